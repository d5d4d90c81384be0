"""AHEAD predict-then-act for LeRobot.

Importing this package registers, with LeRobot's registries, the dynamic-object env types
(`dyn_conveyor`, `dyn_beam`, `dyn_pole_push`, `dyn_rolling_ball`) and their gymnasium ids.
"""

from lerobot_ahead import envs  # noqa: F401  (registers the env configs and gym ids)

__version__ = "0.1.0"
