"""Would a controller that moves every joint at its full speed lift the rolling ball's hardest cell? (a probe)

Paper: Appendix B "Rolling ball" (the gripper must stop the ball; in the acceleration regime it rolls down a
5-15 degree incline). The env's controller (`lerobot_ahead/sim/controller.py`) executes an end-effector target
along a straight line of the TCP; on the inclined ball at 30 cm/s the scripted expert stops 91 of 100 balls
and its search never touches the other nine, while `rolling_ball_reach_bound.py --joint-bound` finds all but
one of them touchable by some motion within the Panda's joint limits (docs/expert_success.md, "What is left
below 95%"). This script measures the gap between the two: the same expert (searches included), the same
episodes, the same latency and servos, with the env's controller replaced by :class:`JointMotionController`,
which moves the arm in joint space, each joint on its own time-optimal profile towards the inverse-kinematics
solution of the commanded target (an industrial arm's joint move, "MoveJ", against its linear move; every joint
at its full speed, none slowed to keep the hand on a line). It is a measurement device, not an env option: every
dataset and measured policy of this project uses the straight-line controller.

    .venv/bin/python benchmarks/rolling_ball_joint_motion.py [--speed 30] [--regime accelerate] \\
        [--episodes 100] [--out docs/benchmarks/rolling_ball_joint_motion.json]

Same env seeds as `benchmarks/expert_success.py` (500000 + i). Prints a table (controller, successes, standard
error) and writes JSON with the per-episode outcomes; ``--controllers straight joint`` (the default) runs both,
so the straight-line row reproduces the benchmark's cell in the same run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mink
import numpy as np

from lerobot_ahead.sim.controller import EndEffectorController, rotation_down_with_yaw, yaw_of_rotation
from lerobot_ahead.sim.panda import TCP_SITE

SEED_BASE = 500_000
IK_ITERATIONS = 40
IK_TOLERANCE_M = 2e-4


class JointMotionController(EndEffectorController):
    """Joint-space execution of the same (x, y, z, yaw) targets: inverse kinematics of the target pose (hand
    pointing down, rotated by yaw; the posture task keeps the elbow near the ready pose, as in the env's
    controller), then every joint towards its goal on its own profile: speed ``min(qd_max, sqrt(2 qdd_max d))``
    (the full bang-bang braking curve; the env's Cartesian one keeps half its budget), the change of speed capped
    by ``qdd_max dt``. Nothing holds the hand down or on a line between targets. Like the env's controller, a step
    leaves the kinematics (:meth:`tcp_pose` without an argument) at the joint reference it started from, so the
    expert's simulated reach reads both controllers alike."""

    def __init__(self) -> None:
        super().__init__()
        self._ik_configuration = mink.Configuration(self._model)
        self._ik_task = mink.FrameTask(TCP_SITE, "site", position_cost=1.0, orientation_cost=0.5)
        self._ik_limits = [mink.ConfigurationLimit(self._model)]

    def reset(self, q_arm: np.ndarray) -> None:  # called by EndEffectorController.__init__ too
        super().reset(q_arm)
        self._goal_key: tuple[float, ...] | None = None
        self._q_goal = np.asarray(q_arm, float).copy()

    def _goal(self, target_position: np.ndarray, target_yaw: float) -> np.ndarray:
        key = (*np.round(target_position, 5), round(target_yaw, 4))
        if key == self._goal_key:
            return self._q_goal
        q_full = self._ik_configuration.q.copy()
        q_full[self._arm_qpos_adr] = self._q_goal
        self._ik_configuration.update(q_full)
        self._ik_task.set_target(
            mink.SE3.from_rotation_and_translation(
                mink.SO3.from_matrix(rotation_down_with_yaw(target_yaw)), np.asarray(target_position, float)
            )
        )
        for _ in range(IK_ITERATIONS):
            velocity = mink.solve_ik(
                self._ik_configuration,
                [self._ik_task, self._posture_task],
                1.0,
                solver="daqp",
                damping=1e-3,
                limits=self._ik_limits,
            )
            self._ik_configuration.integrate_inplace(velocity, 1.0)
            if np.linalg.norm(self._ik_task.compute_error(self._ik_configuration)[:3]) < IK_TOLERANCE_M:
                break
        self._goal_key, self._q_goal = key, self._ik_configuration.q[self._arm_qpos_adr].copy()
        return self._q_goal

    def step(self, target_position: np.ndarray, target_yaw: float, dt: float) -> np.ndarray:
        _, rotation = self.tcp_pose(self.q_ref)
        yaw = yaw_of_rotation(rotation)
        goal = self._goal(target_position, yaw + math.remainder(target_yaw - yaw, 2 * math.pi))
        error = goal - self.q_ref
        qd_max, qdd_max = np.array(self.limits.qd_max), np.array(self.limits.qdd_max)
        cap = np.minimum(qd_max, np.sqrt(2.0 * qdd_max * np.abs(error)))
        desired = np.clip(self.gains.position_gain * error, -cap, cap)
        self.qd_ref = self.qd_ref + np.clip(desired - self.qd_ref, -qdd_max * dt, qdd_max * dt)
        self.q_ref = np.clip(self.q_ref + self.qd_ref * dt, np.array(self.limits.q_min), np.array(self.limits.q_max))
        return self.q_ref


def run_cell(controller: str, speed_cm_s: float, regime: str, episodes: int) -> dict:
    """The scripted expert over ``episodes`` seeds with the env's controller or the joint-motion one."""
    from tqdm import tqdm

    from lerobot_ahead.envs.configs import DynRollingBallEnvConfig
    from lerobot_ahead.scripts.drivers import ExpertDriver

    driver = ExpertDriver(DynRollingBallEnvConfig(speed_cm_s=speed_cm_s, regime=regime))
    if controller == "joint":
        driver.env.controller = JointMotionController()
    outcomes, searched, start = [], 0, time.perf_counter()
    for index in tqdm(range(episodes), desc=f"{controller} {speed_cm_s:g} cm/s {regime}"):
        observation, _ = driver.reset(SEED_BASE + index)
        done, info = False, {"is_success": False}
        while not done:
            observation, _, terminated, truncated, info = driver.step(driver.act(observation))
            done = terminated or truncated
        outcomes.append(bool(info["is_success"]))
        searched += int(getattr(driver.expert, "search_rollouts", 0) > 0)
    driver.close()
    n, k = len(outcomes), sum(outcomes)
    p = k / n
    return {
        "controller": controller,
        "speed_cm_s": speed_cm_s,
        "regime": regime,
        "episodes": n,
        "successes": k,
        "pc_success": 100.0 * p,
        "stderr": 100.0 * math.sqrt(p * (1 - p) / n),
        "searched": searched,
        "failed_seeds": [SEED_BASE + i for i, ok in enumerate(outcomes) if not ok],
        "wall_s": time.perf_counter() - start,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--speed", type=float, default=30.0)
    parser.add_argument("--regime", default="accelerate")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--controllers", nargs="+", choices=("straight", "joint"), default=["straight", "joint"])
    parser.add_argument("--out", default="docs/benchmarks/rolling_ball_joint_motion.json")
    args = parser.parse_args()
    rows = [run_cell(name, args.speed, args.regime, args.episodes) for name in args.controllers]
    print(f"\n| controller | success % (n={args.episodes}) | searched | failed seeds | wall [s] |")
    print("|---|---:|---:|---|---:|")
    for row in rows:
        print(
            f"| {row['controller']} | {row['pc_success']:.0f} ± {row['stderr']:.1f} | {row['searched']} | "
            f"{row['failed_seeds']} | {row['wall_s']:.0f} |"
        )
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        meta = {"command": "python benchmarks/rolling_ball_joint_motion.py", "seed_base": SEED_BASE, **vars(args)}
        out.write_text(json.dumps({"meta": meta, "results": rows}, indent=2) + "\n")
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
