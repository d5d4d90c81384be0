"""`ScriptedXArmAPI`: a recording stand-in for `xarm.wrapper.XArmAPI` at the driver's SDK seam.

Not a simulator: servo targets are reached at once and the kinematics is a made-up linear map
(below), not the xArm 7's. It exists to test the driver and teleoperators without an arm, to
dry-run LeRobot's CLIs (`--robot.sdk_backend=scripted`), and as the executable list of what a
twin must provide: every method the driver calls is here, with the SDK's units (mm; rad or deg
by `is_radian`), return conventions (`code` / `(code, value)`, and `set_fence_mode`'s list) and
behaviour (an error code stops the arm and makes motion calls return 1; a stopped arm returns 9;
joint targets outside the SDK's range return -8; servo commands only move the arm in mode 1).

Scripting a test:
    calls                     every SDK call as `(name, args, kwargs)`; `calls_to(name)` filters
    script_codes(name, *c)    the next calls of `name` return these codes and do nothing else
    inject_error(code)        a controller error (C<code>): the controller stops the arm
    inject_warn(code)         a controller warning (W<code>)
    drop_connection()         the socket closes: every call returns -1, `connected` is False
    move_by_hand(angles)      a human moves the arm (kinesthetic teaching)

Kinematics (mm, rad): x = 400 + 200 q2 + 50 q3, y = 300 q1, z = 150 q4, roll = q5, pitch = q6,
yaw = q7; `HOME_ANGLES` puts the TCP at (400, 0, 150) mm. IK is the least-norm change from the
current angles.
"""

from __future__ import annotations

import math
from collections import defaultdict, deque
from collections.abc import Sequence
from typing import Any

import numpy as np

from .safety import XARM7_JOINT_LIMITS_DEG

HOME_ANGLES = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
_OFFSET = np.array([400.0, 0.0, 0.0, 0.0, 0.0, 0.0])
_JACOBIAN = np.zeros((6, 7))
_JACOBIAN[0, 1], _JACOBIAN[0, 2], _JACOBIAN[1, 0], _JACOBIAN[2, 3] = 200.0, 50.0, 300.0, 150.0
_JACOBIAN[3, 4] = _JACOBIAN[4, 5] = _JACOBIAN[5, 6] = 1.0
_LOWER = np.radians([lo for lo, _ in XARM7_JOINT_LIMITS_DEG])
_UPPER = np.radians([hi for _, hi in XARM7_JOINT_LIMITS_DEG])
NOT_CONNECTED, HAS_ERROR, NOT_READY, OUT_OF_RANGE = -1, 1, 9, -8


def scripted_fk(q: np.ndarray) -> np.ndarray:
    """Pose [x, y, z mm, roll, pitch, yaw rad] of joint angles `q` (rad) in the linear model."""
    return _OFFSET + _JACOBIAN @ np.asarray(q, dtype=float)


