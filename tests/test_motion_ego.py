"""Ego-motion compensation: a camera pan/zoom plus an independently moving object (App. A, Phase 1)."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_ahead.motion import (
    EgoMotionCompensation,
    EgoMotionStatus,
    InvalidParameterError,
    compensate_ego_motion,
    homography_flow,
    make_flow_estimator,
    pool_flow_to_patches,
)
from lerobot_ahead.motion.ego_motion import pixel_grid
from lerobot_ahead.motion.synthetic import smooth_noise_image, warp_by_homography

# camera zooms in by 1% about the origin and pans (+2, -1.5) px
CAMERA = np.array([[1.01, 0.0, 2.0], [0.0, 1.01, -1.5], [0.0, 0.0, 1.0]])
OBJECT_ROWS, OBJECT_COLS = slice(32, 96), slice(128, 192)  # 4x4 patches: rows 2-5, cols 8-11
OBJECT_SHIFT = np.array([-3.0, 2.0])  # px, its own motion in the image


def expected_object_residual() -> np.ndarray:
    """(14, 14, 2): the object's own shift minus what the camera would have done there."""
    return OBJECT_SHIFT - pool_flow_to_patches(homography_flow(CAMERA, 224, 224))


def object_mask(margin: int = 0) -> np.ndarray:
    mask = np.zeros((14, 14), bool)
    mask[2 - margin : 6 + margin, 8 - margin : 12 + margin] = True
    return mask


def test_homography_flow_of_translation_and_zoom():
    translation = np.array([[1.0, 0, 3.0], [0, 1.0, -2.0], [0, 0, 1.0]])
    np.testing.assert_allclose(homography_flow(translation, 8, 8), np.broadcast_to([3.0, -2.0], (8, 8, 2)))
    zoom = np.diag([2.0, 2.0, 1.0])
    np.testing.assert_allclose(homography_flow(zoom, 8, 8), pixel_grid(8, 8))  # 2p - p = p


def test_exact_flow_background_cancels_object_keeps_own_motion():
    flow = homography_flow(CAMERA, 224, 224)  # (H, W, 2) camera-induced
    flow[OBJECT_ROWS, OBJECT_COLS] = OBJECT_SHIFT
    result = compensate_ego_motion(flow)
    assert result.status is EgoMotionStatus.OK
    np.testing.assert_allclose(result.homography / result.homography[2, 2], CAMERA, atol=1e-4)
    assert 0.85 < result.inlier_ratio < 0.95  # the object's 64x64 of 224x224 (8%) are outliers
    residual = pool_flow_to_patches(result.flow)
    assert np.abs(residual[~object_mask()]).max() < 1e-3
    np.testing.assert_allclose(residual[object_mask()], expected_object_residual()[object_mask()], atol=1e-3)


def test_pan_zoom_with_moving_object_through_dis():
    background = smooth_noise_image(224, 224, seed=3)
    thing = smooth_noise_image(64, 64, seed=9)
    prev, nxt = background.copy(), warp_by_homography(background, CAMERA)
    prev[OBJECT_ROWS, OBJECT_COLS] = thing
    dy, dx = int(OBJECT_SHIFT[1]), int(OBJECT_SHIFT[0])
    nxt[OBJECT_ROWS.start + dy : OBJECT_ROWS.stop + dy, OBJECT_COLS.start + dx : OBJECT_COLS.stop + dx] = thing
    flow = make_flow_estimator("dis", preset="medium").estimate(prev, nxt)
    result = compensate_ego_motion(flow)
    assert result.status is EgoMotionStatus.OK and result.inlier_ratio > 0.8
    residual = pool_flow_to_patches(result.flow)  # (14, 14, 2)
    raw = pool_flow_to_patches(flow)
    background_patches = ~object_mask(margin=1)
    background_patches[[0, -1]] = background_patches[:, [0, -1]] = False  # image border: no match
    assert np.linalg.norm(raw[background_patches], axis=-1).mean() > 1.5  # there was camera motion
    assert np.linalg.norm(residual[background_patches], axis=-1).max() < 0.3
    inner = np.zeros((14, 14), bool)
    inner[3:5, 9:11] = True  # the object's interior patches (its edges mix with background)
    np.testing.assert_allclose(residual[inner], expected_object_residual()[inner], atol=0.4)


def test_static_camera_leaves_flow_unchanged():
    flow = np.zeros((224, 224, 2), np.float32)
    flow[OBJECT_ROWS, OBJECT_COLS] = OBJECT_SHIFT
    result = compensate_ego_motion(flow)
    assert result.status is EgoMotionStatus.OK
    np.testing.assert_allclose(result.flow, flow, atol=1e-4)


@pytest.mark.parametrize(
    ("flow", "status"),
    [
        (np.full((64, 64, 2), np.nan, np.float32), EgoMotionStatus.TOO_FEW_POINTS),
        (np.zeros((16, 16, 2), np.float32), EgoMotionStatus.TOO_FEW_POINTS),  # 4 grid points
        ((np.array([10.0, 10.0]) - pixel_grid(64, 64)).astype(np.float32), EgoMotionStatus.NO_HOMOGRAPHY),
        (
            np.random.default_rng(0).normal(scale=20, size=(64, 64, 2)).astype(np.float32),
            EgoMotionStatus.LOW_SUPPORT,
        ),
    ],
    ids=["all_nan", "tiny", "collapse_to_point", "random"],
)
def test_degenerate_cases_return_flow_unchanged(flow, status):
    result = compensate_ego_motion(flow)
    assert result.status is status and result.homography is None
    np.testing.assert_array_equal(result.flow, flow)


def test_homography_with_horizon_in_image_is_degenerate():
    horizon = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, -1 / 32, 1.0]])  # maps row y=32 to infinity
    flow = homography_flow(horizon, 64, 64)
    assert np.isnan(flow[32]).all()
    result = EgoMotionCompensation(grid_step=4)(flow)
    assert result.status is EgoMotionStatus.DEGENERATE and result.homography is None


def test_invalid_settings_and_shapes():
    with pytest.raises(InvalidParameterError, match="min_points"):
        EgoMotionCompensation(min_points=3)
    with pytest.raises(InvalidParameterError, match=r"\(H, W, 2\)"):
        compensate_ego_motion(np.zeros((2, 8, 8, 2), np.float32))
