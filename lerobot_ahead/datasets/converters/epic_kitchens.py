"""EPIC-KITCHENS-100 -> LeRobotDataset, one episode per action segment (paper Appendix A, "Training
Protocol": a pretraining source, first-person kitchen manipulation; curriculum Stage 2).

The corpus as distributed (either frames or videos per video id, checked in this order)::

    rgb_frames/<participant>/<video_id>/frame_0000000001.jpg     extracted frames (456 x 256)
    <participant>/rgb_frames/<video_id>/frame_0000000001.jpg     same, download-script layout
    <participant>/rgb_frames/<video_id>.tar                      same, still packed (read in place)
    <participant>/videos/<video_id>.MP4                          the original video (1920 x 1080)

and the annotations of ``epic-kitchens-100-annotations``: ``EPIC_100_train.csv`` /
``EPIC_100_validation.csv`` (narration_id, participant_id, video_id, narration_timestamp,
start_timestamp, stop_timestamp, start_frame, stop_frame, narration, verb, verb_class, noun,
noun_class, all_nouns, all_noun_classes) and ``EPIC_100_video_info.csv`` (video_id, duration, fps,
resolution). ``start_frame`` and ``stop_frame`` are 1-based, inclusive, at the video's own rate.

Task text = ``narration``; each frame also stores ``epic.verb_class``, ``epic.noun_class`` and
``source.episode_id`` (the narration id). There are no actions. The output rate defaults to 30 fps
(the videos run at 50 or 59.94 fps; one dataset needs one rate, and 30 Hz is the deployment control
rate); ``--fps`` changes it. Motion enrichment: ``--ego_motion=true`` (head-mounted camera).
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_ahead.datasets.converters.base import (
    SOURCE_ID_KEY,
    CorpusConverter,
    EpisodeSpec,
    camera_feature,
    int_feature,
    string_feature,
)
from lerobot_ahead.datasets.converters.errors import EpisodeReadError, MissingColumnError, MissingInputError
from lerobot_ahead.datasets.converters.sources import SOURCES
from lerobot_ahead.datasets.converters.video_io import (
    TarFrames,
    iter_video_frame_numbers,
    output_fps,
    read_jpeg,
    resample_positions,
    resize_rgb,
    video_fps,
)

DEFAULT_FPS = 30
REQUIRED_COLUMNS = (
    "narration_id", "participant_id", "video_id", "start_frame", "stop_frame", "narration", "verb_class", "noun_class",
)  # fmt: skip
VIDEO_INFO = "EPIC_100_video_info.csv"
VERB_KEY, NOUN_KEY = "epic.verb_class", "epic.noun_class"


def frame_name(number: int) -> str:
    """EPIC's frame file name of 1-based frame ``number``."""
    return f"frame_{number:010d}.jpg"


def read_csv(path: Path, required: tuple[str, ...]) -> list[dict[str, str]]:
    """Rows of an annotation CSV; the error names the first missing column and the file."""
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        missing = [c for c in required if c not in (reader.fieldnames or [])]
        if missing:
            raise MissingColumnError(
                f"{path} has no column {missing[0]!r} (columns: {reader.fieldnames}); the converter reads "
                f"{', '.join(required)}. Is this an EPIC-KITCHENS-100 annotation file?"
            )
        return list(reader)


