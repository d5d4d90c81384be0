"""Keyboard end-effector teleoperation of the xArm 7 (`--teleop.type=xarm7_keyboard_ee`)."""

from .config_xarm7_keyboard_ee import XArm7KeyboardEEConfig
from .xarm7_keyboard_ee import XArm7KeyboardEE

__all__ = ["XArm7KeyboardEE", "XArm7KeyboardEEConfig"]
