"""Sources already in LeRobot format (DROID, Bridge V2, CALVIN ports, the OXE xArm subset) -> one
fixed-camera LeRobotDataset each (paper Appendix A, "Training Protocol": the fixed-camera robot
sources of the data table, source factor 3).

The source is a LeRobotDataset v3: a Hub repo id (downloaded into the LeRobot cache, only the files
of the selected episodes) or a local folder holding ``meta/info.json``. The converter keeps
- the fixed third-person camera (``--camera``, else the first of the catalog's candidates that the
  source has), renamed ``observation.images.<camera_name>`` and resized to ``image_size``; the other
  cameras are left out;
- every non-camera feature as it is (actions, states, per-frame metadata such as DROID's
  ``language_instruction``), and each frame's task text;
- ``source.episode_id``: the source's episode index.

``--fps`` subsamples by an integer stride (keeps every ``k``-th frame with its row); actions that are
velocities or per-step deltas then describe the source's step, not the output's, and the card says so.
A LeRobot v2.x source (e.g. IPEC-COMMUNITY's ports) must first be converted with LeRobot's
``convert_dataset_v21_to_v30``; the error gives the command. RLDS/TFDS originals are not read here:
TensorFlow is not a dependency of this package.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lerobot_ahead.datasets.converters.base import (
    SOURCE_ID_KEY,
    CorpusConverter,
    EpisodeSpec,
    camera_feature,
    string_feature,
)
from lerobot_ahead.datasets.converters.errors import InvalidSourceError, MissingInputError
from lerobot_ahead.datasets.converters.lerobot_meta import SourceMeta, v21_fix
from lerobot_ahead.datasets.converters.sources import SOURCES
from lerobot_ahead.datasets.converters.video_io import iter_segment_frames, resize_rgb

BOOKKEEPING = ("timestamp", "frame_index", "episode_index", "index", "task_index")
SUCCESS_KEY = "is_episode_successful"
TOLERANCE_S = 1e-4


class LeRobotSourceConverter(CorpusConverter):
    """A LeRobot-format source; subclasses only set ``info`` (and DROID its episode filter)."""

    def __init__(self, settings) -> None:
        super().__init__(settings)
        self._meta: SourceMeta | None = None
        self._data_cache: tuple[Path, pd.DataFrame] | None = None

    # ------------------------------------------------------------------ source
    def repo_id(self) -> str:
        if self.settings.input and not self._is_local():
            return self.settings.input
        if self.settings.input:
            return f"local/{Path(self.settings.input).name}"
        known = [r.repo_id for r in self.info.hub_repos if r.status == "known"]
        if not known:
            raise MissingInputError(
                f"{self.info.title}: no default Hub repo; pass --input=<Hub repo id or local LeRobotDataset folder>"
            )
        return known[0]

    def _is_local(self) -> bool:
        path = Path(self.settings.input)
        if (path / "meta" / "info.json").is_file():
            return True
        if path.exists() or self.settings.input.startswith((".", "/")):
            example = self.info.hub_repos[0].repo_id if self.info.hub_repos else "<user>/<name>"
            raise MissingInputError(
                f"{path} is not a LeRobotDataset (no {path / 'meta' / 'info.json'}). Pass --input=<folder holding "
                f"meta/info.json> or a Hub repo id such as {example}."
            )
        return False

    @property
    def meta(self) -> SourceMeta:
        if self._meta is None:
            self._meta = SourceMeta.read(self._root(), self.repo_id())
        return self._meta

    def _root(self, episodes: list[int] | None = None) -> Path:
        """The local folder of the source: ``--input``, or the LeRobot cache after a Hub download (the
        metadata only, or with ``episodes`` also their data and video files)."""
        if self.settings.input and self._is_local():
            return Path(self.settings.input)
        from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
        from lerobot.datasets.utils import BackwardCompatibilityError

        try:
            if episodes is None:
                return Path(LeRobotDatasetMetadata(self.repo_id(), revision=self.settings.revision).root)
            dataset = LeRobotDataset(self.repo_id(), revision=self.settings.revision, episodes=episodes)
            return Path(dataset.root)
        except BackwardCompatibilityError as error:
            raise InvalidSourceError(
                f"{self.repo_id()} is not in LeRobot v3 format. {v21_fix(self.repo_id(), None)}"
            ) from error

    def source_camera(self) -> str:
        """The source's fixed-camera key: ``--camera`` or the first catalog candidate present."""
        video_keys = self.meta.video_keys
        if self.settings.camera:
            if self.settings.camera not in video_keys:
                raise InvalidSourceError(
                    f"--camera={self.settings.camera} is not a video feature of {self.repo_id()} ({video_keys})"
                )
            return self.settings.camera
        for key in self.info.camera_candidates:
            if key in video_keys:
                return key
        raise InvalidSourceError(
            f"{self.repo_id()} has none of the fixed cameras expected for {self.info.title} "
            f"({', '.join(self.info.camera_candidates)}); its video features are {video_keys}. "
            "Pass --camera=<the fixed third-person camera's key> (a wrist camera is no substitute)."
        )

    @property
    def robot_type(self) -> str | None:  # type: ignore[override]
        return self.meta.robot_type

    # ------------------------------------------------------------------ episodes
    def _stride(self) -> int:
        fps = self.meta.fps
        if self.settings.fps is None:
            return 1
        if self.settings.fps <= 0 or fps % self.settings.fps:
            raise InvalidSourceError(
                f"--fps={self.settings.fps}: {self.repo_id()} runs at {fps} fps and is subsampled by an integer "
                f"stride; pass a divisor of {fps} (or leave --fps out)."
            )
        return fps // self.settings.fps

    def fps(self) -> int:
        return self.meta.fps // self._stride()

    def keep_episode(self, episode_index: int) -> bool:
        """Whether a source episode is converted; all are, by default."""
        return True

    def list_episodes(self) -> list[EpisodeSpec]:
        self.source_camera()  # fail now on a source without a fixed camera
        self._stride()
        episodes = []
        for index, tasks in zip(self.meta.episodes["episode_index"], self.meta.episodes["tasks"], strict=True):
            if self.keep_episode(int(index)):
                task = str(tasks[0]) if tasks is not None and len(tasks) else ""
                episodes.append(EpisodeSpec(str(int(index)), task, {"episode_index": int(index)}))
        return episodes

    def prepare(self, episodes: list[EpisodeSpec]) -> None:
        """Download the data and video files of ``episodes`` (Hub sources; a local one is already there)."""
        if not (self.settings.input and self._is_local()):
            self._meta = SourceMeta.read(self._root([e.details["episode_index"] for e in episodes]), self.repo_id())

    # ------------------------------------------------------------------ frames
    def _kept_features(self) -> dict[str, dict]:
        return {
            k: f for k, f in self.meta.features.items() if k not in BOOKKEEPING and f["dtype"] not in ("video", "image")
        }

    def features(self, first: EpisodeSpec) -> dict[str, dict]:
        camera = self.meta.features[self.source_camera()]
        size = self.settings.image_size
        shape = (size, size) if size else tuple(camera["shape"][:2])
        return {
            self.settings.camera_key: camera_feature(shape),
            **self._kept_features(),
            SOURCE_ID_KEY: string_feature(),
        }

    def _episode_rows(self, index: int) -> pd.DataFrame:
        path = self.meta.data_file(index)
        if self._data_cache is None or self._data_cache[0] != path:
            self._data_cache = (path, pd.read_parquet(path))
        table = self._data_cache[1]
        return table[table["episode_index"] == index].sort_values("frame_index")

    def iter_frames(self, episode: EpisodeSpec) -> Iterator[dict[str, Any]]:
        index = episode.details["episode_index"]
        rows = self._episode_rows(index).iloc[:: self._stride()]
        path, start = self.meta.video_file(index, self.source_camera())
        times = start + rows["timestamp"].to_numpy(np.float64)
        kept = self._kept_features()
        frames = iter_segment_frames(path, times, TOLERANCE_S, f"{self.repo_id()} episode {index}")
        for row, rgb in zip(rows.to_dict("records"), frames, strict=False):
            frame = {key: _cast(row[key], ft) for key, ft in kept.items()}
            frame[self.settings.camera_key] = resize_rgb(rgb, self.settings.image_size)
            frame[SOURCE_ID_KEY] = episode.episode_id
            frame["task"] = self.meta.tasks.get(int(row["task_index"]), episode.task)
            yield frame

    def provenance(self) -> dict[str, Any]:
        return {
            "source_repo_id": self.repo_id(),
            "source_root": str(self.meta.root),
            "source_camera": self.source_camera(),
            "source_fps": self.meta.fps,
            "stride": self._stride(),
        }


