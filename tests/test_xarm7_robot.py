"""The `XArm7` driver against a scripted `XArmAPI` stand-in: units, both modes, every guard, faults."""

import itertools
import math
import time
from dataclasses import dataclass

import draccus
import numpy as np
import pytest
from lerobot.cameras.camera import Camera
from lerobot.cameras.opencv import OpenCVCameraConfig
from lerobot.robots import RobotConfig, make_robot_from_config

from lerobot_ahead.robots.xarm7 import (
    EE_KEYS,
    JOINT_KEYS,
    XArm7,
    XArm7Config,
)
from lerobot_ahead.robots.xarm7.scripted_sdk import HOME_ANGLES, ScriptedXArmAPI

IP = "192.168.1.185"
NO_CAPS = {"max_ee_speed_m_s": 100.0, "max_ee_acc_m_s2": 1e6, "max_ee_step_m": 1.0, "max_joint_step_rad": 3.0}
SMALL_BOX = {"workspace_min_m": (0.3, -0.2, 0.1), "workspace_max_m": (0.5, 0.2, 0.16)}  # home TCP z = 0.15


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def make_robot(tmp_path, sdk=None, clock=None, **overrides):
    sdk = sdk or ScriptedXArmAPI(IP)
    config = XArm7Config(ip=IP, calibration_dir=tmp_path, watchdog_thread=False, **overrides)
    return XArm7(config, sdk_factory=lambda ip: sdk, clock=clock or FakeClock()), sdk


def joint_action(q, gripper=1.0):
    return {**dict(zip(JOINT_KEYS, q, strict=True)), "gripper.pos": gripper}


def ee_action(pose, gripper=1.0):
    return {**dict(zip(EE_KEYS, pose, strict=True)), "gripper.pos": gripper}


def motion_calls(sdk):
    return [(n, a) for n, a, _ in sdk.calls if n in ("set_servo_angle_j", "set_servo_cartesian")]


class ScriptedCamera(Camera):
    """A LeRobot `Camera` that returns a 480 x 640 frame, like the D435's RGB stream."""

    def __init__(self, config):
        super().__init__(config)
        self.connected = False

    @property
    def is_connected(self) -> bool:
        return self.connected

    @staticmethod
    def find_cameras():
        return []

    def connect(self, warmup: bool = True) -> None:
        self.connected = True

    def read(self):
        return np.full((480, 640, 3), 128, dtype=np.uint8)

    def async_read(self, timeout_ms: float = 200):
        return self.read()

    def read_latest(self, max_age_ms: int = 500):
        return self.read()

    def disconnect(self) -> None:
        self.connected = False


def test_make_robot_from_config_resolves_xarm7_through_lerobots_device_factory(tmp_path):
    config = XArm7Config(ip=IP, sdk_backend="scripted", calibration_dir=tmp_path, watchdog_thread=False)
    robot = make_robot_from_config(config)
    assert type(robot) is XArm7 and robot.config is config and robot.name == "xarm7"
    robot.connect()
    assert isinstance(robot.link.sdk, ScriptedXArmAPI) and robot.is_connected
    robot.disconnect()


def test_the_cli_parses_an_xarm7_config():
    @dataclass
    class Cli:
        robot: RobotConfig

    camera = "{front: {type: opencv, index_or_path: 0, width: 640, height: 480, fps: 30}}"
    args = [
        "--robot.type=xarm7",
        f"--robot.ip={IP}",
        "--robot.control_mode=ee",
        "--robot.workspace_policy=refuse",
        "--robot.workspace_min_m=[0.2,-0.5,0.1]",
        f"--robot.cameras={camera}",
    ]
    robot = draccus.parse(Cli, args=args).robot
    assert isinstance(robot, XArm7Config) and robot.control_mode == "ee"
    assert robot.workspace_min_m == (0.2, -0.5, 0.1) and robot.cameras["front"].width == 640


