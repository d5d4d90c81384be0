"""Privileged scripted experts: they read ground truth, so they drive data generation, never eval."""

from lerobot_ahead.envs.dynamic_scene_env import DynamicSceneEnv
from lerobot_ahead.experts.ball_expert import BallBlockExpert
from lerobot_ahead.experts.pick_expert import PickExpert


def make_expert(env: DynamicSceneEnv) -> PickExpert | BallBlockExpert:
    """The expert for an env's scene (the rolling ball is blocked, every other scene is picked)."""
    return BallBlockExpert() if env.spec_scene.env_type == "dyn_rolling_ball" else PickExpert()


__all__ = ["BallBlockExpert", "PickExpert", "make_expert"]
