"""The one interface every dense optical-flow estimator implements (paper Appendix A, "Velocity").

AHEAD pools a dense flow field ``F_{t-1:t}`` between consecutive observations into per-patch
velocities. The paper uses RAFT; its motion-estimator ablation (Appendix "Motion Estimator") swaps in
CoTracker3, Farneback and frame differencing. :class:`FlowEstimator` is what they share, so the
pooling, the finite differencing and the ego-motion compensation never depend on which one runs.

Conventions, identical for every estimator:

- input: two uint8 RGB frames of the same shape ``(H, W, 3)`` (batched: ``(B, H, W, 3)``);
- output: float32 ``(H, W, 2)`` (batched: ``(B, H, W, 2)``) displacement in pixels from ``prev`` to
  ``next``; channel 0 is x (to the right, along columns), channel 1 is y (down, along rows), and
  ``flow[y, x]`` is where the content at pixel ``(x, y)`` of ``prev`` went, as in OpenCV:
  ``prev[y, x] ~ next[y + flow[y, x, 1], x + flow[y, x, 0]]``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from lerobot_ahead.motion.errors import InvalidFrameError


def check_frame(frame: np.ndarray, what: str = "frame") -> None:
    """Raise :class:`InvalidFrameError` unless ``frame`` is a uint8 ``(H, W, 3)`` RGB image."""
    if not isinstance(frame, np.ndarray) or frame.ndim != 3 or frame.shape[-1] != 3:
        shape = getattr(frame, "shape", None)
        raise InvalidFrameError(f"{what} must be a numpy (H, W, 3) RGB image, got shape {shape}")
    if frame.dtype != np.uint8:
        raise InvalidFrameError(f"{what} must be uint8 RGB in [0, 255], got dtype {frame.dtype}")


def check_frame_pair(prev_rgb: np.ndarray, next_rgb: np.ndarray) -> None:
    """Validate one ``(prev, next)`` pair: both uint8 ``(H, W, 3)`` and of the same shape."""
    check_frame(prev_rgb, "prev_rgb")
    check_frame(next_rgb, "next_rgb")
    if prev_rgb.shape != next_rgb.shape:
        raise InvalidFrameError(f"frames differ in shape: prev {prev_rgb.shape} vs next {next_rgb.shape}")


def check_frame_batch(prev_rgb: np.ndarray, next_rgb: np.ndarray) -> None:
    """Validate a batch of pairs: both uint8 ``(B, H, W, 3)`` and of the same shape."""
    for what, batch in (("prev_rgb", prev_rgb), ("next_rgb", next_rgb)):
        if not isinstance(batch, np.ndarray) or batch.ndim != 4 or batch.shape[-1] != 3:
            shape = getattr(batch, "shape", None)
            raise InvalidFrameError(f"{what} must be a numpy (B, H, W, 3) batch, got shape {shape}")
        if batch.dtype != np.uint8:
            raise InvalidFrameError(f"{what} must be uint8, got dtype {batch.dtype}")
    if prev_rgb.shape != next_rgb.shape:
        raise InvalidFrameError(f"batches differ in shape: prev {prev_rgb.shape} vs next {next_rgb.shape}")


def rgb_to_gray(rgb: np.ndarray) -> np.ndarray:
    """uint8 ``(H, W, 3)`` RGB -> uint8 ``(H, W)`` luma (ITU-R 601 weights, OpenCV's)."""
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)


class FlowEstimator(ABC):
    """Dense optical flow between two RGB frames, in pixels (see the module docstring for axes).

    Subclasses implement :meth:`_estimate_pair`; those that gain from batching (RAFT on a GPU) also
    override :meth:`_estimate_batch`. The public methods validate inputs and the output shape and
    dtype, so every estimator honours the same contract.
    """

    name: ClassVar[str]

    def estimate(self, prev_rgb: np.ndarray, next_rgb: np.ndarray) -> np.ndarray:
        """Flow from ``prev_rgb`` to ``next_rgb``: uint8 ``(H, W, 3)`` x2 -> float32 ``(H, W, 2)``."""
        check_frame_pair(prev_rgb, next_rgb)
        flow = np.asarray(self._estimate_pair(prev_rgb, next_rgb), dtype=np.float32)
        expected = (*prev_rgb.shape[:2], 2)
        if flow.shape != expected:
            raise RuntimeError(f"{self.name} returned flow of shape {flow.shape}, expected {expected}")
        return flow

    def estimate_batch(self, prev_rgb: np.ndarray, next_rgb: np.ndarray) -> np.ndarray:
        """Flow for ``B`` pairs: uint8 ``(B, H, W, 3)`` x2 -> float32 ``(B, H, W, 2)``."""
        check_frame_batch(prev_rgb, next_rgb)
        flow = np.asarray(self._estimate_batch(prev_rgb, next_rgb), dtype=np.float32)
        expected = (*prev_rgb.shape[:3], 2)
        if flow.shape != expected:
            raise RuntimeError(f"{self.name} returned flow of shape {flow.shape}, expected {expected}")
        return flow

    @abstractmethod
    def _estimate_pair(self, prev_rgb: np.ndarray, next_rgb: np.ndarray) -> np.ndarray:
        """Validated uint8 ``(H, W, 3)`` pair -> ``(H, W, 2)`` flow."""

    def _estimate_batch(self, prev_rgb: np.ndarray, next_rgb: np.ndarray) -> np.ndarray:
        """Default batching: one pair at a time (CPU estimators gain nothing from stacking)."""
        flows = [self._estimate_pair(p, n) for p, n in zip(prev_rgb, next_rgb, strict=True)]
        return np.stack(flows) if flows else np.zeros((0, *prev_rgb.shape[1:3], 2), np.float32)

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({params})"
