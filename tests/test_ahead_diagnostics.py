"""`lerobot-ahead-diagnostics`: an untrained tiny AHEAD (around a tiny minivla) for 6 steps of dyn_conveyor."""

import json
import sys

import cv2
import numpy as np
import pytest
import torch
from lerobot.utils.constants import ACTION, OBS_STATE
from test_ahead import ahead_config

from lerobot_ahead.policies.ahead.modeling_ahead import AheadPolicy
from lerobot_ahead.policies.ahead.processor_ahead import make_ahead_pre_post_processors
from lerobot_ahead.scripts import ahead_diagnostics as diag

STEPS = 6


@pytest.fixture(scope="module")
def policy_path(tmp_path_factory) -> str:
    from test_minivla import tiny_config

    from lerobot_ahead.policies.minivla.modeling_minivla import MiniVLAPolicy
    from lerobot_ahead.policies.minivla.processor_minivla import make_minivla_pre_post_processors

    torch.manual_seed(0)
    config = tiny_config()
    stats = {
        OBS_STATE: {"mean": torch.zeros(12), "std": torch.ones(12)},
        ACTION: {"mean": torch.zeros(5), "std": torch.ones(5)},
    }
    backbone = tmp_path_factory.mktemp("minivla")
    for part in (MiniVLAPolicy(config), *make_minivla_pre_post_processors(config, stats)):
        part.save_pretrained(backbone)
    ahead = ahead_config(str(backbone), tau_u=1e-3)
    path = tmp_path_factory.mktemp("ahead") / "policy"
    for part in (AheadPolicy(ahead), *make_ahead_pre_post_processors(ahead)):
        part.save_pretrained(path)
    return str(path)


def test_overlay_marks_the_selected_patches_and_the_heat():
    frame = np.full((224, 224, 3), 128, np.uint8)
    scores = np.zeros(196, np.float32)
    scores[14 * 2 + 3] = 1.0
    image = diag.saliency_overlay(frame, scores, np.array([14 * 2 + 3]), (14, 14), 448, alpha=0.5)
    assert image.shape == (448, 448, 3) and image.dtype == np.uint8
    assert tuple(image[64, 96]) == diag.GRID_COLOR  # the outline's top-left corner: row 2, col 3 at 32 px/patch
    assert not np.array_equal(image[80, 112], [128, 128, 128])  # the heat inside the salient patch
    assert np.array_equal(image[300, 300], [128, 128, 128])  # elsewhere M = 0: the frame unchanged


def test_one_episode_writes_video_and_per_step_json(policy_path, tmp_path, monkeypatch):
    out = tmp_path / "diagnostics"
    argv = [f"--policy.path={policy_path}", "--policy.device=cpu", "--env.type=dyn_conveyor"]
    argv += ["--env.speed_cm_s=20", f"--env.episode_length={STEPS}", "--episodes=1", "--seed=100000"]
    argv += [f"--output_dir={out}", "--save_saliency=true"]
    monkeypatch.setattr(sys, "argv", ["lerobot-ahead-diagnostics", *argv])
    (summary,) = diag.diagnostics_main()

    assert summary["seed"] == 100000 and summary["length"] == STEPS
    video, record_path = out / summary["video"].rsplit("/", 1)[-1], out / summary["json"].rsplit("/", 1)[-1]
    assert video.suffix == ".mp4" and video.name.startswith("episode_000_seed_100000_")
    capture = cv2.VideoCapture(str(video))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == STEPS
    ok, first = capture.read()
    assert ok and first.shape == (448, 448, 3)
    capture.release()

    record = json.loads(record_path.read_text())
    assert record["env"]["type"] == "dyn_conveyor" and record["env"]["speed_cm_s"] == 20.0
    assert len(record["steps"]) == STEPS and [s["step"] for s in record["steps"]] == list(range(STEPS))
    for step in record["steps"]:
        assert step["queried"]  # retarget: every step queries the world model
        assert 1 <= step["horizon"] <= 10 and step["horizon"] <= len(step["uncertainty"])
        assert step["u_K"] == step["uncertainty"][step["horizon"] - 1]
        assert len(step["action"]) == 5 and all(np.isfinite(step["action"]))
        assert len(step["saliency"]) == 196 and len(step["selected_index"]) == step["selected"]
    summary_file = json.loads((out / "summary.json").read_text())
    assert len(summary_file["episodes"]) == 1 and summary_file["settings"]["seed"] == 100000
