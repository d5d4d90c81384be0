"""AHEAD on the xArm 7, end to end on the MuJoCo twin with LeRobot's and our own CLIs (paper Appendix A
"Training Protocol", Phase 3, and Section 5 "Physical platform").

The lab pipeline as docs/xarm7_hardware.md and configs/ahead/finetune_xarm7_lab.yaml give it, each step its
real entry point in a subprocess: `lerobot-record` a kinesthetic demonstration on the twin, check it with
`lerobot-ahead-convert-corpus --source=xarm7_lab`, run the enrich command that check prints, cache the frozen
VLA's tokens (`lerobot-ahead-cache-tokens`), train a small AHEAD world model as the pretrained start
(`lerobot-train --policy.type=ahead`), fine-tune it with the lab config (`lerobot-train
--config_path=configs/ahead/finetune_xarm7_lab.yaml --policy.path=...`), then deploy the fine-tuned AHEAD with
`lerobot-rollout --policy.path=...` (the strategy of configs/xarm7/rollout_*.yaml) on the twin. The frozen VLA
is a tiny untrained `minivla` built with exactly the recording's features and statistics (a real lab run
uses the user's VLA; AHEAD never trains it).
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from test_ahead_train_cli import SMALL
from test_xarm7_twin_cli import record_argv
from test_xarm7_twin_rollout import recorded_frames, rollout_argv

from lerobot_ahead.datasets.token_cache import OBS_VLA_TOKENS

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[1]
IMAGE_KEY = "observation.images.front"
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}


def run_cli(argv: list[str], cwd: Path = REPO, timeout: int = 600) -> str:
    """Run one entry point of .venv/bin; returns its log, fails the test with the log's tail if it fails."""
    result = subprocess.run(
        [str(BIN / argv[0]), *argv[1:]], capture_output=True, text=True, timeout=timeout, env=ENV, cwd=cwd
    )
    log = result.stdout + result.stderr
    assert result.returncode == 0, f"{argv[0]} failed:\n{log[-4000:]}"
    assert "Could not import third-party plugin" not in log
    return log


def save_xarm7_backbone(path: Path, recording: Path) -> None:
    """A tiny untrained minivla with the recording's features and its statistics (the frozen VLA)."""
    from lerobot.configs.types import FeatureType
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.utils.feature_utils import dataset_to_policy_features
    from test_minivla import tiny_config

    from lerobot_ahead.policies.minivla.modeling_minivla import MiniVLAPolicy
    from lerobot_ahead.policies.minivla.processor_minivla import make_minivla_pre_post_processors

    meta = LeRobotDatasetMetadata("local/xarm7_lab", root=recording)
    features = dataset_to_policy_features(meta.features)
    config = tiny_config()
    config.input_features = {k: v for k, v in features.items() if v.type is not FeatureType.ACTION}
    config.output_features = {k: v for k, v in features.items() if v.type is FeatureType.ACTION}
    torch.manual_seed(0)
    for part in (MiniVLAPolicy(config), *make_minivla_pre_post_processors(config, meta.stats)):
        part.save_pretrained(path)


