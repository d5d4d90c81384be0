"""The MuJoCo xArm 7 twin: published kinematics, the SDK seam's conventions, and the driver's guards on it."""

import math
from pathlib import Path

import numpy as np
import pytest

from lerobot_ahead.robots.xarm7 import EE_KEYS, JOINT_KEYS, XArm7, XArm7Config, XArm7TwinCameraConfig, XArmSDK
from lerobot_ahead.robots.xarm7.errors import XArmFaultError
from lerobot_ahead.robots.xarm7.mujoco_sdk import MujocoXArmAPI, connect_twin, find_twin, release_twin
from lerobot_ahead.robots.xarm7.safety import XARM7_JOINT_LIMITS_DEG
from lerobot_ahead.robots.xarm7.twin import XArm7Twin
from lerobot_ahead.robots.xarm7.twin_kinematics import XArm7Kinematics
from lerobot_ahead.robots.xarm7.twin_options import TwinOptions, parse_twin_address
from lerobot_ahead.sim.xarm7 import XARM7_HOME_Q, XARM7_JOINT_RANGES_DEG, XARM7_MDH


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture(scope="module")
def kinematics() -> XArm7Kinematics:
    return XArm7Kinematics()


def make_twin(**options) -> tuple[XArm7Twin, MujocoXArmAPI, FakeClock]:
    clock = FakeClock()
    twin = XArm7Twin(TwinOptions(**options), wall_clock=clock)
    return twin, MujocoXArmAPI(twin), clock


def home_with_j1(j1: float) -> np.ndarray:
    q = np.array(XARM7_HOME_Q)
    q[0] = j1
    return q


def ready(sdk: MujocoXArmAPI, mode: int = 1) -> None:
    assert sdk.motion_enable(True) == 0 and sdk.set_mode(mode) == 0 and sdk.set_state(0) == 0


def make_robot(tmp_path: Path, address: str, **overrides) -> XArm7:
    config = XArm7Config(ip=address, sdk_backend="mujoco", calibration_dir=tmp_path, watchdog_thread=False, **overrides)
    return XArm7(config)


def _mdh_flange(q: np.ndarray) -> np.ndarray:
    """Flange position from UFACTORY's modified DH table by plain matrix products (independent of MJCF)."""
    transform = np.eye(4)
    for (a, d, alpha), qi in zip(XARM7_MDH, q, strict=True):
        ca, sa, cq, sq = math.cos(alpha), math.sin(alpha), math.cos(qi), math.sin(qi)
        link = np.array(
            [[cq, -sq, 0, a], [sq * ca, cq * ca, -sa, -sa * d], [sq * sa, cq * sa, ca, ca * d], [0, 0, 0, 1]]
        )
        transform = transform @ link
    return transform[:3, 3]


# ------------------------------------------------------------------------------------------ model
def test_zero_pose_is_ufactorys_and_the_joint_ranges_are_the_drivers(kinematics):
    position, rotation = kinematics.tcp(np.zeros(7))
    assert position == pytest.approx([0.206, 0.0, 0.1205 - 0.172], abs=1e-9)  # flange 206/0/120.5 mm, TCP below
    assert rotation == pytest.approx(np.diag([1.0, -1.0, -1.0]), abs=1e-9)  # roll = 180 deg
    assert XARM7_JOINT_RANGES_DEG == XARM7_JOINT_LIMITS_DEG
    ranges = kinematics.model.jnt_range[[kinematics.model.joint(f"xarm_joint{i}").id for i in range(1, 8)]]
    assert np.degrees(ranges) == pytest.approx(np.array(XARM7_JOINT_LIMITS_DEG), abs=1e-4)


def test_mjcf_chain_matches_the_dh_table_at_random_joints(kinematics):
    rng = np.random.default_rng(0)
    flange = kinematics.model.body("xarm_link7").id
    for _ in range(20):
        q = rng.uniform(kinematics.q_min, kinematics.q_max)
        kinematics.tcp(q)
        assert kinematics.data.xpos[flange] == pytest.approx(_mdh_flange(q), abs=1e-9)


