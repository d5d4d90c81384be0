"""`XArm7` fault paths: controller codes, lost links, disconnect, e-stop, NaN refusal."""

import math

import numpy as np
import pytest

from lerobot_ahead.robots.xarm7 import (
    JOINT_KEYS,
    UnsafeActionError,
    XArm7,
    XArm7Config,
    XArmConnectionLostError,
    XArmFaultError,
)
from lerobot_ahead.robots.xarm7.scripted_sdk import HOME_ANGLES, ScriptedXArmAPI

IP = "192.168.1.185"


def make_robot(tmp_path, sdk=None, **overrides):
    sdk = sdk or ScriptedXArmAPI(IP)
    config = XArm7Config(ip=IP, calibration_dir=tmp_path, watchdog_thread=False, **overrides)
    return XArm7(config, sdk_factory=lambda ip: sdk), sdk


def joint_action(q, gripper=1.0):
    return {**dict(zip(JOINT_KEYS, q, strict=True)), "gripper.pos": gripper}


def motion_calls(sdk):
    return [(n, a) for n, a, _ in sdk.calls if n in ("set_servo_angle_j", "set_servo_cartesian")]


@pytest.mark.parametrize(
    ("inject", "expected"),
    [("error", r"C35 \(Safety Boundary Limit"), ("warn", r"W12 \(User instruction parameter error")],
)
def test_controller_codes_stop_motion_with_a_named_message_and_latch(tmp_path, inject, expected):
    robot, sdk = make_robot(tmp_path)
    robot.connect()
    sdk.inject_error(35) if inject == "error" else sdk.inject_warn(12)
    before = len(motion_calls(sdk))
    with pytest.raises(XArmFaultError, match=expected):
        robot.send_action(joint_action(HOME_ANGLES))
    assert len(motion_calls(sdk)) == before and sdk.calls_to("set_state")[-1][0] == (4,)
    sdk.clean_error(), sdk.clean_warn()
    with pytest.raises(XArmFaultError, match="latched"):
        robot.get_observation()
    robot.clear_fault()
    assert robot.fault is None and sdk.mode == 1
    robot.send_action(joint_action(HOME_ANGLES))


def test_a_refused_command_stops_and_names_the_sdk_code(tmp_path):
    robot, sdk = make_robot(tmp_path)
    robot.connect()
    sdk.script_codes("set_servo_angle_j", 9)
    with pytest.raises(XArmFaultError, match=r"set_servo_angle_j: code 9 \(the arm is not ready"):
        robot.send_action(joint_action(HOME_ANGLES))
    assert sdk.calls_to("set_state")[-1][0] == (4,) and robot.fault is not None


def test_connect_refuses_an_uncleared_controller_error(tmp_path):
    robot, sdk = make_robot(tmp_path)
    sdk.inject_error(22)
    with pytest.raises(XArmFaultError, match=r"C22 \(Self-Collision Error"):
        robot.connect()
    assert not robot.is_connected and not sdk.connected


def test_unreachable_controller_names_the_fix(tmp_path):
    config = XArm7Config(ip="10.0.0.9", calibration_dir=tmp_path, watchdog_thread=False)

    def unreachable(ip):
        raise OSError("connect socket failed")

    with pytest.raises(ConnectionError, match=r"'10.0.0.9'.*--robot.ip"):
        XArm7(config, sdk_factory=unreachable).connect()


def test_lost_connection_leaves_the_arm_stopped_and_disconnect_still_works(tmp_path):
    robot, sdk = make_robot(tmp_path)
    robot.connect()
    robot.send_action(joint_action(HOME_ANGLES))
    sdk.drop_connection()
    before = len(motion_calls(sdk))
    with pytest.raises(XArmConnectionLostError, match="Lost the connection"):
        robot.send_action(joint_action(np.add(HOME_ANGLES, 0.01)))
    assert not robot.is_connected and len(motion_calls(sdk)) == before
    robot.disconnect()
    assert robot.link is None


def test_a_drop_reported_by_the_command_itself_latches_a_lost_connection(tmp_path):
    robot, sdk = make_robot(tmp_path)
    robot.connect()
    sdk.script_codes("set_servo_angle_j", 3)  # reply timeout
    with pytest.raises(XArmConnectionLostError, match=r"code 3 \(the controller did not reply"):
        robot.send_action(joint_action(HOME_ANGLES))
    with pytest.raises(XArmConnectionLostError, match="latched"):
        robot.send_action(joint_action(HOME_ANGLES))


def test_disconnect_stops_motion_and_leaves_servo_mode(tmp_path):
    robot, sdk = make_robot(tmp_path)
    robot.connect()
    robot.send_action(joint_action(HOME_ANGLES))
    robot.disconnect()
    names = [(n, a) for n, a, _ in sdk.calls]
    tail = names[names.index(("set_state", (4,))) :]
    assert tail == [("set_state", (4,)), ("set_mode", (0,)), ("set_state", (0,)), ("disconnect", ())]
    assert sdk.mode == 0 and not robot.is_connected
    robot.disconnect()  # idempotent


def test_emergency_stop_stops_at_once_and_blocks_motion(tmp_path):
    robot, sdk = make_robot(tmp_path)
    robot.connect()
    robot.emergency_stop("operator pressed the e-stop key")
    assert sdk.calls[-1][0] == "emergency_stop" and sdk.state == 4
    with pytest.raises(XArmFaultError, match="Emergency stop: operator pressed"):
        robot.send_action(joint_action(HOME_ANGLES))
    robot.clear_fault()
    robot.send_action(joint_action(HOME_ANGLES))


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_actions_are_refused_and_the_arm_holds(tmp_path, bad):
    robot, sdk = make_robot(tmp_path)
    robot.connect()
    target = list(HOME_ANGLES)
    target[2] = bad
    with pytest.raises(UnsafeActionError, match=r"joint_3.pos"):
        robot.send_action(joint_action(target))
    with pytest.raises(UnsafeActionError, match=r"gripper.pos"):
        robot.send_action(joint_action(HOME_ANGLES, gripper=bad))
    with pytest.raises(UnsafeActionError, match=r"lacks \['joint_7.pos', 'gripper.pos'\]"):
        robot.send_action({k: 0.0 for k in JOINT_KEYS[:6]})
    sent_values = [v for _, args in motion_calls(sdk) for v in args[0]]
    sent_values += [args[0] for args, _ in sdk.calls_to("set_gripper_position")]
    assert sent_values and all(math.isfinite(v) for v in sent_values)
    assert motion_calls(sdk)[-1][1][0] == pytest.approx(list(HOME_ANGLES))  # held
    assert robot.fault is None  # a refused action is not a controller fault
    with pytest.raises(XArmFaultError, match="non-finite"):
        robot.link.servo_joints(np.full(7, bad))  # the last line before the SDK
