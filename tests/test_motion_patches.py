"""Per-patch pooling, velocity/acceleration units, episode starts, streaming == batch (App. A)."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest
import torch

from lerobot_ahead.motion import (
    EgoMotionCompensation,
    FlowEstimator,
    GroundTruthPatchFlow,
    InvalidParameterError,
    NonFiniteFlowError,
    PatchGridError,
    PatchMotionTracker,
    episode_patch_motion,
    ground_truth_patch_motion,
    make_flow_estimator,
    motion_descriptor,
    motion_from_pair_flows,
    motion_validity,
    pool_flow_to_patches,
)
from lerobot_ahead.motion.synthetic import translating_sequence

FPS = 20.0


class ScriptedFlow(FlowEstimator):
    """Returns ``flows[k]`` for the k-th call, whatever the frames: exact inputs for the maths."""

    name: ClassVar[str] = "scripted"

    def __init__(self, flows: list[np.ndarray]) -> None:
        self._flows, self._calls = flows, 0

    def _estimate_pair(self, prev_rgb: np.ndarray, next_rgb: np.ndarray) -> np.ndarray:
        flow = self._flows[self._calls]
        self._calls += 1
        return flow


def constant_flow(dx: float, dy: float, size: int = 224) -> np.ndarray:
    return np.broadcast_to(np.array([dx, dy], np.float32), (size, size, 2)).copy()


def test_pool_constant_field_numpy_and_torch():
    flow = constant_flow(1.5, -0.25)
    pooled = pool_flow_to_patches(flow)
    assert pooled.shape == (14, 14, 2) and pooled.dtype == np.float32
    np.testing.assert_allclose(pooled, np.broadcast_to([1.5, -0.25], (14, 14, 2)))
    batch = pool_flow_to_patches(torch.from_numpy(np.stack([flow, 2 * flow])))  # (2, 224, 224, 2)
    assert isinstance(batch, torch.Tensor) and batch.shape == (2, 14, 14, 2)
    np.testing.assert_allclose(batch[1].numpy(), 2 * pooled, rtol=1e-6)


def test_pool_averages_each_patch_separately():
    patch_values = np.random.default_rng(0).normal(size=(3, 4, 2)).astype(np.float32)
    flow = np.repeat(np.repeat(patch_values, 8, axis=0), 8, axis=1)  # (24, 32, 2) piecewise constant
    flow[0, 0] += 64.0  # one pixel off by 64 moves its 8x8 patch mean by exactly 1
    expected = patch_values.copy()
    expected[0, 0] += 1.0
    np.testing.assert_allclose(pool_flow_to_patches(flow, patch_size=8), expected, rtol=1e-6)


def test_pool_rejects_sizes_that_do_not_tile():
    with pytest.raises(PatchGridError, match=r"225x224.*16x16"):
        pool_flow_to_patches(np.zeros((225, 224, 2), np.float32))
    with pytest.raises(PatchGridError, match="2 channels"):
        pool_flow_to_patches(np.zeros((224, 224, 3), np.float32))


def test_velocity_and_acceleration_units_exact():
    # pooled flow u_t = 0.5 + 0.25 (t - 1) px/frame for the pair (t-1 -> t)
    pair = np.stack([np.full((196, 2), 0.5 + 0.25 * k, np.float32) for k in range(4)])  # (4, 196, 2)
    velocity, acceleration = motion_from_pair_flows(pair, FPS)
    assert velocity.shape == acceleration.shape == (5, 196, 2)
    np.testing.assert_allclose(velocity[:, 0, 0], [0.0, 10.0, 15.0, 20.0, 25.0])  # px/s = px/frame * fps
    np.testing.assert_allclose(acceleration[:, 0, 0], [0.0, 0.0, 100.0, 100.0, 100.0])  # px/s^2
    assert motion_descriptor(velocity, acceleration).shape == (5, 196, 4)


def test_accelerating_translation_through_farneback():
    # Farneback, not DIS: DIS has ~0.03 px subpixel biases, which x fps^2 = 400 make A noisy (~10%)
    steps = [0.5, 1.0, 1.5, 2.0]  # px/frame: constant acceleration 0.5 px/frame^2 along x
    positions = np.concatenate([[0.0], np.cumsum(steps)])
    frames = translating_sequence(224, 224, [(float(x), 0.0) for x in positions], seed=4)
    velocity, acceleration = episode_patch_motion(frames, make_flow_estimator("farneback"), FPS)
    interior = np.zeros((14, 14), bool)
    interior[2:-2, 2:-2] = True
    interior = interior.reshape(-1)
    mean_vx = velocity[:, interior, 0].mean(axis=1)  # (T,)
    mean_ax = acceleration[:, interior, 0].mean(axis=1)
    np.testing.assert_allclose(mean_vx[1:], np.array(steps) * FPS, rtol=0.02)  # px/s
    np.testing.assert_allclose(mean_ax[2:], 0.5 * FPS**2, rtol=0.03)  # 200 px/s^2
    assert abs(velocity[1:, interior, 1]).mean() < 0.05 * FPS
    assert not velocity[0].any() and not acceleration[:2].any()


def test_streaming_equals_batch_exactly():
    displacements = [(0.0, 0.0), (1.2, 0.3), (2.0, 1.0), (3.5, 1.2), (4.0, 2.5), (5.5, 3.0)]
    frames = translating_sequence(224, 224, displacements, seed=5)
    estimator = make_flow_estimator("dis")
    for ego_motion in (None, EgoMotionCompensation()):
        batch_v, batch_a = episode_patch_motion(frames, estimator, FPS, ego_motion=ego_motion, batch_size=4)
        tracker = PatchMotionTracker(estimator, FPS, ego_motion=ego_motion)
        for t, frame in enumerate(frames):
            velocity, acceleration = tracker.update(frame)
            np.testing.assert_array_equal(velocity, batch_v[t])
            np.testing.assert_array_equal(acceleration, batch_a[t])


def test_episode_start_semantics_and_reset():
    frames = translating_sequence(224, 224, [(0.0, 0.0), (1.0, 0.0), (3.0, 0.0), (0.0, 0.0)], seed=6)
    tracker = PatchMotionTracker(make_flow_estimator("dis"), FPS)
    v_valid, a_valid = motion_validity(len(frames))
    assert v_valid.tolist() == [False, True, True, True] and a_valid.tolist() == [False, False, True, True]

    velocity, acceleration = tracker.update(frames[0])
    assert velocity.shape == (196, 2) and not velocity.any() and not acceleration.any()
    assert not tracker.velocity_valid and not tracker.acceleration_valid
    velocity, acceleration = tracker.update(frames[1])
    assert velocity[:, 0].mean() > 0.8 * FPS and not acceleration.any()
    assert tracker.velocity_valid and not tracker.acceleration_valid
    velocity, acceleration = tracker.update(frames[2])
    assert acceleration[:, 0].mean() > 0.8 * FPS**2 and tracker.acceleration_valid

    tracker.reset()  # new episode: frames[3] must not be differenced against frames[2]
    velocity, acceleration = tracker.update(frames[3])
    assert tracker.frames_seen == 1 and not velocity.any() and not acceleration.any()


def test_single_frame_episode_is_all_zero():
    frames = translating_sequence(224, 224, [(0.0, 0.0)], seed=7)
    velocity, acceleration = episode_patch_motion(frames, make_flow_estimator("dis"), FPS)
    assert velocity.shape == (1, 196, 2) and not velocity.any() and not acceleration.any()


def test_non_finite_flow_names_estimator_and_frame():
    bad = constant_flow(1.0, 0.0)
    bad[10, 20, 1] = np.nan
    frames = np.zeros((3, 224, 224, 3), np.uint8)
    flows = [constant_flow(1.0, 0.0), bad]
    with pytest.raises(NonFiniteFlowError, match=r"'scripted'.*frame 2 \(from frame 1\)"):
        episode_patch_motion(frames, ScriptedFlow(flows), FPS)
    tracker = PatchMotionTracker(ScriptedFlow(flows), FPS)
    tracker.update(frames[0])
    tracker.update(frames[1])
    with pytest.raises(NonFiniteFlowError, match="frame 2"):
        tracker.update(frames[2])


def test_ground_truth_flat_arrays_match_estimator_semantics():
    rng = np.random.default_rng(8)
    stored = rng.normal(size=(5, 392)).astype(np.float32)  # (T, N*2) as in the dataset
    backward = GroundTruthPatchFlow(stored)  # entry t: flow (t-1 -> t)
    velocity, acceleration = ground_truth_patch_motion(backward, FPS)
    expected_v, expected_a = motion_from_pair_flows(stored[1:].reshape(4, 196, 2), FPS)
    np.testing.assert_array_equal(velocity, expected_v)
    np.testing.assert_array_equal(acceleration, expected_a)
    forward = GroundTruthPatchFlow(np.roll(stored, -1, axis=0), convention="forward")  # entry t: t -> t+1
    np.testing.assert_array_equal(ground_truth_patch_motion(forward, FPS)[0], velocity)

    tracker = PatchMotionTracker(None, FPS)  # streaming ground truth for oracles
    for t in range(backward.num_frames):
        streamed_v, streamed_a = tracker.update_patch_flow(backward.patch_flow_into(t))
        np.testing.assert_array_equal(streamed_v, velocity[t])
        np.testing.assert_array_equal(streamed_a, acceleration[t])
    with pytest.raises(PatchGridError, match="196 patches"):
        GroundTruthPatchFlow(np.zeros((3, 100)))


def test_tracker_rejects_inconsistent_input():
    tracker = PatchMotionTracker(None, FPS)
    with pytest.raises(InvalidParameterError, match="only frame 0 has no flow"):
        tracker.update_patch_flow(np.zeros((196, 2)))
    with pytest.raises(InvalidParameterError, match="fps"):
        PatchMotionTracker(None, 0.0)
    with pytest.raises(PatchGridError):
        PatchMotionTracker(None, FPS, image_size=(100, 100))