def test_home_pose_and_ik_round_trip(kinematics):
    position, rotation = kinematics.tcp(np.array(XARM7_HOME_Q))
    assert position == pytest.approx([0.4, 0.0, 0.3], abs=1e-4)
    assert rotation == pytest.approx(np.diag([1.0, -1.0, -1.0]), abs=1e-4)
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = np.array(XARM7_HOME_Q) + rng.uniform(-0.4, 0.4, 7)
        pose = kinematics.forward(q)
        solution = kinematics.inverse(pose, np.array(XARM7_HOME_Q))
        assert solution is not None and kinematics.forward(solution)[:3] == pytest.approx(pose[:3], abs=2e-4)
    assert kinematics.inverse(np.array([1.5, 0.0, 0.3, math.pi, 0.0, 0.0]), np.array(XARM7_HOME_Q)) is None


# ------------------------------------------------------------------------------------------ SDK seam
def test_twin_client_satisfies_the_sdk_protocol_and_addresses_share_twins():
    address = "proto?scene=xarm_rolling_ball&seed=4&speed=20"
    assert parse_twin_address(address) == TwinOptions(scene="xarm_rolling_ball", seed=4, speed_cm_s=20.0)
    with pytest.raises(ValueError, match="valid options"):
        parse_twin_address("twin?colour=red")
    robot_side, teleop_side = connect_twin(address), connect_twin(address)
    try:
        assert isinstance(robot_side, XArmSDK)
        assert robot_side.twin is teleop_side.twin is find_twin(address) is find_twin(None)
        assert connect_twin("other").twin is not robot_side.twin
    finally:
        release_twin(address)
        release_twin("other")


def test_units_codes_and_modes_follow_the_sdk():
    twin, sdk, _ = make_twin()
    code, degrees = sdk.get_servo_angle(is_radian=False)
    assert code == 0 and degrees == pytest.approx(np.degrees(XARM7_HOME_Q).tolist())
    code, pose = sdk.get_position(is_radian=False)
    assert pose == pytest.approx([400.0, 0.0, 300.0, 180.0, 0.0, 0.0], abs=0.2)
    q = home_with_j1(0.05)
    assert sdk.set_servo_angle_j(q) == 9  # stopped until enabled and set_state(0)
    ready(sdk, mode=0)
    assert sdk.set_servo_angle_j(q) == 0 and twin.time == 0.0  # mode 0: accepted, no motion
    assert sdk.set_servo_angle_j(np.radians([0, 0, 0, -20, 0, 0, 0])) == -8  # outside J4's range
    assert sdk.set_fence_mode(True) == [0]
    sdk.disconnect()
    assert sdk.get_servo_angle() == (-1, None) and not sdk.connected


def test_lockstep_servo_command_advances_one_period_and_errors_stop_the_arm():
    twin, sdk, clock = make_twin()
    ready(sdk)
    q = home_with_j1(0.08)
    assert sdk.set_servo_angle_j(q) == 0
    assert twin.time == pytest.approx(1 / 30) and 0.06 < twin.joints()[0] <= 0.0801  # a servo's small lag
    clock.now += 5.0
    sdk.get_servo_angle()  # streaming: reads never move time
    assert twin.time == pytest.approx(1 / 30)
    assert sdk.set_servo_angle_j(q) == 0 and twin.time == pytest.approx(2 / 30)
    assert twin.joints()[0] == pytest.approx(0.08, abs=0.002)
    twin.raise_error(31, "test")
    assert sdk.set_servo_angle_j(q) == 1 and sdk.state == 4
    assert sdk.clean_error() == 0 and sdk.set_state(0) == 0 and sdk.set_servo_angle_j(q) == 0


def test_realtime_clock_moves_the_world_with_the_wall_clock_not_with_commands():
    twin, sdk, clock = make_twin(clock="realtime")
    ready(sdk)
    assert sdk.set_servo_angle_j(home_with_j1(0.08)) == 0 and twin.time == 0.0  # the command only sets the target
    clock.now += 0.1
    assert sdk.get_servo_angle()[1][0] == pytest.approx(0.08, abs=0.002) and twin.time == pytest.approx(0.1)


