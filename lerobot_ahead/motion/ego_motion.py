"""Ego-motion compensation: subtract the dominant homography from a flow field.

Appendix A ("Training Protocol", Phase 1): for egocentric sources (EPIC-Kitchens, Something-
Something V2) the paper "estimate[s] and subtract[s] the dominant homography from each flow field
before pooling, so that residual flow captures independent object motion rather than camera
ego-motion". A homography is the exact image motion of a plane (or of any scene under a pure camera
rotation), so for a table-top scene it models the camera pan/tilt/zoom well.

Method: sample the dense flow on a regular grid (``grid_step`` px), giving correspondences
``p -> p + F(p)``; fit ``H`` with RANSAC (``cv2.findHomography``), which keeps the largest
consistent set, the background, and ignores independently moving objects; evaluate the flow ``H``
induces at every pixel, ``H p - p``; subtract it.

Degenerate cases never raise and never guess; the flow comes back unchanged, ``homography`` is None
and ``status`` says why:

- ``TOO_FEW_POINTS``: fewer than ``min_points`` finite correspondences (tiny or NaN-filled flow);
- ``NO_HOMOGRAPHY``: OpenCV found no model (e.g. collinear points);
- ``LOW_SUPPORT``: the best model explains under ``min_inlier_ratio`` of the points, so there is no
  *dominant* motion and subtracting it could erase an object's motion;
- ``DEGENERATE``: the model is (near) singular or maps some pixel to infinity.

A static camera yields ``H ~ I`` and a residual equal to the input, so compensation is harmless on
fixed-camera sources, but the paper only applies it to egocentric ones and so does this package
(it is opt-in in :mod:`lerobot_ahead.motion.patch_motion`).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from lerobot_ahead.motion.errors import InvalidParameterError


class EgoMotionStatus(enum.Enum):
    """Outcome of one compensation; anything but ``OK`` leaves the flow unchanged."""

    OK = "ok"
    TOO_FEW_POINTS = "too_few_points"
    NO_HOMOGRAPHY = "no_homography"
    LOW_SUPPORT = "low_support"
    DEGENERATE = "degenerate"


@dataclass(frozen=True)
class EgoMotionResult:
    """Compensated flow ``(H, W, 2)``, the fitted homography (prev pixels -> next pixels) or None,
    the RANSAC inlier ratio in [0, 1] (0 when no model was fitted), and the status."""

    flow: np.ndarray
    homography: np.ndarray | None
    inlier_ratio: float
    status: EgoMotionStatus


def pixel_grid(height: int, width: int, step: int = 1) -> np.ndarray:
    """``(h, w, 2)`` float64 pixel coordinates ``(x, y)`` of every ``step``-th pixel, from ``step//2``."""
    ys = np.arange(step // 2, height, step, dtype=np.float64)
    xs = np.arange(step // 2, width, step, dtype=np.float64)
    grid_x, grid_y = np.meshgrid(xs, ys)  # (h, w) each
    return np.stack([grid_x, grid_y], axis=-1)


def homography_flow(homography: np.ndarray, height: int, width: int) -> np.ndarray:
    """float32 ``(H, W, 2)`` flow induced by ``homography``: ``H p - p`` at every pixel ``p``.

    Pixels whose image falls at infinity (projective scale ~0) get NaN, so callers can detect it.
    """
    points = pixel_grid(height, width)  # (H, W, 2)
    homogeneous = np.concatenate([points, np.ones((height, width, 1))], axis=-1)  # (H, W, 3)
    mapped = homogeneous @ np.asarray(homography, np.float64).T  # (H, W, 3)
    scale = mapped[..., 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        projected = np.where(np.abs(scale) > 1e-9, mapped[..., :2] / scale, np.nan)
    return (projected - points).astype(np.float32)


@dataclass(frozen=True)
class EgoMotionCompensation:
    """Settings of the homography fit; call the instance on a flow field.

    - ``grid_step``: spacing in px of the sampled correspondences (8 on 224x224 -> 784 points; the
      fit costs ~1 ms, denser grids add time but no accuracy on smooth flow);
    - ``ransac_threshold_px``: reprojection error under which a point is an inlier; 1 px is about
      the accuracy of DIS/RAFT on textured regions;
    - ``min_points``: fewest finite correspondences worth a fit (a homography needs 4; 16 leaves
      RANSAC some redundancy);
    - ``min_inlier_ratio``: least fraction of points the homography must explain to be "dominant";
    - ``max_iters`` and ``confidence``: RANSAC budget, OpenCV's defaults.
    """

    grid_step: int = 8
    ransac_threshold_px: float = 1.0
    min_points: int = 16
    min_inlier_ratio: float = 0.5
    max_iters: int = 2000
    confidence: float = 0.995

    def __post_init__(self) -> None:
        if self.grid_step < 1 or self.min_points < 4 or not 0.0 <= self.min_inlier_ratio <= 1.0:
            raise InvalidParameterError(f"need grid_step >= 1, min_points >= 4, 0 <= min_inlier_ratio <= 1; got {self}")

    def fit(self, flow: np.ndarray) -> tuple[np.ndarray | None, float, EgoMotionStatus]:
        """Fit the dominant homography to ``flow (H, W, 2)``: ``(H or None, inlier ratio, status)``."""
        height, width = flow.shape[:2]
        src = pixel_grid(height, width, self.grid_step).reshape(-1, 2)  # (P, 2)
        step, offset = self.grid_step, self.grid_step // 2
        dst = src + flow[offset::step, offset::step].reshape(-1, 2)  # (P, 2)
        finite = np.isfinite(dst).all(axis=1)
        if finite.sum() < self.min_points:
            return None, 0.0, EgoMotionStatus.TOO_FEW_POINTS
        homography, mask = cv2.findHomography(
            src[finite].astype(np.float32),
            dst[finite].astype(np.float32),
            cv2.RANSAC,
            self.ransac_threshold_px,
            maxIters=self.max_iters,
            confidence=self.confidence,
        )
        if homography is None or mask is None:
            return None, 0.0, EgoMotionStatus.NO_HOMOGRAPHY
        inlier_ratio = float(mask.mean())
        if inlier_ratio < self.min_inlier_ratio:
            return None, inlier_ratio, EgoMotionStatus.LOW_SUPPORT
        if not np.isfinite(homography).all() or abs(np.linalg.det(homography)) < 1e-6:
            return None, inlier_ratio, EgoMotionStatus.DEGENERATE
        return homography, inlier_ratio, EgoMotionStatus.OK

    def __call__(self, flow: np.ndarray) -> EgoMotionResult:
        """Subtract the dominant homography's flow from ``flow (H, W, 2)`` (see module docstring)."""
        flow = np.asarray(flow, np.float32)
        if flow.ndim != 3 or flow.shape[-1] != 2:
            raise InvalidParameterError(f"flow must be (H, W, 2), got shape {flow.shape}")
        homography, inlier_ratio, status = self.fit(flow)
        if homography is None:
            return EgoMotionResult(flow, None, inlier_ratio, status)
        induced = homography_flow(homography, *flow.shape[:2])  # (H, W, 2)
        if not np.isfinite(induced).all():
            return EgoMotionResult(flow, None, inlier_ratio, EgoMotionStatus.DEGENERATE)
        return EgoMotionResult(flow - induced, homography, inlier_ratio, EgoMotionStatus.OK)


def compensate_ego_motion(flow: np.ndarray, **settings: Any) -> EgoMotionResult:
    """One-call form of :class:`EgoMotionCompensation`: ``compensate_ego_motion(flow, grid_step=8)``."""
    return EgoMotionCompensation(**settings)(flow)