def test_features_are_scalar_floats_and_224_images(tmp_path):
    camera = OpenCVCameraConfig(index_or_path=0, fps=30, width=640, height=480)
    robot, _ = make_robot(tmp_path, cameras={"front": camera})
    features = robot.observation_features
    assert features["front"] == (224, 224, 3)
    assert all(features[k] is float for k in (*JOINT_KEYS, *EE_KEYS, "gripper.pos"))
    assert list(robot.action_features) == [*JOINT_KEYS, "gripper.pos"]
    ee_robot, _ = make_robot(tmp_path, control_mode="ee", use_gripper=False)
    assert list(ee_robot.action_features) == list(EE_KEYS)


def test_connect_configures_boundary_servo_mode_and_gripper(tmp_path):
    robot, sdk = make_robot(tmp_path, controller_reduced_mode=True)
    robot.connect()
    assert sdk.settings["set_reduced_tcp_boundary"] == [900, 100, 600, -600, 650, 50]
    assert sdk.settings["set_fence_mode"] is True
    assert sdk.settings["set_reduced_max_tcp_speed"] == 500.0 and sdk.settings["set_reduced_mode"] is True
    assert len(sdk.settings["set_reduced_joint_range"]) == 14
    assert sdk.settings["set_gripper_enable"] is True
    assert sdk.mode == 1 and sdk.state != 4


def test_observation_converts_mm_to_m_and_reads_radians(tmp_path):
    q = np.radians([10.0, -20.0, 30.0, 60.0, 5.0, -15.0, 45.0])
    sdk = ScriptedXArmAPI(IP, is_radian=False, angles=q)  # the real SDK's default unit is degrees
    sdk.gripper_pulse = 425.0
    robot, _ = make_robot(
        tmp_path,
        sdk=sdk,
        cameras={"front": OpenCVCameraConfig(index_or_path=0, fps=30, width=640, height=480)},
    )
    robot.cameras["front"] = ScriptedCamera(robot.config.cameras["front"])
    robot.connect()
    observation = robot.get_observation()
    assert [observation[k] for k in JOINT_KEYS] == pytest.approx(q.tolist())
    x_mm, y_mm, z_mm = sdk.pose[:3]
    assert [observation["ee.x.pos"], observation["ee.y.pos"], observation["ee.z.pos"]] == pytest.approx(
        [x_mm / 1000, y_mm / 1000, z_mm / 1000]
    )
    assert observation["ee.yaw.pos"] == pytest.approx(q[6])
    assert observation["gripper.pos"] == pytest.approx(0.5)
    assert observation["front"].shape == (224, 224, 3) and observation["front"].dtype == np.uint8
    assert all(kw.get("is_radian") is True for _, kw in sdk.calls_to("get_servo_angle"))


def test_send_action_joint_mode_streams_servo_j_in_radians(tmp_path):
    robot, sdk = make_robot(tmp_path)
    robot.connect()
    target = np.add(HOME_ANGLES, [0.001, 0.002, 0.0, 0.0, 0.01, 0.0, -0.01])
    sent = robot.send_action(joint_action(target, gripper=0.3))
    assert [sent[k] for k in JOINT_KEYS] == pytest.approx(target.tolist())
    assert sent["gripper.pos"] == pytest.approx(0.3) and sdk.gripper_pulse == pytest.approx(255.0)
    (args, kwargs) = sdk.calls_to("set_servo_angle_j")[-1]
    assert args[0] == pytest.approx(target.tolist()) and kwargs == {"is_radian": True}
    assert sdk.joints.tolist() == pytest.approx(target.tolist()) and robot.last_guard_events == []


def test_send_action_ee_mode_streams_servo_cartesian_in_mm(tmp_path):
    robot, sdk = make_robot(tmp_path, control_mode="ee")
    robot.connect()
    target = [0.401, 0.001, 0.15, 0.0, 0.0, 0.02]
    sent = robot.send_action(ee_action(target))
    assert [sent[k] for k in EE_KEYS] == pytest.approx(target)
    (args, kwargs) = sdk.calls_to("set_servo_cartesian")[-1]
    assert args[0] == pytest.approx([401.0, 1.0, 150.0, 0.0, 0.0, 0.02]) and kwargs == {"is_radian": True}
    assert sdk.pose[:3] == pytest.approx([401.0, 1.0, 150.0])