def test_teaching_mode_follows_the_hand_on_the_wall_clock_and_the_gripper_needs_enabling():
    _, sdk, clock = make_twin()
    ready(sdk, mode=2)
    target = home_with_j1(0.3)
    sdk.move_by_hand(target)
    sdk.set_gripper_position(0)
    clock.now += 0.5
    assert sdk.get_servo_angle()[1][0] == pytest.approx(0.3, abs=0.01)  # 0.5 s at up to 180 deg/s
    assert sdk.get_gripper_position()[1] == pytest.approx(850, abs=5)  # not enabled: it did not move
    sdk.set_gripper_enable(True)
    clock.now += 1.0
    assert sdk.get_gripper_position()[1] < 20


def test_twin_camera_renders_224_frames_of_the_robots_twin(tmp_path):
    robot = make_robot(tmp_path, "cam?scene=xarm_ballistic_catch", cameras={"front": XArm7TwinCameraConfig()})
    robot.connect()
    try:
        observation = robot.get_observation()
        assert observation["front"].shape == (224, 224, 3) and observation["front"].dtype == np.uint8
        assert observation["front"].std() > 5  # a scene, not a blank frame
        assert observation["ee.z.pos"] == pytest.approx(0.3, abs=1e-3)
    finally:
        robot.disconnect()
        release_twin("cam?scene=xarm_ballistic_catch")


# ------------------------------------------------------------------------------------------ guards
def test_workspace_box_clips_on_the_twin_and_the_controller_fence_stops_a_raw_client(tmp_path):
    address = "fence"
    robot = make_robot(tmp_path, address, control_mode="ee")
    robot.connect()
    try:
        observation = robot.get_observation()
        target = {**{k: observation[k] for k in EE_KEYS}, "ee.z.pos": -0.05, "gripper.pos": 1.0}
        for _ in range(20):
            robot.send_action(target)
        assert "workspace_clip" in [e.guard for e in robot.last_guard_events]
        assert robot.get_observation()["ee.z.pos"] == pytest.approx(0.05, abs=0.003)  # held on the box floor
        raw = connect_twin(address)  # a second client ignoring the driver: the controller's fence
        pose = raw.get_position()[1]
        assert raw.set_servo_cartesian([50.0, 300.0, 300.0, *pose[3:]]) == 1 and raw.error_code == 35  # x < 100 mm
        with pytest.raises(XArmFaultError, match="C35"):
            robot.get_observation()
        robot.clear_fault()
        assert robot.fault is None and robot.get_observation()["ee.z.pos"] == pytest.approx(0.05, abs=0.003)
    finally:
        robot.disconnect()
        release_twin(address)


def test_joint_limit_guard_halts_on_the_twin(tmp_path):
    robot = make_robot(tmp_path, "joints", max_joint_step_rad=3.0)
    robot.connect()
    try:
        observation = robot.get_observation()
        q = np.array([observation[k] for k in JOINT_KEYS])
        target = q.copy()
        target[3] = math.radians(-8.0)  # J4's limit is -11 deg, its guard at -6 deg
        sent = robot.send_action({**dict(zip(JOINT_KEYS, target, strict=True)), "gripper.pos": 1.0})
        assert [e.guard for e in robot.last_guard_events] == ["joint_limit"]
        assert sent["joint_4.pos"] == pytest.approx(q[3]) and robot.get_observation()["joint_4.pos"] == pytest.approx(
            q[3], abs=1e-3
        )
    finally:
        robot.disconnect()
        release_twin("joints")


def test_pressing_into_the_table_raises_the_collision_error():
    twin, sdk, _ = make_twin()
    ready(sdk)
    pose = sdk.get_position()[1]
    codes = []
    for z in [*np.linspace(pose[2], -30.0, 20), *[-30.0] * 10]:
        codes.append(sdk.set_servo_cartesian([*pose[:2], z, *pose[3:]]))
    assert sdk.error_code == 31 and codes[-1] == 1 and sdk.state == 4
    assert twin.tcp_pose()[2] > 0.0  # stopped on the table, not through it
