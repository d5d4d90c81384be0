"""Entry module for LeRobot's plugin discovery.

LeRobot's CLIs (`lerobot-train`, `lerobot-eval`, `lerobot-record`, ...) import every installed
distribution whose name starts with `lerobot_policy_` by that exact name. Importing this module
imports `lerobot_ahead`, which registers our env types, policy types and robot types.
"""

import lerobot_ahead  # noqa: F401
