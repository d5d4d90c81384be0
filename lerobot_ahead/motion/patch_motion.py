"""Per-patch velocity and acceleration of the VLA's patch grid (Section 4.1; Appendix A, Eqs.
``velocity-pool`` and ``acceleration``).

For a frame ``o_t`` the dense flow ``F_{t-1:t}`` from ``o_{t-1}`` to ``o_t`` is average-pooled over
each ``16 x 16`` patch (224x224 -> 14x14 = 196 patches, row-major) and turned into a velocity, and
two consecutive velocities into an acceleration:

    V_t = AvgPool(F_{t-1:t}) / dt          [px / s]     (pooled flow is px per frame)
    A_t = (V_t - V_{t-1}) / dt             [px / s^2]   with dt = 1 / fps of the dataset

Units: the paper writes ``V_i = AvgPool(F)`` (px per frame) and divides only the difference by
``dt``; we also divide the velocity by ``dt`` so that V and A are in consistent physical units
(px/s, px/s^2) and the kinematic update ``V_k = V_0 + A k dt`` (Eq. ``kinematic-update``) is
dimensionally exact at any frame rate.

Episode starts are explicit: frame 0 has no previous frame, so ``V_0 = 0, A_0 = 0`` and neither is
valid; frame 1 has a real velocity but ``A_1 = 0`` (no previous velocity) and is velocity-valid
only; from frame 2 on both are valid (:func:`motion_validity`). Zero is what the world model sees
for "unknown", the flags let training mask those frames out.

:class:`PatchMotionTracker` is the streaming form (one frame per control step; it caches the
previous velocity so it computes one flow per step where the paper's latency table counts two) and
:func:`episode_patch_motion` the batch form over a recorded episode; both run every pair through
the same code, so their results are identical. A NaN or inf in any flow field raises
:class:`NonFiniteFlowError` naming the estimator and frame.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from lerobot_ahead.motion.base import FlowEstimator, check_frame
from lerobot_ahead.motion.ego_motion import EgoMotionCompensation, EgoMotionResult
from lerobot_ahead.motion.errors import (
    InvalidFrameError,
    InvalidParameterError,
    NonFiniteFlowError,
    PatchGridError,
)
from lerobot_ahead.motion.ground_truth import GroundTruthPatchFlow

if TYPE_CHECKING:
    import torch

PATCH_SIZE = 16  # the frozen VLA's ViT patch (OpenVLA: 224 / 16 = 14 patches per side)


def patch_grid_shape(height: int, width: int, patch_size: int = PATCH_SIZE) -> tuple[int, int]:
    """``(rows, cols)`` of the patch grid; :class:`PatchGridError` if the image does not tile."""
    if patch_size < 1 or height % patch_size or width % patch_size:
        raise PatchGridError(
            f"a {height}x{width} (HxW) image does not tile into {patch_size}x{patch_size} patches: "
            f"H and W must be multiples of patch_size (e.g. 224x224 with 16 -> 14x14)"
        )
    return height // patch_size, width // patch_size


def pool_flow_to_patches(flow: np.ndarray | torch.Tensor, patch_size: int = PATCH_SIZE) -> Any:
    """Average-pool dense flow ``(..., H, W, 2)`` into ``(..., H/p, W/p, 2)`` (Eq. velocity-pool).

    Works on numpy arrays (accumulated in float64, returned as float32) and on torch tensors (on
    their device and dtype), so GPU flow from RAFT need not leave the GPU.
    """
    *lead, height, width, channels = flow.shape
    if channels != 2:
        raise PatchGridError(f"flow must end in 2 channels (x, y), got shape {tuple(flow.shape)}")
    rows, cols = patch_grid_shape(height, width, patch_size)
    blocks = flow.reshape(*lead, rows, patch_size, cols, patch_size, 2)  # (..., R, p, C, p, 2)
    if isinstance(flow, np.ndarray):  # contiguous copy first: numpy's strided multi-axis mean is 8x slower
        pixels = np.ascontiguousarray(np.moveaxis(blocks, (-4, -2), (-2, -1)))  # (..., R, C, 2, p, p)
        pixels = pixels.reshape(*pixels.shape[:-2], patch_size * patch_size)  # (..., R, C, 2, p*p)
        return pixels.mean(axis=-1, dtype=np.float64).astype(np.float32)  # (..., R, C, 2)
    import torch

    if not isinstance(flow, torch.Tensor):
        raise TypeError(f"flow must be a numpy array or a torch tensor, got {type(flow).__name__}")
    return blocks.mean(dim=(-4, -2))  # (..., R, C, 2)


def check_finite_flow(flow: np.ndarray, estimator_name: str, frame_index: int) -> None:
    """Raise :class:`NonFiniteFlowError` if ``flow`` (into frame ``frame_index``) has NaN or inf."""
    finite = np.isfinite(flow)
    if not finite.all():
        raise NonFiniteFlowError(
            f"estimator {estimator_name!r} returned {int((~finite).sum())} non-finite values "
            f"(NaN/inf) in the flow into frame {frame_index} (from frame {frame_index - 1}); "
            f"refusing to pass them on to the world model"
        )


def _check_fps(fps: float) -> float:
    fps = float(fps)  # a numpy float64 scalar would silently promote float32 results
    if not np.isfinite(fps) or fps <= 0:
        raise InvalidParameterError(f"fps must be a positive frame rate, got {fps}")
    return fps


def motion_from_pair_flows(pair_patch_flows: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame ``V, A (T, N, 2)`` from pair flows ``(T-1, N, 2)`` (px per frame) at ``fps``.

    Entry ``t-1`` of ``pair_patch_flows`` is the pooled flow from frame ``t-1`` to ``t``.
    """
    fps = _check_fps(fps)
    pair = np.asarray(pair_patch_flows, np.float32)  # (T-1, N, 2)
    velocity = np.zeros((len(pair) + 1, *pair.shape[1:]), np.float32)  # (T, N, 2)
    acceleration = np.zeros_like(velocity)  # (T, N, 2)
    velocity[1:] = pair * fps  # px/s
    acceleration[2:] = (velocity[2:] - velocity[1:-1]) * fps  # px/s^2, Eq. acceleration
    return velocity, acceleration


