"""The four constant/acceleration scene topologies of the paper's main results table."""

from lerobot_ahead.envs.scenes.beam import BeamScene
from lerobot_ahead.envs.scenes.conveyor import ConveyorScene
from lerobot_ahead.envs.scenes.pole_push import PolePushScene
from lerobot_ahead.envs.scenes.rolling_ball import RollingBallScene

SCENES = {cls.spec.env_type: cls for cls in (ConveyorScene, BeamScene, PolePushScene, RollingBallScene)}

__all__ = ["SCENES", "BeamScene", "ConveyorScene", "PolePushScene", "RollingBallScene"]
