"""Stage 2 of the enrichment: one LeRobotDataset v3 per group of episodes that share video files.

Group ``g`` is written with LeRobot's own metadata writer (``LeRobotDatasetMetadata.create``,
``save_episode_tasks``, the episode-metadata writer ``dataset_tools`` uses, ``write_info``,
``write_stats``) so that ``aggregate_datasets`` (stage 3) merges it like any recorded dataset:

- data: the source rows of the group's kept episodes, re-indexed from 0, plus the motion columns
  of stage 1 (joined by episode and frame), in parquet files of at most the source's
  ``data_files_size_in_mb``, one row group per episode (as LeRobot's recorder writes them);
- videos: the source files, hard-linked (a symbolic link across file systems) under their own
  names: never decoded, never re-encoded, so the frames are bit-for-bit the source's. An episode
  that was skipped only leaves an unreferenced segment in a file that other episodes still use;
- per-episode stats: the source's for every source feature, stage 1's for the motion columns,
  recomputed for the re-indexed ``index``, ``episode_index`` and ``task_index`` (aggregation
  shifts them by each group's offset).

A group is written under a temporary name and renamed when complete; a finished group is not
rewritten by a rerun.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from datatrove.pipeline.base import PipelineStep

from lerobot_ahead.datasets.motion_errors import ShardIncompleteError
from lerobot_ahead.datasets.motion_features import motion_episode_stats, motion_keys
from lerobot_ahead.datasets.shard_plan import Plan, StagingLayout

REINDEXED = ("episode_index", "index", "task_index")


def shard_reports(layout: StagingLayout, plan: Plan, start: int, stop: int) -> dict[int, dict]:
    """Reports of the shards overlapping episode positions ``[start, stop)``; raises if one is missing."""
    reports = {}
    for shard, (first, last) in enumerate(plan.shards):
        if first < stop and start < last:
            if not layout.shard_done(shard):
                raise ShardIncompleteError(
                    f"shard {shard} (episodes at positions {first}-{last - 1}) of {layout.root} is not finished: "
                    "run the compute stage first (lerobot-ahead-enrich-motion resumes it)"
                )
            reports[shard] = layout.read_report(shard)
    return reports


def _read_filtered(path: Path, episodes: list[int]) -> pa.Table:
    return pq.read_table(path, filters=[("episode_index", "in", episodes)])


def _split_by_episode(table: pa.Table) -> dict[int, pa.Table]:
    """``{episode_index: its rows}``, each sorted by ``frame_index``."""
    table = table.sort_by([("episode_index", "ascending"), ("frame_index", "ascending")])
    index = table.column("episode_index").to_numpy()
    starts = np.concatenate(([0], np.nonzero(np.diff(index))[0] + 1)) if len(index) else np.zeros(0, int)
    stops = np.append(starts[1:], len(index)).astype(int)
    return {int(index[a]): table.slice(a, b - a) for a, b in zip(starts, stops, strict=True)}


def _stats_from_row(row: dict[str, Any]) -> dict[str, dict[str, np.ndarray]]:
    """LeRobot's flat ``stats/<feature>/<stat>`` columns -> nested numpy stats."""
    stats: dict[str, dict[str, np.ndarray]] = {}
    for column, value in row.items():
        parts = column.split("/")
        if len(parts) == 3 and parts[0] == "stats" and value is not None:
            stats.setdefault(parts[1], {})[parts[2]] = np.asarray(value)
    return stats


def _rows_by_episode(paths: list[Path], episodes: list[int]) -> dict[int, dict[str, Any]]:
    rows = (row for path in paths for row in _read_filtered(path, episodes).to_pylist())
    return {int(row["episode_index"]): row for row in rows}


class _DataWriter:
    """Rolling data parquet files ``data/chunk-c/file-f.parquet``, one row group per episode."""

    def __init__(self, root: Path, data_path: str, schema: pa.Schema, max_mb: float, chunks_size: int) -> None:
        self.root, self.data_path, self.schema = root, data_path, schema
        self.max_bytes, self.chunks_size = max_mb * 1024**2, chunks_size
        self.chunk, self.file, self.bytes = 0, 0, 0
        self.writer: pq.ParquetWriter | None = None

    def add(self, table: pa.Table) -> tuple[int, int]:
        """Append one episode; returns the ``(chunk_index, file_index)`` it went to."""
        if self.writer is not None and self.bytes + table.nbytes > self.max_bytes:
            self.writer.close()
            self.writer, self.bytes = None, 0
            self.file += 1
            if self.file == self.chunks_size:
                self.chunk, self.file = self.chunk + 1, 0
        if self.writer is None:
            path = self.root / self.data_path.format(chunk_index=self.chunk, file_index=self.file)
            path.parent.mkdir(parents=True, exist_ok=True)
            self.writer = pq.ParquetWriter(path, self.schema, compression="snappy", use_dictionary=True)
        self.writer.write_table(table)
        self.bytes += table.nbytes
        return self.chunk, self.file

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


