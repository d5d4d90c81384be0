"""LeRobot teleoperators of the AHEAD plugin for the xArm 7.

Importing this registers `--teleop.type=xarm7_kinesthetic` and `--teleop.type=xarm7_keyboard_ee`.
"""

from .xarm7_keyboard_ee import XArm7KeyboardEE, XArm7KeyboardEEConfig
from .xarm7_kinesthetic import XArm7Kinesthetic, XArm7KinestheticConfig

__all__ = ["XArm7KeyboardEE", "XArm7KeyboardEEConfig", "XArm7Kinesthetic", "XArm7KinestheticConfig"]
