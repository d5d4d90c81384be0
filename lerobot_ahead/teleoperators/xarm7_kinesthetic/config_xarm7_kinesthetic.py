"""Configuration of kinesthetic teaching on the xArm 7 (`--teleop.type=xarm7_kinesthetic`)."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.teleoperators.config import TeleoperatorConfig


@TeleoperatorConfig.register_subclass("xarm7_kinesthetic")
@dataclass(kw_only=True)
class XArm7KinestheticConfig(TeleoperatorConfig):
    """Settings of `XArm7Kinesthetic`: a human guides the arm in its joint-teaching mode.

    Paper, Section 4 "Training" and Appendix A "Training Protocol": the ~200 in-lab xArm 7
    trajectories that fine-tune the world model. Record them with `lerobot-record
    --robot.type=xarm7 --robot.teach_mode=true --teleop.type=xarm7_kinesthetic` (same `ip` on
    both): the action is the arm's measured joint state, in the robot's "joint" action format.

    Fields:
        ip: the control box's IP address (the robot's `--robot.ip`).
        sdk_backend: `XArmSDK` factory name, as for the robot (`"xarm"` or `"scripted"`).
        use_gripper: include `gripper.pos` (0 closed .. 1 open) in the action.
        keyboard_gripper: the operator's hands are on the arm, so the gripper target comes from
            LeRobot's keyboard teleoperator (right ctrl opens, left ctrl closes). When False, the
            action repeats the measured gripper opening (the gripper does not move).
        gripper_step: change of the gripper target per `get_action` while a ctrl key is held.
        gripper_closed_pulse, gripper_open_pulse: the gripper's SDK positions for 0 and 1.
        restore_position_mode: on disconnect, leave teaching mode for position mode so the arm
            holds where the operator left it (it would otherwise stay free to move).
    """

    ip: str
    sdk_backend: str = "xarm"
    use_gripper: bool = True
    keyboard_gripper: bool = False
    gripper_step: float = 0.05
    gripper_closed_pulse: float = 0.0
    gripper_open_pulse: float = 850.0
    restore_position_mode: bool = True

    def __post_init__(self) -> None:
        if not 0 < self.gripper_step <= 1:
            raise ValueError(f"gripper_step must be in (0, 1], got {self.gripper_step}.")
        if self.gripper_open_pulse == self.gripper_closed_pulse:
            raise ValueError(f"gripper_open_pulse and gripper_closed_pulse are both {self.gripper_open_pulse}.")
