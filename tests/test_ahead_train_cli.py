"""`lerobot-train --policy.type=ahead` on CPU: world-model stage, then the alignment stage from its checkpoint.

The same code path LeRobot's `accelerate launch` runs on GPUs (paper Appendix A "Training Protocol").
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from lerobot_ahead.datasets.token_cache import OBS_VLA_TOKENS

VELOCITY, ACCELERATION = "observation.motion.front.velocity", "observation.motion.front.acceleration"
TOKEN_DIM = 32
SMALL = [
    "--policy.encoder_layers=1",
    "--policy.encoder_dim=32",
    "--policy.encoder_heads=2",
    "--policy.encoder_ff_dim=64",
    "--policy.latent_dim=16",
    "--policy.dynamics_hidden=32",
    "--policy.motion_condition_dim=16",
    "--policy.decoder_hidden=32",
    "--policy.alignment_hidden=16",
    "--policy.saliency_dim=16",
    "--policy.saliency_heads=2",
    "--policy.k_train=3",
    "--policy.tau_flow=3.0",
]


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory) -> Path:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path_factory.mktemp("ahead_data") / "tiny"
    features = {
        OBS_VLA_TOKENS: {"dtype": "float32", "shape": (196 * TOKEN_DIM,), "names": None},
        VELOCITY: {"dtype": "float32", "shape": (392,), "names": None},
        ACCELERATION: {"dtype": "float32", "shape": (392,), "names": None},
        "observation.state": {"dtype": "float32", "shape": (12,), "names": None},
        "action": {"dtype": "float32", "shape": (5,), "names": None},
    }
    dataset = LeRobotDataset.create("local/tiny_ahead", fps=30, root=root, features=features, use_videos=False)
    rng = np.random.default_rng(0)
    for _ in range(2):
        for _ in range(10):
            velocity = np.zeros((196, 2), np.float32)
            velocity[80:84] = 20.0
            dataset.add_frame(
                {
                    OBS_VLA_TOKENS: rng.standard_normal(196 * TOKEN_DIM).astype(np.float32),
                    VELOCITY: velocity.ravel(),
                    ACCELERATION: np.zeros(392, np.float32),
                    "observation.state": rng.standard_normal(12).astype(np.float32),
                    "action": rng.standard_normal(5).astype(np.float32),
                    "task": "pick up the red cup from the conveyor belt",
                }
            )
        dataset.save_episode()
    dataset.finalize()
    return root


def lerobot_train(args: list[str]) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    cli = Path(sys.executable).with_name("lerobot-train")
    return subprocess.run([str(cli), *args], capture_output=True, text=True, timeout=900, env=env)


def test_lerobot_train_world_model_then_alignment(tiny_dataset, backbone_path, tmp_path):
    common = ["--dataset.repo_id=local/tiny_ahead", f"--dataset.root={tiny_dataset}", "--batch_size=2"]
    common += ["--num_workers=0", "--steps=2", "--save_freq=2", "--log_freq=1", "--wandb.enable=false"]
    world = tmp_path / "wm"
    result = lerobot_train(
        [
            "--policy.type=ahead",
            f"--policy.backbone_path={backbone_path}",
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            f"--output_dir={world}",
            *SMALL,
            *common,
        ]
    )
    assert result.returncode == 0, result.stderr[-3000:]
    checkpoint = world / "checkpoints" / "last" / "pretrained_model"
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["type"] == "ahead" and config["stage"] == "world_model" and config["backbone_path"] == backbone_path
    weights = load_file(checkpoint / "model.safetensors")
    assert weights and not any(key.startswith("backbone") for key in weights)  # saved by reference only
    assert "flow_matching" in result.stdout + result.stderr

    aligned = tmp_path / "align"
    result = lerobot_train(
        [f"--policy.path={checkpoint}", "--policy.stage=alignment", f"--output_dir={aligned}", *common]
    )
    assert result.returncode == 0, result.stderr[-3000:]
    after = load_file(aligned / "checkpoints" / "last" / "pretrained_model" / "model.safetensors")
    changed = {k for k in weights if not torch.equal(weights[k], after[k])}
    assert changed and all(k.startswith("model.alignment") for k in changed)  # only the alignment layer trained
