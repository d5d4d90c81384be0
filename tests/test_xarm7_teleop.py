"""xArm 7 teleoperators against the scripted `XArmAPI` and LeRobot's real keyboard teleoperator.

pynput cannot open a display on a headless machine, so `fake_pynput` stands in for the pynput
`keyboard` module inside LeRobot's `teleop_keyboard`; keys are pressed through LeRobot's own
`_on_press` / `_on_release` callbacks, exactly where pynput would deliver them.
"""

import types

import numpy as np
import pytest
from lerobot.teleoperators import TeleopEvents, make_teleoperator_from_config
from lerobot.teleoperators.keyboard import teleop_keyboard

from lerobot_ahead.robots.xarm7 import EE_KEYS, JOINT_KEYS, XArm7, XArm7Config, XArmFaultError
from lerobot_ahead.robots.xarm7.scripted_sdk import HOME_ANGLES, ScriptedXArmAPI
from lerobot_ahead.teleoperators import (
    XArm7KeyboardEE,
    XArm7KeyboardEEConfig,
    XArm7Kinesthetic,
    XArm7KinestheticConfig,
)

IP = "192.168.1.185"


class FakeListener:
    def __init__(self, on_press=None, on_release=None):
        self.alive = False

    def start(self):
        self.alive = True

    def stop(self):
        self.alive = False

    def is_alive(self):
        return self.alive


@pytest.fixture
def fake_pynput(monkeypatch):
    key = types.SimpleNamespace(
        **{name: f"<{name}>" for name in ("up", "down", "left", "right", "shift", "shift_r", "ctrl_r", "ctrl_l", "esc")}
    )
    module = types.SimpleNamespace(Key=key, Listener=FakeListener)
    monkeypatch.setattr(teleop_keyboard, "keyboard", module)
    monkeypatch.setattr(teleop_keyboard, "PYNPUT_AVAILABLE", True)
    monkeypatch.setattr(teleop_keyboard, "pynput_can_capture", lambda: True)
    return key


def char(c):
    return types.SimpleNamespace(char=c)


def make_kinesthetic(tmp_path, sdk, **overrides):
    config = XArm7KinestheticConfig(ip=IP, calibration_dir=tmp_path, **overrides)
    return XArm7Kinesthetic(config, sdk_factory=lambda ip: sdk)


def make_keyboard_ee(tmp_path, sdk, **overrides):
    config = XArm7KeyboardEEConfig(ip=IP, calibration_dir=tmp_path, **overrides)
    return XArm7KeyboardEE(config, sdk_factory=lambda ip: sdk)


def make_robot(tmp_path, sdk, **overrides):
    config = XArm7Config(ip=IP, calibration_dir=tmp_path, watchdog_thread=False, **overrides)
    return XArm7(config, sdk_factory=lambda ip: sdk)


def test_lerobots_teleoperator_factory_resolves_both(tmp_path):
    for config, cls in (
        (XArm7KinestheticConfig(ip=IP, sdk_backend="scripted", calibration_dir=tmp_path), XArm7Kinesthetic),
        (XArm7KeyboardEEConfig(ip=IP, sdk_backend="scripted", calibration_dir=tmp_path), XArm7KeyboardEE),
    ):
        teleop = make_teleoperator_from_config(config)
        assert type(teleop) is cls and teleop.config is config


def test_kinesthetic_teaching_returns_the_hand_guided_joint_state(tmp_path):
    sdk = ScriptedXArmAPI(IP)
    sdk.gripper_pulse = 425.0
    teleop = make_kinesthetic(tmp_path, sdk)
    teleop.connect()
    assert sdk.mode == 2 and teleop.is_connected  # joint-teaching (manual) mode
    guided = np.radians([20.0, 30.0, -10.0, 80.0, 5.0, 40.0, -60.0])
    sdk.move_by_hand(guided)
    action = teleop.get_action()
    assert [action[k] for k in JOINT_KEYS] == pytest.approx(guided.tolist())
    assert action["gripper.pos"] == pytest.approx(0.5)
    assert teleop.action_features == make_robot(tmp_path, sdk).action_features  # the robot's joint format
    teleop.disconnect()
    assert sdk.mode == 0 and not teleop.is_connected  # the arm holds where it was left


def test_kinesthetic_refuses_a_controller_taken_out_of_teaching_mode(tmp_path):
    sdk = ScriptedXArmAPI(IP)
    teleop = make_kinesthetic(tmp_path, sdk)
    teleop.connect()
    sdk.set_mode(1)  # e.g. the robot driver connected without --robot.teach_mode=true
    with pytest.raises(XArmFaultError, match="teach_mode=true"):
        teleop.get_action()
    sdk.set_mode(2)
    sdk.inject_error(37)
    with pytest.raises(XArmFaultError, match=r"C37 \(Abnormal movement in Manual Mode"):
        teleop.get_action()