EPISODES_PER_BATCH = 64  # episodes whose rows are in memory at once (a group can be a whole dataset)


class _GroupSources:
    """The source rows, source episode metadata and stage-1 parts of a batch of kept episodes.

    Reads are filtered by episode; both LeRobot's files and the parts have one row group per episode,
    so parquet's row-group statistics let pyarrow skip the rest of each file.
    """

    def __init__(self, layout: StagingLayout, plan: Plan, batch: pd.DataFrame) -> None:
        indices = [int(i) for i in batch["episode_index"]]
        positions = set(batch.index)  # positions in the plan's episode table
        shards = [s for s, (a, b) in enumerate(plan.shards) if any(a <= p < b for p in positions)]
        root = plan.source_root
        self.data = {}
        for data_file in dict.fromkeys(batch["data_file"]):
            self.data.update(_split_by_episode(_read_filtered(root / data_file, indices)))
        self.motion = {}
        for shard in shards:
            self.motion.update(_split_by_episode(_read_filtered(layout.part(shard, "frames"), indices)))
        # pyarrow's to_pylist gives nested Python lists (pandas would give nested object arrays)
        self.motion_stats = _rows_by_episode([layout.part(shard, "stats") for shard in shards], indices)
        self.meta = _rows_by_episode([root / f for f in dict.fromkeys(batch["meta_file"])], indices)


def _source_task_names(plan: Plan) -> dict[int, str]:
    tasks = pd.read_parquet(plan.source_root / "meta" / "tasks.parquet")
    return {int(i): str(name) for name, i in zip(tasks.index, tasks["task_index"], strict=True)}


def _episode_table(
    sources: _GroupSources, index: int, keys: list[str], new_index: int, first_row: int, task_map: dict[int, int]
) -> pa.Table:
    table, motion = sources.data[index], sources.motion[index]
    if motion.num_rows != table.num_rows:
        raise ShardIncompleteError(
            f"episode {index}: {table.num_rows} source rows but {motion.num_rows} rows of motion features"
        )
    tasks = [task_map[t] for t in table.column("task_index").to_pylist()]
    replacements = {
        "episode_index": pa.array(np.full(table.num_rows, new_index), pa.int64()),
        "index": pa.array(np.arange(first_row, first_row + table.num_rows), pa.int64()),
        "task_index": pa.array(tasks, pa.int64()),
    }
    for name, column in replacements.items():
        table = table.set_column(table.schema.get_field_index(name), name, column)
    for key in keys:
        table = table.append_column(key, motion.column(key))
    return table


def _episode_stats(sources: _GroupSources, index: int, table: pa.Table) -> dict[str, dict[str, np.ndarray]]:
    stats = _stats_from_row(sources.meta[index])
    stats.update(_stats_from_row(sources.motion_stats[index]))
    for name in REINDEXED:  # the source's describe the source's numbering
        stats[name] = motion_episode_stats(table.column(name).to_numpy()[:, None])
    return stats


def _link_videos(plan: Plan, kept: pd.DataFrame, root: Path) -> None:
    for video_key in plan.video_keys:
        for relative in dict.fromkeys(kept[f"videos/{video_key}/file"]):
            target = root / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                os.link(plan.source_root / relative, target)
            except OSError:  # another file system: aggregation copies through the link
                target.symlink_to((plan.source_root / relative).resolve())


