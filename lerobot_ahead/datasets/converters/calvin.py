"""CALVIN in its own release format -> LeRobotDataset (paper Appendix A, "Training Protocol": simulated
Franka manipulation, a fixed-camera source; curriculum Stage 3).

CALVIN is distributed as NumPy files, no TensorFlow needed (``task_ABC_D``, ``task_D_D``, ...)::

    <task>/training/episode_0000000.npz       one frame each: rgb_static (200x200x3), rgb_gripper, actions,
                                              rel_actions, robot_obs (15), scene_obs (24), depth_*, ...
    <task>/training/lang_annotations/auto_lang_ann.npy
        {"language": {"ann": [str], "task": [str], "emb": ...}, "info": {"indx": [(start, end), ...]}}
    <task>/validation/...                     the same

One language-annotated window (``indx[i]``, both ends included, ~64 frames) is one episode, with task
text ``ann[i]``; the unannotated play data between windows is not converted. Features: the static
camera ``rgb_static`` (fixed, third-person) as ``observation.images.<camera_name>``; ``action`` =
``actions`` (absolute TCP x, y, z [m], Euler x, y, z [rad], gripper -1 close / 1 open);
``action.relative`` = ``rel_actions`` (CALVIN's scaled relative actions); ``observation.state`` =
``robot_obs`` (TCP position 3, TCP Euler angles 3, gripper width 1, 7 joint angles, gripper action 1);
``observation.environment_state`` = ``scene_obs`` (24: sliding door, drawer, button, switch,
lightbulb, green light, then position and Euler angles of the red, blue and pink blocks);
``calvin.frame_id`` (the npz number) and ``source.episode_id`` (``<split>:<window index>``). 30 Hz.

``auto_lang_ann.npy`` is a pickle: only open CALVIN files from the official release.
"""

from __future__ import annotations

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
from lerobot_ahead.datasets.converters.errors import (
    EpisodeReadError,
    InvalidSourceError,
    MissingColumnError,
    MissingInputError,
)
from lerobot_ahead.datasets.converters.sources import SOURCES
from lerobot_ahead.datasets.converters.video_io import resize_rgb

CALVIN_FPS = 30
ANNOTATIONS = Path("lang_annotations") / "auto_lang_ann.npy"
SPLIT_FOLDERS = {"train": "training", "training": "training", "validation": "validation"}
FRAME_KEYS = ("rgb_static", "actions", "rel_actions", "robot_obs", "scene_obs")
ACTION_NAMES = ["tcp_x", "tcp_y", "tcp_z", "tcp_euler_x", "tcp_euler_y", "tcp_euler_z", "gripper"]
STATE_NAMES = [
    "tcp_x", "tcp_y", "tcp_z", "tcp_euler_x", "tcp_euler_y", "tcp_euler_z", "gripper_width",
    *[f"joint_{i}" for i in range(1, 8)], "gripper_action",
]  # fmt: skip
FRAME_ID_KEY = "calvin.frame_id"


def is_calvin_folder(path: Path) -> bool:
    """A CALVIN split folder, or a task folder holding ``training/`` or ``validation/``."""
    return (path / ANNOTATIONS).is_file() or any((path / f / ANNOTATIONS).is_file() for f in ("training", "validation"))


def frame_file(folder: Path, frame_id: int) -> Path:
    return folder / f"episode_{frame_id:07d}.npz"


