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

The *whole-hand* bound (``untouchable_by_hand``, per ``--hand-caps`` pair) asks less of a controller still: an
episode is untouchable when no part of the Franka Hand (fingers fully open, palm; each at its best yaw) can touch
the ball anywhere on its path in time, moving from rest in a straight line without having to brake. An
untouchable episode is one no controller with those caps can save, so ``100 - untouchable`` % bounds any
expert's success in the cell from above.

The *joint* bound (``--joint-bound``, ``untouchable_by_joints``) asks what the Panda's joints allow instead of
a straight line: at each point of the ball's path (every 1/30 s, the ball's radius grown by half a step of
its travel), each arm joint anywhere within what its datasheet speed and acceleration limits
(``PandaLimits.qd_max``, ``qdd_max``) let it cover from rest since the latency passed, and inside its
position limits, the fingers at any opening, the TCP within what the env's end-effector caps let it travel
from its start, the hand within ``--joint-max-tilt-deg`` of pointing down. The hand's real collision boxes are
checked against the ball (MuJoCo's ``mj_geomDistance``), every joint moving at once, torque limits, the board
and the arm's own links ignored. An episode is untouchable when no configuration found
puts any hand box on the ball before the board's end: a bounded-box minimisation of that distance
(L-BFGS-B from the previous point's best, the start pose and ``--joint-starts`` random corners and points of
the box)
is numerical evidence, not a proof, that no motion within the Panda's joint limits can touch it.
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


# The Franka Hand around its TCP (lerobot_ahead/sim/panda.py), pointing down, as vertical cylinders whose
# radius is the part's farthest horizontal extent at any yaw (so the bound takes the best yaw for free):
# (radius, lowest, highest point relative to the TCP) [m]. The fingers fully open (8 cm; each link 2.1 cm
# by 1.6 cm, outer faces 5.6 cm from the centre; the gap between them counted as solid) reach from 3 mm
# below the TCP to 4.5 cm above it; the palm (4.6 cm by 20 cm) from 4.34 to 10.34 cm above it. Only these
# bodies count as the gripper in the success check.
HAND_PARTS_M = ((math.hypot(0.0105, 0.056), -0.003, 0.045), (math.hypot(0.023, 0.1), 0.0434, 0.1034))


def distance_to_touch_by_hand(ball_from_tcp: np.ndarray, ball_radius_m: float) -> float:
    """How far the TCP must move, at least, before some part of the hand (HAND_PARTS_M) touches a ball at
    ``ball_from_tcp`` (the ball's centre relative to the TCP): the distance from that point to the
    nearest part's cylinder, less the ball's radius."""
    horizontal = float(np.linalg.norm(ball_from_tcp[:2]))
    height = float(ball_from_tcp[2])
    gaps = [
        math.hypot(max(horizontal - radius, 0.0), max(low - height, height - high, 0.0))
        for radius, low, high in HAND_PARTS_M
    ]
    return max(min(gaps) - ball_radius_m, 0.0)


def min_time_to_pass_s(distance_m: float, speed_max_m_s: float, accel_max_m_s2: float) -> float:
    """Straight-line time over ``distance_m`` from rest at the caps, arriving at any speed (no braking)."""
    if distance_m <= speed_max_m_s**2 / (2.0 * accel_max_m_s2):
        return math.sqrt(2.0 * distance_m / accel_max_m_s2)
    return distance_m / speed_max_m_s + speed_max_m_s / (2.0 * accel_max_m_s2)


def untouchable_by_hand(env, speed_max_m_s: float | None = None, accel_max_m_s2: float | None = None) -> bool:
    """Whether no part of the hand can touch the ball anywhere on its path before the board's end: for
    every point, the latency plus :func:`min_time_to_pass_s` over :func:`distance_to_touch_by_hand` from
    the TCP at reset is later than the ball. Optimistic everywhere (best yaw, the fingers' gap solid, no
    braking, the board and the arm's joints ignored, a touch enough, where the success check wants the
    ball's speed halved), so an untouchable episode is one that no controller with these end-effector
    caps (the env's by default) can save."""
    from lerobot_ahead.envs.scenes.rolling_ball import BALL_RADIUS_M, BOARD_HALF_LENGTH_M

    state, scene, limits = env.privileged_state(), env.scene, env.controller.limits
    speed_max = limits.ee_speed_max_m_s if speed_max_m_s is None else speed_max_m_s
    accel_max = limits.ee_accel_max_m_s2 if accel_max_m_s2 is None else accel_max_m_s2
    board_end = BOARD_HALF_LENGTH_M * math.cos(scene.episode.slope_rad)
    for dt in np.arange(0.0, HORIZON_S, PATH_STEP_S):
        ball = env.predict_object_position(state.time_s + dt)
        if float(np.dot(ball - scene.board_point(0.0), scene.motion_direction())) > board_end:
            return True
        distance = distance_to_touch_by_hand(ball - state.tcp_position, BALL_RADIUS_M)
        if state.latency_s + min_time_to_pass_s(distance, speed_max, accel_max) <= dt:
            return False
    return True


def joint_reach_rad(elapsed_s: float, speed_max: np.ndarray, accel_max: np.ndarray) -> np.ndarray:
    """How far each joint can get from rest in ``elapsed_s`` (bang-bang, arriving at any speed); the same for the
    TCP at the end-effector caps (:func:`min_time_inverse_m`)."""
    elapsed = max(elapsed_s, 0.0)
    accelerating = elapsed <= speed_max / accel_max
    return np.where(accelerating, 0.5 * accel_max * elapsed**2, speed_max * elapsed - speed_max**2 / (2 * accel_max))


class HandBallDistance:
    """Signed distance from the Franka Hand's collision boxes to the ball, as a function of the arm's seven joint
    angles and the two finger positions, on a scratch MjData of the env's model (the env's own state untouched)."""

    def __init__(self, env) -> None:
        import mujoco

        from lerobot_ahead.experts.ball_expert import hand_ball_gap, hand_ball_geoms
        from lerobot_ahead.sim.panda import FINGER_JOINT_NAMES, JOINT_NAMES, TCP_SITE

        self._mujoco, self.model = mujoco, env.model
        self.data = mujoco.MjData(env.model)
        self.data.qpos[:] = env.data.qpos
        self.pairs, self._gap = hand_ball_geoms(env), hand_ball_gap
        ball_joint = self.model.joint("ball_free")
        self._ball_qpos = int(ball_joint.qposadr[0])
        joints = [self.model.joint(n) for n in (*JOINT_NAMES, *FINGER_JOINT_NAMES)]
        self._qpos = np.array([joint.qposadr[0] for joint in joints])
        self.lower, self.upper = self.model.jnt_range[[joint.id for joint in joints]].T
        self._tcp_site = self.model.site(TCP_SITE).id
        self.tcp = np.zeros(3)
        self.tilt_rad = 0.0

    def place_ball(self, centre: np.ndarray) -> None:
        self.data.qpos[self._ball_qpos : self._ball_qpos + 3] = centre

    def __call__(self, q: np.ndarray, inflate_m: float = 0.0) -> float:
        self.data.qpos[self._qpos] = q
        self._mujoco.mj_kinematics(self.model, self.data)
        self.tcp = self.data.site_xpos[self._tcp_site].copy()
        down = -float(self.data.site_xmat[self._tcp_site][8])  # the TCP z axis against the world's -z
        self.tilt_rad = math.acos(min(max(down, -1.0), 1.0))
        return self._gap(self.model, self.data, self.pairs) - inflate_m


def untouchable_by_joints(
    env, starts: int = 8, ee_caps: bool = False, max_tilt_deg: float | None = None, seed: int = 0
) -> bool:
    """Whether no configuration within the Panda's joint limits (module docstring, the joint bound) puts a hand box
    on the ball anywhere on its path before the board's end."""
    from scipy.optimize import minimize

    from lerobot_ahead.envs.scenes.rolling_ball import BOARD_HALF_LENGTH_M
    from lerobot_ahead.sim.panda import FINGER_JOINT_NAMES, JOINT_NAMES

    state, scene, limits = env.privileged_state(), env.scene, env.controller.limits
    distance = HandBallDistance(env)
    q_start = env.data.qpos[[env.model.joint(n).qposadr[0] for n in (*JOINT_NAMES, *FINGER_JOINT_NAMES)]].copy()
    tcp_start = state.tcp_position
    speed_max, accel_max = np.array(limits.qd_max), np.array(limits.qdd_max)
    board_end = BOARD_HALF_LENGTH_M * math.cos(scene.episode.slope_rad)
    rng = np.random.default_rng(seed)
    step = 1.0 / 30.0
    best = q_start.copy()
    max_tilt = math.inf if max_tilt_deg is None else math.radians(max_tilt_deg)
    for dt in np.arange(step, HORIZON_S, step):
        ball = env.predict_object_position(state.time_s + dt)
        if float(np.dot(ball - scene.board_point(0.0), scene.motion_direction())) > board_end:
            return True
        # Half a step of the ball's travel either side, and the joints' reach at the later end of it.
        travel = float(np.linalg.norm(env.predict_object_position(state.time_s + dt + step / 2) - ball))
        elapsed = dt + step / 2 - state.latency_s
        if elapsed <= 0:
            continue
        reach = np.concatenate([joint_reach_rad(elapsed, speed_max, accel_max), [np.inf, np.inf]])
        low, high = np.maximum(q_start - reach, distance.lower), np.minimum(q_start + reach, distance.upper)
        bounds = list(zip(low, high, strict=True))
        ee_reach = math.inf
        if ee_caps:
            ee_reach = min_time_inverse_m(elapsed, limits.ee_speed_max_m_s, limits.ee_accel_max_m_s2)
        distance.place_ball(ball)

        def violations(q: np.ndarray, travel: float = travel, ee_reach: float = ee_reach) -> tuple[float, float]:
            """(gap to the ball, how far the TCP reach and the tilt are exceeded) at ``q``."""
            gap = distance(q, travel)
            excess = max(float(np.linalg.norm(distance.tcp - tcp_start)) - ee_reach, 0.0)
            return gap, excess + max(distance.tilt_rad - max_tilt, 0.0)

        def objective(q: np.ndarray, violations=violations) -> float:
            gap, excess = violations(q)
            return max(gap, -1e-3) + 10.0 * excess  # no credit for overlap beyond a touch

        guesses = [np.clip(best, low, high), np.clip(q_start, low, high)]
        guesses += [low + (high - low) * rng.integers(0, 2, len(low)) for _ in range(starts // 2)]
        guesses += [rng.uniform(low, high) for _ in range(starts - starts // 2)]
        best_gap = math.inf
        for guess in guesses:
            result = minimize(objective, guess, method="L-BFGS-B", bounds=bounds)
            gap, excess = violations(result.x)
            if gap <= 0.0 and excess <= 1e-6:
                return False
            if result.fun < best_gap:
                best_gap, best = float(result.fun), result.x
    return True


def min_time_inverse_m(elapsed_s: float, speed_max_m_s: float, accel_max_m_s2: float) -> float:
    """How far the TCP can get from rest in ``elapsed_s`` at the end-effector caps (the inverse of
    :func:`min_time_to_pass_s`)."""
    return float(joint_reach_rad(elapsed_s, np.float64(speed_max_m_s), np.float64(accel_max_m_s2)))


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


def count_untouchable_by_hand(
    speed_cm_s: float, regime: str, episodes: int, caps: list[tuple[float, float]]
) -> list[int]:
    """Episodes of a rolling-ball cell no part of the hand can touch in time, per (speed, acceleration) cap."""
    gym_env, env = make_env(speed_cm_s, regime)
    counts = [0] * len(caps)
    for i in range(episodes):
        env.reset(seed=SEED_BASE + i)
        for j, (speed_max, accel_max) in enumerate(caps):
            counts[j] += untouchable_by_hand(env, speed_max, accel_max)
    gym_env.close()
    return counts


def count_untouchable_by_joints(
    speed_cm_s: float, regime: str, episodes: int, starts: int, max_tilt_deg: float
) -> tuple[int, list[int]]:
    """Episodes of a rolling-ball cell the joint bound finds untouchable (within the env's end-effector caps, the
    hand within ``max_tilt_deg`` of pointing down), and their seeds."""
    from tqdm import tqdm

    gym_env, env = make_env(speed_cm_s, regime)
    seeds = []
    for i in tqdm(range(episodes), desc=f"joint bound {speed_cm_s:g} cm/s", leave=False):
        env.reset(seed=SEED_BASE + i)
        if untouchable_by_joints(env, starts=starts, ee_caps=True, max_tilt_deg=max_tilt_deg):
            seeds.append(SEED_BASE + i)
    gym_env.close()
    return len(seeds), seeds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--speeds", type=float, nargs="*", default=[20.0, 25.0, 30.0])
    parser.add_argument("--tolerances", type=float, nargs="*", default=[0.0, 0.03, 0.1], help="metres")
    parser.add_argument("--regime", default="accelerate")
    parser.add_argument(
        "--hand-caps",
        type=float,
        nargs="*",
        default=[1.0, 5.0, 1.7, 13.0],
        help="(m/s, m/s^2) pairs for the whole-hand bound: the env's default caps and the Panda datasheet's",
    )
    parser.add_argument(
        "--joint-bound", action="store_true", help="also the joint bound (seconds per episode; module docstring)"
    )
    parser.add_argument("--joint-starts", type=int, default=8, help="random starts per path point (joint bound)")
    parser.add_argument("--joint-max-tilt-deg", type=float, default=5.0, help="the hand's tilt from down, at most")
    parser.add_argument("--out", type=Path, default=Path("docs/benchmarks/rolling_ball_reach_bound.json"))
    args = parser.parse_args()
    if args.joint_starts < 0 or args.joint_max_tilt_deg < 0:
        parser.error("--joint-starts and --joint-max-tilt-deg must be >= 0")
    if len(args.hand_caps) % 2:
        parser.error("--hand-caps takes (m/s, m/s^2) pairs: an even count of numbers")
    caps = list(zip(args.hand_caps[::2], args.hand_caps[1::2], strict=True))
    print(f"unreachable episodes of {args.episodes} (straight-line bang-bang bound), regime {args.regime}")
    rows = []
    for speed in args.speeds:
        counts = count_unreachable(speed, args.regime, args.episodes, args.tolerances)
        by_hand = count_untouchable_by_hand(speed, args.regime, args.episodes, caps)
        text = "  ".join(f"tolerance {t:g} m: {n}" for t, n in counts.items())
        text += "  " + "  ".join(
            f"whole hand at {v:g} m/s, {a:g} m/s^2: {n}" for (v, a), n in zip(caps, by_hand, strict=True)
        )
        row = {
            "speed_cm_s": speed,
            "unreachable_by_tolerance_m": {str(t): n for t, n in counts.items()},
            "untouchable_by_hand": [
                {"ee_speed_max_m_s": v, "ee_accel_max_m_s2": a, "episodes": n}
                for (v, a), n in zip(caps, by_hand, strict=True)
            ],
        }
        if args.joint_bound:
            n, seeds = count_untouchable_by_joints(
                speed, args.regime, args.episodes, args.joint_starts, args.joint_max_tilt_deg
            )
            text += f"  joints + end-effector caps + hand down: {n}"
            row["untouchable_by_joints"] = {"episodes": n, "seeds": seeds}
        print(f"{speed:5g} cm/s  {text}", flush=True)
        rows.append(row)
    settings = {
        "episodes": args.episodes,
        "regime": args.regime,
        "tolerances_m": args.tolerances,
        "hand_parts_m": [list(part) for part in HAND_PARTS_M],
        "seed_range": [SEED_BASE, SEED_BASE + args.episodes - 1],
    }
    if args.joint_bound:
        settings["joint_bound"] = {"starts": args.joint_starts, "max_tilt_deg": args.joint_max_tilt_deg}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"settings": settings, "results": rows}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
