"""Configuration of the UFACTORY xArm 7 driver (`--robot.type=xarm7`).

Paper, Section 5 "Physical platform" and Appendix B "Physical Robot Setup": an xArm 7 with a
parallel-jaw gripper, a fixed third-person Intel RealSense D435 whose RGB stream is downsampled
to 224 x 224, a safety box of about 1.2 x 0.8 x 0.6 m centred in front of the base and joint-limit
guards that halt motion near the manufacturer limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from lerobot.cameras import CameraConfig
from lerobot.robots.config import RobotConfig

from .safety import XARM7_JOINT_LIMITS_DEG, JointLimitGuard, MotionCaps, WorkspaceBox


@RobotConfig.register_subclass("xarm7")
@dataclass(kw_only=True)
class XArm7Config(RobotConfig):
    """Settings of `XArm7`. Units: metres, radians, seconds, except where a name says `_deg`.

    Connection:
        ip: the control box's IP address (UFACTORY ships 192.168.1.x; it is printed on the box).
        sdk_backend: which `XArmSDK` factory to use (`sdk.register_sdk_backend`): "xarm" is
            UFACTORY's `XArmAPI`, "scripted" a recording stand-in with no arm behind it.

    Control:
        control_mode: "joint" streams `joint_<i>.pos` targets with `set_servo_angle_j`; "ee" streams
            `ee.x.pos .. ee.yaw.pos` targets with `set_servo_cartesian`. Both use servo mode (SDK mode 1).
        control_fps: the rate actions arrive at (the paper's 30 Hz). Servo mode reaches each
            target within one period, so the speed and acceleration caps act per period.
        teach_mode: kinesthetic teaching. `connect` puts the controller in joint-teaching mode
            (SDK mode 2) and `send_action` commands only the gripper: the human moves the arm. Use
            with `--teleop.type=xarm7_kinesthetic`; needs control_mode "joint".

    Observation:
        cameras: LeRobot camera configs, e.g. the paper's D435 as `intelrealsense` or any `opencv`.
        image_size: (height, width) every camera frame is resized to (the paper's 224 x 224, the
            OpenVLA input), whole frame without cropping (a 640 x 480 frame is squashed, as
            OpenVLA's naive resize does); None keeps each camera's native size.
        use_gripper: read and command the xArm Gripper (`gripper.pos`, 0 closed to 1 open).
        gripper_closed_pulse, gripper_open_pulse: the gripper's SDK positions for 0 and 1.
        gripper_speed: gripper speed in the SDK's r/min.
        gripper_deadband: gripper targets closer than this to the last one are not re-sent.

    Safety (guards in `safety.py`; `XArm7.last_guard_events` lists what fired; each field has
    its comment below):
        workspace_min_m, workspace_max_m, workspace_policy: the box and clip-or-refuse.
        controller_boundary, controller_reduced_mode: mirror the limits into the controller.
        joint_limits_deg, joint_limit_margin_deg, ee_ik_joint_check: the joint-limit halt.
        max_ee_speed_m_s, max_ee_acc_m_s2, max_ee_step_m, max_ee_rot_step_rad, max_joint_step_rad:
            motion caps per action.
        watchdog_timeout_s, watchdog_thread: the stale-command hold.
    """

    # Connection
    ip: str
    sdk_backend: str = "xarm"

    # Control
    control_mode: Literal["joint", "ee"] = "joint"
    control_fps: int = 30
    teach_mode: bool = False

    # Observation
    cameras: dict[str, CameraConfig] = field(default_factory=dict)
    image_size: tuple[int, int] | None = (224, 224)
    use_gripper: bool = True
    gripper_closed_pulse: float = 0.0
    gripper_open_pulse: float = 850.0
    gripper_speed: float = 3000.0
    gripper_deadband: float = 0.01

    # Safety: workspace box for the TCP in the base frame. The paper gives only "about 1.2 x 0.8 x
    # 0.6 m centred in front of the base"; we read 1.2 m as the lateral (y) extent, 0.8 m as the
    # forward (x) extent from 0.1 m to 0.9 m, and 0.6 m as height from 5 cm above the mount plane.
    workspace_min_m: tuple[float, float, float] = (0.1, -0.6, 0.05)
    workspace_max_m: tuple[float, float, float] = (0.9, 0.6, 0.65)
    # "clip": targets outside the box are moved onto it. "refuse": the arm holds instead. Joint
    # targets are always refused (a joint target has no unique "nearest point in the box").
    workspace_policy: Literal["clip", "refuse"] = "clip"
    # Mirror the box into the controller's own safety boundary (set_reduced_tcp_boundary +
    # set_fence_mode), so the controller stops the arm even if this driver misbehaves.
    controller_boundary: bool = True
    # Also turn on the controller's reduced mode with max_ee_speed_m_s and the guarded joint
    # ranges. Off by default: reduced mode caps speed for every program using the arm.
    controller_reduced_mode: bool = False
    # Manufacturer joint limits (deg), UFACTORY's xArm 7 spec; override for other arm types.
    joint_limits_deg: tuple[tuple[float, float], ...] = XARM7_JOINT_LIMITS_DEG
    # Motion that would bring a joint closer than this to its limit halts the arm (paper, App. B).
    joint_limit_margin_deg: float = 5.0
    # In "ee" mode, solve each target's joints with the controller's IK so the joint-limit guard
    # applies to Cartesian targets too (one extra round trip per action; the IK solution stands in
    # for the joints set_servo_cartesian will reach, close for one capped step). No solution: hold.
    ee_ik_joint_check: bool = True
    # End-effector speed cap (m/s). The simulation caps the gripper at 0.5 m/s too.
    max_ee_speed_m_s: float = 0.5
    # End-effector acceleration cap (m/s^2) on speeding up or turning; a commanded stop is honoured.
    max_ee_acc_m_s2: float = 3.0
    # Largest translation one action may command (m), whatever the rate.
    max_ee_step_m: float = 0.02
    # Largest rotation one "ee" action may command (rad).
    max_ee_rot_step_rad: float = 0.1
    # Largest change of any joint one "joint" action may command (rad); 0.1 rad at 30 Hz = 3 rad/s.
    max_joint_step_rad: float = 0.1
    # No fresh action within this time (s): the arm holds position. Covers a stalled policy.
    watchdog_timeout_s: float = 0.5
    # Also check the watchdog from a background thread (not only at each get_observation call).
    watchdog_thread: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.control_fps <= 0:
            raise ValueError(f"control_fps must be positive, got {self.control_fps}.")
        if self.teach_mode and self.control_mode != "joint":
            raise ValueError(f"teach_mode records joint actions: set control_mode='joint' (got {self.control_mode!r}).")
        if self.image_size is not None and min(self.image_size) <= 0:
            raise ValueError(f"image_size must be (height, width) > 0 or None, got {self.image_size}.")
        if self.gripper_open_pulse == self.gripper_closed_pulse:
            raise ValueError(f"gripper_open_pulse and gripper_closed_pulse are both {self.gripper_open_pulse}.")
        if len(self.joint_limits_deg) != 7:
            raise ValueError(f"joint_limits_deg needs 7 (lower, upper) pairs, got {len(self.joint_limits_deg)}.")
        for name in (
            "max_ee_speed_m_s",
            "max_ee_acc_m_s2",
            "max_ee_step_m",
            "max_ee_rot_step_rad",
            "max_joint_step_rad",
            "watchdog_timeout_s",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}.")
        if self.joint_limit_margin_deg < 0:
            raise ValueError(f"joint_limit_margin_deg must be >= 0, got {self.joint_limit_margin_deg}.")
        self.workspace_box()  # validates the box corners
        self.joint_guard()  # validates the margin against the ranges

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_fps

    def workspace_box(self) -> WorkspaceBox:
        return WorkspaceBox(tuple(self.workspace_min_m), tuple(self.workspace_max_m))

    def joint_guard(self) -> JointLimitGuard:
        return JointLimitGuard.from_degrees(self.joint_limits_deg, self.joint_limit_margin_deg)

    def motion_caps(self) -> MotionCaps:
        return MotionCaps(self.max_ee_speed_m_s, self.max_ee_acc_m_s2, self.max_ee_step_m, self.control_period_s)

    def guarded_joint_range_rad(self) -> list[float]:
        """[J1_min, J1_max, ..., J7_min, J7_max] inside the margin, for the controller's reduced mode."""
        margin = self.joint_limit_margin_deg
        return [math.radians(v) for lo, hi in self.joint_limits_deg for v in (lo + margin, hi - margin)]
