"""Dynamic-object MuJoCo scenes as LeRobot env types (paper Section 5, Appendix B)."""

from lerobot_ahead.envs import xarm_tasks  # noqa: F401  (the xArm 7 twin's five physical tasks)
from lerobot_ahead.envs.configs import (
    DynamicSceneEnvConfig,
    DynBeamEnvConfig,
    DynConveyorEnvConfig,
    DynPolePushEnvConfig,
    DynRollingBallEnvConfig,
)

__all__ = [
    "DynBeamEnvConfig",
    "DynConveyorEnvConfig",
    "DynPolePushEnvConfig",
    "DynRollingBallEnvConfig",
    "DynamicSceneEnvConfig",
]