def test_workspace_clip_moves_an_outside_target_onto_the_box(tmp_path):
    robot, sdk = make_robot(tmp_path, control_mode="ee", **SMALL_BOX, **NO_CAPS)
    robot.connect()
    sent = robot.send_action(ee_action([0.4, 0.0, 0.3, 0.0, 0.0, 0.0]))
    assert sent["ee.z.pos"] == pytest.approx(0.16) and sdk.pose[2] == pytest.approx(160.0)
    assert [e.guard for e in robot.last_guard_events] == ["workspace_clip"]


def test_workspace_refuse_holds_and_still_lets_an_outside_arm_come_back(tmp_path):
    robot, sdk = make_robot(tmp_path, control_mode="ee", workspace_policy="refuse", **SMALL_BOX, **NO_CAPS)
    robot.connect()
    sent = robot.send_action(ee_action([0.4, 0.0, 0.3, 0.0, 0.0, 0.0]))
    assert sent["ee.z.pos"] == pytest.approx(0.15) and sdk.pose[2] == pytest.approx(150.0)  # held
    assert robot.last_guard_events[-1].guard == "workspace_refuse"
    robot.config.workspace_max_m = (0.5, 0.2, 0.14)
    robot._box = robot.config.workspace_box()  # the arm (z = 0.15) is now outside the box
    sent = robot.send_action(ee_action([0.4, 0.0, 0.145, 0.0, 0.0, 0.0]))
    assert sent["ee.z.pos"] == pytest.approx(0.145)


def test_joint_targets_outside_the_box_are_refused_even_in_clip_mode(tmp_path):
    robot, _ = make_robot(tmp_path, **SMALL_BOX, **NO_CAPS)
    robot.connect()
    target = np.array(HOME_ANGLES)
    target[3] = 2.0  # z = 150 q4 mm = 0.3 m, above the box
    sent = robot.send_action(joint_action(target))
    assert [sent[k] for k in JOINT_KEYS] == pytest.approx(list(HOME_ANGLES))
    assert robot.last_guard_events[-1].guard == "workspace_refuse"


@pytest.mark.parametrize("control_mode", ["joint", "ee"])
def test_joint_limit_guard_halts_motion_towards_a_limit(tmp_path, control_mode):
    start = np.array(HOME_ANGLES)
    start[1] = math.radians(114.0)  # J2: guard at 115 deg, limit 120 deg
    robot, sdk = make_robot(tmp_path, sdk=ScriptedXArmAPI(IP, angles=start), control_mode=control_mode, **NO_CAPS)
    robot.connect()
    if control_mode == "joint":
        towards, away = start.copy(), start.copy()
        towards[1], away[1] = math.radians(116.0), math.radians(113.0)
        sent = robot.send_action(joint_action(towards))
        assert [sent[k] for k in JOINT_KEYS] == pytest.approx(start.tolist())
        assert robot.last_guard_events[-1].guard == "joint_limit"
        assert "joint_2" in robot.last_guard_events[-1].detail
        robot.send_action(joint_action(away))
        assert sdk.joints[1] == pytest.approx(away[1])
    else:
        pose = sdk.pose / np.array([1000, 1000, 1000, 1, 1, 1])
        sent = robot.send_action(ee_action(np.add(pose, [0.01, 0, 0, 0, 0, 0])))  # IK: J2 +2.7 deg
        assert sent["ee.x.pos"] == pytest.approx(pose[0]) and sdk.joints[1] == pytest.approx(start[1])
        assert robot.last_guard_events[-1].guard == "joint_limit"