def _cast(value: Any, feature: dict) -> Any:
    """A parquet cell as LeRobot's ``add_frame`` wants it for ``feature``."""
    if feature["dtype"] == "string":
        return str(value)
    return np.asarray(value, dtype=feature["dtype"]).reshape(feature["shape"])


class DroidConverter(LeRobotSourceConverter):
    """DROID (``lerobot/droid_1.0.1``); keeps successful episodes only unless ``success_only=false``.

    The flag is the per-episode mean of the ``is_episode_successful`` column (constant per episode)."""

    info = SOURCES["droid"]

    def __init__(self, settings) -> None:
        super().__init__(settings)
        self._successful: set[int] | None = None

    def keep_episode(self, episode_index: int) -> bool:
        if not self.settings.success_only:
            return True
        if self._successful is None:
            try:
                flags = self.meta.episode_stat(SUCCESS_KEY)
            except KeyError:
                raise InvalidSourceError(
                    f"{self.repo_id()}: meta/episodes has no stats/{SUCCESS_KEY}/mean (DROID's success flag); pass "
                    "--success_only=false to convert every episode"
                ) from None
            self._successful = {int(i) for i, value in flags.items() if value > 0.5}
        return episode_index in self._successful


class BridgeV2Converter(LeRobotSourceConverter):
    info = SOURCES["bridge_v2"]


class CalvinHubConverter(LeRobotSourceConverter):
    info = SOURCES["calvin"]


class OxeXarmConverter(LeRobotSourceConverter):
    info = SOURCES["oxe_xarm"]
