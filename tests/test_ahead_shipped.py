"""The shipped AHEAD checkpoint (`checkpoints/ahead_conveyor`, issue "The AHEAD policy", show 3): what its folder
says it is, and the README's main job, `lerobot-eval --policy.path=checkpoints/ahead_conveyor --env.type=dyn_conveyor`,
on a short episode."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_ahead.policies.ahead.modeling_ahead import MEASURED_RESULTS_FILE

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "checkpoints" / "ahead_conveyor"
BIN = Path(sys.executable).parent


def test_the_shipped_checkpoint_is_small_calibrated_and_references_the_embedded_vla():
    config = json.loads((SHIPPED / "config.json").read_text())
    assert config["type"] == "ahead" and config["backbone_path"] == "checkpoints/minivla_static_2026_12_22"
    assert (ROOT / config["backbone_path"] / "model.safetensors").is_file()
    assert config["tau_flow"] is not None and config["tau_u"] is not None
    assert config["keep_hand_tokens_radius"] == 2 and config["flow_source"] == "previous_latent"
    assert sum(f.stat().st_size for f in SHIPPED.iterdir()) < 20e6  # the world model only, never the VLA
    for name in ("README.md", MEASURED_RESULTS_FILE):
        assert "2026-12-22" in (SHIPPED / name).read_text()


@pytest.mark.slow
def test_lerobot_eval_runs_the_shipped_checkpoint_in_dyn_conveyor(tmp_path):
    result = subprocess.run(
        [
            str(BIN / "lerobot-eval"),
            "--policy.path=checkpoints/ahead_conveyor",
            "--env.type=dyn_conveyor",
            "--env.episode_length=12",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            f"--output_dir={tmp_path / 'eval'}",
        ],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,  # the checkpoint names its backbone relative to the checkout, as the README runs it
        env={k: v for k, v in os.environ.items() if k != "MUJOCO_GL"},
    )
    log = result.stdout + result.stderr
    assert result.returncode == 0, log[-3000:]
    assert "Could not import third-party plugin" not in log
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    assert len(list((tmp_path / "eval" / "videos").rglob("*.mp4"))) == 1
