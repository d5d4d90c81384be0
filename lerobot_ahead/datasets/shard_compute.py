"""Stage 1 of the enrichment: the motion features of one shard (an episode range), in parallel.

Paper Appendix A, "Training Protocol", Phase 1 (one-time encoding: flow for every frame of the
corpus) with the features of Section 4.1 / "Motion Estimation Details". Shard ``k`` decodes each of
its episodes camera by camera (:mod:`.motion_video`), streams the frames through the flow
estimator, pooling and finite differencing (:func:`.motion_features.stream_patch_motion`) and
writes three files into the staging folder, the report last, so that its presence means "done":

- ``parts/shard-k.frames.parquet``: ``episode_index``, ``frame_index`` and the motion columns;
- ``parts/shard-k.stats.parquet``: per-episode stats of the motion columns (LeRobot's layout);
- ``parts/shard-k.report.json``: episodes done and skipped (with the reason), frames, seconds.

An episode whose video cannot be decoded is skipped and listed in the report
(``on_decode_error="skip"``), or recorded in ``failures/shard-k.json`` and raised
(``"fail"``), which leaves the shard unfinished and every other finished shard intact.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from datatrove.pipeline.base import PipelineStep
from datatrove.utils.logging import logger

from lerobot_ahead.datasets.motion_errors import EpisodeDecodeError
from lerobot_ahead.datasets.motion_features import (
    MotionSettings,
    motion_episode_stats,
    motion_keys,
    stream_patch_motion,
)
from lerobot_ahead.datasets.motion_video import VideoSegment, iter_segment_frames
from lerobot_ahead.datasets.shard_plan import Plan, StagingLayout, write_json_atomic

DECODE_ERROR_POLICIES = ("skip", "fail")


def episode_timestamps(source_root: Path, episodes: pd.DataFrame) -> dict[int, np.ndarray]:
    """``{episode_index: (T,) timestamps}`` in frame order, read from the source's data files."""
    wanted = [int(i) for i in episodes["episode_index"]]
    result: dict[int, np.ndarray] = {}
    for data_file in dict.fromkeys(episodes["data_file"]):
        table = pq.read_table(
            source_root / data_file,
            columns=["episode_index", "frame_index", "timestamp"],
            filters=[("episode_index", "in", wanted)],
        ).to_pandas()
        for index, rows in table.groupby("episode_index"):
            result[int(index)] = rows.sort_values("frame_index")["timestamp"].to_numpy(np.float64)
    return result


class _PartWriter:
    """Writes a shard's frames parquet (one row group per episode) and stats parquet."""

    def __init__(self, layout: StagingLayout, shard: int, keys: list[str], feature_size: int) -> None:
        self.layout, self.shard, self.keys = layout, shard, keys
        fields = [pa.field("episode_index", pa.int64()), pa.field("frame_index", pa.int64())]
        fields += [pa.field(key, pa.list_(pa.float32(), feature_size)) for key in keys]
        self.schema = pa.schema(fields)
        self.frames_tmp = layout.part(shard, "frames").with_suffix(".tmp")
        self.frames_tmp.parent.mkdir(parents=True, exist_ok=True)
        self.writer = pq.ParquetWriter(self.frames_tmp, self.schema, compression="snappy")
        self.stats_rows: list[dict[str, Any]] = []

    def add(self, episode_index: int, motion: dict[str, np.ndarray]) -> None:
        length = len(next(iter(motion.values())))
        columns = [pa.array(np.full(length, episode_index), pa.int64()), pa.array(np.arange(length), pa.int64())]
        for key in self.keys:
            flat = np.ascontiguousarray(motion[key], np.float32)  # (T, N*2)
            columns.append(pa.FixedSizeListArray.from_arrays(pa.array(flat.reshape(-1)), flat.shape[1]))
        self.writer.write_table(pa.Table.from_arrays(columns, schema=self.schema))
        row: dict[str, Any] = {"episode_index": episode_index}
        for key in self.keys:
            for stat, value in motion_episode_stats(motion[key]).items():
                row[f"stats/{key}/{stat}"] = value.tolist()
        self.stats_rows.append(row)

    def close(self) -> None:
        """Move both parquet files to their final names (the report is the caller's, written last)."""
        self.writer.close()
        stats = pd.DataFrame(self.stats_rows, columns=self._stats_columns())
        stats_tmp = self.layout.part(self.shard, "stats").with_suffix(".tmp")
        stats.to_parquet(stats_tmp, index=False)
        self.frames_tmp.replace(self.layout.part(self.shard, "frames"))
        stats_tmp.replace(self.layout.part(self.shard, "stats"))

    def abort(self) -> None:
        self.writer.close()
        self.frames_tmp.unlink(missing_ok=True)

    def _stats_columns(self) -> list[str]:
        names = ["min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"]
        return ["episode_index"] + [f"stats/{key}/{stat}" for key in self.keys for stat in names]