class CalvinConverter(CorpusConverter):
    """Language-annotated windows of one or more CALVIN splits."""

    info = SOURCES["calvin"]
    robot_type = "franka"

    def split_folder(self, split: str) -> Path:
        root = Path(self.settings.input)
        if split not in SPLIT_FOLDERS:
            raise InvalidSourceError(f"CALVIN: --split={split!r}; use train or validation")
        candidates = [root / SPLIT_FOLDERS[split], root]
        for folder in candidates:
            if (folder / ANNOTATIONS).is_file():
                return folder
        tried = ", ".join(str(f / ANNOTATIONS) for f in candidates)
        raise MissingInputError(
            f"CALVIN: {ANNOTATIONS} not found (looked for {tried}). Pass --input=<a CALVIN task folder such as "
            "task_ABC_D, or one of its training/ validation/ folders>."
        )

    def _windows(self, folder: Path) -> tuple[list[tuple[int, int]], list[str]]:
        path = folder / ANNOTATIONS
        data = np.load(path, allow_pickle=True).item()
        try:
            return [(int(a), int(b)) for a, b in data["info"]["indx"]], [str(t) for t in data["language"]["ann"]]
        except (KeyError, TypeError) as error:
            raise MissingColumnError(
                f"{path} has no {error} entry; CALVIN's annotations hold info.indx and language.ann"
            ) from None

    def list_episodes(self) -> list[EpisodeSpec]:
        episodes = []
        for split in self.settings.splits():
            folder = self.split_folder(split)
            windows, texts = self._windows(folder)
            for index, ((start, end), text) in enumerate(zip(windows, texts, strict=True)):
                details = {"folder": str(folder), "start": start, "end": end}
                episodes.append(EpisodeSpec(f"{split}:{index}", text, details))
        if episodes:
            first = episodes[0].details
            if not frame_file(Path(first["folder"]), first["start"]).is_file():
                raise MissingInputError(
                    f"CALVIN: the frames of window {episodes[0].episode_id} are missing "
                    f"({frame_file(Path(first['folder']), first['start'])}); is the split folder complete?"
                )
        return episodes

    def _stride(self) -> int:
        if self.settings.fps is None:
            return 1
        if self.settings.fps <= 0 or CALVIN_FPS % self.settings.fps:
            raise InvalidSourceError(f"--fps={self.settings.fps}: CALVIN runs at 30 Hz; pass a divisor of 30")
        return CALVIN_FPS // self.settings.fps

    def fps(self) -> int:
        return CALVIN_FPS // self._stride()

    def features(self, first: EpisodeSpec) -> dict[str, dict]:
        size = self.settings.image_size
        vector = {"dtype": "float32"}
        return {
            self.settings.camera_key: camera_feature((size, size) if size else (200, 200)),
            "action": {**vector, "shape": (7,), "names": ACTION_NAMES},
            "action.relative": {**vector, "shape": (7,), "names": ACTION_NAMES},
            "observation.state": {**vector, "shape": (15,), "names": STATE_NAMES},
            "observation.environment_state": {**vector, "shape": (24,), "names": None},
            FRAME_ID_KEY: int_feature(),
            SOURCE_ID_KEY: string_feature(),
        }

    def _load(self, path: Path) -> dict[str, np.ndarray]:
        try:
            with np.load(path) as data:
                return {key: data[key] for key in FRAME_KEYS}
        except FileNotFoundError:
            raise EpisodeReadError(f"CALVIN: frame file {path} is missing") from None
        except KeyError as error:
            raise MissingColumnError(f"CALVIN: {path} has no array {error}; the converter reads {FRAME_KEYS}") from None

    def iter_frames(self, episode: EpisodeSpec) -> Iterator[dict[str, Any]]:
        folder = Path(episode.details["folder"])
        for frame_id in range(episode.details["start"], episode.details["end"] + 1, self._stride()):
            data = self._load(frame_file(folder, frame_id))
            yield {
                self.settings.camera_key: resize_rgb(data["rgb_static"], self.settings.image_size),
                "action": data["actions"].astype(np.float32),
                "action.relative": data["rel_actions"].astype(np.float32),
                "observation.state": data["robot_obs"].astype(np.float32),
                "observation.environment_state": data["scene_obs"].astype(np.float32),
                FRAME_ID_KEY: np.array([frame_id], np.int64),
                SOURCE_ID_KEY: episode.episode_id,
            }

    def provenance(self) -> dict[str, Any]:
        return {"source_format": "CALVIN npz release", "source_camera": "rgb_static", "splits": self.settings.splits()}
