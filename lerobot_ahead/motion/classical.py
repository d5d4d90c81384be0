"""CPU flow estimators built on OpenCV and numpy: DIS, Farneback, frame differencing, and zeros.

These are the paper's non-learned motion estimators (Appendix "Motion Estimator" ablation table:
Farneback, frame differencing, "no velocity input") plus DIS, which this project uses as the CPU
default because RAFT costs ~0.4 s per pair on a CPU and its weights are a download (DESIGN.md,
"Measured on this machine"). All follow the :class:`~lerobot_ahead.motion.base.FlowEstimator`
contract: uint8 RGB in, float32 ``(H, W, 2)`` pixel displacement out, x right and y down.
"""

from __future__ import annotations

from typing import ClassVar

import cv2
import numpy as np

from lerobot_ahead.motion.base import FlowEstimator, rgb_to_gray
from lerobot_ahead.motion.errors import InvalidParameterError

DIS_PRESETS: dict[str, int] = {
    "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}


class DisFlowEstimator(FlowEstimator):
    """OpenCV's Dense Inverse Search flow (Kroeger et al., ECCV 2016) on grayscale frames.

    The CPU default of this project. ``preset`` trades accuracy for speed: ``"ultrafast"``,
    ``"fast"`` (default; ~2 ms per 224x224 pair on 2 cores) or ``"medium"``. The OpenCV object is
    created once and reused; it keeps no state between calls (no initial flow is passed).
    """

    name: ClassVar[str] = "dis"

    def __init__(self, preset: str = "fast") -> None:
        if preset not in DIS_PRESETS:
            raise InvalidParameterError(f"unknown DIS preset {preset!r}; valid presets: {sorted(DIS_PRESETS)}")
        self.preset = preset
        self._dis = cv2.DISOpticalFlow_create(DIS_PRESETS[preset])

    def _estimate_pair(self, prev_rgb: np.ndarray, next_rgb: np.ndarray) -> np.ndarray:
        return self._dis.calc(rgb_to_gray(prev_rgb), rgb_to_gray(next_rgb), None)  # (H, W, 2)


class FarnebackFlowEstimator(FlowEstimator):
    """Farneback's polynomial-expansion flow (SCIA 2003) via ``cv2.calcOpticalFlowFarneback``.

    The paper's classical ablation baseline. Defaults are the values OpenCV's own samples use:

    - ``pyr_scale=0.5``: each pyramid level halves the image;
    - ``levels=3``: pyramid levels, so displacements up to ~``winsize * 2**levels / 2`` px;
    - ``winsize=15``: averaging window; larger is more robust to noise but blurs motion edges;
    - ``iterations=3``: iterations per pyramid level;
    - ``poly_n=5`` and ``poly_sigma=1.2``: neighbourhood and Gaussian sigma of the per-pixel
      polynomial fit (OpenCV recommends 1.1-1.2 for ``poly_n=5``, 1.5 for ``poly_n=7``);
    - ``gaussian_window=False``: box window (OpenCV's default) instead of a Gaussian one.
    """

    name: ClassVar[str] = "farneback"

    def __init__(
        self,
        pyr_scale: float = 0.5,
        levels: int = 3,
        winsize: int = 15,
        iterations: int = 3,
        poly_n: int = 5,
        poly_sigma: float = 1.2,
        gaussian_window: bool = False,
    ) -> None:
        self.pyr_scale = pyr_scale
        self.levels = levels
        self.winsize = winsize
        self.iterations = iterations
        self.poly_n = poly_n
        self.poly_sigma = poly_sigma
        self.gaussian_window = gaussian_window

    def _estimate_pair(self, prev_rgb: np.ndarray, next_rgb: np.ndarray) -> np.ndarray:
        flags = cv2.OPTFLOW_FARNEBACK_GAUSSIAN if self.gaussian_window else 0
        return cv2.calcOpticalFlowFarneback(
            rgb_to_gray(prev_rgb),
            rgb_to_gray(next_rgb),
            None,
            self.pyr_scale,
            self.levels,
            self.winsize,
            self.iterations,
            self.poly_n,
            self.poly_sigma,
            flags,
        )  # (H, W, 2)


class FrameDiffFlowEstimator(FlowEstimator):
    """Frame differencing turned into a 2-D field: gradient-constrained *normal flow*.

    The paper's weakest ablation baseline ("Frame differencing", Appendix "Motion Estimator") does
    not say how a difference image becomes a velocity vector. Plain ``|I_t - I_{t-1}|`` has no
    direction, so we use the only direction a single difference image carries: linearised
    brightness constancy ``I_x u + I_y v + I_t = 0`` constrains the flow only along the image
    gradient (the aperture problem), and the minimum-norm solution is

        n = -I_t * grad(I) / (|grad(I)|^2 + eps^2)

    with both frames converted to gray in [0, 1], blurred by a Gaussian of ``blur_sigma`` px,
    ``I_t = I_next - I_prev`` and ``grad(I)`` the central-difference gradient of their mean.
    ``eps`` (intensity per pixel) damps flat regions where the gradient carries no information.

    What to expect (and why it is the weakest baseline): per pixel it is the projection of the true
    motion on the gradient direction, so pooled over an isotropic texture it points the right way
    but has at most half the true magnitude (about a third on this package's synthetic texture);
    the linearisation breaks down once the displacement approaches the blur scale (a few px per
    frame); and it has no coarse-to-fine search.
    """

    name: ClassVar[str] = "frame_diff"

    def __init__(self, blur_sigma: float = 1.5, eps: float = 0.01) -> None:
        if blur_sigma <= 0 or eps <= 0:
            raise InvalidParameterError(f"blur_sigma and eps must be positive, got {blur_sigma=}, {eps=}")
        self.blur_sigma = blur_sigma
        self.eps = eps

    def _smooth_gray(self, rgb: np.ndarray) -> np.ndarray:
        gray = rgb_to_gray(rgb).astype(np.float32) / 255.0  # (H, W)
        return cv2.GaussianBlur(gray, (0, 0), self.blur_sigma, borderType=cv2.BORDER_REFLECT)

    def _estimate_pair(self, prev_rgb: np.ndarray, next_rgb: np.ndarray) -> np.ndarray:
        prev_gray, next_gray = self._smooth_gray(prev_rgb), self._smooth_gray(next_rgb)
        temporal = next_gray - prev_gray  # (H, W): I_t
        grad_y, grad_x = np.gradient(0.5 * (prev_gray + next_gray))  # (H, W) each
        scale = -temporal / (grad_x**2 + grad_y**2 + self.eps**2)  # (H, W)
        return np.stack([scale * grad_x, scale * grad_y], axis=-1)  # (H, W, 2)


class ZeroFlowEstimator(FlowEstimator):
    """Zero flow everywhere: the paper's "No velocity input" ablation row, and a plumbing stub."""

    name: ClassVar[str] = "none"

    def _estimate_pair(self, prev_rgb: np.ndarray, next_rgb: np.ndarray) -> np.ndarray:
        return np.zeros((*prev_rgb.shape[:2], 2), np.float32)

    def _estimate_batch(self, prev_rgb: np.ndarray, next_rgb: np.ndarray) -> np.ndarray:
        return np.zeros((*prev_rgb.shape[:3], 2), np.float32)
