"""What every corpus converter provides, and the settings they share (paper Appendix A, "Training
Protocol": the pretraining corpus of the data table, turned into LeRobotDatasets once so that Phase 1
can enrich every frame with motion features and VLA tokens).

A converter lists its episodes cheaply (:meth:`CorpusConverter.list_episodes`: annotations only, no
pixels), declares the output's features and fps, and streams one episode's frames on demand
(:meth:`CorpusConverter.iter_frames`). The pipeline (:mod:`.pipeline`) does the rest: selection,
shards, staging, LeRobot writing, card and metadata.

Every output holds the camera as ``observation.images.<camera_name>`` (``front`` by default, as the
simulated scenes, so that the enriched corpora share one motion key ``observation.motion.front.*``;
the source's own camera key is recorded in ``meta/ahead_source.json``), the task text as LeRobot's
``task``, and the source's episode identifier as the string feature ``source.episode_id``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lerobot_ahead.datasets.converters.sources import SourceInfo

SOURCE_ID_KEY = "source.episode_id"
IMAGES_PREFIX = "observation.images."


@dataclass
class SourceSettings:
    """How a converter reads its source (the CLI's source-side flags).

    Attributes:
        input: the corpus folder (SSv2 videos, EPIC-KITCHENS root, CALVIN split folder) or, for the Hub
            sources, a Hub repo id or a local LeRobotDataset folder (empty: the catalog's default repo).
        split: annotation split(s), comma-separated: ``train``, ``validation`` or ``train,validation``.
        annotations: SSv2's labels folder or EPIC's annotations folder, if not found next to ``input``.
        camera: the source's camera feature key (Hub sources; default: the catalog's candidates).
        camera_name: the output camera ``observation.images.<camera_name>``.
        image_size: side of the square output frames (the VLA's 224); 0 keeps the source resolution.
        fps: output frame rate (default: the source's); never above it.
        source_fps: EPIC frame folders only, when ``EPIC_100_video_info.csv`` is not there.
        min_frames: shorter episodes are skipped (3 frames: o_{t-2}, o_{t-1}, o_t of one rollout step).
        success_only: DROID: keep only the episodes marked successful (the paper's ~76K).
        revision: Hub revision of a Hub source.
    """

    input: str = ""
    split: str = "train"
    annotations: str | None = None
    camera: str | None = None
    camera_name: str = "front"
    image_size: int = 224
    fps: int | None = None
    source_fps: float | None = None
    min_frames: int = 3
    success_only: bool = True
    revision: str | None = None

    @property
    def camera_key(self) -> str:
        return f"{IMAGES_PREFIX}{self.camera_name}"

    def splits(self) -> list[str]:
        return [s.strip() for s in self.split.split(",") if s.strip()]


@dataclass(frozen=True)
class EpisodeSpec:
    """One output episode before any pixel is read: its source id, task text and reading details."""

    episode_id: str
    task: str
    details: dict[str, Any] = field(default_factory=dict)


def camera_feature(shape: tuple[int, int]) -> dict[str, Any]:
    """LeRobot feature entry of an RGB camera stored as video."""
    return {"dtype": "video", "shape": (*shape, 3), "names": ["height", "width", "channels"]}


def int_feature() -> dict[str, Any]:
    return {"dtype": "int64", "shape": (1,), "names": None}


def string_feature() -> dict[str, Any]:
    return {"dtype": "string", "shape": (1,), "names": None}


class CorpusConverter(ABC):
    """One source of the data table; subclasses set ``info`` and implement the abstract methods."""

    info: SourceInfo
    robot_type: str | None = None

    def __init__(self, settings: SourceSettings) -> None:
        self.settings = settings

    @abstractmethod
    def list_episodes(self) -> list[EpisodeSpec]:
        """Every episode of the selected split(s), in a fixed order, from annotations only."""

    @abstractmethod
    def fps(self) -> int:
        """The output's frame rate."""

    @abstractmethod
    def features(self, first: EpisodeSpec) -> dict[str, dict]:
        """The output's features (camera, source id, actions and state where the source has them).

        ``first`` is the first selected episode, read when the source has no fixed frame size.
        """

    @abstractmethod
    def iter_frames(self, episode: EpisodeSpec) -> Iterator[dict[str, Any]]:
        """The episode's frames as LeRobot frame dicts (without ``task``), at the output fps."""

    def prepare(self, episodes: list[EpisodeSpec]) -> None:  # noqa: B027  (an optional hook, not abstract)
        """Fetch what reading ``episodes`` needs (a Hub download); nothing for local corpora."""

    def provenance(self) -> dict[str, Any]:
        """What ``meta/ahead_source.json`` records beyond the catalog (source repo, camera, ...)."""
        return {}

    def frame_size(self, first_frame: np.ndarray) -> tuple[int, int]:
        """``(H, W)`` of the output frames given a source frame (the square unless native size)."""
        size = self.settings.image_size
        return (size, size) if size else tuple(first_frame.shape[:2])