def _write_batch(
    meta: Any, writer: _DataWriter, plan: Plan, batch: pd.DataFrame, sources: _GroupSources
) -> list[dict[str, dict[str, np.ndarray]]]:
    """Append the episodes of ``batch`` (data rows, then episode metadata); returns their stats.

    Episode metadata goes through ``LeRobotDatasetMetadata._save_episode_metadata``, as LeRobot's own
    ``dataset_tools`` write it: the public ``save_episode`` also rewrites ``info.json`` and the whole
    ``stats.json`` after every episode, 0.1-0.2 s each with the 392-wide motion stats, which would
    make a group of 100k episodes take hours. The caller writes both once, at the end.
    """
    from lerobot.utils.utils import flatten_dict

    keys = [key for video_key in plan.video_keys for key in motion_keys(video_key)]
    task_names = _source_task_names(plan)
    batch_stats = []
    for episode in batch.to_dict("records"):
        index, new_index = int(episode["episode_index"]), meta.info.total_episodes
        tasks = list(sources.meta[index]["tasks"])
        meta.save_episode_tasks(tasks)
        task_map = {i: meta.get_task_index(name) for i, name in task_names.items() if name in tasks}
        table = _episode_table(sources, index, keys, new_index, meta.info.total_frames, task_map)
        chunk, file = writer.add(table.select(writer.schema.names).cast(writer.schema))
        videos = {
            f"videos/{video_key}/{name}": np.asarray(episode[f"videos/{video_key}/{name}"]).item()
            for video_key in plan.video_keys
            for name in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")
        }
        stats = _episode_stats(sources, index, table)
        episode_dict = {"episode_index": new_index, "tasks": tasks, "length": table.num_rows}
        episode_dict.update({"data/chunk_index": chunk, "data/file_index": file, **videos})
        meta._save_episode_metadata({**episode_dict, **flatten_dict({"stats": stats})})
        meta.info.total_episodes += 1
        meta.info.total_frames += table.num_rows
        batch_stats.append(stats)
    return batch_stats


def write_group_dataset(layout: StagingLayout, plan: Plan, group: int, kept: pd.DataFrame) -> None:
    """Write group ``group`` (its kept episodes ``kept``, rows of the plan) to a temporary folder."""
    from lerobot.datasets.compute_stats import aggregate_stats
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.feature_utils import get_hf_features_from_features
    from lerobot.datasets.io_utils import write_info, write_stats

    src = plan.source
    root = layout.group(group).with_name(layout.group(group).name + ".tmp")
    shutil.rmtree(root, ignore_errors=True)
    meta = LeRobotDatasetMetadata.create(
        repo_id=f"{plan.output['repo_id']}_group{group:05d}",
        fps=src["fps"],
        features=plan.output_features,
        robot_type=src["robot_type"],
        root=root,
        use_videos=True,
        chunks_size=src["chunks_size"],
        data_files_size_in_mb=src["data_files_size_in_mb"],
        video_files_size_in_mb=src["video_files_size_in_mb"],
    )
    schema = get_hf_features_from_features(meta.features).arrow_schema
    writer = _DataWriter(root, meta.data_path, schema, src["data_files_size_in_mb"], src["chunks_size"])
    stats: list[dict] = []  # the running aggregate, then one batch of episode stats
    for start in range(0, len(kept), EPISODES_PER_BATCH):
        batch = kept.iloc[start : start + EPISODES_PER_BATCH]
        stats = [aggregate_stats(stats + _write_batch(meta, writer, plan, batch, _GroupSources(layout, plan, batch)))]
    writer.close()
    meta.finalize()
    meta.info.total_tasks = len(meta.tasks)
    meta.info.splits = {"train": f"0:{meta.info.total_episodes}"}
    write_info(meta.info, root)
    write_stats(stats[0], root)
    _link_videos(plan, kept, root)


def assemble_group(layout: StagingLayout, plan: Plan, group: int) -> Path | None:
    """Write group ``group`` unless finished; returns its folder, or None if all its episodes were skipped."""
    final = layout.group(group)
    if final.is_dir():
        return final
    if layout.group_empty(group).exists():
        return None
    start, stop = plan.groups[group]
    reports = shard_reports(layout, plan, start, stop)
    skipped = {item["episode_index"] for report in reports.values() for item in report["skipped"]}
    episodes = plan.episodes(layout).iloc[start:stop]
    kept = episodes[~episodes["episode_index"].isin(skipped)]
    if kept.empty:
        layout.group_empty(group).parent.mkdir(parents=True, exist_ok=True)
        layout.group_empty(group).touch()
        return None
    write_group_dataset(layout, plan, group, kept)
    os.replace(final.with_name(final.name + ".tmp"), final)
    return final


class AssembleGroupsStep(PipelineStep):
    """datatrove step of stage 2: task ``rank`` writes groups ``rank, rank + world_size, ...``."""

    name = "motion features (assemble)"
    type = "AHEAD"

    def __init__(self, staging_dir: str) -> None:
        super().__init__()
        self.staging_dir = str(staging_dir)

    def run(self, data: Any = None, rank: int = 0, world_size: int = 1) -> None:
        layout = StagingLayout(Path(self.staging_dir))
        plan = Plan.load(layout)
        for group in range(rank, len(plan.groups), world_size):
            with self.track_time(unit="group"):
                assemble_group(layout, plan, group)
            self.stat_update("groups", unit="task")
