"""Per-frame motion features of a LeRobotDataset camera (paper Section 4.1; Appendix A, "Motion
Estimation Details" and "Training Protocol", Phase 1).

For every camera ``observation.images.<camera>`` the enriched dataset holds two float32 columns:

- ``observation.motion.<camera>.velocity``: ``V_t = AvgPool(F_{t-1:t}) * fps`` in px/s
  (Eq. velocity-pool), from the dense flow of frame ``t-1`` to frame ``t``;
- ``observation.motion.<camera>.acceleration``: ``A_t = (V_t - V_{t-1}) * fps`` in px/s^2
  (Eq. acceleration).

Both are flat ``(N * 2,)``: ``N`` patches of the ``patch_size`` grid (196 for 16x16 patches of a
224x224 image) in row-major order, ``(x, y)`` per patch, x right and y down. They are flat because
LeRobot's aggregation and stats crash on N-D columns (lerobot issue #2445); reshape to ``(N, 2)`` in
the policy. Pixels are pixels of the ``image_size`` x ``image_size`` image the frozen VLA sees:
frames of any other resolution are resized to it (plain resize, aspect ratio not kept, as the VLA's
own preprocessing does) *before* the flow is computed.

Episode starts follow :mod:`lerobot_ahead.motion.patch_motion`: ``V = A = 0`` at frame 0 and
``A = 0`` at frame 1; validity follows from the ``frame_index`` column (velocity valid from frame 1,
acceleration from frame 2). The motion itself runs through the same public functions as the
policy's streaming tracker, one episode streamed in batches of frames so that memory does not grow
with episode length.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_ahead.motion import (
    IMAGE_FLOW_ESTIMATOR_NAMES,
    EgoMotionCompensation,
    FlowEstimator,
    InvalidParameterError,
    make_flow_estimator,
    motion_from_pair_flows,
    patch_grid_shape,
    pool_flow_to_patches,
)
from lerobot_ahead.motion.patch_motion import check_finite_flow

IMAGES_PREFIX = "observation.images."
MOTION_PREFIX = "observation.motion."
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)  # LeRobot's DEFAULT_QUANTILES, keys q01 ... q99


def camera_name(video_key: str) -> str:
    """``observation.images.front`` -> ``front``; a single-camera ``observation.image`` -> ``image``."""
    if video_key.startswith(IMAGES_PREFIX):
        return video_key[len(IMAGES_PREFIX) :]
    return video_key.removeprefix("observation.")


MOTION_METADATA_FILE = "meta/motion_features.json"  # written by lerobot-ahead-enrich-motion, kept by the token cache


def motion_estimator_of(root: str | Path) -> str | None:
    """The flow estimator that made the motion features of the dataset at ``root`` (``meta/motion_features.json``);
    None when the dataset does not say (made before the file existed, or by another tool)."""
    path = Path(root) / MOTION_METADATA_FILE
    if not path.is_file():
        return None
    try:
        return str(json.loads(path.read_text())["estimator"]["name"])
    except (ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{path} does not name its estimator ({type(error).__name__}: {error})") from error


def motion_keys(video_key: str) -> tuple[str, str]:
    """The ``(velocity, acceleration)`` feature keys of one camera."""
    base = f"{MOTION_PREFIX}{camera_name(video_key)}"
    return f"{base}.velocity", f"{base}.acceleration"


def patch_value_names(grid_shape: tuple[int, int]) -> list[str]:
    """Names of the flat columns' entries: ``r00c00_x, r00c00_y, r00c01_x, ...`` (row-major)."""
    rows, cols = grid_shape
    return [f"r{r:02d}c{c:02d}_{axis}" for r in range(rows) for c in range(cols) for axis in ("x", "y")]


