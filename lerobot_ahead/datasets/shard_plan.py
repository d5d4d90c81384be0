"""The plan of a motion-enrichment run and the staging folder it lives in.

The run has three stages, each a datatrove pipeline step (see :mod:`.motion_enrichment`):

1. *compute* (parallel, CPU-bound): shard ``k`` decodes the episodes of its episode range, computes
   their motion (Appendix A, Phase 1) and writes a *part*: the motion columns and per-episode stats;
2. *assemble* (parallel, IO-bound): group ``g`` writes a LeRobotDataset of the episodes that share
   source video files: source rows plus motion columns, the source videos hard-linked (never
   re-encoded), per-episode stats for every feature;
3. *merge* (one task): LeRobot's ``aggregate_datasets`` merges the groups; the result is validated
   and moved into place atomically.

Groups are the finest split of the episode list in which no source video file is shared by two
groups, so aggregation copies every video file exactly once. Shards need no such alignment, so
stage 1 runs in parallel however the source packs its videos (one file of every camera for a whole
small dataset is common).

The staging folder holds everything between the stages. Each piece appears under its final name only
when complete (written under a temporary name, then renamed), so a crash never leaves a piece that a
rerun would trust, and a rerun skips every finished piece. ``plan.json`` pins the source dataset and
the motion settings; a rerun with others is refused.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lerobot_ahead.datasets.motion_errors import StagingMismatchError

PLAN_VERSION = 1


def write_json_atomic(path: Path, payload: Any) -> None:
    """Write ``payload`` as JSON to ``path`` via a temporary file and an atomic rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(payload, indent=1, default=_json_default))
    os.replace(tmp, path)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic | np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


@dataclass(frozen=True)
class StagingLayout:
    """Paths inside the staging folder ``root``."""

    root: Path

    @property
    def plan(self) -> Path:
        return self.root / "plan.json"

    @property
    def plan_episodes(self) -> Path:
        return self.root / "plan_episodes.parquet"

    def part(self, shard: int, kind: str) -> Path:
        """``kind``: ``frames`` (parquet), ``stats`` (parquet) or ``report`` (json, written last)."""
        suffix = "json" if kind == "report" else "parquet"
        return self.root / "parts" / f"shard-{shard:05d}.{kind}.{suffix}"

    def progress(self, shard: int) -> Path:
        return self.root / "progress" / f"shard-{shard:05d}.json"

    def failure(self, shard: int) -> Path:
        return self.root / "failures" / f"shard-{shard:05d}.json"

    def group(self, group: int) -> Path:
        return self.root / "groups" / f"group-{group:05d}"

    def group_empty(self, group: int) -> Path:
        """Marker of a finished group all of whose episodes were skipped."""
        return self.root / "groups" / f"group-{group:05d}.empty"

    @property
    def output(self) -> Path:
        return self.root / "output"

    def logs(self, stage: str) -> Path:
        return self.root / "logs" / stage

    def shard_done(self, shard: int) -> bool:
        return all(self.part(shard, kind).is_file() for kind in ("frames", "stats", "report"))

    def read_report(self, shard: int) -> dict:
        return json.loads(self.part(shard, "report").read_text())


def split_ranges(count: int, per_range: int) -> list[tuple[int, int]]:
    """``[0, count)`` cut into consecutive ``[start, stop)`` ranges of at most ``per_range`` items."""
    per_range = max(1, per_range)
    return [(start, min(start + per_range, count)) for start in range(0, count, per_range)]


def video_file_groups(episodes: pd.DataFrame, video_keys: list[str]) -> list[tuple[int, int]]:
    """Cut the episode list (positions) where no video file is shared across the cut.

    A cut before position ``p`` is allowed when every file used by an episode before ``p`` is last
    used before ``p``: then the two sides reference disjoint sets of files, for every camera.
    """
    count = len(episodes)
    last_use: dict[str, int] = {}
    for key in video_keys:
        for position, name in enumerate(episodes[f"videos/{key}/file"]):
            last_use[f"{key}:{name}"] = position
    reach = np.zeros(count, np.int64)  # reach[p]: last position using a file that position p uses
    for key in video_keys:
        files = episodes[f"videos/{key}/file"].to_numpy()
        reach = np.maximum(reach, [last_use[f"{key}:{name}"] for name in files])
    groups, start, furthest = [], 0, -1
    for position in range(count):
        furthest = max(furthest, int(reach[position]))
        if furthest == position:  # nothing up to here reaches past here
            groups.append((start, position + 1))
            start = position + 1
    return groups


def episode_meta_files(root: Path, episodes: np.ndarray) -> list[str]:
    """The ``meta/episodes`` file (relative to ``root``) that holds each of ``episodes``' rows, read from the files.

    Not from the ``meta/episodes/{chunk,file}_index`` columns: ``lerobot-edit-dataset --operation.type=merge``
    (LeRobot 0.6) writes the merged rows into new files but keeps the sources' values in those columns,
    so a merge of sources with several episode files names files that do not exist.
    """
    import pyarrow.parquet as pq

    where: dict[int, str] = {}
    for path in sorted((root / "meta" / "episodes").glob("*/*.parquet")):
        relative = path.relative_to(root).as_posix()
        for index in pq.read_table(path, columns=["episode_index"]).column("episode_index").to_pylist():
            where.setdefault(int(index), relative)
    missing = [int(e) for e in episodes if int(e) not in where]
    if missing:
        raise FileNotFoundError(
            f"{root / 'meta' / 'episodes'} holds no row for episode(s) {missing[:10]}: the dataset's metadata "
            "is incomplete (re-create or re-merge the dataset)"
        )
    return [where[int(e)] for e in episodes]


