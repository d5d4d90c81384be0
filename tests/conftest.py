"""Shared test setup: headless MuJoCo rendering through EGL (osmesa and glfw fail on these machines)."""

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(autouse=True, scope="session")
def onnx_rollout_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The exported ONNX rollout steps of the whole run in one temporary folder (not the user's cache)."""
    path = tmp_path_factory.mktemp("ahead_onnx")
    os.environ["LEROBOT_AHEAD_ONNX_CACHE"] = str(path)
    return path


def save_tiny_act_policy(path: Path) -> None:
    """A small untrained ACT (no pretrained backbone download) for dyn_conveyor, saved with its processors."""
    from lerobot.configs import FeatureType
    from lerobot.envs.utils import env_to_policy_features
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    from lerobot_ahead.envs.configs import DynConveyorEnvConfig

    features = env_to_policy_features(DynConveyorEnvConfig())
    cfg = ACTConfig(
        pretrained_backbone_weights=None,
        dim_model=32,
        n_heads=2,
        dim_feedforward=64,
        n_encoder_layers=1,
        n_decoder_layers=1,
        chunk_size=5,
        n_action_steps=5,
        use_vae=False,
        device="cpu",
        push_to_hub=False,
        input_features={k: v for k, v in features.items() if v.type is not FeatureType.ACTION},
        output_features={k: v for k, v in features.items() if v.type is FeatureType.ACTION},
    )
    policy = make_policy(cfg, env_cfg=DynConveyorEnvConfig())
    preprocessor, postprocessor = make_pre_post_processors(cfg)
    for part in (policy, preprocessor, postprocessor):
        part.save_pretrained(path)


@pytest.fixture(scope="session")
def tiny_act_policy(tmp_path_factory) -> Path:
    """Path of a saved tiny untrained ACT checkpoint for dyn_conveyor (built once per session)."""
    path = tmp_path_factory.mktemp("tiny_act") / "policy"
    save_tiny_act_policy(path)
    return path


@pytest.fixture(scope="session")
def backbone_path(tmp_path_factory) -> str:
    """A tiny random-weight minivla checkpoint with its processors: the frozen backbone of AHEAD tests."""
    import torch
    from test_minivla import tiny_config

    from lerobot_ahead.policies.minivla.modeling_minivla import MiniVLAPolicy
    from lerobot_ahead.policies.minivla.processor_minivla import make_minivla_pre_post_processors

    torch.manual_seed(0)
    config = tiny_config()
    stats = {
        "observation.state": {"mean": torch.zeros(12), "std": torch.ones(12)},
        "action": {"mean": torch.zeros(5), "std": torch.ones(5)},
    }
    path = tmp_path_factory.mktemp("minivla")
    for part in (MiniVLAPolicy(config), *make_minivla_pre_post_processors(config, stats)):
        part.save_pretrained(path)
    return str(path)
