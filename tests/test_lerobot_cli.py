"""LeRobot's own CLIs find the plugin by discovery alone (no --env.discover_packages_path)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from lerobot.configs import FeatureType
from lerobot.envs.utils import env_to_policy_features
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.factory import make_policy, make_pre_post_processors

from lerobot_ahead.envs.configs import DynConveyorEnvConfig

BIN = Path(sys.executable).parent


def save_tiny_act_policy(path: Path) -> None:
    """A small untrained ACT (no pretrained backbone download) to drive the env through lerobot-eval."""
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


@pytest.mark.slow
def test_lerobot_eval_runs_a_saved_policy_in_dyn_conveyor(tmp_path):
    save_tiny_act_policy(tmp_path / "policy")
    result = subprocess.run(
        [
            str(BIN / "lerobot-eval"),
            f"--policy.path={tmp_path / 'policy'}",
            "--env.type=dyn_conveyor",
            "--env.episode_length=15",
            "--eval.n_episodes=4",
            "--eval.batch_size=2",
            "--policy.device=cpu",
            f"--output_dir={tmp_path / 'eval'}",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env={k: v for k, v in os.environ.items() if k != "MUJOCO_GL"},  # the plugin must pick EGL itself
    )
    log = result.stdout + result.stderr
    assert result.returncode == 0, log[-3000:]
    assert "Could not import third-party plugin" not in log
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 4
    assert len(list((tmp_path / "eval" / "videos").rglob("*.mp4"))) >= 1


def test_env_configs_are_registered_with_lerobot():
    from lerobot.envs.configs import EnvConfig

    import lerobot_ahead  # noqa: F401

    for name in ("dyn_conveyor", "dyn_beam", "dyn_pole_push", "dyn_rolling_ball"):
        cfg = EnvConfig.get_choice_class(name)()
        assert cfg.type == name and cfg.gym_id.startswith("lerobot_ahead/")