def episodes_table(source_meta: Any) -> pd.DataFrame:
    """The per-episode facts the workers need, from a ``LeRobotDatasetMetadata``, as a DataFrame."""
    meta = source_meta
    table = meta.episodes.select_columns([c for c in meta.episodes.column_names if not c.startswith("stats/")])
    frame = table.to_pandas()
    columns = {
        "episode_index": frame["episode_index"].astype(np.int64),
        "length": frame["length"].astype(np.int64),
        "data_file": [
            meta.data_path.format(chunk_index=int(c), file_index=int(f))
            for c, f in zip(frame["data/chunk_index"], frame["data/file_index"], strict=True)
        ],
        "meta_file": episode_meta_files(Path(meta.root), frame["episode_index"].to_numpy()),
    }
    for key in meta.video_keys:
        chunks, files = frame[f"videos/{key}/chunk_index"], frame[f"videos/{key}/file_index"]
        columns[f"videos/{key}/file"] = [
            meta.video_path.format(video_key=key, chunk_index=int(c), file_index=int(f))
            for c, f in zip(chunks, files, strict=True)
        ]
        for name in ("chunk_index", "file_index", "from_timestamp", "to_timestamp"):
            columns[f"videos/{key}/{name}"] = frame[f"videos/{key}/{name}"].to_numpy()
    return pd.DataFrame(columns)


@dataclass
class Plan:
    """Everything the stages share, saved as ``plan.json`` (+ the episodes table as parquet)."""

    source: dict[str, Any]  # repo_id, root, fps, robot_type, video_keys, file-size settings, ...
    output: dict[str, Any]  # repo_id, root
    settings: dict[str, Any]  # MotionSettings fields (as given) ...
    resolved_settings: dict[str, Any]  # ... and with every default spelled out
    fingerprint: dict[str, str]  # source and settings hashes: what a resumed run must match
    output_features: dict[str, dict]  # the features of the enriched dataset
    shards: list[tuple[int, int]]  # episode positions [start, stop) of each compute shard
    groups: list[tuple[int, int]]  # episode positions [start, stop) of each assembly group
    tolerance_s: float = 1e-4
    version: int = PLAN_VERSION

    def save(self, layout: StagingLayout, episodes: pd.DataFrame) -> None:
        layout.root.mkdir(parents=True, exist_ok=True)
        tmp = layout.plan_episodes.with_name(layout.plan_episodes.name + ".tmp")
        episodes.to_parquet(tmp, index=False)
        os.replace(tmp, layout.plan_episodes)
        write_json_atomic(layout.plan, self.__dict__)  # written last: its presence means "plan complete"

    @classmethod
    def load(cls, layout: StagingLayout) -> Plan:
        if not layout.plan.is_file():
            raise StagingMismatchError(
                f"{layout.root} holds no plan.json: it is not a motion-enrichment staging folder"
            )
        payload = json.loads(layout.plan.read_text())
        if payload.get("version") != PLAN_VERSION:
            raise StagingMismatchError(
                f"{layout.plan} was written by another version of the pipeline; delete {layout.root} to start over"
            )
        payload["shards"] = [tuple(r) for r in payload["shards"]]
        payload["groups"] = [tuple(r) for r in payload["groups"]]
        for feature in payload["output_features"].values():  # JSON lists -> tuples, as LeRobot's load_info
            feature["shape"] = tuple(feature["shape"])
        return cls(**payload)

    def check_resumable(self, other: Plan, layout: StagingLayout) -> None:
        """Refuse to resume a staging folder made from another source or with other settings."""
        for what in ("source", "settings"):
            if self.fingerprint[what] != other.fingerprint[what]:
                mine, theirs = self.__dict__[what], other.__dict__[what]
                raise StagingMismatchError(
                    f"{layout.root} holds a run of another {what} (staged: {theirs}; requested: {mine}). "
                    f"Rerun with the staged flags to resume it, pass another --staging_dir, or delete {layout.root}."
                )
        if self.output["root"] != other.output["root"]:
            raise StagingMismatchError(
                f"{layout.root} was staged for output {other.output['root']}, not {self.output['root']}; "
                f"pass --output.root={other.output['root']} or delete {layout.root}"
            )

    @property
    def video_keys(self) -> list[str]:
        return list(self.source["video_keys"])

    @property
    def source_root(self) -> Path:
        return Path(self.source["root"])

    def episodes(self, layout: StagingLayout) -> pd.DataFrame:
        return pd.read_parquet(layout.plan_episodes)

    def total_frames(self, episodes: pd.DataFrame, ranges: list[tuple[int, int]]) -> int:
        return int(sum(episodes["length"].iloc[start:stop].sum() for start, stop in ranges))
