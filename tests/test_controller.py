"""The Panda model and its end-effector controller: published kinematics, limits, no teleporting."""

import math

import mujoco
import numpy as np
import pytest

from lerobot_ahead.sim.controller import (
    EndEffectorController,
    GripperReference,
    rotation_down_with_yaw,
    yaw_of_rotation,
)
from lerobot_ahead.sim.panda import HAND_BODY, JOINT_NAMES, PANDA_HOME_Q, PandaLimits
from lerobot_ahead.sim.scene_builder import SceneBuilder

HOME = np.array(PANDA_HOME_Q)


def test_forward_kinematics_matches_franka_dh_at_zero():
    """Franka's documentation: at q = 0 the flange is at (0.088, 0, 0.926) m in the base frame."""
    model = SceneBuilder().build()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.body(HAND_BODY).xpos, [0.088, 0.0, 0.926], atol=1e-6)


def test_joint_limits_are_the_datasheet_values():
    model = SceneBuilder().build()
    limits = PandaLimits()
    for name, lo, hi in zip(JOINT_NAMES, limits.q_min, limits.q_max, strict=True):
        np.testing.assert_allclose(model.joint(name).range, [lo, hi])


@pytest.mark.parametrize(
    ("target", "yaw"), [((0.55, 0.3, 0.1), 1.5), ((0.45, -0.3, 0.06), 0.5), ((0.6, 0.0, 0.3), -1.0)]
)
def test_reaches_target_within_limits_and_without_teleporting(target, yaw):
    controller = EndEffectorController()
    controller.reset(HOME)
    start, _ = controller.tcp_pose(HOME)
    target = np.array(target)
    dt, limits = 1 / 60, controller.limits
    previous_qd, reached_at = np.zeros(7), None
    for k in range(180):
        q = controller.step(target, yaw, dt)
        qd = controller.qd_ref
        assert np.all(np.abs(qd) <= np.array(limits.qd_max) + 1e-9)
        assert np.all(np.abs(qd - previous_qd) / dt <= np.array(limits.qdd_max) * 1.05)
        previous_qd = qd.copy()
        position, rotation = controller.tcp_pose(q)
        if reached_at is None and np.linalg.norm(position - target) < 0.005:
            reached_at = (k + 1) * dt
    assert reached_at is not None
    # No faster than the 1 m/s end-effector speed cap allows.
    assert reached_at >= np.linalg.norm(target - start) / limits.ee_speed_max_m_s
    assert np.linalg.norm(position - target) < 1e-3
    assert abs(math.remainder(yaw_of_rotation(rotation) - yaw, 2 * math.pi)) < 1e-2
    np.testing.assert_allclose(rotation[:, 2], [0, 0, -1], atol=1e-2)  # still pointing down


def test_rotation_helpers_round_trip():
    for yaw in (-3.0, -1.0, 0.0, 0.7, 3.0):
        assert yaw_of_rotation(rotation_down_with_yaw(yaw)) == pytest.approx(yaw)


def test_gripper_moves_at_the_hand_speed():
    gripper = GripperReference()
    finger = [gripper.step(1.0, 0.01) for _ in range(100)]
    widths = 2 * np.array(finger)
    assert widths[0] == pytest.approx(0.08 - 0.001)  # 0.1 m/s for 10 ms
    assert widths[-1] == pytest.approx(0.0)
    assert np.all(np.diff(widths) >= -0.001 - 1e-12)


def test_torque_limited_arm_follows_its_reference_through_a_moving_grasp():
    """The joint-1 / joint-3 swing: near the ready pose the two axes nearly line up, and an IK solution
    that trades them from step to step is faster than their 87 N m can follow. With the upper-arm roll
    damped (controller docstring) the measured TCP stays within millimetres of the reference through a
    whole expert episode on a fast accelerating belt; without it, 3.5-4 cm (measured on this seed)."""
    from lerobot_ahead.envs.configs import DynConveyorEnvConfig
    from lerobot_ahead.scripts.drivers import ExpertDriver

    driver = ExpertDriver(DynConveyorEnvConfig(speed_cm_s=25.0, regime="accelerate"))
    observation, _ = driver.reset(500009)
    worst, done = 0.0, False
    while not done:
        action = driver.act(observation)
        reference, _ = driver.env.controller.tcp_pose()
        worst = max(worst, float(np.linalg.norm(reference - driver.env.privileged_state().tcp_position)))
        observation, _, terminated, truncated, info = driver.step(action)
        done = terminated or truncated
    driver.close()
    assert worst < 0.015
    assert info["is_success"]
