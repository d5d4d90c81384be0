"""LeRobotDataset tools of AHEAD: per-patch motion features as dataset columns (paper Section 4.1;
Appendix A, "Training Protocol", Phase 1).

- :mod:`.motion_features`: feature keys, layout and units, :class:`MotionSettings`, the streaming
  per-episode computation;
- :mod:`.motion_enrichment`: the ``lerobot-ahead-enrich-motion`` CLI (:func:`enrich_motion`);
- :mod:`.shard_plan`, :mod:`.shard_compute`, :mod:`.shard_assembly`, :mod:`.shard_merge`,
  :mod:`.shard_executors`: its datatrove stages (compute, assemble, merge) and executors.

The pipeline modules import datatrove and are loaded on first use (``from lerobot_ahead.datasets
import enrich_motion``), so that a policy reading the features does not import them.
"""

from importlib import import_module
from typing import Any

from lerobot_ahead.datasets.motion_errors import (
    EpisodeDecodeError,
    MotionEnrichmentError,
    NoVideoFeaturesError,
    OutputExistsError,
    ShardIncompleteError,
    SourceDatasetNotFoundError,
    StagingMismatchError,
)
from lerobot_ahead.datasets.motion_features import (
    MOTION_PREFIX,
    MotionSettings,
    camera_name,
    motion_keys,
    stream_patch_motion,
)

_LAZY = {
    "EnrichMotionConfig": "lerobot_ahead.datasets.motion_enrichment",
    "OutputDatasetConfig": "lerobot_ahead.datasets.motion_enrichment",
    "SourceDatasetConfig": "lerobot_ahead.datasets.motion_enrichment",
    "enrich_motion": "lerobot_ahead.datasets.motion_enrichment",
    "ExecutorConfig": "lerobot_ahead.datasets.shard_executors",
    "MotionShardStep": "lerobot_ahead.datasets.shard_compute",
    "AssembleGroupsStep": "lerobot_ahead.datasets.shard_assembly",
    "MergeShardsStep": "lerobot_ahead.datasets.shard_merge",
    "METADATA_FILE": "lerobot_ahead.datasets.shard_merge",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'lerobot_ahead.datasets' has no attribute {name!r}")


__all__ = [
    "MOTION_PREFIX",
    "EpisodeDecodeError",
    "MotionEnrichmentError",
    "MotionSettings",
    "NoVideoFeaturesError",
    "OutputExistsError",
    "ShardIncompleteError",
    "SourceDatasetNotFoundError",
    "StagingMismatchError",
    "camera_name",
    "motion_keys",
    "stream_patch_motion",
    *_LAZY,
]
