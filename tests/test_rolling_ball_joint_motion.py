"""benchmarks/rolling_ball_joint_motion.py: the joint-space controller the probe swaps in for the env's."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import rolling_ball_joint_motion as probe

from lerobot_ahead.sim.controller import yaw_of_rotation


def test_the_joint_motion_controller_reaches_the_pose_within_every_joints_limits():
    """A 60 cm move down and across: the TCP ends within 3 mm of the target with the hand pointing down at the
    commanded yaw, no joint's reference speed exceeds its datasheet limit, no change of speed its acceleration
    limit, and the path is not the straight line (the joints move on their own profiles)."""
    controller = probe.JointMotionController()
    start, _ = controller.tcp_pose()
    target, dt = start + np.array([0.15, 0.45, -0.35]), 1.0 / 30.0
    qd_max, qdd_max = np.array(controller.limits.qd_max), np.array(controller.limits.qdd_max)
    speeds, path = [np.zeros(7)], []
    for _ in range(60):
        controller.step(target, 0.5, dt)
        speeds.append(controller.qd_ref.copy())
        path.append(controller.tcp_pose(controller.q_ref)[0])
    speeds = np.array(speeds)
    assert np.all(np.abs(speeds) <= qd_max + 1e-9)
    assert np.all(np.abs(np.diff(speeds, axis=0)) <= qdd_max * dt + 1e-9)
    position, rotation = controller.tcp_pose(controller.q_ref)
    assert np.linalg.norm(position - target) < 3e-3
    assert abs(yaw_of_rotation(rotation) - 0.5) < 0.01 and rotation[2, 2] < -0.999
    line = (target - start) / np.linalg.norm(target - start)
    off_line = [np.linalg.norm((p - start) - np.dot(p - start, line) * line) for p in path]
    assert max(off_line) > 0.02


def test_the_expert_with_joint_motion_stops_a_slow_ball_and_the_row_counts_it():
    row = probe.run_cell("joint", 10.0, "constant", 1)
    assert row["successes"] == 1 and row["failed_seeds"] == [] and row["pc_success"] == 100.0
    assert row["controller"] == "joint" and row["episodes"] == 1
