"""benchmarks/minivla_height_probe.py: the camera readout's height at episode starts (tiny, untrained)."""

import json
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import minivla_height_probe
from test_minivla import CELL_CAMERA, tiny_config

from lerobot_ahead.policies.minivla.modeling_minivla import MiniVLAPolicy
from lerobot_ahead.policies.minivla.processor_minivla import make_minivla_pre_post_processors


@pytest.fixture(scope="module")
def camera_readout_path(tmp_path_factory) -> str:
    torch.manual_seed(0)
    votes = {"object_head_type": "votes", "n_keypoints": 0, "object_token": True, "object_position_relative": True}
    config = tiny_config(**CELL_CAMERA, **votes, vote_readout="camera")
    stats = {
        "observation.state": {"mean": torch.zeros(12), "std": torch.ones(12)},
        "action": {"mean": torch.zeros(5), "std": torch.ones(5)},
    }
    path = tmp_path_factory.mktemp("minivla_camera")
    for part in (MiniVLAPolicy(config, dataset_stats=stats), *make_minivla_pre_post_processors(config, stats)):
        part.save_pretrained(path)
    return str(path)


def test_probe_compares_the_read_height_with_the_true_one_per_scene(camera_readout_path, tmp_path, capsys):
    out = tmp_path / "probe.json"
    argv = ["--policy.path", camera_readout_path, "--env", "dyn_conveyor", "--episodes", "2", "--out", str(out)]
    assert minivla_height_probe.main(argv) == 0
    (row,) = json.loads(out.read_text())["results"]
    assert row["env"] == "dyn_conveyor" and row["seed_range"] == [50000, 50001]
    read, true = torch.tensor(row["read_m"]), torch.tensor(row["true_m"])
    assert row["mae_cm"] == pytest.approx(100 * (read - true).abs().mean().item(), rel=1e-5)
    assert len(set(row["true_m"])) == 2  # the belt's height differs between episodes
    assert "| dyn_conveyor | 2 |" in capsys.readouterr().out


def test_a_checkpoint_without_the_camera_readout_is_named(backbone_path):
    with pytest.raises(SystemExit, match="camera readout"):
        minivla_height_probe.main(["--policy.path", backbone_path, "--env", "dyn_conveyor", "--episodes", "2"])
