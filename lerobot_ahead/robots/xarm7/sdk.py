"""The narrow seam between the xArm 7 driver and UFACTORY's SDK (`xarm-python-sdk`).

Everything the driver (`XArm7`) and the xArm teleoperators ask of the controller goes through
an object with the subset of `xarm.wrapper.XArmAPI` listed in `XArmSDK` below, and nothing else.
A backend is a factory `ip -> XArmSDK` registered under a name; the config field
`sdk_backend` picks one (`--robot.sdk_backend=...` on LeRobot's CLIs):

- `"xarm"`: the real `XArmAPI`, connected to the controller over TCP (the default).
- `"scripted"`: `ScriptedXArmAPI`, a recording stand-in for tests and dry runs (no motion).
- `"mujoco"`: `mujoco_sdk.MujocoXArmAPI` on a MuJoCo twin of the arm and a lab task scene
  (`--robot.ip` names the twin and its options, see `mujoco_sdk`).

Conventions at the seam are the SDK's own, so a twin can copy them from UFACTORY's docs:

- positions in millimetres, angles in radians: the driver always passes `is_radian=True` /
  `input_is_radian=True, return_is_radian=True` and also creates `XArmAPI(is_radian=True)`;
- orientation as roll/pitch/yaw about fixed X, Y, Z axes (R = Rz(yaw) Ry(pitch) Rx(roll));
- setters return an int code (0 = success), getters return `(code, value)`; a few SDK setters
  (`set_fence_mode`) return a list whose first item is the code: use `return_code` to read both;
- gripper positions in the xArm Gripper's pulses (about 0 closed to 850 open);
- `error_code` / `warn_code` are the controller's codes (tables in `xarm.core.config.x_code`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from enum import IntEnum
from typing import Any, Protocol, runtime_checkable


class XArmMode(IntEnum):
    """Controller modes (`XArmAPI.set_mode`)."""

    POSITION = 0  # planned point-to-point motion; the mode the driver leaves the arm in
    SERVO = 1  # servo motion: set_servo_angle_j / set_servo_cartesian, only the last command runs
    JOINT_TEACHING = 2  # manual mode: gravity-compensated, guided by hand (kinesthetic teaching)


class XArmState(IntEnum):
    """Controller states. `set_state` accepts READY, PAUSE and STOP; the others are read back."""

    READY = 0  # set_state(0): allow motion in the current mode
    MOVING = 1
    SLEEPING = 2
    PAUSE = 3
    STOP = 4  # set_state(4): stop motion and clear the command cache


# SDK API return codes (`xarm.x3.code.APIState`), with what they mean for this driver.
API_CODE_MEANINGS: dict[int, str] = {
    -1: "not connected to the controller",
    -2: "arm not ready (motion not enabled or state not set)",
    -3: "SDK interface exception (bad parameter)",
    -4: "command does not exist",
    -6: "Cartesian target beyond the SDK's TCP limit",
    -7: "joint target beyond the SDK's joint limit",
    -8: "target out of range",
    -9: "emergency stop",
    1: "the controller has an uncleared error",
    2: "the controller has an uncleared warning",
    3: "the controller did not reply in time",
    4: "TCP reply length error",
    5: "TCP reply sequence error",
    6: "TCP protocol flag error",
    7: "TCP reply does not match the command",
    8: "could not send to the controller",
    9: "the arm is not ready to move (stopped or in error)",
    10: "result invalid or execution failed",
    11: "other controller error",
    12: "parameter error",
}
CONNECTION_LOST_CODES = frozenset({-1, 3, 8})  # the link to the controller is gone
CONTROLLER_FLAG_CODES = frozenset({1, 2})  # read error_code / warn_code for the reason


@runtime_checkable
class XArmSDK(Protocol):
    """The subset of `xarm.wrapper.XArmAPI` the driver and teleoperators use (see module docs)."""

    @property
    def connected(self) -> bool: ...
    @property
    def error_code(self) -> int: ...
    @property
    def warn_code(self) -> int: ...
    @property
    def mode(self) -> int: ...
    @property
    def state(self) -> int: ...

    def motion_enable(self, enable: bool = True) -> int: ...
    def set_mode(self, mode: int = 0) -> int: ...
    def set_state(self, state: int = 0) -> int: ...
    def clean_error(self) -> int: ...
    def clean_warn(self) -> int: ...
    def get_servo_angle(self, is_radian: bool | None = None) -> tuple[int, list[float]]: ...
    def get_position(self, is_radian: bool | None = None) -> tuple[int, list[float]]: ...
    def get_forward_kinematics(
        self,
        angles: Sequence[float],
        input_is_radian: bool | None = None,
        return_is_radian: bool | None = None,
    ) -> tuple[int, list[float]]: ...
    def get_inverse_kinematics(
        self, pose: Sequence[float], input_is_radian: bool | None = None, return_is_radian: bool | None = None
    ) -> tuple[int, list[float]]: ...
    def set_servo_angle_j(self, angles: Sequence[float], is_radian: bool | None = None) -> int: ...
    def set_servo_cartesian(self, mvpose: Sequence[float], is_radian: bool | None = None) -> int: ...
    def set_reduced_tcp_boundary(self, boundary: Sequence[int]) -> int: ...
    def set_fence_mode(self, on: bool) -> Any: ...
    def set_reduced_max_tcp_speed(self, speed: float) -> int: ...
    def set_reduced_joint_range(self, joint_range: Sequence[float], is_radian: bool | None = None) -> int: ...
    def set_reduced_mode(self, on: bool) -> int: ...
    def set_gripper_mode(self, mode: int) -> int: ...
    def set_gripper_enable(self, enable: bool) -> int: ...
    def set_gripper_speed(self, speed: float) -> int: ...
    def set_gripper_position(self, pos: float, wait: bool = False) -> int: ...
    def get_gripper_position(self) -> tuple[int, float]: ...
    def emergency_stop(self) -> Any: ...
    def disconnect(self) -> Any: ...


SdkFactory = Callable[[str], XArmSDK]


def connect_xarm_api(ip: str) -> XArmSDK:
    """Open UFACTORY's `XArmAPI` on `ip` (the `"xarm"` backend); imports the SDK only here."""
    try:
        from xarm.wrapper import XArmAPI
    except ImportError as e:
        raise ImportError(
            "The xArm 7 driver needs UFACTORY's SDK: `pip install xarm-python-sdk`, "
            "or pick another backend with --robot.sdk_backend."
        ) from e
    return XArmAPI(ip, is_radian=True)


