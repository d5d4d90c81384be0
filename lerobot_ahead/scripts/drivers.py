"""Who acts in a recorded or evaluated episode: the privileged expert or a LeRobot policy.

Both drive the same single gymnasium env built from a :class:`DynamicSceneEnvConfig`. The policy
path mirrors `lerobot-eval`'s rollout (observation preprocessing, the policy's own pre/post
processors, ``select_action``), so a recording driven by a checkpoint sees exactly what the policy
sees under `lerobot-eval`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch

from lerobot_ahead.envs.configs import DynamicSceneEnvConfig
from lerobot_ahead.envs.dynamic_scene_env import DynamicSceneEnv
from lerobot_ahead.experts import make_expert


class EpisodeDriver:
    """An env plus the thing that chooses its actions."""

    def __init__(self, env_cfg: DynamicSceneEnvConfig) -> None:
        self.env_cfg = env_cfg
        kwargs = env_cfg.gym_kwargs
        self.gym_env = gym.make(env_cfg.gym_id, disable_env_checker=True, **kwargs)
        self.env: DynamicSceneEnv = self.gym_env.unwrapped

    def reset(self, seed: int) -> tuple[dict, dict]:
        observation, info = self.gym_env.reset(seed=seed)
        self._on_reset(observation)
        return observation, info

    def _on_reset(self, observation: dict) -> None:
        raise NotImplementedError

    def act(self, observation: dict) -> np.ndarray:
        raise NotImplementedError

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict[str, Any]]:
        return self.gym_env.step(action)

    def execution_noise_scale(self) -> float:
        """How much of a recording's execution noise (DART) to apply now: all of it by default."""
        return 1.0

    def close(self) -> None:
        self.gym_env.close()


class ExpertDriver(EpisodeDriver):
    """The scene's privileged scripted expert (it reads ground truth, so it is for data only)."""

    def _on_reset(self, observation: dict) -> None:
        self.expert = make_expert(self.env)
        self.expert.reset(self.env)

    def act(self, observation: dict) -> np.ndarray:
        return self.expert.act(self.env)

    def execution_noise_scale(self) -> float:
        """The expert's own fade: full noise while reaching, none for the final grasp."""
        return self.expert.execution_noise_scale(self.env)


class PolicyDriver(EpisodeDriver):
    """A LeRobot policy checkpoint, fed like `lerobot-eval` feeds it."""

    def __init__(self, env_cfg: DynamicSceneEnvConfig, policy_cfg: Any) -> None:
        super().__init__(env_cfg)
        from lerobot.envs.utils import preprocess_observation
        from lerobot.policies.factory import make_policy, make_pre_post_processors

        self._preprocess_observation = preprocess_observation
        self.policy = make_policy(cfg=policy_cfg, env_cfg=env_cfg)
        self.policy.eval()
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            policy_cfg=policy_cfg,
            pretrained_path=policy_cfg.pretrained_path,
            preprocessor_overrides={"device_processor": {"device": str(self.policy.config.device)}},
        )

    def _on_reset(self, observation: dict) -> None:
        self.policy.reset()

    def act(self, observation: dict) -> np.ndarray:
        batch = self._preprocess_observation(observation)
        batch["task"] = [self.env.task_description]
        batch = self.preprocessor(batch)
        with torch.inference_mode():
            action = self.postprocessor(self.policy.select_action(batch))
        return action.squeeze(0).to("cpu").numpy()


def make_driver(env_cfg: DynamicSceneEnvConfig, policy_cfg: Any | None) -> EpisodeDriver:
    return ExpertDriver(env_cfg) if policy_cfg is None else PolicyDriver(env_cfg, policy_cfg)
