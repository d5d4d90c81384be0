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

    def executed(self, label: np.ndarray) -> np.ndarray:
        """The action the env executes for this step's recorded ``label`` (the label itself by default)."""
        return label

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


class HoldingExpertDriver(ExpertDriver):
    """The expert until a per-episode time drawn uniformly from ``hold_after_s = (low, high)``, then the arm
    holds: every later step repeats the expert's last command (its absolute TCP target and gripper), so the hand
    settles there while the object moves on.

    Why (our addition, not in the paper; docs/ahead.md, "Futures with the hand held"): a world model trained on
    the expert's own futures learns where the expert's arm goes, and the frozen VLA, which reads the object
    relative to its hand in the image, then reads the lead as a lag. Episodes whose hand stops at a random
    point of its reach show the object's motion with the hand where it is, the picture the VLA needs. The time
    is drawn from the episode's seed, so a recording is reproducible and resumable.
    """

    def __init__(self, env_cfg: DynamicSceneEnvConfig, hold_after_s: tuple[float, float]) -> None:
        super().__init__(env_cfg)
        self.hold_after_s = (float(hold_after_s[0]), float(hold_after_s[1]))
        self._hold_step = 0
        self._step = 0
        self._held: np.ndarray | None = None

    def reset(self, seed: int) -> tuple[dict, dict]:
        low, high = self.hold_after_s
        hold_s = np.random.default_rng([seed, 7]).uniform(low, high)
        self._hold_step = int(np.rint(hold_s / self.env.control_dt))
        self._step, self._held = 0, None
        return super().reset(seed)

    def act(self, observation: dict) -> np.ndarray:
        if self._step < self._hold_step or self._held is None:
            self._held = np.array(super().act(observation))  # a copy: the caller may change what it is given
        self._step += 1
        return self._held.copy()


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


class ExpertLabelledPolicyDriver(PolicyDriver):
    """DAgger (Ross et al. 2011, "A Reduction of Imitation Learning and Structured Prediction to No-Regret
    Online Learning"): the policy drives, the privileged expert labels every state the policy visits.

    Behaviour cloning only ever sees the expert's own states; a cloned policy drifts into states no
    demonstration shows (for minivla: the hand in front of the cup on the camera's line of sight, or shut on
    nothing high above it, docs/minivla.md) and has no label there. Here ``act`` returns the expert's action
    for the current state (the recorded label) and the env executes the policy's own action, or with
    probability ``expert_execute_prob`` per step the expert's (DAgger's beta). The expert follows the hand
    it does not move (:meth:`PickExpert.follow`).
    """

    def __init__(self, env_cfg: DynamicSceneEnvConfig, policy_cfg: Any, expert_execute_prob: float) -> None:
        super().__init__(env_cfg, policy_cfg)
        self.expert_execute_prob = expert_execute_prob
        self._policy_action: np.ndarray | None = None
        self._rng = np.random.default_rng(0)

    def reset(self, seed: int) -> tuple[dict, dict]:
        self._rng = np.random.default_rng(seed)  # which steps the expert executes: reproducible per episode
        return super().reset(seed)

    def _on_reset(self, observation: dict) -> None:
        super()._on_reset(observation)
        self.expert = make_expert(self.env)
        self.expert.reset(self.env)

    def act(self, observation: dict) -> np.ndarray:
        self._policy_action = super().act(observation)
        self.expert.follow(self.env)
        return self.expert.act(self.env)

    def executed(self, label: np.ndarray) -> np.ndarray:
        if self._policy_action is None or self._rng.random() < self.expert_execute_prob:
            return label
        return self._policy_action

    def execution_noise_scale(self) -> float:
        return self.expert.execution_noise_scale(self.env)


def make_driver(
    env_cfg: DynamicSceneEnvConfig,
    policy_cfg: Any | None,
    label_with_expert: bool = False,
    expert_execute_prob: float = 0.0,
    expert_hold_after_s: tuple[float, float] | None = None,
) -> EpisodeDriver:
    """The expert alone (no policy; holding the arm from a random time with ``expert_hold_after_s``), the
    policy alone, or the policy labelled by the expert (DAgger)."""
    if policy_cfg is None:
        if expert_hold_after_s is not None:
            return HoldingExpertDriver(env_cfg, expert_hold_after_s)
        return ExpertDriver(env_cfg)
    if label_with_expert:
        return ExpertLabelledPolicyDriver(env_cfg, policy_cfg, expert_execute_prob)
    return PolicyDriver(env_cfg, policy_cfg)
