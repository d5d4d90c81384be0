"""UFACTORY xArm 7 driver (`--robot.type=xarm7`): paper Section 5 and Appendix B.

`config_xarm7.XArm7Config` -> `xarm7.XArm7`, named as LeRobot's device factory expects.
Guards in `safety.py`, the SDK seam in `sdk.py`, a scripted SDK stand-in in `scripted_sdk.py`.
"""

from .config_xarm7 import XArm7Config
from .errors import UnsafeActionError, XArm7Error, XArmConnectionLostError, XArmFaultError
from .sdk import XArmSDK, register_sdk_backend
from .xarm7 import EE_KEYS, GRIPPER_KEY, JOINT_KEYS, XArm7

__all__ = [
    "EE_KEYS",
    "GRIPPER_KEY",
    "JOINT_KEYS",
    "UnsafeActionError",
    "XArm7",
    "XArm7Config",
    "XArm7Error",
    "XArmConnectionLostError",
    "XArmFaultError",
    "XArmSDK",
    "register_sdk_backend",
]