class ScriptedXArmAPI:
    """Stand-in for `XArmAPI(port, is_radian=...)`; see the module docstring."""

    def __init__(self, port: str | None = None, is_radian: bool = False, angles: Sequence[float] = HOME_ANGLES):
        self.port = port
        self.default_is_radian = is_radian
        self.joints = np.array(angles, dtype=float)  # rad
        self.gripper_pulse = 850.0
        self.calls: list[tuple[str, tuple, dict]] = []
        self.settings: dict[str, Any] = {}  # boundary, fence mode, reduced mode, gripper setup
        self._scripted: dict[str, deque[int]] = defaultdict(deque)
        self._connected = True
        self._enabled = False
        self.error_code = 0
        self.warn_code = 0
        self.mode = 0
        self.state = 4

    # ------------------------------------------------------------------ scripting
    def calls_to(self, name: str) -> list[tuple[tuple, dict]]:
        return [(args, kwargs) for n, args, kwargs in self.calls if n == name]

    def script_codes(self, name: str, *codes: int) -> None:
        self._scripted[name].extend(codes)

    def inject_error(self, code: int) -> None:
        self.error_code, self.state = code, 4

    def inject_warn(self, code: int) -> None:
        self.warn_code = code

    def drop_connection(self) -> None:
        self._connected = False

    def move_by_hand(self, angles: Sequence[float]) -> None:
        self.joints = np.array(angles, dtype=float)

    @property
    def pose(self) -> np.ndarray:
        """Current TCP pose [mm, rad]."""
        return scripted_fk(self.joints)

    def _enter(self, name: str, *args: Any, **kwargs: Any) -> int | None:
        """Record the call; return the code to answer with instead of acting, if any."""
        self.calls.append((name, args, kwargs))
        if not self._connected:
            return NOT_CONNECTED
        if self._scripted[name]:
            return self._scripted[name].popleft()
        return None

    def _radian(self, is_radian: bool | None) -> bool:
        return self.default_is_radian if is_radian is None else bool(is_radian)

    def _motion_refusal(self) -> int | None:
        if self.error_code:
            return HAS_ERROR
        if self.state == 4 or not self._enabled:
            return NOT_READY
        return None

    # ------------------------------------------------------------------ SDK: state
    @property
    def connected(self) -> bool:
        return self._connected

    def motion_enable(self, enable: bool = True, servo_id: int | None = None) -> int:
        code = self._enter("motion_enable", enable=enable)
        if code is None:
            self._enabled, code = bool(enable), 0
        return code

    def set_mode(self, mode: int = 0, detection_param: int = 0) -> int:
        code = self._enter("set_mode", mode)
        if code is None:
            self.mode, code = int(mode), 0
        return code

    def set_state(self, state: int = 0) -> int:
        code = self._enter("set_state", state)
        if code is not None:
            return code
        if state == 0 and (self.error_code or not self._enabled):
            return HAS_ERROR if self.error_code else NOT_READY
        self.state = 2 if state == 0 else int(state)
        return 0

    def clean_error(self) -> int:
        code = self._enter("clean_error")
        if code is None:
            self.error_code, code = 0, 0
        return code

    def clean_warn(self) -> int:
        code = self._enter("clean_warn")
        if code is None:
            self.warn_code, code = 0, 0
        return code

    def emergency_stop(self) -> None:
        if self._enter("emergency_stop") is None:
            self.state = 4

    def disconnect(self) -> None:
        self.calls.append(("disconnect", (), {}))
        self._connected = False

    # ------------------------------------------------------------------ SDK: reads
    def get_servo_angle(self, servo_id: int | None = None, is_radian: bool | None = None, is_real: bool = False):
        code = self._enter("get_servo_angle", is_radian=is_radian)
        if code is not None:
            return code, "scripted failure"
        angles = self.joints if self._radian(is_radian) else np.degrees(self.joints)
        return 0, [float(a) for a in angles]

    def get_position(self, is_radian: bool | None = None):
        code = self._enter("get_position", is_radian=is_radian)
        if code is not None:
            return code, "scripted failure"
        return 0, self._pose_out(self.pose, self._radian(is_radian))

    def get_forward_kinematics(self, angles, input_is_radian=None, return_is_radian=None):
        code = self._enter("get_forward_kinematics", list(angles), input_is_radian=input_is_radian)
        if code is not None:
            return code, []
        q = np.asarray(angles, float) if self._radian(input_is_radian) else np.radians(angles)
        return 0, self._pose_out(scripted_fk(q), self._radian(return_is_radian))

    def get_inverse_kinematics(self, pose, input_is_radian=None, return_is_radian=None, **kwargs):
        code = self._enter("get_inverse_kinematics", list(pose), input_is_radian=input_is_radian)
        if code is not None:
            return code, []
        q = self._solve_ik(self._pose_in(pose, self._radian(input_is_radian)))
        return 0, [float(a) for a in (q if self._radian(return_is_radian) else np.degrees(q))]

    def get_gripper_position(self, **kwargs):
        code = self._enter("get_gripper_position")
        return (code, None) if code is not None else (0, self.gripper_pulse)

    # ------------------------------------------------------------------ SDK: motion
    def set_servo_angle_j(self, angles, speed=None, mvacc=None, mvtime=None, is_radian=None, **kwargs) -> int:
        code = self._enter("set_servo_angle_j", list(angles), is_radian=is_radian)
        code = self._motion_refusal() if code is None else code
        if code is not None:
            return code
        q = np.asarray(angles, float) if self._radian(is_radian) else np.radians(angles)
        if np.any(q < _LOWER) or np.any(q > _UPPER):
            return OUT_OF_RANGE  # the SDK's own joint-range check
        if self.mode == 1:
            self.joints = q
        return 0

    def set_servo_cartesian(self, mvpose, speed=None, mvacc=None, mvtime=0, is_radian=None, **kwargs) -> int:
        code = self._enter("set_servo_cartesian", list(mvpose), is_radian=is_radian)
        code = self._motion_refusal() if code is None else code
        if code is not None:
            return code
        if self.mode == 1:
            self.joints = self._solve_ik(self._pose_in(mvpose, self._radian(is_radian)))
        return 0

    def set_gripper_position(self, pos, wait=False, speed=None, auto_enable=False, timeout=None, **kwargs) -> int:
        code = self._enter("set_gripper_position", pos, wait=wait)
        if code is None:
            self.gripper_pulse, code = float(pos), 0
        return code

    # ------------------------------------------------------------------ SDK: settings
    def _setting(self, name: str, value: Any, **kwargs: Any) -> int:
        code = self._enter(name, value, **kwargs)
        if code is None:
            self.settings[name], code = value, 0
        return code

    def set_reduced_tcp_boundary(self, boundary) -> int:
        return self._setting("set_reduced_tcp_boundary", [int(v) for v in boundary])

    def set_fence_mode(self, on) -> list[int]:
        return [self._setting("set_fence_mode", bool(on))]  # the real SDK returns a list here

    def set_reduced_max_tcp_speed(self, speed) -> int:
        return self._setting("set_reduced_max_tcp_speed", float(speed))

    def set_reduced_joint_range(self, joint_range, is_radian=None) -> int:
        return self._setting("set_reduced_joint_range", list(joint_range), is_radian=is_radian)

    def set_reduced_mode(self, on) -> int:
        return self._setting("set_reduced_mode", bool(on))

    def set_gripper_mode(self, mode, **kwargs) -> int:
        return self._setting("set_gripper_mode", mode)

    def set_gripper_enable(self, enable, **kwargs) -> int:
        return self._setting("set_gripper_enable", bool(enable))

    def set_gripper_speed(self, speed, **kwargs) -> int:
        return self._setting("set_gripper_speed", float(speed))

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _pose_out(pose: np.ndarray, radian: bool) -> list[float]:
        return [float(v) for v in pose[:3]] + [float(v if radian else math.degrees(v)) for v in pose[3:]]

    @staticmethod
    def _pose_in(pose: Sequence[float], radian: bool) -> np.ndarray:
        values = np.asarray(pose, dtype=float)[:6].copy()
        if not radian:
            values[3:] = np.radians(values[3:])
        return values

    def _solve_ik(self, pose: np.ndarray) -> np.ndarray:
        error = pose - scripted_fk(self.joints)
        error[3:] = (error[3:] + np.pi) % (2 * np.pi) - np.pi
        return self.joints + np.linalg.pinv(_JACOBIAN) @ error