class EpicKitchensConverter(CorpusConverter):
    """Action segments of the selected split(s), task text = the narration."""

    info = SOURCES["epic_kitchens"]

    def __init__(self, settings) -> None:
        super().__init__(settings)
        self._source_cache: dict[str, tuple[str, Any, float]] = {}
        self._open_tar: TarFrames | None = None
        self._video_fps: dict[str, float] | None = None

    # ------------------------------------------------------------------ annotations
    def annotations_dir(self) -> Path:
        root = Path(self.settings.input)
        candidates = [Path(self.settings.annotations)] if self.settings.annotations else []
        candidates += [root / "epic-kitchens-100-annotations", root / "annotations", root]
        wanted = f"EPIC_100_{self.settings.splits()[0]}.csv"
        for folder in candidates:
            if (folder / wanted).is_file():
                return folder
        tried = ", ".join(str(p / wanted) for p in candidates)
        raise MissingInputError(
            f"EPIC-KITCHENS-100: {wanted} not found (looked for {tried}). Pass --annotations=<folder of the "
            "epic-kitchens-100-annotations repository>, or check --split (train, validation)."
        )

    def list_episodes(self) -> list[EpisodeSpec]:
        folder = self.annotations_dir()
        episodes = []
        for split in self.settings.splits():
            path = folder / f"EPIC_100_{split}.csv"
            if not path.is_file():
                raise MissingInputError(f"EPIC-KITCHENS-100: {path} not found (split {split!r}); check --split")
            for row in read_csv(path, REQUIRED_COLUMNS):
                details = {
                    "participant": row["participant_id"],
                    "video_id": row["video_id"],
                    "start_frame": int(row["start_frame"]),
                    "stop_frame": int(row["stop_frame"]),
                    "verb_class": int(row["verb_class"]),
                    "noun_class": int(row["noun_class"]),
                }
                episodes.append(EpisodeSpec(row["narration_id"], row["narration"], details))
        if episodes:
            self._locate(episodes[0])  # a wrong --input fails now, not after the first shard
        return episodes

    def _video_info(self) -> dict[str, float]:
        if self._video_fps is None:
            path = self.annotations_dir() / VIDEO_INFO
            rows = read_csv(path, ("video_id", "fps")) if path.is_file() else []
            self._video_fps = {row["video_id"]: float(row["fps"]) for row in rows}
        return self._video_fps

    # ------------------------------------------------------------------ frames
    def _frames_fps(self, video_id: str) -> float:
        fps = self._video_info().get(video_id, self.settings.source_fps)
        if fps is None:
            raise MissingInputError(
                f"EPIC-KITCHENS-100: the frame rate of {video_id} is unknown: {VIDEO_INFO} (from the annotations "
                f"repository) is not in {self.annotations_dir()} and --source_fps is not set. Copy the file there "
                "or pass --source_fps=50 (EPIC-KITCHENS-100 extension) / 59.94 (EPIC-KITCHENS-55)."
            )
        return fps

    def _locate(self, episode: EpisodeSpec) -> tuple[str, Any, float]:
        """``(kind, where, fps)`` of the episode's video: kind ``frames``, ``tar`` or ``video``."""
        participant, video_id = episode.details["participant"], episode.details["video_id"]
        if video_id in self._source_cache:
            return self._source_cache[video_id]
        root = Path(self.settings.input)
        candidates = [
            ("frames", root / "rgb_frames" / participant / video_id),
            ("frames", root / participant / "rgb_frames" / video_id),
            ("tar", root / participant / "rgb_frames" / f"{video_id}.tar"),
            ("tar", root / "rgb_frames" / participant / f"{video_id}.tar"),
            ("video", root / participant / "videos" / f"{video_id}.MP4"),
            ("video", root / participant / "videos" / f"{video_id}.mp4"),
        ]
        for kind, path in candidates:
            if path.is_dir() if kind == "frames" else path.is_file():
                fps = video_fps(path) if kind == "video" else self._frames_fps(video_id)
                self._source_cache = {video_id: (kind, path, fps)}  # segments come grouped by video
                return self._source_cache[video_id]
        tried = "\n  ".join(str(p) for _, p in candidates)
        raise MissingInputError(
            f"EPIC-KITCHENS-100: no frames or video of {video_id} (segment {episode.episode_id}); looked for\n"
            f"  {tried}\nPass --input=<the EPIC-KITCHENS folder holding the participant folders (or rgb_frames/)>."
        )

    def fps(self) -> int:
        """``--fps`` (default 30); each segment checks it against its own video's rate."""
        return output_fps(float("inf"), self.settings.fps or DEFAULT_FPS, "EPIC-KITCHENS")

    def _frame_numbers(self, episode: EpisodeSpec, source_fps: float) -> np.ndarray:
        """1-based source frame numbers of the output frames."""
        if self.fps() > source_fps + 1e-6:
            raise EpisodeReadError(
                f"EPIC-KITCHENS-100 segment {episode.episode_id}: its video runs at {source_fps:g} fps, below "
                f"--fps={self.fps()}; frames are never repeated. Pass a lower --fps."
            )
        start, stop = episode.details["start_frame"], episode.details["stop_frame"]
        return start + resample_positions(stop - start + 1, source_fps, self.fps())

    def _raw_frames(self, episode: EpisodeSpec) -> Iterator[np.ndarray]:
        kind, path, source_fps = self._locate(episode)
        numbers = self._frame_numbers(episode, source_fps)
        if kind == "video":
            yield from iter_video_frame_numbers(path, [int(n) - 1 for n in numbers])
        elif kind == "frames":
            for number in numbers:
                yield read_jpeg(path / frame_name(int(number)))
        else:
            if self._open_tar is None or self._open_tar.path != path:
                if self._open_tar is not None:
                    self._open_tar.close()
                self._open_tar = TarFrames(path)
            for number in numbers:
                yield self._open_tar.read(frame_name(int(number)))

    def features(self, first: EpisodeSpec) -> dict[str, dict]:
        if self.settings.image_size:
            shape = (self.settings.image_size, self.settings.image_size)
        else:
            shape = next(iter(self._raw_frames(first))).shape[:2]
        return {
            self.settings.camera_key: camera_feature(shape),
            VERB_KEY: int_feature(),
            NOUN_KEY: int_feature(),
            SOURCE_ID_KEY: string_feature(),
        }

    def iter_frames(self, episode: EpisodeSpec) -> Iterator[dict[str, Any]]:
        verb = np.array([episode.details["verb_class"]], np.int64)
        noun = np.array([episode.details["noun_class"]], np.int64)
        for rgb in self._raw_frames(episode):
            yield {
                self.settings.camera_key: resize_rgb(rgb, self.settings.image_size),
                VERB_KEY: verb,
                NOUN_KEY: noun,
                SOURCE_ID_KEY: episode.episode_id,
            }

    def provenance(self) -> dict[str, Any]:
        return {"splits": self.settings.splits(), "source_camera": "head-mounted GoPro"}
