"""Gymnasium entry point: build a :class:`DynamicSceneEnv` for a scene name."""

from __future__ import annotations

from lerobot_ahead.envs.dynamic_scene_env import DynamicSceneEnv
from lerobot_ahead.envs.scenes import SCENES


def make_dynamic_scene_env(scene: str, **kwargs) -> DynamicSceneEnv:
    """``gym.make`` entry point; ``scene`` is an env type such as ``"dyn_conveyor"``."""
    if scene not in SCENES:
        raise ValueError(f"Unknown scene {scene!r}; valid scenes: {sorted(SCENES)}")
    return DynamicSceneEnv(SCENES[scene](), **kwargs)