@pytest.fixture(scope="module")
def lab_pipeline(tmp_path_factory) -> dict[str, Path]:
    """Record on the twin, check, enrich, cache tokens, pretrain, fine-tune with the lab config."""
    tmp = tmp_path_factory.mktemp("xarm7_ahead")
    calibration, recording = tmp / "calibration", tmp / "xarm7_lab"
    argv = record_argv(recording, calibration)
    argv = [a.replace("local/xarm7_twin_smoke", "local/xarm7_lab") for a in argv]
    argv = [re.sub(r"episode_time_s=\d+", "episode_time_s=2", a) for a in argv]
    run_cli(argv)

    check = run_cli(
        [
            "lerobot-ahead-convert-corpus",
            "--source=xarm7_lab",
            f"--input={recording}",
            "--output_repo_id=local/xarm7_lab",
        ]
    )
    enrich = re.search(r"Next, Phase 1: (lerobot-ahead-enrich-motion .*)", check)
    assert enrich, check[-2000:]
    enriched = Path(f"{recording}_motion")
    run_cli(enrich.group(1).split())  # as printed: writes local/xarm7_lab_motion next to the recording

    backbone = tmp / "minivla_xarm7"
    save_xarm7_backbone(backbone, recording)
    tokens = tmp / "xarm7_lab_tokens"
    run_cli(
        [
            "lerobot-ahead-cache-tokens",
            "--dataset.repo_id=local/xarm7_lab_motion",
            f"--dataset.root={enriched}",
            f"--backbone.path={backbone}",
            "--output.repo_id=local/xarm7_lab_tokens",
            f"--output.root={tokens}",
        ]
    )
    common = ["--dataset.repo_id=local/xarm7_lab_tokens", f"--dataset.root={tokens}", "--num_workers=0"]
    common += ["--log_freq=1", "--wandb.enable=false", "--policy.device=cpu"]
    pretrained = tmp / "pretrain"
    run_cli(
        [
            "lerobot-train",
            "--policy.type=ahead",
            f"--policy.backbone_path={backbone}",
            "--policy.push_to_hub=false",
            *SMALL,
            *common,
            "--batch_size=2",
            "--steps=1",
            "--save_freq=1",
            f"--output_dir={pretrained}",
        ]
    )
    start = pretrained / "checkpoints" / "last" / "pretrained_model"
    finetuned = tmp / "finetune"
    log = run_cli(
        [
            "lerobot-train",
            "--config_path=configs/ahead/finetune_xarm7_lab.yaml",
            f"--policy.path={start}",
            "--policy.stage=world_model",  # the overrides the config's header names
            "--policy.scheduler_warmup_steps=200",
            "--policy.scheduler_decay_steps=4688",
            "--policy.sampling_weights_path=null",
            *common,
            "--batch_size=4",
            "--steps=2",
            "--save_freq=2",
            f"--output_dir={finetuned}",
        ]
    )
    return {
        "calibration": calibration,
        "recording": recording,
        "tokens": tokens,
        "backbone": backbone,
        "pretrained": start,
        "finetuned": finetuned / "checkpoints" / "last" / "pretrained_model",
        "finetune_log": log,
        "tmp": tmp,
    }


@pytest.mark.slow
def test_lab_finetune_config_trains_the_world_model_on_a_twin_recording(lab_pipeline):
    info = json.loads((lab_pipeline["tokens"] / "meta" / "info.json").read_text())
    assert info["robot_type"] == "xarm7" and info["total_frames"] >= 30
    assert OBS_VLA_TOKENS in info["features"] and "observation.motion.front.velocity" in info["features"]
    assert info["features"]["observation.state"]["names"][-1] == "gripper.pos"

    checkpoint = lab_pipeline["finetuned"]
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["type"] == "ahead" and config["stage"] == "world_model"
    assert config["backbone_path"] == str(lab_pipeline["backbone"])  # the frozen VLA by reference, as pretrained
    train_config = json.loads((checkpoint / "train_config.json").read_text())
    assert train_config["job_name"] == "ahead_xarm7_lab" and train_config["policy"]["scheduler_warmup_steps"] == 200
    before, after = (
        load_file(lab_pipeline["pretrained"] / "model.safetensors"),
        load_file(checkpoint / "model.safetensors"),
    )
    assert before.keys() == after.keys() and not any(k.startswith("backbone") for k in after)
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert any(k.startswith("model.encoder") for k in changed) and not any(
        k.startswith("model.alignment") for k in changed
    )
    assert "flow_matching" in lab_pipeline["finetune_log"]


@pytest.mark.slow
def test_lerobot_rollout_deploys_the_finetuned_ahead_on_the_twin(lab_pipeline):
    root, calibration = lab_pipeline["tmp"] / "rollout", lab_pipeline["calibration"]
    argv = rollout_argv(lab_pipeline["finetuned"], root, calibration)  # the task recorded, the rolling ball
    log = run_cli([Path(argv[0]).name, *argv[1:]])
    assert "Rollout finished" in log

    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["robot_type"] == "xarm7" and info["total_episodes"] == 1
    frames = recorded_frames(root)
    assert np.isfinite(frames["action"]).all()
    state = frames["observation.state"]
    assert np.abs(state[-1, :7] - state[0, :7]).max() > 1e-3  # the arm moved under AHEAD's actions
