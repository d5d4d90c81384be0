"""The five physical xArm 7 tasks as twin scenes and LeRobot env types (paper Section 5, Appendix B).

Importing this package registers the env types `xarm_conveyor_to_box`, `xarm_box_on_conveyor`,
`xarm_paddle_projectile`, `xarm_rolling_ball`, `xarm_ballistic_catch` with LeRobot and their
gymnasium ids `lerobot_ahead/XArmConveyorToBox-v0`, ... The same task objects are the scenes of
the driver's MuJoCo twin (`--robot.sdk_backend=mujoco --robot.ip='twin?scene=xarm_rolling_ball'`).
"""

from lerobot_ahead.envs.xarm_tasks.catalog import XARM_TASKS, make_task
from lerobot_ahead.envs.xarm_tasks.configs import XARM_ENV_CONFIGS, XArmTaskEnvConfig

__all__ = ["XARM_ENV_CONFIGS", "XARM_TASKS", "XArmTaskEnvConfig", "make_task"]
