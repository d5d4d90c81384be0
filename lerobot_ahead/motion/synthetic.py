"""Synthetic frames with known motion, for tests, sanity checks and estimator timing.

A flow estimator can only be checked against motion whose answer is known. These helpers make a
smooth random texture (every patch has gradients in all directions, so the aperture problem does
not bite) and move it by a known translation or homography, with subpixel accuracy because the
texture is band-limited before bilinear resampling.
"""

from __future__ import annotations

import cv2
import numpy as np


def smooth_noise_image(height: int, width: int, seed: int = 0, sigma: float = 2.5) -> np.ndarray:
    """uint8 ``(H, W, 3)`` RGB texture: white noise blurred by ``sigma`` px, stretched to 0..255.

    The three channels are independent noise, so the gray conversion estimators use stays textured.
    """
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((height, width, 3)).astype(np.float32)  # (H, W, 3)
    smooth = cv2.GaussianBlur(noise, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    smooth -= smooth.min()
    smooth *= 255.0 / max(float(smooth.max()), 1e-6)
    return smooth.round().astype(np.uint8)


def warp_by_homography(image: np.ndarray, homography: np.ndarray) -> np.ndarray:
    """Move the content of ``image`` by ``homography``: content at ``p`` lands at ``H p``.

    So the true flow from ``image`` to the result is ``H p - p`` (see
    :func:`lerobot_ahead.motion.ego_motion.homography_flow`). Borders are reflected.
    """
    height, width = image.shape[:2]
    return cv2.warpPerspective(
        image,
        np.asarray(homography, np.float64),
        (width, height),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REFLECT,
    )


def translate(image: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """Shift the content of ``image`` by ``(dx, dy)`` pixels (x right, y down), subpixel allowed."""
    shift = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]])
    return warp_by_homography(image, shift)


def translating_sequence(
    height: int, width: int, displacements: list[tuple[float, float]], seed: int = 0
) -> np.ndarray:
    """uint8 ``(T, H, W, 3)`` frames; frame ``t`` is the texture moved by ``displacements[t]``.

    Each frame is resampled from the same larger texture (not from the previous frame), so errors do
    not accumulate and the flow between frames ``t-1`` and ``t`` is exactly
    ``displacements[t] - displacements[t-1]``.
    """
    margin = 32 + int(np.ceil(max(max(abs(dx), abs(dy)) for dx, dy in displacements)))
    base = smooth_noise_image(height + 2 * margin, width + 2 * margin, seed=seed)
    frames = [translate(base, dx, dy)[margin : margin + height, margin : margin + width] for dx, dy in displacements]
    return np.stack(frames)  # (T, H, W, 3)
