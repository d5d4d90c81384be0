"""Flow estimators against a known translation, the registry, and RAFT's contract (Appendix A)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_ahead.motion import (
    FLOW_ESTIMATOR_NAMES,
    FlowEstimator,
    GroundTruthPatchFlow,
    InvalidFrameError,
    InvalidParameterError,
    RaftWeightsError,
    UnknownFlowEstimatorError,
    make_flow_estimator,
    pool_flow_to_patches,
)
from lerobot_ahead.motion.raft import RaftFlowEstimator
from lerobot_ahead.motion.synthetic import translating_sequence

SHIFT = (2.3, -1.4)  # px, subpixel in both axes (x right, y down)


@pytest.fixture(scope="module")
def shifted_pair() -> np.ndarray:
    return translating_sequence(224, 224, [(0.0, 0.0), SHIFT], seed=1)  # (2, 224, 224, 3)


def interior_patch_flow(flow: np.ndarray) -> np.ndarray:
    """Pooled ``(12, 12, 2)`` flow without the border ring of patches (edges have no match)."""
    return pool_flow_to_patches(flow)[1:-1, 1:-1]


@pytest.mark.parametrize(
    ("name", "params", "tolerance_px"),
    [
        ("dis", {"preset": "ultrafast"}, 0.3),
        ("dis", {"preset": "fast"}, 0.3),
        ("dis", {"preset": "medium"}, 0.15),
        ("farneback", {}, 0.15),
    ],
)
def test_dense_estimators_recover_subpixel_translation(shifted_pair, name, params, tolerance_px):
    estimator = make_flow_estimator(name, **params)
    flow = estimator.estimate(shifted_pair[0], shifted_pair[1])
    assert flow.shape == (224, 224, 2) and flow.dtype == np.float32
    error = np.abs(interior_patch_flow(flow) - np.array(SHIFT))  # (12, 12, 2)
    assert error.max() < tolerance_px, f"{estimator}: worst patch error {error.max():.3f} px"


def test_frame_diff_points_the_right_way(shifted_pair):
    patches = interior_patch_flow(make_flow_estimator("frame_diff").estimate(*shifted_pair))
    mean = patches.reshape(-1, 2).mean(axis=0)
    cosine = mean @ np.array(SHIFT) / (np.linalg.norm(mean) * np.linalg.norm(SHIFT))
    assert cosine > 0.95, mean
    assert np.sign(patches[..., 0]).mean() > 0.9 and np.sign(patches[..., 1]).mean() < -0.9
    # documented bias: the normal flow underestimates the magnitude, never overshoots
    assert 0.1 * np.linalg.norm(SHIFT) < np.linalg.norm(mean) < np.linalg.norm(SHIFT)


def test_frame_diff_of_identical_frames_is_zero(shifted_pair):
    flow = make_flow_estimator("frame_diff").estimate(shifted_pair[0], shifted_pair[0])
    assert np.all(flow == 0)


def test_none_is_zero_single_and_batched(shifted_pair):
    estimator = make_flow_estimator("none")
    assert not estimator.estimate(*shifted_pair).any()
    batch = estimator.estimate_batch(shifted_pair[:1], shifted_pair[1:])
    assert batch.shape == (1, 224, 224, 2) and not batch.any()


def test_batch_equals_single_pairs(shifted_pair):
    estimator = make_flow_estimator("dis")
    prev, nxt = shifted_pair[[0, 1]], shifted_pair[[1, 0]]
    batch = estimator.estimate_batch(prev, nxt)  # (2, H, W, 2)
    for i in range(2):
        np.testing.assert_array_equal(batch[i], estimator.estimate(prev[i], nxt[i]))


def test_registry_lists_every_name_and_builds_each():
    assert set(FLOW_ESTIMATOR_NAMES) == {"dis", "farneback", "frame_diff", "raft", "none", "ground_truth"}
    for name in ("dis", "farneback", "frame_diff", "none"):
        estimator = make_flow_estimator(name)
        assert isinstance(estimator, FlowEstimator) and estimator.name == name
    ground_truth = make_flow_estimator("ground_truth", patch_flows=np.zeros((3, 392)))
    assert isinstance(ground_truth, GroundTruthPatchFlow) and ground_truth.num_frames == 3
    assert make_flow_estimator().name == "dis"  # the CPU default


def test_unknown_name_lists_valid_names():
    with pytest.raises(UnknownFlowEstimatorError) as info:
        make_flow_estimator("cotracker3")
    assert isinstance(info.value, ValueError)
    for name in FLOW_ESTIMATOR_NAMES:
        assert name in str(info.value)


def test_unknown_dis_preset_lists_presets():
    with pytest.raises(InvalidParameterError, match="ultrafast"):
        make_flow_estimator("dis", preset="slow")


def test_bad_frames_are_rejected(shifted_pair):
    estimator = make_flow_estimator("dis")
    with pytest.raises(InvalidFrameError, match="uint8"):
        estimator.estimate(shifted_pair[0].astype(np.float32), shifted_pair[1])
    with pytest.raises(InvalidFrameError, match="differ in shape"):
        estimator.estimate(shifted_pair[0], shifted_pair[1][:112])
    with pytest.raises(InvalidFrameError, match=r"\(H, W, 3\)"):
        estimator.estimate(shifted_pair[0][..., 0], shifted_pair[1][..., 0])


# RAFT: random weights, so only the contract (shape, finiteness, padding/resizing) is checked.


@pytest.fixture(scope="module")
def random_raft_small() -> RaftFlowEstimator:
    torch.manual_seed(0)
    return RaftFlowEstimator("small", random_init=True, num_flow_updates=2)


def test_raft_network_itself_rejects_small_frames(random_raft_small):
    # why the estimator resizes: torchvision's RAFT needs >= 128 px (and multiples of 8)
    frames = torch.zeros(1, 3, 64, 64)
    with pytest.raises(ValueError, match="at least 8 \\* 16 = 128"):
        random_raft_small._model(frames, frames, num_flow_updates=1)


@pytest.mark.parametrize("size", [(64, 80), (130, 140)])  # under RAFT's 128 minimum; not multiples of 8
def test_raft_random_weights_shape_and_finite(random_raft_small, size):
    frames = translating_sequence(*size, [(0.0, 0.0), (1.0, 0.5)], seed=2)
    flow = random_raft_small.estimate(frames[0], frames[1])
    assert flow.shape == (*size, 2) and flow.dtype == np.float32
    assert np.isfinite(flow).all()


def test_raft_batch_matches_pairs(random_raft_small):
    frames = translating_sequence(128, 128, [(0.0, 0.0), (1.0, 0.0), (2.0, 1.0)], seed=3)
    batch = random_raft_small.estimate_batch(frames[:2], frames[1:])  # (2, 128, 128, 2)
    for i in range(2):
        np.testing.assert_allclose(batch[i], random_raft_small.estimate(frames[i], frames[i + 1]), atol=1e-4)


def test_raft_missing_weights_file_names_file_and_fix(tmp_path):
    missing = tmp_path / "raft_small_C_T_V2-01064c6d.pth"
    with pytest.raises(RaftWeightsError) as info:
        make_flow_estimator("raft", variant="small", weights_path=missing)
    message = str(info.value)
    assert str(missing) in message and "download.pytorch.org" in message and "weights_path=" in message


def test_raft_no_cache_and_no_download_names_cache_path(tmp_path, monkeypatch):
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))
    with pytest.raises(RaftWeightsError, match="allow_download=False") as info:
        RaftFlowEstimator("large", allow_download=False)
    assert str(tmp_path / "hub" / "checkpoints") in str(info.value)


def test_raft_loads_local_state_dict_and_rejects_wrong_one(tmp_path):
    torch.manual_seed(0)
    source = RaftFlowEstimator("small", random_init=True)
    path = tmp_path / "raft_small.pth"
    torch.save(source._model.state_dict(), path)
    loaded = RaftFlowEstimator("small", weights_path=path)
    for key, value in source._model.state_dict().items():
        assert torch.equal(value, loaded._model.state_dict()[key]), key
    with pytest.raises(RaftWeightsError, match="not a torchvision raft_large state dict"):
        RaftFlowEstimator("large", weights_path=path)