def motion_validity(num_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Boolean ``(T,)`` masks: velocity valid from frame 1, acceleration valid from frame 2."""
    index = np.arange(num_frames)
    return index >= 1, index >= 2


def motion_descriptor(velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """``[V_i; A_i]`` per patch, ``(..., N, 4)``: the descriptor appended to each token (App. A)."""
    return np.concatenate([velocity, acceleration], axis=-1)


def _pair_patch_flow(
    flow: np.ndarray,
    estimator_name: str,
    frame_index: int,
    patch_size: int,
    ego_motion: EgoMotionCompensation | None,
) -> tuple[np.ndarray, EgoMotionResult | None]:
    """Dense flow ``(H, W, 2)`` into ``frame_index`` -> pooled ``(N, 2)``: the one shared path."""
    check_finite_flow(flow, estimator_name, frame_index)
    ego = None
    if ego_motion is not None:  # Phase 1: subtract the camera's homography before pooling
        ego = ego_motion(flow)
        flow = ego.flow
    return pool_flow_to_patches(flow, patch_size).reshape(-1, 2), ego  # (N, 2)


def episode_patch_motion(
    frames: np.ndarray,
    estimator: FlowEstimator,
    fps: float,
    patch_size: int = PATCH_SIZE,
    ego_motion: EgoMotionCompensation | None = None,
    batch_size: int = 16,
) -> tuple[np.ndarray, np.ndarray]:
    """``V, A (T, N, 2)`` in px/s and px/s^2 for one episode's uint8 ``frames (T, H, W, 3)``.

    Pairs go to ``estimator.estimate_batch`` ``batch_size`` at a time (RAFT batches them on the
    GPU). Frame semantics as in the module docstring; masks from :func:`motion_validity`.
    """
    if isinstance(estimator, GroundTruthPatchFlow):
        raise TypeError("ground truth is not an image estimator: use ground_truth_patch_motion(gt, fps)")
    frames = np.asarray(frames)
    if frames.ndim != 4 or len(frames) == 0:
        raise InvalidFrameError(f"frames must be a non-empty (T, H, W, 3) array, got shape {frames.shape}")
    check_frame(frames[0], "frames[0]")
    patch_grid_shape(*frames.shape[1:3], patch_size)  # fail before any flow is computed
    fps = _check_fps(fps)
    pair_flows: list[np.ndarray] = []  # each (N, 2)
    for start in range(0, len(frames) - 1, max(1, batch_size)):
        stop = min(start + max(1, batch_size), len(frames) - 1)
        flows = estimator.estimate_batch(frames[start:stop], frames[start + 1 : stop + 1])  # (b, H, W, 2)
        for offset, flow in enumerate(flows):
            frame_index = start + offset + 1
            pair_flows.append(_pair_patch_flow(flow, estimator.name, frame_index, patch_size, ego_motion)[0])
    num_patches = frames.shape[1] * frames.shape[2] // patch_size**2
    pair = np.stack(pair_flows) if pair_flows else np.zeros((0, num_patches, 2), np.float32)
    return motion_from_pair_flows(pair, fps)


def ground_truth_patch_motion(ground_truth: GroundTruthPatchFlow, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """``V, A (T, N, 2)`` from the simulator's stored per-patch flow, same semantics as estimators."""
    pair = ground_truth.pair_patch_flows()  # (T-1, N, 2)
    for index, flow in enumerate(pair):
        check_finite_flow(flow, ground_truth.name, index + 1)
    return motion_from_pair_flows(pair, fps)


class PatchMotionTracker:
    """Streaming ``V, A (N, 2)`` one frame at a time, e.g. inside a policy's ``select_action``.

    Keeps the previous frame and the previous velocity; :meth:`reset` at every episode start (a
    LeRobot policy's ``reset()``). ``estimator`` may be None when only :meth:`update_patch_flow`
    (ground-truth flow from the simulator) is used.
    """

    def __init__(
        self,
        estimator: FlowEstimator | None,
        fps: float,
        image_size: tuple[int, int] = (224, 224),
        patch_size: int = PATCH_SIZE,
        ego_motion: EgoMotionCompensation | None = None,
    ) -> None:
        if isinstance(estimator, GroundTruthPatchFlow):
            raise TypeError("pass estimator=None and feed ground truth through update_patch_flow()")
        self.estimator = estimator
        self.fps = _check_fps(fps)
        self.image_size = image_size
        self.patch_size = patch_size
        self.grid_shape = patch_grid_shape(*image_size, patch_size)
        self.ego_motion = ego_motion
        self.last_ego_motion: EgoMotionResult | None = None
        self.reset()

    @property
    def num_patches(self) -> int:
        """``N = rows * cols`` (196 for 224x224 and 16x16 patches)."""
        return self.grid_shape[0] * self.grid_shape[1]

    @property
    def frames_seen(self) -> int:
        """Frames of the current episode given to the tracker so far."""
        return self._frames_seen

    @property
    def velocity_valid(self) -> bool:
        """Whether the last returned V came from a real flow (not the frame-0 zero)."""
        return self._frames_seen >= 2

    @property
    def acceleration_valid(self) -> bool:
        """Whether the last returned A came from two real velocities (from frame 2 on)."""
        return self._frames_seen >= 3

    def reset(self) -> None:
        """Forget the episode: the next frame is treated as frame 0 (V = A = 0, invalid)."""
        self._prev_rgb: np.ndarray | None = None
        self._prev_velocity: np.ndarray | None = None
        self._frames_seen = 0
        self.last_ego_motion = None

    def update(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Add uint8 ``rgb (H, W, 3)``; return this frame's ``V (N, 2)`` px/s and ``A (N, 2)`` px/s^2."""
        if self.estimator is None:
            raise InvalidParameterError("this tracker has no estimator; use update_patch_flow()")
        check_frame(rgb, "rgb")
        if rgb.shape[:2] != tuple(self.image_size):
            raise InvalidFrameError(f"frame of size {rgb.shape[:2]} but tracker expects {self.image_size}")
        pair = None
        if self._prev_rgb is not None:
            flow = self.estimator.estimate(self._prev_rgb, rgb)  # (H, W, 2)
            pair, self.last_ego_motion = _pair_patch_flow(
                flow, self.estimator.name, self._frames_seen, self.patch_size, self.ego_motion
            )
        self._prev_rgb = rgb.copy()  # callers often reuse their frame buffer
        return self.update_patch_flow(pair)

    def update_patch_flow(self, patch_flow: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Add a frame by its pooled flow ``(N, 2)`` px/frame from the previous frame (None at frame 0)."""
        frame_index = self._frames_seen
        if (patch_flow is None) != (frame_index == 0):
            raise InvalidParameterError(
                f"frame {frame_index} of the episode got "
                f"patch_flow={'None' if patch_flow is None else 'an array'}: only frame 0 has no flow "
                "(call reset() at every episode start)"
            )
        zeros = np.zeros((self.num_patches, 2), np.float32)
        velocity, acceleration = zeros, zeros.copy()
        if patch_flow is not None:
            pair = np.asarray(patch_flow, np.float32).reshape(self.num_patches, 2)
            name = self.estimator.name if self.estimator is not None else GroundTruthPatchFlow.name
            check_finite_flow(pair, name, frame_index)
            velocity = pair * self.fps  # px/s; same expression as motion_from_pair_flows
            if self._prev_velocity is not None:
                acceleration = (velocity - self._prev_velocity) * self.fps  # px/s^2
            self._prev_velocity = velocity.copy()
        self._frames_seen += 1
        return velocity, acceleration