def test_recording_with_kinesthetic_teaching_streams_no_joint_targets(tmp_path):
    sdk = ScriptedXArmAPI(IP)  # one controller, two clients, in lerobot-record's connect order
    teleop, robot = make_kinesthetic(tmp_path, sdk), make_robot(tmp_path, sdk, teach_mode=True)
    teleop.connect()
    robot.connect()
    assert sdk.mode == 2
    sdk.move_by_hand(np.add(HOME_ANGLES, 0.2))
    sent = robot.send_action(teleop.get_action())
    assert sent == {"gripper.pos": 1.0}
    assert sdk.calls_to("set_servo_angle_j") == [] and sdk.joints == pytest.approx(np.add(HOME_ANGLES, 0.2))
    robot.disconnect()
    teleop.disconnect()


def test_kinesthetic_gripper_from_lerobots_keyboard(tmp_path, fake_pynput):
    sdk = ScriptedXArmAPI(IP)
    teleop = make_kinesthetic(tmp_path, sdk, keyboard_gripper=True, gripper_step=0.1)
    teleop.connect()
    teleop.keyboard._on_press(fake_pynput.ctrl_l)  # close
    assert teleop.get_action()["gripper.pos"] == pytest.approx(0.9)
    assert teleop.get_action()["gripper.pos"] == pytest.approx(0.8)
    teleop.keyboard._on_release(fake_pynput.ctrl_l)  # LeRobot then reports -1: treated as "stay"
    assert teleop.get_action()["gripper.pos"] == pytest.approx(0.8)
    teleop.disconnect()
    assert teleop.keyboard is None


def test_keyboard_ee_turns_key_presses_into_tcp_targets_from_the_measured_pose(tmp_path, fake_pynput):
    sdk = ScriptedXArmAPI(IP)
    teleop = make_keyboard_ee(tmp_path, sdk, step_m=0.004)
    teleop.connect()
    pose = sdk.pose / np.array([1000, 1000, 1000, 1, 1, 1])
    teleop.keyboard._on_press(fake_pynput.left)  # LeRobot: delta_x = +1
    teleop.keyboard._on_press(fake_pynput.shift_r)  # delta_z = +1
    action = teleop.get_action()
    assert [action[k] for k in EE_KEYS] == pytest.approx(np.add(pose, [0.004, 0, 0.004, 0, 0, 0]).tolist())
    teleop.keyboard._on_release(fake_pynput.left)
    teleop.keyboard._on_release(fake_pynput.shift_r)
    assert [teleop.get_action()[k] for k in EE_KEYS] == pytest.approx(pose.tolist())  # no key: stay


def test_keyboard_ee_drives_the_ee_robot_through_its_guards(tmp_path, fake_pynput):
    sdk = ScriptedXArmAPI(IP)
    teleop = make_keyboard_ee(tmp_path, sdk, step_m=0.004)
    robot = make_robot(tmp_path, sdk, control_mode="ee")
    teleop.connect()
    robot.connect()
    x0 = sdk.pose[0]
    teleop.keyboard._on_press(fake_pynput.left)
    teleop.keyboard._on_press(fake_pynput.ctrl_l)
    for _ in range(5):
        sent = robot.send_action(teleop.get_action())
    assert sdk.pose[0] > x0 + 10.0  # about 4 mm a step once the acceleration ramp is over
    assert sent["gripper.pos"] == pytest.approx(0.75) and sdk.gripper_pulse == pytest.approx(0.75 * 850)
    robot.disconnect()
    teleop.disconnect()


def test_keyboard_ee_passes_lerobots_episode_events(tmp_path, fake_pynput):
    teleop = make_keyboard_ee(tmp_path, ScriptedXArmAPI(IP))
    teleop.connect()
    teleop.keyboard._on_press(char("s"))
    teleop.get_action()
    assert teleop.get_teleop_events()[TeleopEvents.SUCCESS] is True


def test_keyboard_ee_without_a_display_says_why_and_leaves_nothing_open(tmp_path):
    sdk = ScriptedXArmAPI(IP)
    teleop = make_keyboard_ee(tmp_path, sdk)
    with pytest.raises(ConnectionError, match="X11"):
        teleop.connect()
    assert not teleop.is_connected and teleop.link is None