_BACKENDS: dict[str, SdkFactory | str] = {
    "xarm": connect_xarm_api,
    "scripted": "lerobot_ahead.robots.xarm7.scripted_sdk:ScriptedXArmAPI",
    "mujoco": "lerobot_ahead.robots.xarm7.mujoco_sdk:connect_twin",
}


def register_sdk_backend(name: str, factory: SdkFactory | str) -> None:
    """Make `factory` selectable as `sdk_backend=name`.

    `factory` is a callable `ip -> XArmSDK`, or a `"package.module:attribute"` string resolved on
    first use (so registering a MuJoCo twin does not import MuJoCo).
    """
    _BACKENDS[name] = factory


def resolve_sdk_backend(name: str) -> SdkFactory:
    """Return the factory registered as `name`; the error lists the registered names."""
    if name not in _BACKENDS:
        raise ValueError(
            f"Unknown xArm SDK backend {name!r}. Registered backends: {sorted(_BACKENDS)}. "
            "Register a new one with lerobot_ahead.robots.xarm7.sdk.register_sdk_backend()."
        )
    factory = _BACKENDS[name]
    if isinstance(factory, str):
        module_name, _, attribute = factory.partition(":")
        factory = getattr(importlib.import_module(module_name), attribute)
        _BACKENDS[name] = factory
    return factory


def return_code(ret: Any) -> int:
    """The SDK's return code from `code`, `(code, value)` or `[code, ...]`."""
    if isinstance(ret, (tuple, list)):
        return int(ret[0]) if ret else 0
    return 0 if ret is None else int(ret)


def describe_api_code(code: int) -> str:
    """`'code 9 (the arm is not ready to move ...)'` for an SDK API return code."""
    return f"code {code} ({API_CODE_MEANINGS.get(code, 'unknown SDK return code')})"


def describe_controller_code(code: int, kind: str) -> str:
    """Name a controller error (`kind="error"`, shown as C<code>) or warning (`"warn"`, W<code>).

    Titles and advice come from the SDK's own tables (`xarm.core.config.x_code`), imported here
    only, so reading the driver's modules does not need the SDK.
    """
    prefix = "C" if kind == "error" else "W"
    try:
        from xarm.core.config.x_code import ControllerErrorCodeMap, ControllerWarnCodeMap
    except ImportError:
        return f"{prefix}{code} (install xarm-python-sdk for its description)"
    table = ControllerErrorCodeMap if kind == "error" else ControllerWarnCodeMap
    info = table.get(code, table.get("other", {})).get("en", {})
    title = info.get("title", "unknown code")
    advice = info.get("desc", "")
    return f"{prefix}{code} ({title}{': ' + advice if advice else ''})"
