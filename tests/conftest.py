"""Shared test setup: headless MuJoCo rendering through EGL (osmesa and glfw fail on these machines)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
