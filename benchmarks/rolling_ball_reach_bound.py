"""How many rolling-ball episodes no hand within the arm's end-effector caps could block in time (a bound).

Paper: Appendix B "Rolling ball" (the gripper must stop the ball; in the acceleration regime it rolls
down a 5-15 degree incline). The scripted expert (`lerobot_ahead/experts/ball_expert.py`) fails only
where its simulated reach finds no point of the ball's path that the hand reaches before the ball; this
script bounds how many of those episodes any controller with the same limits could still save:

    .venv/bin/python benchmarks/rolling_ball_reach_bound.py [--episodes 100] [--speeds 20 25 30] \\
        [--tolerances 0 0.03 0.1] [--regime accelerate] [--out docs/benchmarks/rolling_ball_reach_bound.json]

An episode counts as *unreachable* with tolerance ``r`` when for every point of the ball's path before
the board's end, at 1/120 s steps, ``latency + t_min(d) > t``: ``t`` the time the ball is there, ``d``
the straight-line distance from the TCP at reset to within ``r`` of the ball's surface, ``t_min`` the
bang-bang time over ``d`` at the end-effector caps (1 m/s, 5 m/s^2 by default) from rest to rest,
ignoring the arm's joint limits, its braking curve and its orientation. That is optimistic, so the
counts are a lower bound on the episodes no reach can block; ``r`` = 0 asks for the TCP to touch the
ball, 10 cm lets any part of the hand within 10 cm of it count. Same env seeds as
`benchmarks/expert_success.py` (``SEED_BASE + i``), default 158 ms latency.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

SEED_BASE = 500_000
PATH_STEP_S = 1.0 / 120.0
HORIZON_S = 4.0


def unreachable(env, tolerance_m: float) -> bool:
    """Whether no point of the ball's path (before the board's end) can be touched in time, within
    ``tolerance_m`` of the ball's surface, by a straight-line bang-bang move from the TCP at reset."""
    from lerobot_ahead.envs.scenes.rolling_ball import BALL_RADIUS_M, BOARD_HALF_LENGTH_M
    from lerobot_ahead.experts.ball_expert import min_reach_time_s

    state, scene, limits = env.privileged_state(), env.scene, env.controller.limits
    board_end = BOARD_HALF_LENGTH_M * math.cos(scene.episode.slope_rad)
    for dt in np.arange(0.0, HORIZON_S, PATH_STEP_S):
        ball = env.predict_object_position(state.time_s + dt)
        if float(np.dot(ball - scene.board_point(0.0), scene.motion_direction())) > board_end:
            return True
        distance = max(float(np.linalg.norm(ball - state.tcp_position)) - BALL_RADIUS_M - tolerance_m, 0.0)
        if state.latency_s + min_reach_time_s(distance, limits.ee_speed_max_m_s, limits.ee_accel_max_m_s2) <= dt:
            return False
    return True


def make_env(speed_cm_s: float, regime: str):
    """The rolling-ball gymnasium env of a cell (as the benchmark builds it) and its unwrapped env."""
    import gymnasium as gym
    from lerobot.envs.configs import EnvConfig

    import lerobot_ahead  # noqa: F401

    cfg = EnvConfig.get_choice_class("dyn_rolling_ball")(speed_cm_s=speed_cm_s, regime=regime)
    gym_env = gym.make(cfg.gym_id, disable_env_checker=True, **cfg.gym_kwargs)
    return gym_env, gym_env.unwrapped


def count_unreachable(speed_cm_s: float, regime: str, episodes: int, tolerances: list[float]) -> dict[float, int]:
    """Unreachable episodes of a rolling-ball cell, per tolerance (seeds ``SEED_BASE + i``)."""
    gym_env, env = make_env(speed_cm_s, regime)
    counts = dict.fromkeys(tolerances, 0)
    for i in range(episodes):
        env.reset(seed=SEED_BASE + i)
        for tolerance in tolerances:
            counts[tolerance] += unreachable(env, tolerance)
    gym_env.close()
    return counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--speeds", type=float, nargs="*", default=[20.0, 25.0, 30.0])
    parser.add_argument("--tolerances", type=float, nargs="*", default=[0.0, 0.03, 0.1], help="metres")
    parser.add_argument("--regime", default="accelerate")
    parser.add_argument("--out", type=Path, default=Path("docs/benchmarks/rolling_ball_reach_bound.json"))
    args = parser.parse_args()
    print(f"unreachable episodes of {args.episodes} (straight-line bang-bang bound), regime {args.regime}")
    rows = []
    for speed in args.speeds:
        counts = count_unreachable(speed, args.regime, args.episodes, args.tolerances)
        print(f"{speed:5g} cm/s  " + "  ".join(f"tolerance {t:g} m: {n}" for t, n in counts.items()), flush=True)
        rows.append({"speed_cm_s": speed, "unreachable_by_tolerance_m": {str(t): n for t, n in counts.items()}})
    settings = {
        "episodes": args.episodes,
        "regime": args.regime,
        "tolerances_m": args.tolerances,
        "seed_range": [SEED_BASE, SEED_BASE + args.episodes - 1],
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"settings": settings, "results": rows}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
