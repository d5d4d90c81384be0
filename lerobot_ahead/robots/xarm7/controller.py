"""`XArmLink`: one SDK client, with unit conversion and return-code handling in one place.

The driver and both teleoperators talk to the controller only through this class. Its readings
and commands are in SI units: metres for positions and radians for angles (the SDK works in mm;
the driver passes `is_radian=True` everywhere, so SDK angles are radians too), and the gripper
opening as a fraction, 0 closed to 1 open (the SDK reports pulses). Every non-zero return code
becomes an exception naming the code and what it means:

- `XArmConnectionLostError` when the link is gone (codes -1, 3, 8 or `connected` false);
- `XArmFaultError` for a controller error or warning (named from UFACTORY's tables) or any other
  refusal. Before either is raised, the link tries to stop motion (`set_state(4)`).

`servo_joints` / `servo_pose` are the only calls that command motion, and they refuse any
non-finite value, so a NaN or inf can never reach the controller.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import XArmConnectionLostError, XArmFaultError
from .safety import WorkspaceBox
from .sdk import (
    CONNECTION_LOST_CODES,
    CONTROLLER_FLAG_CODES,
    SdkFactory,
    XArmMode,
    XArmSDK,
    XArmState,
    describe_api_code,
    describe_controller_code,
    return_code,
)

logger = logging.getLogger(__name__)
MM_PER_M = 1000.0


class XArmLink:
    """A connected SDK client (`XArmSDK`) plus the xArm Gripper's pulse range."""

    def __init__(self, sdk: XArmSDK, ip: str, gripper_pulses: tuple[float, float] = (0.0, 850.0)):
        self.sdk = sdk
        self.ip = ip
        self.gripper_closed_pulse, self.gripper_open_pulse = gripper_pulses

    @classmethod
    def open(cls, factory: SdkFactory, ip: str, gripper_pulses: tuple[float, float] = (0.0, 850.0)) -> XArmLink:
        """Create the SDK client for `ip`; a failure names the likely fixes."""
        try:
            sdk = factory(ip)
        except Exception as e:
            raise ConnectionError(
                f"Could not reach the xArm controller at {ip!r} ({e}). Check that the control box is "
                "powered and its emergency stop released, that this machine is on the controller's "
                "subnet, and that --robot.ip (or --teleop.ip) is the address printed on the box."
            ) from e
        link = cls(sdk, ip, gripper_pulses)
        if not sdk.connected:
            raise ConnectionError(f"The xArm SDK client for {ip!r} was created but is not connected.")
        return link

    @property
    def connected(self) -> bool:
        try:
            return bool(self.sdk.connected)
        except Exception:
            return False

    @property
    def mode(self) -> int:
        return int(self.sdk.mode)

    # ------------------------------------------------------------------ health and codes
    def check_health(self) -> None:
        """Raise if the link dropped or the controller reports an error or warning code."""
        if not self.connected:
            raise XArmConnectionLostError(self._lost_message("the SDK reports the socket closed"))
        error, warn = int(self.sdk.error_code or 0), int(self.sdk.warn_code or 0)
        if error:
            self.stop()
            raise XArmFaultError(
                f"xArm controller error {describe_controller_code(error, 'error')}. Motion was stopped. "
                "Fix the cause, then call clear_fault() (or clear it in UFACTORY Studio).",
                code=error,
            )
        if warn:
            self.stop()
            raise XArmFaultError(
                f"xArm controller warning {describe_controller_code(warn, 'warn')}. Motion was stopped. "
                "Check the last command, then call clear_fault().",
                code=warn,
            )

    def expect_ok(self, ret: Any, what: str) -> None:
        """Turn the SDK return `ret` of call `what` into an exception unless it is 0."""
        code = return_code(ret)
        if code == 0:
            return
        if code in CONNECTION_LOST_CODES:
            raise XArmConnectionLostError(self._lost_message(f"{what} returned {describe_api_code(code)}"))
        if code in CONTROLLER_FLAG_CODES:
            self.check_health()  # raises with the controller's own code when it has one
        self.stop()
        raise XArmFaultError(
            f"The xArm refused {what}: {describe_api_code(code)}. Motion was stopped; "
            "call clear_fault() once the cause is fixed.",
            code=code,
        )

    def _lost_message(self, why: str) -> str:
        return (
            f"Lost the connection to the xArm controller at {self.ip!r} ({why}). No command can reach "
            "the arm; in servo mode it stays at its last target, at most one capped step ahead. "
            "Check the Ethernet link and the control box, then reconnect."
        )

    # ------------------------------------------------------------------ reads (SI units)
    def _read(self, ret: Any, what: str, length: int) -> np.ndarray:
        code, values = ret
        self.expect_ok(code, what)
        array = np.asarray(values, dtype=float).reshape(-1)
        if array.size < length or not np.all(np.isfinite(array[:length])):
            raise XArmFaultError(f"{what} returned {values!r}, expected {length} finite numbers.")
        return array[:length]

    def read_joints(self) -> np.ndarray:
        """Joint angles (7,), rad."""
        return self._read(self.sdk.get_servo_angle(is_radian=True), "get_servo_angle", 7)

    def read_pose(self) -> np.ndarray:
        """TCP pose (6,): x, y, z in m, roll, pitch, yaw in rad (SDK: mm and rad)."""
        pose = self._read(self.sdk.get_position(is_radian=True), "get_position", 6)
        return np.concatenate([pose[:3] / MM_PER_M, pose[3:]])

    def read_gripper(self) -> float:
        """Gripper opening, 0 closed to 1 open (SDK: pulses)."""
        code, pulse = self.sdk.get_gripper_position()
        self.expect_ok(code, "get_gripper_position")
        if pulse is None or not math.isfinite(float(pulse)):
            raise XArmFaultError(f"get_gripper_position returned {pulse!r}; is the xArm Gripper attached?")
        span = self.gripper_open_pulse - self.gripper_closed_pulse
        return float(np.clip((float(pulse) - self.gripper_closed_pulse) / span, 0.0, 1.0))

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """TCP pose (m, rad) of joint angles `q` (rad), solved by the controller."""
        ret = self.sdk.get_forward_kinematics(_finite_list(q), input_is_radian=True, return_is_radian=True)
        pose = self._read(ret, "get_forward_kinematics", 6)
        return np.concatenate([pose[:3] / MM_PER_M, pose[3:]])

    def inverse_kinematics(self, pose: np.ndarray) -> np.ndarray | None:
        """Joint angles (rad) reaching `pose` (m, rad), or None if the controller finds none."""
        ret = self.sdk.get_inverse_kinematics(_pose_to_sdk(pose), input_is_radian=True, return_is_radian=True)
        code, values = ret
        if return_code(code) in CONNECTION_LOST_CODES:
            self.expect_ok(code, "get_inverse_kinematics")
        if return_code(code) != 0 or values is None or len(values) < 7:
            return None
        q = np.asarray(values[:7], dtype=float)
        return q if np.all(np.isfinite(q)) else None

    # ------------------------------------------------------------------ commands
    def servo_joints(self, q: np.ndarray) -> None:
        """Stream one joint target (rad) in servo mode."""
        self.expect_ok(self.sdk.set_servo_angle_j(_finite_list(q), is_radian=True), "set_servo_angle_j")

    def servo_pose(self, pose: np.ndarray) -> None:
        """Stream one TCP target (m, rad) in servo mode."""
        self.expect_ok(self.sdk.set_servo_cartesian(_pose_to_sdk(pose), is_radian=True), "set_servo_cartesian")

    def set_gripper(self, opening: float) -> None:
        """Command the gripper opening (0 closed, 1 open) without waiting."""
        pulse = self.gripper_closed_pulse + _finite_list([opening])[0] * (
            self.gripper_open_pulse - self.gripper_closed_pulse
        )
        self.expect_ok(self.sdk.set_gripper_position(pulse, wait=False), "set_gripper_position")

    def enable_gripper(self, speed: float) -> None:
        self.expect_ok(self.sdk.set_gripper_mode(0), "set_gripper_mode(0)")
        self.expect_ok(self.sdk.set_gripper_enable(True), "set_gripper_enable(True)")
        self.expect_ok(self.sdk.set_gripper_speed(speed), "set_gripper_speed")

    def enter_mode(self, mode: XArmMode) -> None:
        """Enable the motors and switch to `mode` (the SDK applies a mode on `set_state(0)`)."""
        self.expect_ok(self.sdk.motion_enable(enable=True), "motion_enable(True)")
        self.expect_ok(self.sdk.set_mode(int(mode)), f"set_mode({int(mode)})")
        self.expect_ok(self.sdk.set_state(int(XArmState.READY)), "set_state(0)")

    def apply_boundary(self, box: WorkspaceBox) -> bool:
        """Mirror `box` into the controller's safety boundary (fence mode); False if unsupported."""
        return self._try_setting("set_reduced_tcp_boundary", box.controller_boundary_mm()) and self._try_setting(
            "set_fence_mode", True
        )

    def apply_reduced_mode(self, max_tcp_speed_m_s: float, joint_range_rad: Sequence[float]) -> bool:
        """Cap TCP speed and joint ranges in the controller's reduced mode; False if unsupported."""
        return (
            self._try_setting("set_reduced_max_tcp_speed", max_tcp_speed_m_s * MM_PER_M)
            and self._try_setting("set_reduced_joint_range", list(joint_range_rad), is_radian=True)
            and self._try_setting("set_reduced_mode", True)
        )

    def _try_setting(self, name: str, *args: Any, **kwargs: Any) -> bool:
        method = getattr(self.sdk, name, None)
        if method is None:
            logger.warning("This xArm SDK backend has no %s(); the driver's own guard still applies.", name)
            return False
        code = return_code(method(*args, **kwargs))
        if code in CONNECTION_LOST_CODES:
            self.expect_ok(code, name)
        if code != 0:
            logger.warning(
                "The controller did not accept %s (%s; firmware >= 1.2.11 needed). "
                "The driver's own guard still applies.",
                name,
                describe_api_code(code),
            )
            return False
        return True

    def stop(self) -> None:
        """Best effort `set_state(4)`: stop motion and clear the command cache. Never raises."""
        try:
            self.sdk.set_state(int(XArmState.STOP))
        except Exception as e:  # the link may already be gone; nothing else to try
            logger.warning("set_state(4) failed while stopping the xArm: %s", e)

    def leave_streaming(self) -> None:
        """Stop, then switch to position mode so no servo stream is accepted. Never raises."""
        self.stop()
        try:
            self.sdk.set_mode(int(XArmMode.POSITION))
            self.sdk.set_state(int(XArmState.READY))
        except Exception as e:
            logger.warning("Switching the xArm to position mode failed: %s", e)

    def emergency_stop(self) -> None:
        """The SDK's emergency stop (repeated `set_state(4)`); falls back to `stop()`. Never raises."""
        try:
            self.sdk.emergency_stop()
        except Exception as e:
            logger.error("XArmAPI.emergency_stop() failed (%s); trying set_state(4).", e)
            self.stop()

    def close(self) -> None:
        try:
            self.sdk.disconnect()
        except Exception as e:
            logger.warning("XArmAPI.disconnect() failed: %s", e)


def _finite_list(values: Sequence[float] | np.ndarray) -> list[float]:
    """Plain floats for the SDK; raises instead of ever sending a NaN or inf."""
    out = [float(v) for v in values]
    if not all(math.isfinite(v) for v in out):
        raise XArmFaultError(f"Refused to send non-finite values {out} to the xArm controller.")
    return out


def _pose_to_sdk(pose: np.ndarray) -> list[float]:
    """(m, rad) -> the SDK's [x mm, y mm, z mm, roll, pitch, yaw rad]."""
    values = _finite_list(pose)
    return [v * MM_PER_M for v in values[:3]] + values[3:6]
