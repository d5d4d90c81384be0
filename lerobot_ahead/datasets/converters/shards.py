"""Staging folder and shards of a conversion: resumable, and never a half-written output.

Paper Appendix A, "Training Protocol": the pretraining corpus is ~656K sequences, converted once; a
run of that size gets interrupted. The selected episodes are cut into shards of consecutive episodes;
each shard is written as its own complete LeRobotDataset (finalized) in ``<staging>/shards/``, first
under ``shard-NNNNN.tmp`` and renamed to ``shard-NNNNN`` once its ``report.json`` is written: the
rename marks it done. A rerun with the same settings skips finished shards and rewrites unfinished
ones; ``plan.json`` holds the settings' fingerprint, and a rerun with other settings is refused.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_ahead.datasets.converters.base import CorpusConverter, EpisodeSpec
from lerobot_ahead.datasets.converters.errors import (
    CorpusConversionError,
    EpisodeReadError,
    MissingInputError,
    StagingMismatchError,
)

ON_ERROR_POLICIES = ("fail", "skip")


def write_json_atomic(path: Path, data: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str))
    os.replace(tmp, path)


def fingerprint(data: Any) -> str:
    return hashlib.sha1(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Staging:
    """The staging folder's layout (``<output root>.staging`` by default, next to the output)."""

    root: Path

    @property
    def plan(self) -> Path:
        return self.root / "plan.json"

    @property
    def final(self) -> Path:
        return self.root / "final"

    def shard(self, index: int) -> Path:
        return self.root / "shards" / f"shard-{index:05d}"

    def is_done(self, index: int) -> bool:
        return (self.shard(index) / "report.json").is_file()

    def report(self, index: int) -> dict[str, Any]:
        return json.loads((self.shard(index) / "report.json").read_text())

    def open(self, plan: dict[str, Any]) -> None:
        """Create the staging folder for ``plan``, or check that the one there holds the same plan."""
        if self.plan.is_file():
            staged = json.loads(self.plan.read_text())
            if staged["fingerprint"] != plan["fingerprint"]:
                changed = sorted(k for k in plan["settings"] if plan["settings"][k] != staged["settings"].get(k))
                what = ", ".join(changed) if changed else "the selected episodes"
                raise StagingMismatchError(
                    f"{self.root} holds an interrupted conversion with other settings (changed: {what}); rerun "
                    f"with the same flags to resume, or delete {self.root} to start over"
                )
            logging.info(
                "Resuming %s: %d finished shards are kept",
                self.root,
                sum(map(self.is_done, range(len(plan["shards"])))),
            )
            return
        if self.root.exists() and any(self.root.iterdir()):
            raise StagingMismatchError(f"{self.root} exists but holds no plan.json; delete it or pass --staging_dir")
        (self.root / "shards").mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.plan, plan)
        shutil.rmtree(self.final, ignore_errors=True)


def split_ranges(count: int, per_shard: int) -> list[tuple[int, int]]:
    """``[start, stop)`` ranges of at most ``per_shard`` episodes covering ``count``."""
    return [(start, min(start + per_shard, count)) for start in range(0, count, per_shard)]


def _check_camera(frame: dict[str, Any], features: dict[str, dict], episode: EpisodeSpec) -> None:
    for key, feature in features.items():
        if feature["dtype"] == "video" and tuple(np.shape(frame[key])) != tuple(feature["shape"]):
            raise EpisodeReadError(
                f"episode {episode.episode_id}: frames of {key} are {np.shape(frame[key])}, the dataset's are "
                f"{tuple(feature['shape'])} (its first episode's size); pass --image_size=224 to resize all frames"
            )


def write_episode(dataset: Any, converter: CorpusConverter, episode: EpisodeSpec, features: dict) -> int:
    """Add one episode's frames to ``dataset``'s buffer; returns the number of frames (not saved yet)."""
    count = 0
    for frame in converter.iter_frames(episode):
        if count == 0:
            _check_camera(frame, features, episode)
        frame["task"] = frame.pop("task", episode.task)
        dataset.add_frame(frame)
        count += 1
    return count


@dataclass
class ShardJob:
    """What :func:`write_shard` needs besides the converter: output description and policies."""

    repo_id: str
    fps: int
    features: dict[str, dict]
    robot_type: str | None
    vcodec: str
    on_error: str
    min_frames: int


def _create_dataset(job: ShardJob, root: Path, index: int) -> Any:
    from lerobot.configs.video import RGBEncoderConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset.create(
        repo_id=f"{job.repo_id}_shard{index:05d}",
        fps=job.fps,
        features=job.features,
        root=root,
        robot_type=job.robot_type,
        use_videos=True,
        streaming_encoding=True,
        rgb_encoder=RGBEncoderConfig(vcodec=job.vcodec),
    )


def write_shard(
    staging: Staging, index: int, episodes: list[EpisodeSpec], converter: CorpusConverter, job: ShardJob, progress: Any
) -> dict[str, Any]:
    """Write shard ``index`` (its ``episodes``) and mark it done; returns its report."""
    done = staging.shard(index)
    tmp = done.with_name(f"{done.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    dataset = _create_dataset(job, tmp / "dataset", index)
    written, skipped, frames = [], [], 0
    try:
        for episode in episodes:
            count, reason = _try_episode(dataset, converter, episode, job)
            if reason is None:
                dataset.save_episode()
                written.append(episode.episode_id)
                frames += count
            else:
                dataset.clear_episode_buffer()
                skipped.append({"episode_id": episode.episode_id, "reason": reason})
            progress.update(1)
    finally:
        dataset.finalize()
    if not written:
        shutil.rmtree(tmp / "dataset")
    report = {"shard": index, "episodes": written, "skipped": skipped, "frames": frames}
    write_json_atomic(tmp / "report.json", report)
    shutil.rmtree(done, ignore_errors=True)
    os.replace(tmp, done)
    return report


def _try_episode(
    dataset: Any, converter: CorpusConverter, episode: EpisodeSpec, job: ShardJob
) -> tuple[int, str | None]:
    """``(frames, None)`` for an episode to keep, ``(0, reason)`` for one to skip; raises under ``fail``."""
    try:
        count = write_episode(dataset, converter, episode, job.features)
    except CorpusConversionError as error:
        if job.on_error == "fail" or not isinstance(error, EpisodeReadError | MissingInputError):
            dataset.clear_episode_buffer()
            raise
        return 0, str(error)
    if count < job.min_frames:
        return 0, f"{count} frames at {job.fps} fps, fewer than --min_frames={job.min_frames}"
    return count, None
