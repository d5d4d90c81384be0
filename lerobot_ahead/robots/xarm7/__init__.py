"""UFACTORY xArm 7 driver (`--robot.type=xarm7`): paper Section 5 and Appendix B.

`config_xarm7.XArm7Config` -> `xarm7.XArm7`, named as LeRobot's device factory expects.
Guards in `safety.py`, the SDK seam in `sdk.py`, a scripted SDK stand-in in `scripted_sdk.py`, a
MuJoCo twin (`twin.py`, SDK backend `"mujoco"` in `mujoco_sdk.py`) and its camera type `xarm7_twin`
(`config_xarm7_twin_camera.py`; importing it registers the type, and imports no MuJoCo).
"""

from .config_xarm7 import XArm7Config
from .config_xarm7_twin_camera import XArm7TwinCameraConfig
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
    "XArm7TwinCameraConfig",
    "XArmConnectionLostError",
    "XArmFaultError",
    "XArmSDK",
    "register_sdk_backend",
]
