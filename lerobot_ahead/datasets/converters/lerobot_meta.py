"""The metadata of a local LeRobotDataset v3, read directly from its ``meta/`` files.

Used by :mod:`.lerobot_source` (paper Appendix A, the fixed-camera robot sources of the data table)
instead of ``LeRobotDatasetMetadata``, which builds a Hugging Face ``datasets`` table of
``meta/episodes`` with all its per-episode stats columns: ~12 s for a 3-episode sample with DROID's
~30 features, minutes for the real corpus. Here only the columns needed are read with pandas:
episode index, tasks, length, data file, and per camera the video file and its time offset.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow.parquet as pq

from lerobot_ahead.datasets.converters.errors import InvalidSourceError, MissingInputError

EPISODE_COLUMNS = ("episode_index", "tasks", "length", "data/chunk_index", "data/file_index")


def v21_fix(repo_id: str, root: Path | None) -> str:
    """How to turn a LeRobot v2.x dataset into the v3.0 this converter reads."""
    where = f" --root={root}" if root else ""
    return (
        f"Convert it once with `python -m lerobot.scripts.convert_dataset_v21_to_v30 --repo-id={repo_id}{where} "
        "--push-to-hub=false`, then pass --input=<the converted folder>."
    )


@dataclass
class SourceMeta:
    """``info.json``, the needed ``meta/episodes`` columns (indexed by episode) and ``meta/tasks``."""

    root: Path
    info: dict[str, Any]
    episodes: pd.DataFrame
    tasks: dict[int, str]

    @classmethod
    def read(cls, root: Path, repo_id: str) -> SourceMeta:
        info_path = root / "meta" / "info.json"
        if not info_path.is_file():
            raise MissingInputError(f"{root} is not a LeRobotDataset: {info_path} is missing")
        info = json.loads(info_path.read_text())
        version = str(info.get("codebase_version", "?"))
        if not version.startswith("v3"):
            raise InvalidSourceError(
                f"{root} is a LeRobot {version} dataset; this converter reads v3.x. {v21_fix(repo_id, root)}"
            )
        files = sorted((root / "meta" / "episodes").glob("*/*.parquet"))
        if not files:
            raise MissingInputError(f"{root}: no meta/episodes/*/*.parquet; the dataset is incomplete")
        videos = [f"videos/{k}/{c}" for k, f in info["features"].items() if f["dtype"] == "video"
                  for c in ("chunk_index", "file_index", "from_timestamp")]  # fmt: skip
        episodes = pd.concat([pd.read_parquet(f, columns=[*EPISODE_COLUMNS, *videos]) for f in files])
        tasks_table = pd.read_parquet(root / "meta" / "tasks.parquet")
        tasks = {int(i): str(t) for t, i in zip(tasks_table.index, tasks_table["task_index"], strict=True)}
        return cls(root, info, episodes.set_index("episode_index", drop=False).sort_index(), tasks)

    @property
    def fps(self) -> int:
        return int(self.info["fps"])

    @property
    def features(self) -> dict[str, dict]:
        return self.info["features"]

    @property
    def robot_type(self) -> str | None:
        return self.info.get("robot_type")

    @property
    def video_keys(self) -> list[str]:
        return [k for k, f in self.features.items() if f["dtype"] == "video"]

    def data_file(self, episode: int) -> Path:
        row = self.episodes.loc[episode]
        name = self.info["data_path"].format(
            chunk_index=int(row["data/chunk_index"]), file_index=int(row["data/file_index"])
        )
        return self.root / name

    def video_file(self, episode: int, key: str) -> tuple[Path, float]:
        """The video file holding ``episode`` of camera ``key`` and the episode's start time in it."""
        row = self.episodes.loc[episode]
        name = self.info["video_path"].format(
            video_key=key,
            chunk_index=int(row[f"videos/{key}/chunk_index"]),
            file_index=int(row[f"videos/{key}/file_index"]),
        )
        return self.root / name, float(row[f"videos/{key}/from_timestamp"])

    def episode_stat(self, feature: str, stat: str = "mean") -> pd.Series:
        """Per-episode stat of ``feature`` (``stats/<feature>/<stat>`` of ``meta/episodes``), by episode."""
        column = f"stats/{feature}/{stat}"
        files = sorted((self.root / "meta" / "episodes").glob("*/*.parquet"))
        if column not in pq.read_schema(files[0]).names:
            raise KeyError(column)
        table = pd.concat([pd.read_parquet(f, columns=["episode_index", column]) for f in files])
        return pd.Series([float(pd.Series(v).iloc[0]) for v in table[column]], index=table["episode_index"].astype(int))
