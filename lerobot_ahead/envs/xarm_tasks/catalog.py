"""The five physical xArm 7 tasks by env type (paper Section 5 "Physical platform", tasks i-v)."""

from __future__ import annotations

from lerobot_ahead.envs.xarm_tasks.conveyor_tasks import BoxOnConveyorTask, ConveyorToBoxTask
from lerobot_ahead.envs.xarm_tasks.projectile_tasks import BallisticCatchTask, PaddleProjectileTask
from lerobot_ahead.envs.xarm_tasks.rolling_ball import RollingBallTask
from lerobot_ahead.envs.xarm_tasks.task import XArmTask

XARM_TASKS: dict[str, type[XArmTask]] = {
    cls.spec.env_type: cls
    for cls in (BoxOnConveyorTask, ConveyorToBoxTask, PaddleProjectileTask, RollingBallTask, BallisticCatchTask)
}


def make_task(env_type: str) -> XArmTask:
    """A fresh task object; the error lists the valid names."""
    if env_type not in XARM_TASKS:
        raise ValueError(f"Unknown xArm 7 task {env_type!r}; valid tasks: {sorted(XARM_TASKS)}")
    return XARM_TASKS[env_type]()
