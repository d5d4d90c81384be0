"""The SDK seam: what the driver calls exists in UFACTORY's `XArmAPI` with those arguments."""

import inspect

import numpy as np
import pytest

from lerobot_ahead.robots.xarm7 import EE_KEYS, JOINT_KEYS, XArm7, XArm7Config, XArmSDK
from lerobot_ahead.robots.xarm7.scripted_sdk import HOME_ANGLES, ScriptedXArmAPI
from lerobot_ahead.robots.xarm7.sdk import (
    describe_api_code,
    describe_controller_code,
    register_sdk_backend,
    resolve_sdk_backend,
    return_code,
)

xarm_wrapper = pytest.importorskip("xarm.wrapper")


class CallSpy:
    """Wraps an SDK object and records each call exactly as the driver makes it."""

    def __init__(self, sdk):
        self._sdk, self.calls = sdk, []

    def __getattr__(self, name):
        value = getattr(self._sdk, name)
        if not callable(value):
            return value

        def call(*args, **kwargs):
            self.calls.append((name, args, kwargs))
            return value(*args, **kwargs)

        return call


def run_session(tmp_path, control_mode):
    spy = CallSpy(ScriptedXArmAPI("192.168.1.185"))
    config = XArm7Config(
        ip="192.168.1.185",
        calibration_dir=tmp_path,
        control_mode=control_mode,
        watchdog_thread=False,
        controller_reduced_mode=True,
    )
    robot = XArm7(config, sdk_factory=lambda ip: spy)
    robot.connect()
    observation = robot.get_observation()
    keys = JOINT_KEYS if control_mode == "joint" else EE_KEYS
    action = {k: observation[k] + 0.001 for k in keys} | {"gripper.pos": 0.5}
    robot.send_action(action)
    robot.emergency_stop()
    robot.clear_fault()
    robot.disconnect()
    return spy.calls


@pytest.mark.parametrize("control_mode", ["joint", "ee"])
def test_every_call_the_driver_makes_binds_to_the_real_xarm_api(tmp_path, control_mode):
    calls = run_session(tmp_path, control_mode)
    names = {name for name, _, _ in calls}
    assert {
        "set_servo_angle_j" if control_mode == "joint" else "set_servo_cartesian",
        "set_fence_mode",
    } <= names
    for name, args, kwargs in calls:
        signature = inspect.signature(getattr(xarm_wrapper.XArmAPI, name))
        signature.bind(object(), *args, **kwargs)  # raises TypeError on a wrong name or argument


def test_the_protocol_lists_only_members_of_the_real_api_and_the_stand_in_has_them_all():
    members = XArmSDK.__protocol_attrs__
    assert {"connected", "error_code", "set_servo_angle_j", "get_gripper_position"} <= members
    assert all(hasattr(xarm_wrapper.XArmAPI, name) for name in members)
    assert isinstance(ScriptedXArmAPI(), XArmSDK)


def test_code_descriptions_come_from_the_sdk_tables():
    assert describe_controller_code(35, "error").startswith("C35 (Safety Boundary Limit")
    assert describe_controller_code(60, "error").startswith("C60 (Linear speed exceeded limit in servo_j")
    assert describe_controller_code(14, "warn").startswith("W14 (User instructions and parameters have no")
    assert "Other" in describe_controller_code(999, "error")
    assert describe_api_code(-1) == "code -1 (not connected to the controller)"
    assert return_code([0]) == 0 and return_code((9, None)) == 9 and return_code(None) == 0


def test_backend_registry_resolves_names_and_lazy_strings():
    assert resolve_sdk_backend("scripted") is ScriptedXArmAPI
    register_sdk_backend("test_twin", "lerobot_ahead.robots.xarm7.scripted_sdk:ScriptedXArmAPI")
    twin = resolve_sdk_backend("test_twin")("10.0.0.2")
    assert isinstance(twin, ScriptedXArmAPI) and twin.port == "10.0.0.2"
    with pytest.raises(ValueError, match=r"Unknown xArm SDK backend 'no_such_backend'.*'scripted'"):
        resolve_sdk_backend("no_such_backend")


def test_scripted_stand_in_follows_sdk_units_and_refusals():
    sdk = ScriptedXArmAPI(is_radian=False)
    assert sdk.get_servo_angle()[1][3] == pytest.approx(np.degrees(HOME_ANGLES[3]))  # degrees by default
    assert sdk.set_servo_angle_j(list(HOME_ANGLES), is_radian=True) == 9  # not enabled yet
    sdk.motion_enable(True), sdk.set_mode(1), sdk.set_state(0)
    beyond = list(HOME_ANGLES)
    beyond[1] = np.radians(121.0)
    assert sdk.set_servo_angle_j(beyond, is_radian=True) == -8  # the SDK's own range check
    sdk.inject_error(24)
    assert sdk.set_servo_angle_j(list(HOME_ANGLES), is_radian=True) == 1 and sdk.state == 4
