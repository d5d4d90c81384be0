"""One conversion, source-independent: select episodes, write shards, assemble, publish atomically.

Paper Appendix A, "Training Protocol": each source of the data table becomes one LeRobotDataset v3,
which ``lerobot-ahead-enrich-motion`` then enriches (Phase 1) with ``--ego_motion`` set from the
source (``meta/ahead_source.json`` and the card say which). Steps:

1. list the source's episodes from its annotations and select ``max_episodes`` of them: the first ones,
   or a uniform random sample with ``sample_seed`` (the paper samples ~150K OXE xArm trajectories
   uniformly);
2. write them in shards into the staging folder (:mod:`.shards`: resumable, settings-checked);
3. assemble the shards with LeRobot's ``aggregate_datasets`` (a single shard is moved as it is), add
   ``meta/ahead_source.json`` and the card as ``README.md``;
4. rename the assembled folder to the output root: the output appears complete or not at all.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import random
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lerobot_ahead.datasets.converters.base import CorpusConverter, EpisodeSpec
from lerobot_ahead.datasets.converters.cards import render_card
from lerobot_ahead.datasets.converters.errors import CorpusConversionError, InvalidSourceError, OutputExistsError
from lerobot_ahead.datasets.converters.shards import (
    ON_ERROR_POLICIES,
    ShardJob,
    Staging,
    fingerprint,
    split_ranges,
    write_json_atomic,
    write_shard,
)

METADATA_FILE = "meta/ahead_source.json"


@dataclass
class OutputSettings:
    """Where and how the output is written (the CLI's output-side flags).

    Attributes:
        repo_id: the output's repo id (``push_to_hub`` uses it).
        root: the output folder (default ``$HF_LEROBOT_HOME/<repo_id>``); must not exist.
        max_episodes: convert at most this many of the listed episodes (None: all).
        sample_seed: pick ``max_episodes`` uniformly at random with this seed instead of the first ones.
        episodes_per_shard: episodes per staging shard (the unit a rerun resumes from).
        vcodec: video codec of the output (LeRobot's default AV1 encoder ``libsvtav1``; ``h264`` is faster).
        on_error: an episode that cannot be read: ``fail`` (stop, keep finished shards) or ``skip`` it.
        staging_dir: default ``<root>.staging``, next to the output so that the final rename is atomic.
        keep_staging: keep the staging folder after success.
    """

    repo_id: str = ""
    root: str | None = None
    max_episodes: int | None = None
    sample_seed: int | None = None
    episodes_per_shard: int = 200
    vcodec: str = "libsvtav1"
    on_error: str = "fail"
    staging_dir: str | None = None
    keep_staging: bool = False

    def __post_init__(self) -> None:
        if self.on_error not in ON_ERROR_POLICIES:
            raise ValueError(f"--on_error={self.on_error!r}; use one of {ON_ERROR_POLICIES}")
        if self.episodes_per_shard < 1:
            raise ValueError(f"--episodes_per_shard={self.episodes_per_shard} must be >= 1")
        if self.max_episodes is not None and self.max_episodes < 1:
            raise ValueError(f"--max_episodes={self.max_episodes} must be >= 1 (leave it out for all)")

    def output_root(self) -> Path:
        from lerobot.utils.constants import HF_LEROBOT_HOME

        return Path(self.root) if self.root else Path(HF_LEROBOT_HOME) / self.repo_id

    def staging(self) -> Staging:
        return Staging(Path(self.staging_dir) if self.staging_dir else Path(f"{self.output_root()}.staging"))


def select_episodes(episodes: list[EpisodeSpec], max_episodes: int | None, seed: int | None) -> list[EpisodeSpec]:
    """The first ``max_episodes``, or with ``seed`` a uniform sample of them kept in source order."""
    if max_episodes is None or max_episodes >= len(episodes):
        return list(episodes)
    if seed is None:
        return episodes[:max_episodes]
    chosen = sorted(random.Random(seed).sample(range(len(episodes)), max_episodes))
    return [episodes[i] for i in chosen]


def enrich_command(converter: CorpusConverter, repo_id: str, root: Path) -> str:
    """The Phase 1 command to run next on the output (ego-motion compensation for egocentric sources)."""
    return (
        f"lerobot-ahead-enrich-motion --dataset.repo_id={repo_id} --dataset.root={root} "
        f"--output.root={root}_motion {converter.info.enrich_motion_flags()}"
    )


def _plan(converter: CorpusConverter, output: OutputSettings, episodes: list[EpisodeSpec], job: ShardJob) -> dict:
    settings = {
        "source": converter.info.name,
        **dataclasses.asdict(converter.settings),
        **{
            k: v
            for k, v in dataclasses.asdict(output).items()
            if k not in ("root", "staging_dir", "on_error", "keep_staging")
        },
        "fps_out": job.fps,
    }
    ids = fingerprint([e.episode_id for e in episodes])
    ranges = split_ranges(len(episodes), output.episodes_per_shard)
    return {"fingerprint": fingerprint([settings, ids]), "settings": settings, "episodes": ids, "shards": ranges}


def _write_shards(
    converter: CorpusConverter, staging: Staging, plan: dict, episodes: list, job: ShardJob
) -> list[dict]:
    from tqdm import tqdm

    ranges = plan["shards"]
    done = [i for i in range(len(ranges)) if staging.is_done(i)]
    initial = sum(ranges[i][1] - ranges[i][0] for i in done)
    reports = {i: staging.report(i) for i in done}
    with tqdm(total=len(episodes), initial=initial, unit="episode", desc=f"converting {converter.info.name}") as bar:
        for index, (start, stop) in enumerate(ranges):
            if index not in reports:
                reports[index] = write_shard(staging, index, episodes[start:stop], converter, job, bar)
    return [reports[i] for i in range(len(ranges))]


def _assemble(staging: Staging, reports: list[dict], repo_id: str) -> None:
    from lerobot.datasets.aggregate import aggregate_datasets

    shutil.rmtree(staging.final, ignore_errors=True)
    indices = [r["shard"] for r in reports if r["episodes"]]
    if not indices:
        reasons = [s["reason"] for r in reports for s in r["skipped"]][:3]
        raise CorpusConversionError(f"every selected episode was skipped; first reasons: {reasons}")
    if len(indices) == 1:
        shutil.copytree(staging.shard(indices[0]) / "dataset", staging.final)
        return
    aggregate_datasets(
        repo_ids=[f"{repo_id}_shard{i:05d}" for i in indices],
        aggr_repo_id=repo_id,
        roots=[staging.shard(i) / "dataset" for i in indices],
        aggr_root=staging.final,
    )


def _publish(final: Path, output_root: Path) -> None:
    """Rename ``final`` to ``output_root`` (a copy next to it first if they are on different disks)."""
    output_root.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.replace(final, output_root)
    except OSError:
        incoming = output_root.with_name(f".{output_root.name}.incoming")
        shutil.rmtree(incoming, ignore_errors=True)
        shutil.copytree(final, incoming)
        os.replace(incoming, output_root)


def _metadata(converter, output: OutputSettings, reports: list[dict], listed: int, command: str) -> dict[str, Any]:
    info = converter.info
    root = output.output_root()
    return {
        "repo_id": output.repo_id,
        "source": info.name,
        "title": info.title,
        "egocentric": info.egocentric,
        "ego_motion": info.egocentric,
        "source_factor": info.source_factor,
        "curriculum_stage": info.curriculum_stage,
        "license": info.license,
        "homepage": info.homepage,
        "command": command,
        "enrich_motion_command": enrich_command(converter, output.repo_id, root),
        "settings": dataclasses.asdict(converter.settings),
        "provenance": converter.provenance(),
        "episodes_listed": listed,
        "episodes_written": sum(len(r["episodes"]) for r in reports),
        "frames_written": sum(r["frames"] for r in reports),
        "skipped": [s for r in reports for s in r["skipped"]],
    }


def convert_corpus(converter: CorpusConverter, output: OutputSettings, command: str) -> Path:
    """Run one conversion (module docstring); returns the output folder."""
    output_root = output.output_root()
    if output_root.exists():
        raise OutputExistsError(f"{output_root} already exists; delete it or choose another --output_root")
    listed = converter.list_episodes()
    episodes = select_episodes(listed, output.max_episodes, output.sample_seed)
    if not episodes:
        raise InvalidSourceError(
            f"{converter.info.title}: no episodes in {converter.settings.input} (split {converter.settings.split})"
        )
    converter.prepare(episodes)
    job = ShardJob(
        repo_id=output.repo_id,
        fps=converter.fps(),
        features=converter.features(episodes[0]),
        robot_type=converter.robot_type,
        vcodec=output.vcodec,
        on_error=output.on_error,
        min_frames=converter.settings.min_frames,
    )
    staging = output.staging()
    plan = _plan(converter, output, episodes, job)
    staging.open(plan)
    reports = _write_shards(converter, staging, plan, episodes, job)
    _assemble(staging, reports, output.repo_id)
    metadata = _metadata(converter, output, reports, len(listed), command)
    write_json_atomic(staging.final / METADATA_FILE, metadata)
    (staging.final / "README.md").write_text(render_card(converter.info, staging.final, metadata))
    _publish(staging.final, output_root)
    if not output.keep_staging:
        shutil.rmtree(staging.root, ignore_errors=True)
    logging.info(
        "Wrote %s: %d episodes, %d frames (%d skipped). Next, Phase 1: %s",
        output_root, metadata["episodes_written"], metadata["frames_written"], len(metadata["skipped"]),
        metadata["enrich_motion_command"],
    )  # fmt: skip
    return output_root
