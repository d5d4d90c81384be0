"""LeRobot robots of the AHEAD plugin. Importing this registers `--robot.type=xarm7`."""

from .xarm7 import XArm7, XArm7Config

__all__ = ["XArm7", "XArm7Config"]
