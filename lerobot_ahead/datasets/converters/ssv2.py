"""Something-Something V2 -> LeRobotDataset (paper Appendix A, "Training Protocol": a pretraining
source, egocentric-ish hand-object video; curriculum Stage 1, "simple linear motion").

The corpus as distributed::

    20bn-something-something-v2/<id>.webm      one VP9 (or VP8) clip per video, 12 fps, 240 px high
    labels/labels.json                         {"<template without brackets>": "<class index>", ...}
    labels/train.json, labels/validation.json  [{"id", "label", "template", "placeholders"}, ...]

One clip is one episode; its task text is ``label``, the template filled in with the placeholders
("putting a white remote into a cardboard box"). Each frame also stores ``ssv2.template_index`` (the
174-class index, from ``labels.json``: selecting templates is how a curriculum picks linear motions)
and ``source.episode_id`` (the video id). There are no actions. ``test.json`` has no labels and is not
convertible. Motion enrichment: ``--ego_motion=true`` (the camera is hand-held).
"""

from __future__ import annotations

import json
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
from lerobot_ahead.datasets.converters.errors import InvalidSourceError, MissingColumnError, MissingInputError
from lerobot_ahead.datasets.converters.sources import SOURCES
from lerobot_ahead.datasets.converters.video_io import decode_clip, output_fps, resample_positions, resize_rgb

NOMINAL_FPS = 12.0
VIDEO_FOLDER = "20bn-something-something-v2"
ENTRY_FIELDS = ("id", "label", "template")
TEMPLATE_KEY = "ssv2.template_index"


def template_name(template: str) -> str:
    """``labels.json`` keys are the templates without the brackets of ``[something]``."""
    return template.replace("[", "").replace("]", "")


def _first_existing(candidates: list[Path], what: str, flag: str) -> Path:
    for path in candidates:
        if path.exists():
            return path
    tried = ", ".join(str(p) for p in candidates)
    raise MissingInputError(f"Something-Something V2: {what} not found (looked for {tried}). {flag}")


class SSv2Converter(CorpusConverter):
    """Clips of the selected split(s), task text = the filled-in label."""

    info = SOURCES["ssv2"]

    def video_dir(self) -> Path:
        root = Path(self.settings.input)
        return _first_existing(
            [root / VIDEO_FOLDER, root], "the video folder", "Pass --input=<folder holding the <id>.webm clips>."
        )

    def labels_dir(self) -> Path:
        root = Path(self.settings.input)
        candidates = [Path(self.settings.annotations)] if self.settings.annotations else []
        candidates += [root / "labels", root.parent / "labels", root]
        for folder in candidates:
            if (folder / "labels.json").is_file():
                return folder
        tried = ", ".join(str(p / "labels.json") for p in candidates)
        raise MissingInputError(
            f"Something-Something V2: labels.json not found (looked for {tried}). Pass --annotations=<the labels "
            "folder of something-something-v2-labels.zip, holding labels.json, train.json, validation.json>."
        )

    def _entries(self, labels: Path, split: str) -> list[dict[str, Any]]:
        if split == "test":
            raise InvalidSourceError("Something-Something V2: test.json has no labels; use --split=train,validation")
        path = labels / f"{split}.json"
        if not path.is_file():
            raise MissingInputError(f"Something-Something V2: {path} not found (split {split!r}); check --split")
        entries = json.loads(path.read_text())
        for entry in entries:
            missing = [name for name in ENTRY_FIELDS if name not in entry]
            if missing:
                raise MissingColumnError(
                    f"{path}: entry {entry.get('id', '?')} has no field {missing[0]!r} (fields read: "
                    f"{', '.join(ENTRY_FIELDS)}); is this the labels file of Something-Something V2?"
                )
        return entries

    def list_episodes(self) -> list[EpisodeSpec]:
        labels = self.labels_dir()
        classes = {template_name(k): int(v) for k, v in json.loads((labels / "labels.json").read_text()).items()}
        video_dir = self.video_dir()
        episodes = []
        for split in self.settings.splits():
            for entry in self._entries(labels, split):
                index = classes.get(template_name(entry["template"]))
                if index is None:
                    raise MissingColumnError(
                        f"{labels / 'labels.json'} has no class for template {entry['template']!r} (video "
                        f"{entry['id']}): labels.json and {split}.json come from different releases"
                    )
                details = {"path": str(video_dir / f"{entry['id']}.webm"), "template_index": index, "split": split}
                episodes.append(EpisodeSpec(str(entry["id"]), entry["label"], details))
        if episodes and not Path(episodes[0].details["path"]).is_file():
            raise MissingInputError(
                f"Something-Something V2: the clip of video {episodes[0].episode_id} is not at "
                f"{episodes[0].details['path']}. Pass --input=<folder holding the <id>.webm clips>."
            )
        return episodes

    def fps(self) -> int:
        return output_fps(NOMINAL_FPS, self.settings.fps, "Something-Something V2")

    def features(self, first: EpisodeSpec) -> dict[str, dict]:
        if self.settings.image_size == 0:
            raise InvalidSourceError(
                "Something-Something V2 clips differ in width (240 px high); pass --image_size=224 (or another size)"
            )
        size = self.settings.image_size
        return {
            self.settings.camera_key: camera_feature((size, size)),
            TEMPLATE_KEY: int_feature(),
            SOURCE_ID_KEY: string_feature(),
        }

    def iter_frames(self, episode: EpisodeSpec) -> Iterator[dict[str, Any]]:
        frames, clip_fps = decode_clip(Path(episode.details["path"]))
        template = np.array([episode.details["template_index"]], np.int64)
        for position in resample_positions(len(frames), clip_fps, self.fps()):
            yield {
                self.settings.camera_key: resize_rgb(frames[position], self.settings.image_size),
                TEMPLATE_KEY: template,
                SOURCE_ID_KEY: episode.episode_id,
            }

    def provenance(self) -> dict[str, Any]:
        return {"splits": self.settings.splits(), "source_camera": "the clip (hand-held camera)"}
