"""AHEAD predict-then-act for LeRobot.

Importing this package registers, with LeRobot's registries:

* env types `dyn_conveyor`, `dyn_beam`, `dyn_pole_push`, `dyn_rolling_ball` (and their gymnasium
  ids `lerobot_ahead/DynConveyor-v0`, ...), paper Section 5 / Appendix B;
* robot type `xarm7` and teleoperator types `xarm7_kinesthetic`, `xarm7_keyboard_ee`, paper
  Section 5 "Physical platform".

LeRobot's CLIs import it through the `lerobot_policy_ahead` distribution (see pyproject.toml).
"""

import os

# Headless rendering through EGL unless the user chose a backend: osmesa and glfw fail without a display.
# This must run before anything imports mujoco, which reads MUJOCO_GL once at import.
os.environ.setdefault("MUJOCO_GL", "egl")

from lerobot_ahead import envs, robots, teleoperators  # noqa: F401  (registration side effects)
from lerobot_ahead.policies import ahead, minivla  # noqa: F401

__version__ = "0.1.0"
