"""`XArm7`: LeRobot driver for the UFACTORY xArm 7 (`--robot.type=xarm7`), with the paper's guards.

Paper, Section 5 "Physical platform" and Appendix B: an xArm 7 with a parallel-jaw gripper and a
fixed third-person RGB camera at 224 x 224, controlled at 30 Hz inside a safety box, with
joint-limit guards that halt motion near the manufacturer limits.

Observation (SI units; the SDK's mm and degrees are converted in `controller.XArmLink`):
    joint_1.pos .. joint_7.pos   joint angles, rad
    ee.x.pos, ee.y.pos, ee.z.pos TCP position in the base frame, m (".pos" so lerobot-rollout passes them)
    ee.roll.pos .. ee.yaw.pos    TCP orientation, rad (R = Rz(yaw) Ry(pitch) Rx(roll))
    gripper.pos                  gripper opening, 0 closed to 1 open (if use_gripper)
    <camera name>                (H, W, 3) uint8 RGB, resized to `image_size` (224 x 224)

Action, streamed in servo mode (SDK mode 1), one command per call:
    control_mode "joint": joint_1.pos .. joint_7.pos (rad) -> set_servo_angle_j
    control_mode "ee":    ee.x.pos .. ee.yaw.pos (m, rad) -> set_servo_cartesian
    gripper.pos (0..1) -> set_gripper_position, re-sent only when it moved by the deadband.
`send_action` returns the command actually sent after every guard (`safety.py`); when a guard
halts the arm the returned command is the hold target (the measured position). What fired is in
`last_guard_events`.

Faults: a controller error or warning code, a refused command or a dropped link stops motion,
latches the fault (every call re-raises it) and raises `XArmFaultError` /
`XArmConnectionLostError` with the code and its meaning; `clear_fault()` resumes, `disconnect()`
always stops motion and leaves servo mode, `emergency_stop()` works from any thread.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import cached_property

import numpy as np
from lerobot.cameras import make_cameras_from_configs
from lerobot.lerobot_types import RobotAction, RobotObservation
from lerobot.robots.robot import Robot
from lerobot.utils.decorators import check_if_already_connected
from lerobot.utils.errors import DeviceNotConnectedError

from .config_xarm7 import XArm7Config
from .controller import XArmLink
from .errors import UnsafeActionError, XArmConnectionLostError, XArmFaultError
from .safety import (
    GuardEvent,
    PeriodicCheck,
    StaleCommandWatchdog,
    action_vector,
    cap_joint_step,
    cap_rotation_step,
    motion_scale,
)
from .sdk import SdkFactory, XArmMode, resolve_sdk_backend

logger = logging.getLogger(__name__)

JOINT_KEYS = tuple(f"joint_{i}.pos" for i in range(1, 8))
EE_KEYS = ("ee.x.pos", "ee.y.pos", "ee.z.pos", "ee.roll.pos", "ee.pitch.pos", "ee.yaw.pos")
GRIPPER_KEY = "gripper.pos"


class XArm7(Robot):
    """UFACTORY xArm 7 over `XArmAPI` (see the module docstring for keys, units and faults).

    `sdk_factory` replaces the backend named by `config.sdk_backend` (tests inject a scripted
    `XArmAPI` here); `clock` drives the stale-command watchdog (tests pass a fake clock).
    """

    config_class = XArm7Config
    name = "xarm7"

    def __init__(
        self,
        config: XArm7Config,
        sdk_factory: SdkFactory | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__(config)
        self.config = config
        self._sdk_factory = sdk_factory
        self.cameras = make_cameras_from_configs(config.cameras)
        self.link: XArmLink | None = None
        self.last_guard_events: list[GuardEvent] = []
        self._lock = threading.RLock()
        self._box = config.workspace_box()
        self._joint_guard = config.joint_guard()
        self._caps = config.motion_caps()
        self._watchdog = StaleCommandWatchdog(config.watchdog_timeout_s, clock)
        self._watchdog_thread: PeriodicCheck | None = None
        self._fault: XArmFaultError | XArmConnectionLostError | None = None
        self._ee_velocity = np.zeros(3)  # last commanded TCP velocity (m/s), for the acceleration cap
        self._gripper_sent: float | None = None

    # ------------------------------------------------------------------ features
    @property
    def _arm_keys(self) -> tuple[str, ...]:
        return JOINT_KEYS if self.config.control_mode == "joint" else EE_KEYS

    @property
    def _gripper_keys(self) -> tuple[str, ...]:
        return (GRIPPER_KEY,) if self.config.use_gripper else ()

    @cached_property
    def observation_features(self) -> dict[str, type | tuple]:
        features: dict[str, type | tuple] = dict.fromkeys(JOINT_KEYS + EE_KEYS + self._gripper_keys, float)
        for name, camera in self.cameras.items():
            height, width = self.config.image_size or (camera.height, camera.width)
            features[name] = (height, width, 3)
        return features

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(self._arm_keys + self._gripper_keys, float)

    @property
    def is_connected(self) -> bool:
        return (
            self.link is not None
            and self.link.connected
            and all(camera.is_connected for camera in self.cameras.values())
        )

    @property
    def is_calibrated(self) -> bool:
        return True  # the controller holds the arm's calibration

    def calibrate(self) -> None:
        """Nothing to do: UFACTORY calibrates the xArm in the factory."""

    @property
    def fault(self) -> str | None:
        """The latched fault's message, or None when the arm may move."""
        return None if self._fault is None else str(self._fault)

    # ------------------------------------------------------------------ connection
    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        """Open the SDK client, set up the controller (`configure`), connect the cameras."""
        self._release_link()  # a link left over from a dropped connection
        factory = self._sdk_factory or resolve_sdk_backend(self.config.sdk_backend)
        pulses = (self.config.gripper_closed_pulse, self.config.gripper_open_pulse)
        self.link = XArmLink.open(factory, self.config.ip, pulses)
        try:
            self.configure()
            for camera in self.cameras.values():
                camera.connect()
        except BaseException:
            self.disconnect()
            raise
        self._fault = None
        if self.config.watchdog_thread and not self.config.teach_mode:
            self._start_watchdog_thread()
        # str(self), not self: a log record held by a handler (pytest's capture) must not keep the robot alive, or
        # LeRobot's Robot.__del__ disconnects it, and logs, whenever that record is dropped
        logger.info("%s connected to the xArm controller at %s.", str(self), self.config.ip)

    def configure(self) -> None:
        """Refuse an uncleared controller fault, mirror the safety box, enter the control mode."""
        link = self._require_link()
        link.check_health()
        link.enter_mode(XArmMode.POSITION)
        if self.config.controller_boundary:
            link.apply_boundary(self._box)
        if self.config.controller_reduced_mode:
            link.apply_reduced_mode(self.config.max_ee_speed_m_s, self.config.guarded_joint_range_rad())
        link.enter_mode(self._streaming_mode)
        if self.config.use_gripper:
            link.enable_gripper(self.config.gripper_speed)
        self._ee_velocity = np.zeros(3)
        self._gripper_sent = None

    @property
    def _streaming_mode(self) -> XArmMode:
        return XArmMode.JOINT_TEACHING if self.config.teach_mode else XArmMode.SERVO

    def disconnect(self) -> None:
        """Stop motion and leave servo mode, then close the link and cameras.

        Safe to call at any time: after a dropped link, after a fault, or twice (LeRobot's ``Robot.__del__``
        calls it again at garbage collection); only a call that released something logs.
        """
        self._stop_watchdog_thread()
        released = self.link is not None
        with self._lock:
            self._watchdog.disarm()
            self._release_link()
        for camera in self.cameras.values():
            if camera.is_connected:
                released = True
                try:
                    camera.disconnect()
                except Exception as e:
                    logger.warning("Could not disconnect camera %s: %s", camera, e)
        if released:
            logger.info("%s disconnected.", str(self))

    def _release_link(self) -> None:
        if self.link is None:
            return
        if self.link.connected:
            self.link.leave_streaming()
        self.link.close()
        self.link = None

    # ------------------------------------------------------------------ faults
    def emergency_stop(self, reason: str = "emergency_stop() was called") -> None:
        """Stop the arm at once (SDK emergency stop) and latch a fault until `clear_fault()`.

        Takes no lock, so it pre-empts a control loop blocked in another thread.
        """
        self._fault = XArmFaultError(f"Emergency stop: {reason}. Call clear_fault() before moving again.")
        self._watchdog.disarm()
        link = self.link
        if link is not None:
            link.emergency_stop()
        logger.error("xArm 7 emergency stop: %s", reason)

    def clear_fault(self) -> None:
        """Clear the controller's error and warning, re-enable the motors, unlatch the fault."""
        with self._lock:
            link = self._require_link()
            link.expect_ok(link.sdk.clean_error(), "clean_error")
            link.expect_ok(link.sdk.clean_warn(), "clean_warn")
            link.enter_mode(self._streaming_mode)
            link.check_health()
            self._fault = None
            self._ee_velocity = np.zeros(3)

    @contextmanager
    def _latching_faults(self) -> Iterator[None]:
        try:
            yield
        except (XArmFaultError, XArmConnectionLostError) as e:
            if self._fault is None:
                self._fault = e
            self._watchdog.disarm()
            if self.link is not None and self.link.connected:
                self.link.stop()
            raise

    def _require_link(self) -> XArmLink:
        if self.link is None:
            raise DeviceNotConnectedError(f"{self} is not connected. Run `.connect()` first.")
        return self.link

    def _link_for_io(self) -> XArmLink:
        link = self._require_link()
        if self._fault is not None:
            kind = type(self._fault)
            raise kind(f"{self._fault} [latched: call clear_fault() or reconnect]")
        link.check_health()
        return link

    # ------------------------------------------------------------------ observation
    def get_observation(self) -> RobotObservation:
        with self._lock, self._latching_faults():
            link = self._link_for_io()
            self._poll_watchdog(link)
            q, pose = link.read_joints(), link.read_pose()
            gripper = (link.read_gripper(),) if self.config.use_gripper else ()
        values = (*q, *pose, *gripper)
        observation: RobotObservation = {
            k: float(v) for k, v in zip(JOINT_KEYS + EE_KEYS + self._gripper_keys, values, strict=True)
        }
        for name, camera in self.cameras.items():
            observation[name] = self._resize(camera.read_latest())
        return observation

    def _resize(self, frame: np.ndarray) -> np.ndarray:
        """Resize to `image_size` (the paper downsamples the D435's RGB to 224 x 224)."""
        if self.config.image_size is None or tuple(frame.shape[:2]) == tuple(self.config.image_size):
            return frame
        import cv2

        height, width = self.config.image_size
        return cv2.resize(frame, (width, height), interpolation=cv2.INTER_AREA)

    # ------------------------------------------------------------------ action
    def send_action(self, action: RobotAction) -> RobotAction:
        """Guard `action`, stream it, return the command actually sent (see module docstring)."""
        with self._lock, self._latching_faults():
            link = self._link_for_io()
            self.last_guard_events = []
            arm_keys = () if self.config.teach_mode else self._arm_keys
            try:
                values = action_vector(action, arm_keys + self._gripper_keys)
            except UnsafeActionError as e:
                if arm_keys:
                    self._hold(link, GuardEvent("unsafe_action", str(e)))
                raise
            sent: RobotAction = {}
            if arm_keys:
                target = values[: len(arm_keys)]
                step = self._joint_step if self.config.control_mode == "joint" else self._ee_step
                sent.update(step(link, target))
                self._watchdog.feed()
            if self.config.use_gripper:
                sent.update(self._send_gripper(link, float(values[-1])))
            return sent

    def _joint_step(self, link: XArmLink, q_target: np.ndarray) -> RobotAction:
        q_now = link.read_joints()
        hit = self._joint_guard.check(q_now, q_target)
        if hit is not None:
            return self._hold(link, GuardEvent("joint_limit", hit.describe()), q_now=q_now)
        q_cmd = cap_joint_step(q_now, q_target, self.config.max_joint_step_rad)
        if np.any(np.abs(q_cmd - q_target) > 1e-9):
            self._note("joint_step_cap", f"joint steps capped at {self.config.max_joint_step_rad} rad")
        p_now = link.read_pose()[:3]
        p_cmd = link.forward_kinematics(q_cmd)[:3]
        scale = motion_scale(p_cmd - p_now, self._ee_velocity, self._caps)
        if scale < 1.0 - 1e-9:
            q_cmd = q_now + scale * (q_cmd - q_now)
            p_cmd = link.forward_kinematics(q_cmd)[:3]
            self._note("motion_cap", f"step scaled by {scale:.3f} for the end-effector speed/acc/step caps")
        if self._box.refuses(p_now, p_cmd):
            detail = f"joint target puts the TCP at {np.round(p_cmd, 3).tolist()} m, outside {self._box}"
            return self._hold(link, GuardEvent("workspace_refuse", detail), q_now=q_now)
        link.servo_joints(q_cmd)
        self._ee_velocity = (p_cmd - p_now) / self._caps.dt
        return dict(zip(JOINT_KEYS, map(float, q_cmd), strict=True))

    def _ee_step(self, link: XArmLink, target: np.ndarray) -> RobotAction:
        pose_now = link.read_pose()
        p_now, p_target = pose_now[:3], target[:3]
        if self._box.violation(p_target) > 0:
            where = f"target {np.round(p_target, 3).tolist()} m is outside {self._box}"
            if self.config.workspace_policy == "refuse" and self._box.refuses(p_now, p_target):
                return self._hold(link, GuardEvent("workspace_refuse", where), pose_now=pose_now)
            if self.config.workspace_policy == "clip":
                p_target = self._box.clip(p_target)
                self._note("workspace_clip", f"{where}; clipped to {np.round(p_target, 3).tolist()}")
        scale = motion_scale(p_target - p_now, self._ee_velocity, self._caps)
        if scale < 1.0 - 1e-9:
            self._note("motion_cap", f"step scaled by {scale:.3f} for the end-effector speed/acc/step caps")
        p_cmd = p_now + scale * (p_target - p_now)
        rpy_cmd, angle = cap_rotation_step(pose_now[3:], target[3:], self.config.max_ee_rot_step_rad)
        if angle > self.config.max_ee_rot_step_rad:
            self._note("rotation_cap", f"rotation of {angle:.3f} rad capped at {self.config.max_ee_rot_step_rad}")
        pose_cmd = np.concatenate([p_cmd, rpy_cmd])
        if self.config.ee_ik_joint_check:
            q_now, q_cmd = link.read_joints(), link.inverse_kinematics(pose_cmd)
            if q_cmd is None:
                detail = f"the controller's IK has no solution for {np.round(pose_cmd, 3).tolist()}"
                return self._hold(link, GuardEvent("ik_failed", detail), pose_now=pose_now)
            hit = self._joint_guard.check(q_now, q_cmd)
            if hit is not None:
                return self._hold(link, GuardEvent("joint_limit", hit.describe()), pose_now=pose_now)
        link.servo_pose(pose_cmd)
        self._ee_velocity = (p_cmd - p_now) / self._caps.dt
        return dict(zip(EE_KEYS, map(float, pose_cmd), strict=True))

    def _send_gripper(self, link: XArmLink, opening: float) -> RobotAction:
        opening = float(np.clip(opening, 0.0, 1.0))
        if self._gripper_sent is None or abs(opening - self._gripper_sent) > self.config.gripper_deadband:
            link.set_gripper(opening)
            self._gripper_sent = opening
        return {GRIPPER_KEY: self._gripper_sent}

    def _note(self, guard: str, detail: str) -> None:
        self.last_guard_events.append(GuardEvent(guard, detail))
        logger.debug("xArm 7 guard %s: %s", guard, detail)

    def _hold(
        self,
        link: XArmLink,
        event: GuardEvent,
        q_now: np.ndarray | None = None,
        pose_now: np.ndarray | None = None,
    ) -> RobotAction:
        """Command the measured position (the arm stops where it is); returns that command."""
        self.last_guard_events.append(event)
        logger.warning("xArm 7 holds position (%s): %s", event.guard, event.detail)
        self._ee_velocity = np.zeros(3)
        if self.config.control_mode == "joint":
            q = link.read_joints() if q_now is None else q_now
            link.servo_joints(q)
            return dict(zip(JOINT_KEYS, map(float, q), strict=True))
        pose = link.read_pose() if pose_now is None else pose_now
        link.servo_pose(pose)
        return dict(zip(EE_KEYS, map(float, pose), strict=True))

    # ------------------------------------------------------------------ watchdog
    def _poll_watchdog(self, link: XArmLink) -> None:
        if self._watchdog.poll():
            timeout = self.config.watchdog_timeout_s
            self._hold(link, GuardEvent("watchdog", f"no fresh action for more than {timeout:.3f} s"))

    def check_watchdog(self) -> None:
        """One watchdog check, as the background thread does it (also runs in get_observation)."""
        with self._lock:
            if self.link is None or self._fault is not None or self.config.teach_mode:
                return
            with self._latching_faults():
                self.link.check_health()
                self._poll_watchdog(self.link)

    def _start_watchdog_thread(self) -> None:
        period = min(self.config.watchdog_timeout_s / 4.0, self.config.control_period_s)
        self._watchdog_thread = PeriodicCheck(self.check_watchdog, period, name="xarm7-watchdog")
        self._watchdog_thread.start()

    def _stop_watchdog_thread(self) -> None:
        thread, self._watchdog_thread = self._watchdog_thread, None
        if thread is not None:
            thread.stop()
