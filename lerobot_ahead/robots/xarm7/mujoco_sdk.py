"""The `"mujoco"` SDK backend: `XArmSDK` on a MuJoCo twin of the arm (`--robot.sdk_backend=mujoco`).

Paper: Section 5 "Physical platform" and Appendix B. With this backend the driver (`XArm7`, all of
its guards), both teleoperators and LeRobot's `lerobot-record`, `lerobot-replay` and
`lerobot-rollout` run with no hardware: the arm, the controller's modes and error codes and the lab
task scene are simulated by `twin.XArm7Twin`.

The address (`--robot.ip`, `--teleop.ip`, and optionally the twin camera's `ip`) names the twin:
every client opened on the same address gets the same simulated controller, as clients of one real
control box do. Options follow a `?` as `key=value` pairs joined by `&` (quote the argument in a
shell): `scene` (an `xarm_*` task, default none: the bare cell), `seed` (0), `clock` (`lockstep`,
`realtime`), `fps` (30), `image_size` (224), `hand` (`none`, `sway`), `rearm` (true),
`speed_cm_s` (drawn per trial), `collision_force_n` (60). Examples:

    --robot.ip=twin
    --robot.ip='twin?scene=xarm_rolling_ball&seed=3'
    --robot.ip='lab?scene=xarm_conveyor_to_box&speed_cm_s=15&hand=sway'

Units and return conventions are the SDK's (`sdk.py`): mm and radians (or degrees when
`is_radian` is False), `code` / `(code, value)`, `set_fence_mode` returns a list.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from typing import Any

import numpy as np

from .twin import NOT_CONNECTED, XArm7Twin
from .twin_options import parse_twin_address

_TWINS: dict[str, XArm7Twin] = {}
_REGISTRY_LOCK = threading.Lock()
_LATEST: list[str] = []  # the address of the latest client connection


def twin_at(address: str) -> XArm7Twin:
    """The twin for `address`, created on first use (the controller "powers on")."""
    with _REGISTRY_LOCK:
        twin = _TWINS.get(address)
        if twin is None:
            twin = _TWINS[address] = XArm7Twin(parse_twin_address(address))
        return twin


def register_twin(address: str, twin: XArm7Twin) -> None:
    """Serve an existing twin at `address` (the env types register theirs under a private address)."""
    with _REGISTRY_LOCK:
        _TWINS[address] = twin


def release_twin(address: str) -> None:
    """Forget the twin at `address`; the next client gets a fresh one."""
    with _REGISTRY_LOCK:
        twin = _TWINS.pop(address, None)
    if twin is not None:
        twin.close()


def find_twin(address: str | None = None) -> XArm7Twin:
    """The twin at `address`; None: the one the latest SDK client connected to (for the twin camera).

    A robot connects its SDK client just before its cameras, so None finds the robot's own twin.
    """
    with _REGISTRY_LOCK:
        address = _LATEST[0] if address is None and _LATEST else address
        if address not in _TWINS:
            raise ConnectionError(
                f"No xArm twin at {address!r}; connect the robot with --robot.sdk_backend=mujoco and "
                f"--robot.ip={address!r} first. Twins in this process: {sorted(_TWINS)}"
            )
        return _TWINS[address]


def connect_twin(ip: str) -> MujocoXArmAPI:
    """The backend factory: an SDK client on the twin named `ip`."""
    client = MujocoXArmAPI(twin_at(ip), ip, is_radian=True)
    _LATEST[:] = [ip]
    return client


class MujocoXArmAPI:
    """`XArmAPI`'s subset (`sdk.XArmSDK`) on an `XArm7Twin`; one instance per client connection."""

    def __init__(self, twin: XArm7Twin, port: str = "twin", is_radian: bool = True) -> None:
        self.twin = twin
        self.port = port
        self.default_is_radian = is_radian
        self._connected = True

    # ------------------------------------------------------------------ state
    @property
    def connected(self) -> bool:
        return self._connected

    @property
    def error_code(self) -> int:
        return self.twin.error_code

    @property
    def warn_code(self) -> int:
        return self.twin.warn_code

    @property
    def mode(self) -> int:
        return self.twin.mode

    @property
    def state(self) -> int:
        return self.twin.state

    def _radian(self, is_radian: bool | None) -> bool:
        return self.default_is_radian if is_radian is None else bool(is_radian)

    def motion_enable(self, enable: bool = True, servo_id: int | None = None) -> int:
        if not self._connected:
            return NOT_CONNECTED
        with self.twin.lock:
            self.twin.enabled = bool(enable)
        return 0

    def set_mode(self, mode: int = 0, detection_param: int = 0) -> int:
        return NOT_CONNECTED if not self._connected else self.twin.set_mode(mode)

    def set_state(self, state: int = 0) -> int:
        return NOT_CONNECTED if not self._connected else self.twin.set_state(state)

    def clean_error(self) -> int:
        if not self._connected:
            return NOT_CONNECTED
        with self.twin.lock:
            self.twin.error_code = 0
        return 0

    def clean_warn(self) -> int:
        if not self._connected:
            return NOT_CONNECTED
        with self.twin.lock:
            self.twin.warn_code = 0
        return 0

    def emergency_stop(self) -> None:
        if self._connected:
            self.twin.set_state(4)

    def disconnect(self) -> None:
        self._connected = False

    # ------------------------------------------------------------------ reads
    def get_servo_angle(self, servo_id: int | None = None, is_radian: bool | None = None, is_real: bool = False):
        if not self._connected:
            return NOT_CONNECTED, None
        self.twin.sync()
        q = self.twin.joints()
        return 0, [float(a) for a in (q if self._radian(is_radian) else np.degrees(q))]

    def get_position(self, is_radian: bool | None = None):
        if not self._connected:
            return NOT_CONNECTED, None
        self.twin.sync()
        return 0, _pose_out(self.twin.tcp_pose(), self._radian(is_radian))

    def get_forward_kinematics(self, angles, input_is_radian=None, return_is_radian=None):
        if not self._connected:
            return NOT_CONNECTED, []
        q = np.asarray(angles, float) if self._radian(input_is_radian) else np.radians(angles)
        return 0, _pose_out(self.twin.kinematics.forward(q), self._radian(return_is_radian))

    def get_inverse_kinematics(self, pose, input_is_radian=None, return_is_radian=None, **kwargs):
        if not self._connected:
            return NOT_CONNECTED, []
        with self.twin.lock:
            q = self.twin.kinematics.inverse(_pose_in(pose, self._radian(input_is_radian)), self.twin.q_goal)
        if q is None:
            return -8, []  # no solution: "target out of range"
        return 0, [float(a) for a in (q if self._radian(return_is_radian) else np.degrees(q))]

    def get_gripper_position(self, **kwargs):
        if not self._connected:
            return NOT_CONNECTED, None
        self.twin.sync()
        return 0, self.twin.gripper_opening_m() / self.twin.limits.gripper_stroke_m * 850.0

    # ------------------------------------------------------------------ motion
    def set_servo_angle_j(self, angles, speed=None, mvacc=None, mvtime=None, is_radian=None, **kwargs) -> int:
        if not self._connected:
            return NOT_CONNECTED
        q = np.asarray(angles, float) if self._radian(is_radian) else np.radians(angles)
        return self.twin.servo_joints(q[:7])

    def set_servo_cartesian(self, mvpose, speed=None, mvacc=None, mvtime=0, is_radian=None, **kwargs) -> int:
        if not self._connected:
            return NOT_CONNECTED
        return self.twin.servo_pose(_pose_in(mvpose, self._radian(is_radian)))

    def set_gripper_position(self, pos, wait=False, speed=None, auto_enable=False, timeout=None, **kwargs) -> int:
        if not self._connected:
            return NOT_CONNECTED
        with self.twin.lock:
            self.twin.gripper_goal_m = float(np.clip(pos, 0.0, 850.0)) / 850.0 * self.twin.limits.gripper_stroke_m
        return 0

    def move_by_hand(self, angles: Sequence[float]) -> None:
        """A human guides the arm (kinesthetic teaching; the arm follows in mode 2), radians."""
        self.twin.move_by_hand(np.asarray(angles, dtype=float))

    # ------------------------------------------------------------------ settings
    def _set(self, **attributes: Any) -> int:
        if not self._connected:
            return NOT_CONNECTED
        with self.twin.lock:
            for name, value in attributes.items():
                setattr(self.twin, name, value)
        return 0

    def set_reduced_tcp_boundary(self, boundary) -> int:
        return self._set(boundary_mm=[int(v) for v in boundary])

    def set_fence_mode(self, on) -> list[int]:
        return [self._set(fence_on=bool(on))]  # the real SDK returns a list here

    def set_reduced_max_tcp_speed(self, speed) -> int:
        return self._set(reduced_tcp_speed_mm_s=float(speed))  # stored; the twin does not cap TCP speed

    def set_reduced_joint_range(self, joint_range, is_radian=None) -> int:
        values = np.asarray(joint_range, float)
        return self._set(reduced_joint_range=values if self._radian(is_radian) else np.radians(values))

    def set_reduced_mode(self, on) -> int:
        return self._set(reduced_on=bool(on))

    def set_gripper_mode(self, mode, **kwargs) -> int:
        return self._set(gripper_mode=int(mode))

    def set_gripper_enable(self, enable, **kwargs) -> int:
        return self._set(gripper_enabled=bool(enable))

    def set_gripper_speed(self, speed, **kwargs) -> int:
        return self._set(gripper_speed_rpm=float(speed))


def _pose_out(pose: np.ndarray, radian: bool) -> list[float]:
    """(m, rad) -> the SDK's [mm, mm, mm, rad or deg x 3]."""
    return [float(v) * 1000.0 for v in pose[:3]] + [float(v if radian else math.degrees(v)) for v in pose[3:6]]


def _pose_in(pose: Sequence[float], radian: bool) -> np.ndarray:
    """The SDK's [mm, rad or deg] -> (m, rad)."""
    values = np.asarray(pose, dtype=float)[:6].copy()
    values[:3] /= 1000.0
    if not radian:
        values[3:] = np.radians(values[3:])
    return values