def episode_motion(
    episode: dict[str, Any],
    timestamps: np.ndarray,
    plan: Plan,
    settings: MotionSettings,
    estimators: tuple[Any, Any],
    decoder_threads: int = 1,
) -> dict[str, np.ndarray]:
    """``{motion key: (T, N*2) float32}`` for every camera of one episode (a plan row)."""
    estimator, ego = estimators
    fps = float(plan.source["fps"])
    motion = {}
    for video_key in plan.video_keys:
        from_ts = float(episode[f"videos/{video_key}/from_timestamp"])
        segment = VideoSegment(
            episode_index=int(episode["episode_index"]),
            video_key=video_key,
            path=plan.source_root / episode[f"videos/{video_key}/file"],
            from_timestamp=from_ts,
            to_timestamp=float(episode[f"videos/{video_key}/to_timestamp"]),
            frame_times=from_ts + timestamps,
        )
        frames = iter_segment_frames(segment, settings.image_size, plan.tolerance_s, decoder_threads)
        velocity, acceleration = stream_patch_motion(
            frames, estimator, fps, settings.patch_size, ego, settings.batch_size
        )  # (T, N, 2) each
        velocity_key, acceleration_key = motion_keys(video_key)
        motion[velocity_key] = velocity.reshape(len(velocity), -1)  # (T, N*2) px/s
        motion[acceleration_key] = acceleration.reshape(len(acceleration), -1)  # (T, N*2) px/s^2
    return motion


def _clear_partial(layout: StagingLayout, shard: int) -> None:
    for kind in ("frames", "stats", "report"):
        for path in (layout.part(shard, kind), layout.part(shard, kind).with_suffix(".tmp")):
            path.unlink(missing_ok=True)
    layout.progress(shard).unlink(missing_ok=True)


def compute_shard(
    layout: StagingLayout, plan: Plan, shard: int, on_decode_error: str = "fail", decoder_threads: int = 1
) -> dict[str, Any]:
    """Compute and write shard ``shard``; returns its report. A finished shard is not recomputed."""
    if layout.shard_done(shard):
        return layout.read_report(shard)
    _clear_partial(layout, shard)
    start, stop = plan.shards[shard]
    episodes = plan.episodes(layout).iloc[start:stop]
    settings = MotionSettings(**plan.settings)
    estimators = (settings.build_estimator(), settings.build_ego_motion())
    timestamps = episode_timestamps(plan.source_root, episodes)
    keys = [key for video_key in plan.video_keys for key in motion_keys(video_key)]
    writer = _PartWriter(layout, shard, keys, settings.feature_size)
    report: dict[str, Any] = {"shard": shard, "episodes": [start, stop], "done": [], "skipped": [], "frames": 0}
    began = time.perf_counter()
    try:
        for episode in episodes.to_dict("records"):
            index = int(episode["episode_index"])
            try:
                motion = episode_motion(
                    episode, timestamps.get(index, np.zeros(0)), plan, settings, estimators, decoder_threads
                )
            except EpisodeDecodeError as error:
                if on_decode_error == "fail":
                    write_json_atomic(layout.failure(shard), {"episode_index": index, "error": str(error)})
                    raise
                logger.warning(f"skipping {error}")
                report["skipped"].append({"episode_index": index, "error": str(error)})
                continue
            writer.add(index, motion)
            report["done"].append(index)
            report["frames"] += int(episode["length"])
            write_json_atomic(layout.progress(shard), {"frames": report["frames"]})
    except BaseException:
        writer.abort()
        raise
    writer.close()
    report["seconds"] = time.perf_counter() - began
    report["flow_pairs"] = (report["frames"] - len(report["done"])) * len(plan.video_keys)
    write_json_atomic(layout.part(shard, "report"), report)  # last: the shard is now finished
    layout.failure(shard).unlink(missing_ok=True)
    return report


class MotionShardStep(PipelineStep):
    """datatrove step of stage 1: task ``rank`` computes shards ``rank, rank + world_size, ...``.

    Run it with as many tasks as the plan has shards (one shard per task, the finest resume unit).
    """

    name = "motion features (compute)"
    type = "AHEAD"

    def __init__(self, staging_dir: str, on_decode_error: str = "fail", decoder_threads: int = 1) -> None:
        super().__init__()
        if on_decode_error not in DECODE_ERROR_POLICIES:
            raise ValueError(f"on_decode_error={on_decode_error!r}; use one of {DECODE_ERROR_POLICIES}")
        self.staging_dir = str(staging_dir)
        self.on_decode_error = on_decode_error
        self.decoder_threads = decoder_threads

    def run(self, data: Any = None, rank: int = 0, world_size: int = 1) -> None:
        layout = StagingLayout(Path(self.staging_dir))
        plan = Plan.load(layout)
        for shard in range(rank, len(plan.shards), world_size):
            with self.track_time(unit="shard"):
                report = compute_shard(layout, plan, shard, self.on_decode_error, self.decoder_threads)
            self.stat_update("frames", value=report["frames"], unit="shard")
            self.stat_update("skipped_episodes", value=len(report["skipped"]), unit="shard")
