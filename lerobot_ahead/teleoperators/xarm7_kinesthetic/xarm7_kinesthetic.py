"""`XArm7Kinesthetic`: kinesthetic teaching on the xArm 7, as a LeRobot teleoperator.

On `connect` the controller enters joint-teaching mode (SDK mode 2: gravity-compensated, the
arm moves under the operator's hands). `get_action` returns the measured joint angles (rad) and
gripper opening in the `XArm7` "joint" action format, so `lerobot-record` stores exactly what the
human demonstrated. Pair it with `--robot.teach_mode=true`, which keeps the driver from
streaming joint targets against the human. Paper: the in-lab xArm 7 trajectories (Section 4
"Training", Appendix A "Training Protocol").
"""

from __future__ import annotations

import logging
from functools import cached_property
from typing import Any

from lerobot.lerobot_types import RobotAction
from lerobot.teleoperators.keyboard import KeyboardEndEffectorTeleop
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.decorators import check_if_already_connected
from lerobot.utils.errors import DeviceNotConnectedError

from ...robots.xarm7.controller import XArmLink
from ...robots.xarm7.errors import XArmFaultError
from ...robots.xarm7.sdk import SdkFactory, XArmMode, resolve_sdk_backend
from ...robots.xarm7.xarm7 import GRIPPER_KEY, JOINT_KEYS
from ..keyboard_support import close_keyboard, open_keyboard, step_gripper
from .config_xarm7_kinesthetic import XArm7KinestheticConfig

logger = logging.getLogger(__name__)


class XArm7Kinesthetic(Teleoperator):
    """Reads the hand-guided xArm 7; `sdk_factory` overrides `config.sdk_backend` (tests)."""

    config_class = XArm7KinestheticConfig
    name = "xarm7_kinesthetic"

    def __init__(self, config: XArm7KinestheticConfig, sdk_factory: SdkFactory | None = None):
        super().__init__(config)
        self.config = config
        self._sdk_factory = sdk_factory
        self.link: XArmLink | None = None
        self.keyboard: KeyboardEndEffectorTeleop | None = None
        self._gripper_target = 1.0

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(JOINT_KEYS + ((GRIPPER_KEY,) if self.config.use_gripper else ()), float)

    @cached_property
    def feedback_features(self) -> dict[str, type]:
        return {}

    @property
    def is_connected(self) -> bool:
        keyboard_ok = not self.config.keyboard_gripper or (self.keyboard is not None and self.keyboard.is_connected)
        return self.link is not None and self.link.connected and keyboard_ok

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """Nothing to calibrate: the controller reports calibrated joint angles."""

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        factory = self._sdk_factory or resolve_sdk_backend(self.config.sdk_backend)
        pulses = (self.config.gripper_closed_pulse, self.config.gripper_open_pulse)
        self.link = XArmLink.open(factory, self.config.ip, pulses)
        try:
            self.configure()
            if self.config.keyboard_gripper:
                self.keyboard = open_keyboard(self.id, self.config.calibration_dir)
        except BaseException:
            self.disconnect()
            raise
        logger.info("%s: the xArm at %s is in joint-teaching mode; guide it by hand.", str(self), self.config.ip)

    def configure(self) -> None:
        """Refuse an uncleared controller fault, then enter joint-teaching mode (SDK mode 2)."""
        link = self._require_link()
        link.check_health()
        link.enter_mode(XArmMode.JOINT_TEACHING)
        if self.config.use_gripper:
            self._gripper_target = link.read_gripper()

    def _require_link(self) -> XArmLink:
        if self.link is None:
            raise DeviceNotConnectedError(f"{self} is not connected. Run `.connect()` first.")
        return self.link

    def get_action(self) -> RobotAction:
        link = self._require_link()
        link.check_health()
        if link.mode != XArmMode.JOINT_TEACHING:
            raise XArmFaultError(
                f"The xArm left joint-teaching mode (mode is now {link.mode}): another client switched it, "
                "usually the robot driver connected without --robot.teach_mode=true. Set it and reconnect."
            )
        action: RobotAction = dict(zip(JOINT_KEYS, map(float, link.read_joints()), strict=True))
        if self.config.use_gripper:
            if self.keyboard is not None:
                command = self.keyboard.get_action()["gripper"]
                self._gripper_target = step_gripper(self._gripper_target, command, self.config.gripper_step)
            else:
                self._gripper_target = link.read_gripper()
            action[GRIPPER_KEY] = self._gripper_target
        return action

    def send_feedback(self, feedback: dict[str, Any]) -> None:
        """No feedback channel: the operator feels the arm itself."""

    def disconnect(self) -> None:
        """Leave teaching mode (the arm holds where it was left) and close the link; idempotent."""
        close_keyboard(self.keyboard)
        self.keyboard = None
        if self.link is not None:
            if self.link.connected and self.config.restore_position_mode:
                self.link.leave_streaming()
            self.link.close()
            self.link = None
