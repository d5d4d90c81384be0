"""Exceptions of the motion-enrichment pipeline (one root, one subclass per failure kind).

Every message names what failed and how to fix it: the dataset folder and the flag to pass for a
missing dataset, the features found for a dataset without cameras, the episode, camera, video file
and time range for a video that cannot be decoded. Subclasses also derive from the matching
built-in (``FileNotFoundError``, ``ValueError``, ``RuntimeError``) so that callers that only know
the built-ins still catch them.

All of them take a single message argument, so that they survive pickling between datatrove's
worker processes and the driver unchanged.
"""

from __future__ import annotations


class MotionEnrichmentError(Exception):
    """Root of every error raised by :mod:`lerobot_ahead.datasets`."""


class SourceDatasetNotFoundError(MotionEnrichmentError, FileNotFoundError):
    """The input dataset is neither at ``--dataset.root`` nor loadable by repo id."""


class NoVideoFeaturesError(MotionEnrichmentError, ValueError):
    """The input dataset has no camera stored as video, so there is nothing to compute flow from."""


class OutputExistsError(MotionEnrichmentError, FileExistsError):
    """The output dataset folder already exists; the pipeline never writes into an existing one."""


class StagingMismatchError(MotionEnrichmentError, ValueError):
    """The staging folder holds shards of another source dataset or other motion settings."""


class EpisodeDecodeError(MotionEnrichmentError, RuntimeError):
    """One episode's video segment cannot be decoded (missing file, corrupt data, missing frames)."""


class ShardIncompleteError(MotionEnrichmentError, RuntimeError):
    """A later stage found a shard (or a decode failure) that an earlier stage left unfinished."""
