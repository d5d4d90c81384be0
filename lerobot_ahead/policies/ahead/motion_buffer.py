"""Per-environment frame buffer and motion estimation inside ``select_action``.

Paper: Section 4.1 and Appendix A "Motion Estimation Details": velocity from ``flow(o_{t-1} -> o_t)``
and acceleration from the previous velocity (``flow(o_{t-2} -> o_{t-1})``), so the policy needs the
last three frames of each environment. ``lerobot-eval`` hands the policy one frame per step and calls
``reset()`` at each rollout start (DESIGN.md), so the buffer lives here: one
:class:`~lerobot_ahead.motion.PatchMotionTracker` per environment of the batch (it keeps the previous
frame and velocity, i.e. the information of the last three frames, and computes one new flow per step).

Episode starts are explicit: at the first frame V = A = 0, at the second A = 0 (the tracker's
validity rules); with zero motion nothing passes the motion floor and the world model sees "no
motion", so AHEAD then acts like the frozen VLA on the current tokens. Frames whose size changes
within an episode, or a batch whose size changes without a reset, raise a clear error.
"""

import numpy as np
import torch
from torch import Tensor

from lerobot_ahead.motion import PatchMotionTracker, make_flow_estimator


class MotionBufferError(ValueError):
    """Frames given to the motion buffer are inconsistent; the message says what to fix."""


class BatchedMotionBuffer:
    """Streaming ``V, A (B, N, 2)`` in px/s, px/s^2 for a batch of environments."""

    def __init__(self, estimator: str, estimator_params: dict, fps: float, patch_size: int) -> None:
        self.estimator = make_flow_estimator(estimator, **estimator_params)
        self.fps, self.patch_size = fps, patch_size
        self.trackers: list[PatchMotionTracker] = []
        self.image_size: tuple[int, int] | None = None

    def reset(self) -> None:
        self.trackers, self.image_size = [], None

    @property
    def frames_seen(self) -> int:
        return self.trackers[0].frames_seen if self.trackers else 0

    def update(self, images: Tensor) -> tuple[Tensor, Tensor]:
        """``images (B, 3, H, W)`` float in [0, 1] -> ``V, A (B, N, 2)`` on the images' device."""
        if images.ndim != 4 or images.shape[1] != 3:
            raise MotionBufferError(f"motion buffer expects images (B, 3, H, W); got {tuple(images.shape)}")
        size = (int(images.shape[-2]), int(images.shape[-1]))
        if self.image_size is not None and size != self.image_size:
            raise MotionBufferError(
                f"frame size changed within an episode: {self.image_size} -> {size}; every frame of an episode "
                "must have the same size (call policy.reset() between episodes)"
            )
        if self.trackers and len(self.trackers) != images.shape[0]:
            raise MotionBufferError(
                f"batch of {images.shape[0]} environments but the buffer holds {len(self.trackers)}: call "
                "policy.reset() when the number of environments changes"
            )
        if not self.trackers:
            self.image_size = size
            self.trackers = [
                PatchMotionTracker(self.estimator, self.fps, size, self.patch_size) for _ in range(images.shape[0])
            ]
        frames = (images.detach().clamp(0, 1) * 255).round().to(torch.uint8).permute(0, 2, 3, 1).cpu().numpy()
        pairs = zip(self.trackers, frames, strict=True)
        results = [tracker.update(np.ascontiguousarray(frame)) for tracker, frame in pairs]
        velocity = torch.from_numpy(np.stack([v for v, _ in results])).to(images.device)
        acceleration = torch.from_numpy(np.stack([a for _, a in results])).to(images.device)
        return velocity, acceleration