@dataclass
class MotionSettings:
    """What the motion features are computed with; recorded in the output's metadata.

    - ``estimator``: a registered image flow estimator (``dis``, ``farneback``, ``frame_diff``,
      ``raft``, ``none``); the paper uses RAFT, this package's CPU default is DIS;
    - ``estimator_params``: its constructor keywords, e.g. ``{"preset": "medium"}`` for DIS or
      ``{"variant": "small", "device": "cuda", "weights_path": "..."}`` for RAFT;
    - ``ego_motion``: subtract the dominant homography before pooling (Phase 1, for egocentric
      sources only); ``ego_motion_params``: :class:`EgoMotionCompensation` fields;
    - ``image_size``: side of the square image the flow is computed on (the VLA's 224);
    - ``patch_size``: the VLA's ViT patch (16 -> a 14x14 grid at 224);
    - ``batch_size``: frame pairs handed to the estimator at once (RAFT batches them on a GPU).
    """

    estimator: str = "dis"
    estimator_params: dict[str, Any] = field(default_factory=dict)
    ego_motion: bool = False
    ego_motion_params: dict[str, Any] = field(default_factory=dict)
    image_size: int = 224
    patch_size: int = 16
    batch_size: int = 16

    def __post_init__(self) -> None:
        if self.estimator not in IMAGE_FLOW_ESTIMATOR_NAMES:
            raise InvalidParameterError(
                f"--estimator={self.estimator!r} is not an image flow estimator; valid names: "
                f"{', '.join(IMAGE_FLOW_ESTIMATOR_NAMES)}"
            )
        patch_grid_shape(self.image_size, self.image_size, self.patch_size)  # raises if it does not tile
        if self.batch_size < 1:
            raise InvalidParameterError(f"batch_size={self.batch_size} must be >= 1")

    @property
    def grid_shape(self) -> tuple[int, int]:
        return patch_grid_shape(self.image_size, self.image_size, self.patch_size)

    @property
    def feature_size(self) -> int:
        """Length of one flat column: ``N * 2``."""
        rows, cols = self.grid_shape
        return rows * cols * 2

    def build_estimator(self) -> FlowEstimator:
        return make_flow_estimator(self.estimator, **self.estimator_params)  # type: ignore[return-value]

    def build_ego_motion(self) -> EgoMotionCompensation | None:
        return EgoMotionCompensation(**self.ego_motion_params) if self.ego_motion else None

    def resolved(self) -> dict[str, Any]:
        """The settings with every estimator and ego-motion parameter spelled out (defaults included).

        The estimator's constructor defaults come from its signature, so RAFT is not built here: the
        driver must not load weights or touch a GPU before it forks its workers. The OpenCV
        estimators are built once, which checks their parameters before any work starts.
        """
        if self.estimator != "raft":
            self.build_estimator()  # raises on a bad parameter, e.g. an unknown DIS preset
        params = {**_constructor_defaults(self.estimator), **self.estimator_params}
        ego = self.build_ego_motion()
        return {
            **dataclasses.asdict(self),
            "estimator_params": json.loads(json.dumps(params, default=str)),
            "ego_motion_params": dataclasses.asdict(ego) if ego is not None else {},
        }

    def fingerprint(self) -> str:
        """A short hash of the settings that change the features (not ``batch_size``)."""
        resolved = self.resolved()
        resolved.pop("batch_size")
        return hashlib.sha1(json.dumps(resolved, sort_keys=True).encode()).hexdigest()[:16]

    def feature_specs(self, video_keys: Iterable[str]) -> dict[str, dict]:
        """LeRobot feature entries of the motion columns of ``video_keys``."""
        names = patch_value_names(self.grid_shape)
        specs = {}
        for video_key in video_keys:
            for key in motion_keys(video_key):
                specs[key] = {"dtype": "float32", "shape": (self.feature_size,), "names": names}
        return specs


def _constructor_defaults(estimator: str) -> dict[str, Any]:
    """Keyword defaults of the estimator class registered as ``estimator``."""
    from lerobot_ahead.motion import classical

    if estimator == "raft":
        from lerobot_ahead.motion.raft import RaftFlowEstimator

        estimator_class: type = RaftFlowEstimator
    else:
        classes = [classical.DisFlowEstimator, classical.FarnebackFlowEstimator, classical.FrameDiffFlowEstimator]
        estimator_class = {c.name: c for c in [*classes, classical.ZeroFlowEstimator]}[estimator]
    parameters = inspect.signature(estimator_class.__init__).parameters.values()
    return {p.name: p.default for p in parameters if p.default is not inspect.Parameter.empty}