def test_speed_and_acceleration_caps_ramp_the_end_effector(tmp_path):
    robot, sdk = make_robot(tmp_path, control_mode="ee")
    robot.connect()
    far = [0.6, 0.0, 0.15, 0.0, 0.0, 0.0]
    steps, x = [], sdk.pose[0] / 1000
    for _ in range(8):
        sent = robot.send_action(ee_action(far))
        steps.append(sent["ee.x.pos"] - x)
        x = sent["ee.x.pos"]
    dt, acc, speed = 1 / 30, robot.config.max_ee_acc_m_s2, robot.config.max_ee_speed_m_s
    assert steps[0] == pytest.approx(acc * dt * dt)
    assert all(b - a <= acc * dt * dt + 1e-9 for a, b in itertools.pairwise(steps))
    assert max(steps) == pytest.approx(speed * dt)
    assert "motion_cap" in {e.guard for e in robot.last_guard_events}


def test_step_caps_for_translation_rotation_and_joints(tmp_path):
    robot, _ = make_robot(tmp_path, control_mode="ee", **{**NO_CAPS, "max_ee_step_m": 0.005})
    robot.connect()
    sent = robot.send_action(ee_action([0.42, 0.0, 0.15, 0.0, 0.0, 1.0]))
    assert sent["ee.x.pos"] == pytest.approx(0.405) and sent["ee.yaw.pos"] == pytest.approx(0.1)
    assert {"motion_cap", "rotation_cap"} <= {e.guard for e in robot.last_guard_events}

    joint_robot, _ = make_robot(tmp_path, **{**NO_CAPS, "max_joint_step_rad": 0.1})
    joint_robot.connect()
    sent = joint_robot.send_action(joint_action(np.add(HOME_ANGLES, [0, 0, 0, 0, 0.5, 0, 0])))
    assert sent["joint_5.pos"] == pytest.approx(0.1)
    assert joint_robot.last_guard_events[0].guard == "joint_step_cap"


def test_watchdog_holds_the_arm_when_actions_go_stale(tmp_path):
    clock = FakeClock()
    robot, sdk = make_robot(tmp_path, clock=clock)
    robot.connect()
    robot.get_observation()
    assert motion_calls(sdk) == []  # never commanded: nothing to hold
    robot.send_action(joint_action(HOME_ANGLES))
    clock.now += 0.4
    robot.get_observation()
    assert len(motion_calls(sdk)) == 1
    clock.now += 0.2
    robot.get_observation()
    assert len(motion_calls(sdk)) == 2 and robot.last_guard_events[-1].guard == "watchdog"
    assert motion_calls(sdk)[-1][1][0] == pytest.approx(sdk.joints.tolist())  # held where it is
    clock.now += 5.0
    robot.check_watchdog()
    assert len(motion_calls(sdk)) == 2  # holds once per stale episode


def test_watchdog_thread_holds_without_any_call_from_the_control_loop(tmp_path):
    sdk = ScriptedXArmAPI(IP)
    config = XArm7Config(ip=IP, calibration_dir=tmp_path, watchdog_timeout_s=0.05)
    robot = XArm7(config, sdk_factory=lambda ip: sdk)
    robot.connect()
    robot.send_action(joint_action(HOME_ANGLES))
    deadline = time.monotonic() + 2.0
    while len(motion_calls(sdk)) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert len(motion_calls(sdk)) == 2 and robot.last_guard_events[-1].guard == "watchdog"
    robot.disconnect()
    assert robot._watchdog_thread is None


def test_teach_mode_commands_only_the_gripper(tmp_path):
    robot, sdk = make_robot(tmp_path, teach_mode=True)
    robot.connect()
    assert sdk.mode == 2
    sent = robot.send_action(joint_action(np.add(HOME_ANGLES, 0.05), gripper=0.2))
    assert sent == {"gripper.pos": pytest.approx(0.2)} and motion_calls(sdk) == []
    with pytest.raises(ValueError, match="control_mode='joint'"):
        XArm7Config(ip=IP, teach_mode=True, control_mode="ee")


def test_unsupported_controller_boundary_only_warns(tmp_path, caplog):
    robot, sdk = make_robot(tmp_path)
    sdk.script_codes("set_fence_mode", -4)
    robot.connect()
    assert robot.is_connected and "set_fence_mode" in caplog.text
