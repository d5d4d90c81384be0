"""benchmarks/policy_replay.py: open-loop replay of a checkpoint on recorded frames (tiny minivla)."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_STATE

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import policy_replay

IMAGE = "observation.images.front"
FRAMES_PER_EPISODE = 6


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("replay") / "data"
    vector = {"dtype": "float32", "names": None}
    features = {
        IMAGE: {"dtype": "image", "shape": (224, 224, 3), "names": ["height", "width", "channels"]},
        OBS_STATE: {**vector, "shape": (12,)},
        ACTION: {**vector, "shape": (5,)},
    }
    dataset = LeRobotDataset.create("local/replay", fps=10, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(0)
    for _episode in range(2):
        for _ in range(FRAMES_PER_EPISODE):
            dataset.add_frame({
                IMAGE: rng.integers(0, 255, (224, 224, 3), dtype=np.uint8),
                OBS_STATE: rng.standard_normal(12).astype(np.float32),
                ACTION: rng.standard_normal(5).astype(np.float32),
                "task": "pick up the red cup",
            })  # fmt: skip
        dataset.save_episode()
    dataset.finalize()
    return root


def test_errors_are_the_policy_against_the_recorded_action(recorded, backbone_path, tmp_path, capsys):
    out = tmp_path / "replay.json"
    policy_replay.main([
        "--policy.path", backbone_path, "--dataset.repo_id", "local/replay", "--dataset.root", str(recorded),
        "--episodes", "1", "--stride", "2", "--early", "3", "--out", str(out),
    ])  # fmt: skip
    result = json.loads(out.read_text())
    assert result["phases"]["early"]["frames"] == 2 and result["phases"]["rest"]["frames"] == 1  # frames 0, 2 | 4
    assert "| early | 2 |" in capsys.readouterr().out
    # The same frames through the same checkpoint by hand.
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_ahead.policies.minivla.modeling_minivla import MiniVLAPolicy

    config = PreTrainedConfig.from_pretrained(backbone_path)
    policy = MiniVLAPolicy.from_pretrained(backbone_path, config=config).eval()
    pre, post = make_pre_post_processors(config, pretrained_path=backbone_path)
    dataset = LeRobotDataset("local/replay", root=recorded)
    errors = []
    for index in (FRAMES_PER_EPISODE + 0, FRAMES_PER_EPISODE + 2):
        item = dataset[index]
        batch = {k: v.unsqueeze(0) if isinstance(v, torch.Tensor) else [v] for k, v in item.items()}
        policy.reset()
        errors.append((post(policy.select_action(pre(batch)))[0] - item[ACTION]).abs())
    expected = torch.stack(errors).mean(0).numpy()
    np.testing.assert_allclose(result["phases"]["early"]["mean_abs_error"], expected, atol=1e-4)


def test_a_missing_episode_is_named(recorded, backbone_path):
    with pytest.raises(SystemExit, match="episode 7"):
        policy_replay.main([
            "--policy.path", backbone_path, "--dataset.repo_id", "local/replay", "--dataset.root", str(recorded),
            "--episodes", "7",
        ])  # fmt: skip
