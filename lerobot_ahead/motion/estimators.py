"""Registry of motion estimators: ``make_flow_estimator(name, **params)``.

The paper conditions the world model on RAFT flow (Section 4.1, Appendix A) and ablates the
estimator (Appendix "Motion Estimator": RAFT, CoTracker3, Farneback, frame differencing, no
velocity). Registered names:

- ``"dis"``: OpenCV DIS flow, the CPU default (``preset="ultrafast" | "fast" | "medium"``);
- ``"farneback"``: OpenCV Farneback flow (paper ablation);
- ``"frame_diff"``: normal flow from a frame difference (paper ablation, weakest estimator);
- ``"raft"``: torchvision RAFT (the paper's estimator; ``variant="large" | "small"``, weights from a
  local file or torchvision's cache/download, see :mod:`lerobot_ahead.motion.raft`);
- ``"none"``: zeros (paper ablation "No velocity input");
- ``"ground_truth"``: the simulator's per-patch flow stored in the dataset
  (:class:`~lerobot_ahead.motion.ground_truth.GroundTruthPatchFlow`; not an image estimator, it is
  built from ``patch_flows=...`` and feeds the same per-patch pipeline).

CoTracker3 (the paper's second-best estimator) is deliberately not included: it is a point tracker
whose weights come from a Hugging Face Hub / torch.hub download and whose code is a separate package
(``cotracker``) that is not a dependency of this plugin, and no machine here reaches the Hub.

``raft`` is imported lazily so that using the OpenCV estimators does not import torch.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from lerobot_ahead.motion.base import FlowEstimator
from lerobot_ahead.motion.classical import (
    DisFlowEstimator,
    FarnebackFlowEstimator,
    FrameDiffFlowEstimator,
    ZeroFlowEstimator,
)
from lerobot_ahead.motion.errors import UnknownFlowEstimatorError
from lerobot_ahead.motion.ground_truth import GroundTruthPatchFlow

DEFAULT_FLOW_ESTIMATOR = "dis"


def _make_raft(**params: Any) -> FlowEstimator:
    from lerobot_ahead.motion.raft import RaftFlowEstimator

    return RaftFlowEstimator(**params)


_FACTORIES: dict[str, Callable[..., FlowEstimator | GroundTruthPatchFlow]] = {
    "dis": DisFlowEstimator,
    "farneback": FarnebackFlowEstimator,
    "frame_diff": FrameDiffFlowEstimator,
    "raft": _make_raft,
    "none": ZeroFlowEstimator,
    "ground_truth": GroundTruthPatchFlow,
}

FLOW_ESTIMATOR_NAMES: tuple[str, ...] = tuple(_FACTORIES)
IMAGE_FLOW_ESTIMATOR_NAMES: tuple[str, ...] = tuple(n for n in _FACTORIES if n != "ground_truth")


def make_flow_estimator(name: str = DEFAULT_FLOW_ESTIMATOR, **params: Any) -> FlowEstimator | GroundTruthPatchFlow:
    """Build the estimator registered as ``name`` with constructor keyword ``params``.

    Raises :class:`UnknownFlowEstimatorError` (a ``ValueError``) listing the valid names.
    """
    try:
        factory = _FACTORIES[name]
    except KeyError:
        raise UnknownFlowEstimatorError(
            f"unknown flow estimator {name!r}; valid names: {', '.join(FLOW_ESTIMATOR_NAMES)}"
        ) from None
    return factory(**params)
