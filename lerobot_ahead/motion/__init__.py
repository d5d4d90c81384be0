"""Motion features for AHEAD: dense flow -> per-patch velocity and acceleration (Section 4.1,
Appendix A "Motion Estimation Details"), with ego-motion compensation for egocentric video
(Appendix A, "Training Protocol", Phase 1).

Quick use::

    from lerobot_ahead.motion import make_flow_estimator, episode_patch_motion

    estimator = make_flow_estimator("dis")  # or "raft", "farneback", "frame_diff", "none"
    V, A = episode_patch_motion(frames, estimator, fps=30)  # (T, 196, 2) px/s, px/s^2
"""

from lerobot_ahead.motion.base import FlowEstimator
from lerobot_ahead.motion.ego_motion import (
    EgoMotionCompensation,
    EgoMotionResult,
    EgoMotionStatus,
    compensate_ego_motion,
    homography_flow,
)
from lerobot_ahead.motion.errors import (
    InvalidFrameError,
    InvalidParameterError,
    MotionError,
    NonFiniteFlowError,
    PatchGridError,
    RaftWeightsError,
    UnknownFlowEstimatorError,
)
from lerobot_ahead.motion.estimators import (
    DEFAULT_FLOW_ESTIMATOR,
    FLOW_ESTIMATOR_NAMES,
    IMAGE_FLOW_ESTIMATOR_NAMES,
    make_flow_estimator,
)
from lerobot_ahead.motion.ground_truth import GroundTruthPatchFlow
from lerobot_ahead.motion.patch_motion import (
    PATCH_SIZE,
    PatchMotionTracker,
    episode_patch_motion,
    ground_truth_patch_motion,
    motion_descriptor,
    motion_from_pair_flows,
    motion_validity,
    patch_grid_shape,
    pool_flow_to_patches,
)

__all__ = [
    "DEFAULT_FLOW_ESTIMATOR",
    "FLOW_ESTIMATOR_NAMES",
    "IMAGE_FLOW_ESTIMATOR_NAMES",
    "PATCH_SIZE",
    "EgoMotionCompensation",
    "EgoMotionResult",
    "EgoMotionStatus",
    "FlowEstimator",
    "GroundTruthPatchFlow",
    "InvalidFrameError",
    "InvalidParameterError",
    "MotionError",
    "NonFiniteFlowError",
    "PatchGridError",
    "PatchMotionTracker",
    "RaftWeightsError",
    "UnknownFlowEstimatorError",
    "compensate_ego_motion",
    "episode_patch_motion",
    "ground_truth_patch_motion",
    "homography_flow",
    "make_flow_estimator",
    "motion_descriptor",
    "motion_from_pair_flows",
    "motion_validity",
    "patch_grid_shape",
    "pool_flow_to_patches",
]
