"""benchmarks/ahead_readout_probe.py: the frozen VLA's object reading of four grids, on a tiny token-cached dataset."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import OBS_STATE
from test_ahead import TASK, TOKEN_DIM, ahead_config, token_dataset_features

from lerobot_ahead.datasets.token_cache import OBS_VLA_TOKENS
from lerobot_ahead.policies.ahead.modeling_ahead import AheadPolicy
from lerobot_ahead.policies.ahead.processor_ahead import make_ahead_pre_post_processors

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import ahead_readout_probe as probe

FRAMES, EPISODES = 12, 2


@pytest.fixture(scope="module")
def policy_path(backbone_path, tmp_path_factory) -> str:
    torch.manual_seed(0)
    config = ahead_config(backbone_path)
    path = tmp_path_factory.mktemp("ahead") / "policy"
    for part in (AheadPolicy(config), *make_ahead_pre_post_processors(config)):
        part.save_pretrained(path)
    return str(path)


def make_dataset(root: Path, with_object: bool = True) -> Path:
    features = token_dataset_features()
    if with_object:
        features[probe.OBJECT_KEY] = {"dtype": "float32", "shape": (3,), "names": None}
    dataset = LeRobotDataset.create("local/probe", fps=30, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(0)
    for _ in range(EPISODES):
        for _ in range(FRAMES):
            frame = {key: rng.standard_normal(f["shape"]).astype(np.float32) for key, f in features.items()}
            dataset.add_frame({**frame, "task": TASK})
        dataset.save_episode()
    dataset.finalize()
    return root


def test_readings_against_the_true_offset(policy_path, backbone_path, tmp_path):
    root = make_dataset(tmp_path / "data")
    out = tmp_path / "probe.json"
    argv = ["--policy.path", policy_path, "--dataset.repo_id", "local/probe", "--dataset.root", str(root)]
    probe.main([*argv, "--episodes", "0", "1", "--horizon", "3", "--every", "2", "--out", str(out)])
    report = json.loads(out.read_text())
    without_camera = {name for name in probe.GRIDS if not name.endswith("hand_kept")}  # this VLA places no hand
    assert report["n_frames"] == 2 * len(range(2, FRAMES - 3, 2)) and set(report["grids"]) == without_camera
    grids = report["grids"]
    # an untrained alignment layer is the identity: the two predicted grids read the same
    np.testing.assert_allclose(grids["predicted_unaligned"]["mae_m"], grids["predicted_aligned"]["mae_m"], atol=1e-6)
    # the current grid's reading is the VLA's own on the cached tokens
    policy = AheadPolicy.from_pretrained(policy_path).eval()
    pre, _ = make_ahead_pre_post_processors(policy.config)
    dataset = LeRobotDataset("local/probe", root=root)
    errors, lead_errors = [], []
    for frame in report["frames"]:
        episode_start = int(dataset.meta.episodes[frame["episode"]]["dataset_from_index"])
        item = dataset[episode_start + frame["frame_index"]]
        state = pre({OBS_STATE: item[OBS_STATE][None], "task": [TASK]})[OBS_STATE]
        tokens = item[OBS_VLA_TOKENS].view(1, 196, TOKEN_DIM)
        read = policy.backbone.policy.model.locate_object(tokens, state)[0].detach().numpy()
        errors.append(np.abs(read - (item[probe.OBJECT_KEY] - item[OBS_STATE][:3]).numpy()))
        later = dataset[episode_start + frame["frame_index"] + 3][probe.OBJECT_KEY]  # K = 3 steps of 1 frame
        lead_errors.append(np.abs(read - (later - item[OBS_STATE][:3]).numpy()))
    np.testing.assert_allclose(grids["current"]["mae_m"], np.mean(errors, 0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(grids["current"]["lead_mae_m"], np.mean(lead_errors, 0), rtol=1e-5, atol=1e-6)


def test_a_dataset_without_the_object_position_is_named(policy_path, tmp_path):
    root = make_dataset(tmp_path / "data", with_object=False)
    argv = ["--policy.path", policy_path, "--dataset.repo_id", "local/probe", "--dataset.root", str(root)]
    with pytest.raises(SystemExit, match=r"privileged\.object_position"):
        probe.main([*argv, "--episodes", "0"])


def test_patch_selected_reads_the_kept_selection():
    from types import SimpleNamespace

    selection = SimpleNamespace(index=torch.tensor([[15, 30]]), keep=torch.tensor([[True, False]]))

    def camera(points):  # every point projects to patch (1, 1) = index 15; (2, 2) = 30 is selected but not kept
        return torch.tensor([[1.2, 0.9]]).expand(len(points), 2)

    assert probe.patch_selected(selection, torch.zeros(3), camera, cols=14)
    selection.keep = torch.tensor([[False, True]])
    assert not probe.patch_selected(selection, torch.zeros(3), camera, cols=14)


def test_hand_kept_drops_the_selected_tokens_around_the_tcp_patch():
    from types import SimpleNamespace

    index = torch.tensor([[0, 15, 30, 100, 195]])  # (row, col) on 14 columns: (0,0) (1,1) (2,2) (7,2) (13,13)
    selection = SimpleNamespace(index=index, keep=torch.tensor([[True, True, True, True, False]]))

    def camera(points):  # the TCP projects to patch (1, 1)
        return torch.tensor([[1.2, 0.9]]).expand(len(points), 2)

    keep = probe.hand_kept(selection, torch.zeros(3), camera, cols=14, radius=1)
    assert keep.tolist() == [[False, False, False, True, False]]


def test_still_hand_keeps_only_frames_whose_tcp_stays(policy_path, tmp_path):
    """--still-hand-cm: a bound no frame meets stops with a message; one every frame meets keeps them all."""
    root = make_dataset(tmp_path / "data")
    argv = ["--policy.path", policy_path, "--dataset.repo_id", "local/probe", "--dataset.root", str(root)]
    argv += ["--episodes", "0", "1", "--horizon", "3", "--every", "2"]
    with pytest.raises(SystemExit, match=r"the hand within 0\.0 cm"):
        probe.main([*argv, "--still-hand-cm", "0"])  # the generated states jump every frame
    out = tmp_path / "probe.json"
    probe.main([*argv, "--still-hand-cm", "1e6", "--out", str(out)])
    report = json.loads(out.read_text())
    assert report["n_frames"] == 2 * len(range(2, FRAMES - 3, 2)) and report["still_hand_cm"] == 1e6
