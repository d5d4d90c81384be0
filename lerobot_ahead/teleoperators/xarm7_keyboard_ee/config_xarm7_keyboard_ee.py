"""Configuration of keyboard end-effector teleoperation of the xArm 7 (`--teleop.type=xarm7_keyboard_ee`)."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.teleoperators.config import TeleoperatorConfig


@TeleoperatorConfig.register_subclass("xarm7_keyboard_ee")
@dataclass(kw_only=True)
class XArm7KeyboardEEConfig(TeleoperatorConfig):
    """Settings of `XArm7KeyboardEE`: LeRobot's keyboard deltas turned into xArm 7 TCP targets.

    Use with `--robot.type=xarm7 --robot.control_mode=ee` (same `ip`): the action is in the
    robot's "ee" format, so every guard of the driver applies to it.

    Fields:
        ip: the control box's IP address (the robot's `--robot.ip`); this client only reads.
        sdk_backend: `XArmSDK` factory name, as for the robot (`"xarm"` or `"scripted"`).
        step_m: TCP displacement per `get_action` along each axis whose key is held
            (0.004 m at 30 Hz is 0.12 m/s, under the driver's default 0.5 m/s cap).
        use_gripper: include `gripper.pos` (0 closed .. 1 open); right ctrl opens, left ctrl closes.
        gripper_step: change of the gripper target per `get_action` while a ctrl key is held.
        gripper_closed_pulse, gripper_open_pulse: the gripper's SDK positions for 0 and 1.
    """

    ip: str
    sdk_backend: str = "xarm"
    step_m: float = 0.004
    use_gripper: bool = True
    gripper_step: float = 0.05
    gripper_closed_pulse: float = 0.0
    gripper_open_pulse: float = 850.0

    def __post_init__(self) -> None:
        if not 0 < self.step_m <= 0.05:
            raise ValueError(f"step_m must be in (0, 0.05] m per step, got {self.step_m}.")
        if not 0 < self.gripper_step <= 1:
            raise ValueError(f"gripper_step must be in (0, 1], got {self.gripper_step}.")
        if self.gripper_open_pulse == self.gripper_closed_pulse:
            raise ValueError(f"gripper_open_pulse and gripper_closed_pulse are both {self.gripper_open_pulse}.")
