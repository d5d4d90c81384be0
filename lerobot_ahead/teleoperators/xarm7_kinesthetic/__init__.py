"""Kinesthetic teaching on the xArm 7 (`--teleop.type=xarm7_kinesthetic`)."""

from .config_xarm7_kinesthetic import XArm7KinestheticConfig
from .xarm7_kinesthetic import XArm7Kinesthetic

__all__ = ["XArm7Kinesthetic", "XArm7KinestheticConfig"]