def _pool_pairs(
    flows: np.ndarray, estimator_name: str, first_frame: int, patch_size: int, ego: EgoMotionCompensation | None
) -> list[np.ndarray]:
    pooled = []
    for offset, flow in enumerate(flows):  # (H, W, 2) each, into frame first_frame + offset
        check_finite_flow(flow, estimator_name, first_frame + offset)
        if ego is not None:  # Phase 1: subtract the camera's homography before pooling
            flow = ego(flow).flow
        pooled.append(pool_flow_to_patches(flow, patch_size).reshape(-1, 2))  # (N, 2)
    return pooled


def stream_patch_motion(
    frames: Iterator[np.ndarray],
    estimator: FlowEstimator,
    fps: float,
    patch_size: int = 16,
    ego_motion: EgoMotionCompensation | None = None,
    batch_size: int = 16,
) -> tuple[np.ndarray, np.ndarray]:
    """``V, A (T, N, 2)`` of an episode whose uint8 ``(H, W, 3)`` frames arrive one by one.

    Same result as :func:`lerobot_ahead.motion.episode_patch_motion` on the stacked frames, with at
    most ``batch_size + 1`` frames in memory.
    """
    pair_flows: list[np.ndarray] = []  # (N, 2) each: pooled flow from frame t-1 to t
    prev_batch: list[np.ndarray] = []
    next_batch: list[np.ndarray] = []
    previous: np.ndarray | None = None
    num_frames, height, width = 0, 0, 0

    def flush() -> None:
        flows = estimator.estimate_batch(np.stack(prev_batch), np.stack(next_batch))  # (b, H, W, 2)
        first = len(pair_flows) + 1
        pair_flows.extend(_pool_pairs(flows, estimator.name, first, patch_size, ego_motion))
        prev_batch.clear()
        next_batch.clear()

    for frame in frames:
        if previous is None:
            height, width = frame.shape[:2]
            patch_grid_shape(height, width, patch_size)
        else:
            prev_batch.append(previous)
            next_batch.append(frame)
            if len(next_batch) == batch_size:
                flush()
        previous, num_frames = frame, num_frames + 1
    if next_batch:
        flush()
    if num_frames == 0:
        raise InvalidParameterError("an episode needs at least one frame")
    num_patches = (height // patch_size) * (width // patch_size)
    pair = np.stack(pair_flows) if pair_flows else np.zeros((0, num_patches, 2), np.float32)
    return motion_from_pair_flows(pair, fps)  # (T, N, 2) px/s, (T, N, 2) px/s^2


def motion_episode_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """Per-dimension stats of one episode's ``(T, D)`` column, in LeRobot's per-episode format.

    Keys and shapes are those of ``lerobot.datasets.compute_stats.compute_episode_stats`` for a
    vector feature (``min, max, mean, std, q01..q99`` of shape ``(D,)``, ``count`` of shape
    ``(1,)``), but the quantiles are exact (``np.quantile``) where LeRobot's running histogram
    approximates them, and it costs ~1 ms instead of ~120 ms for ``D = 392``, which would otherwise
    be a quarter of the whole enrichment time on short episodes.
    """
    values = np.asarray(values, np.float64)  # (T, D)
    stats = {
        "min": values.min(axis=0),
        "max": values.max(axis=0),
        "mean": values.mean(axis=0),
        "std": values.std(axis=0),
        "count": np.array([len(values)], np.int64),
    }
    quantiles = np.quantile(values, QUANTILES, axis=0)  # (Q, D)
    for q, row in zip(QUANTILES, quantiles, strict=True):
        stats[f"q{round(q * 100):02d}"] = row
    return stats
