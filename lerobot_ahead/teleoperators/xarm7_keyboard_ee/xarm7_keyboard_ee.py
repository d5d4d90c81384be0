"""`XArm7KeyboardEE`: end-effector teleoperation of the xArm 7 with LeRobot's keyboard teleoperator.

Each `get_action` reads LeRobot's `KeyboardEndEffectorTeleop` (arrow keys: x and y, shifts: z,
ctrl keys: gripper; see `keyboard_support`) and the arm's measured TCP pose, and returns the
target `measured position + step_m * (delta_x, delta_y, delta_z)` with the orientation held at
its value at connect, in the `XArm7` "ee" action format. Targets start from the measured pose
rather than from the previous target, so a target the driver clipped never winds up: with no
key held the target is where the arm is, and it stops.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import numpy as np
from lerobot.lerobot_types import RobotAction
from lerobot.teleoperators.keyboard import KeyboardEndEffectorTeleop
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.decorators import check_if_already_connected
from lerobot.utils.errors import DeviceNotConnectedError

from ...robots.xarm7.controller import XArmLink
from ...robots.xarm7.sdk import SdkFactory, resolve_sdk_backend
from ...robots.xarm7.xarm7 import EE_KEYS, GRIPPER_KEY
from ..keyboard_support import close_keyboard, open_keyboard, step_gripper
from .config_xarm7_keyboard_ee import XArm7KeyboardEEConfig


class XArm7KeyboardEE(Teleoperator):
    """Keyboard -> xArm 7 TCP targets; `sdk_factory` overrides `config.sdk_backend` (tests)."""

    config_class = XArm7KeyboardEEConfig
    name = "xarm7_keyboard_ee"

    def __init__(self, config: XArm7KeyboardEEConfig, sdk_factory: SdkFactory | None = None):
        super().__init__(config)
        self.config = config
        self._sdk_factory = sdk_factory
        self.link: XArmLink | None = None
        self.keyboard: KeyboardEndEffectorTeleop | None = None
        self._rpy_hold = np.zeros(3)
        self._gripper_target = 1.0

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(EE_KEYS + ((GRIPPER_KEY,) if self.config.use_gripper else ()), float)

    @cached_property
    def feedback_features(self) -> dict[str, type]:
        return {}

    @property
    def is_connected(self) -> bool:
        return (
            self.link is not None and self.link.connected and self.keyboard is not None and self.keyboard.is_connected
        )

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """Nothing to calibrate."""

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        factory = self._sdk_factory or resolve_sdk_backend(self.config.sdk_backend)
        pulses = (self.config.gripper_closed_pulse, self.config.gripper_open_pulse)
        try:
            self.keyboard = open_keyboard(self.id, self.config.calibration_dir)
            self.link = XArmLink.open(factory, self.config.ip, pulses)
            self.configure()
        except BaseException:
            self.disconnect()
            raise

    def configure(self) -> None:
        """Read the pose to hold the orientation at, and the gripper opening to start from."""
        link = self._require_link()
        link.check_health()
        self._rpy_hold = link.read_pose()[3:]
        if self.config.use_gripper:
            self._gripper_target = link.read_gripper()

    def _require_link(self) -> XArmLink:
        if self.link is None or self.keyboard is None:
            raise DeviceNotConnectedError(f"{self} is not connected. Run `.connect()` first.")
        return self.link

    def get_action(self) -> RobotAction:
        link = self._require_link()
        keys = self.keyboard.get_action()
        link.check_health()
        delta = np.array([keys["delta_x"], keys["delta_y"], keys["delta_z"]], dtype=float)
        position = link.read_pose()[:3] + self.config.step_m * delta
        action: RobotAction = dict(zip(EE_KEYS, map(float, (*position, *self._rpy_hold)), strict=True))
        if self.config.use_gripper:
            self._gripper_target = step_gripper(self._gripper_target, keys["gripper"], self.config.gripper_step)
            action[GRIPPER_KEY] = self._gripper_target
        return action

    def get_teleop_events(self) -> dict[Any, Any]:
        """LeRobot's keyboard episode events (s: success, r: re-record, q: quit, interventions)."""
        self._require_link()
        return self.keyboard.get_teleop_events()

    def send_feedback(self, feedback: dict[str, Any]) -> None:
        """No feedback channel on a keyboard."""

    def disconnect(self) -> None:
        """Close the keyboard listener and the read-only link (the arm is the robot's); idempotent."""
        close_keyboard(self.keyboard)
        self.keyboard = None
        if self.link is not None:
            self.link.close()
            self.link = None
