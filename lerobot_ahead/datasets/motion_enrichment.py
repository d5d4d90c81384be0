"""`lerobot-ahead-enrich-motion`: a LeRobotDataset plus per-patch motion features, as a new dataset.

Paper: Appendix A, "Training Protocol", Phase 1 (flow for every frame of the corpus, computed once)
and Section 4.1 / "Motion Estimation Details" (per-patch velocity and acceleration). For every camera
``observation.images.<camera>`` the output holds ``observation.motion.<camera>.velocity`` (px/s) and
``.acceleration`` (px/s^2), flat float32 ``(392,)`` at 224x224 with 16x16 patches, with stats (see
:mod:`.motion_features` for the exact definition and ``docs/motion_features.md`` for the guide)::

    lerobot-ahead-enrich-motion --dataset.repo_id=local/dyn_conveyor --dataset.root=data/dyn_conveyor \\
        --output.root=data/dyn_conveyor_motion --estimator=dis --estimator_params='{preset: fast}'

The run is sharded by episode ranges on datatrove (:mod:`.shard_executors`), resumable (a rerun
skips every finished shard), and atomic: the output folder appears, complete, at the very end, or
not at all. Stages and staging folder: :mod:`.shard_plan`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lerobot_ahead.datasets.motion_errors import (
    EpisodeDecodeError,
    NoVideoFeaturesError,
    OutputExistsError,
    SourceDatasetNotFoundError,
)
from lerobot_ahead.datasets.motion_features import MotionSettings
from lerobot_ahead.datasets.shard_compute import DECODE_ERROR_POLICIES
from lerobot_ahead.datasets.shard_executors import ExecutorConfig, ProgressBar, local_executors, slurm_executors
from lerobot_ahead.datasets.shard_plan import (
    Plan,
    StagingLayout,
    episodes_table,
    split_ranges,
    video_file_groups,
    write_json_atomic,
)


@dataclass
class SourceDatasetConfig:
    """The dataset to enrich: ``repo_id`` (required), a local ``root`` (else the local LeRobot cache
    ``$HF_LEROBOT_HOME/<repo_id>``, else a Hub download), and a Hub ``revision``."""

    repo_id: str = ""
    root: str | None = None
    revision: str | None = None


@dataclass
class OutputDatasetConfig:
    """The new dataset: ``repo_id`` (default ``<source repo_id>_motion``) and ``root`` (default
    ``$HF_LEROBOT_HOME/<repo_id>``). The root must not exist yet."""

    repo_id: str = ""
    root: str | None = None


@dataclass
class EnrichMotionConfig:
    """Attributes:
    dataset: the source dataset; output: the new one.
    estimator: flow estimator (dis: the CPU default; farneback, frame_diff, raft, none).
    estimator_params: its keyword parameters, e.g. ``'{preset: medium}'`` for dis (default ``fast``).
    ego_motion: subtract the dominant homography before pooling (for egocentric sources, Appendix A).
    ego_motion_params: fields of ``EgoMotionCompensation`` (grid_step, ransac_threshold_px, ...).
    image_size / patch_size: the VLA's input side and ViT patch (frames are resized to image_size).
    batch_size: frame pairs per estimator call (RAFT batches them on a GPU).
    on_decode_error: ``fail`` (default: stop, name the episode, write no output) or ``skip`` (leave the
        episode out of the output and list it in its metadata).
    episodes_per_shard: episodes per compute shard (0: about 4 shards per worker).
    tolerance_s: how far a video frame may be from the time LeRobot expects it (LeRobot's default).
    staging_dir: where the shards go (default: ``<output root>.staging``, next to the output so that
        the final rename is atomic); kept after a failure so that a rerun resumes.
    keep_staging: keep the staging folder after success too.
    executor: where the stages run (``--executor.type=local|slurm``, ``--executor.workers``).
    """

    dataset: SourceDatasetConfig = field(default_factory=SourceDatasetConfig)
    output: OutputDatasetConfig = field(default_factory=OutputDatasetConfig)
    estimator: str = "dis"
    estimator_params: dict[str, Any] = field(default_factory=dict)
    ego_motion: bool = False
    ego_motion_params: dict[str, Any] = field(default_factory=dict)
    image_size: int = 224
    patch_size: int = 16
    batch_size: int = 16
    on_decode_error: str = "fail"
    episodes_per_shard: int = 0
    tolerance_s: float = 1e-4
    staging_dir: str | None = None
    keep_staging: bool = False
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)

    def __post_init__(self) -> None:
        if not self.dataset.repo_id:
            raise ValueError("--dataset.repo_id is required, e.g. --dataset.repo_id=lerobot/pusht")
        if self.on_decode_error not in DECODE_ERROR_POLICIES:
            raise ValueError(f"--on_decode_error={self.on_decode_error!r}; use one of {DECODE_ERROR_POLICIES}")
        if self.episodes_per_shard < 0:
            raise ValueError(f"--episodes_per_shard={self.episodes_per_shard} must be >= 0 (0: automatic)")
        self.output.repo_id = self.output.repo_id or f"{self.dataset.repo_id}_motion"

    def motion_settings(self) -> MotionSettings:
        return MotionSettings(
            estimator=self.estimator,
            estimator_params=dict(self.estimator_params),
            ego_motion=self.ego_motion,
            ego_motion_params=dict(self.ego_motion_params),
            image_size=self.image_size,
            patch_size=self.patch_size,
            batch_size=self.batch_size,
        )

    def output_root(self) -> Path:
        from lerobot.utils.constants import HF_LEROBOT_HOME

        return Path(self.output.root) if self.output.root else HF_LEROBOT_HOME / self.output.repo_id

    def staging_layout(self) -> StagingLayout:
        root = Path(self.staging_dir) if self.staging_dir else Path(f"{self.output_root()}.staging")
        return StagingLayout(root)


def load_source(cfg: SourceDatasetConfig) -> Any:
    """The source's ``LeRobotDatasetMetadata``, with its files local; errors say what to pass instead."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.utils.constants import HF_LEROBOT_HOME

    if cfg.root is not None:
        if not (Path(cfg.root) / "meta" / "info.json").is_file():
            raise SourceDatasetNotFoundError(
                f"no LeRobotDataset at --dataset.root={cfg.root} (meta/info.json is missing). Pass the folder that "
                f"holds meta/info.json, or leave --dataset.root out to load --dataset.repo_id={cfg.repo_id} from "
                f"{HF_LEROBOT_HOME} or the Hugging Face Hub."
            )
        return LeRobotDatasetMetadata(cfg.repo_id, root=cfg.root)
    try:  # local cache first, else the Hub; download the videos too, once, before the workers start
        dataset = LeRobotDataset(cfg.repo_id, revision=cfg.revision, download_videos=True)
    except Exception as error:
        raise SourceDatasetNotFoundError(
            f"could not load --dataset.repo_id={cfg.repo_id} from {HF_LEROBOT_HOME / cfg.repo_id} nor from the Hub "
            f"({type(error).__name__}: {error}). Check the repo id (and `hf auth login` for a private dataset), or "
            "pass --dataset.root=<local folder holding meta/info.json>."
        ) from error
    return dataset.meta


def check_has_videos(meta: Any) -> None:
    """Raise :class:`NoVideoFeaturesError` (with the conversion command for image cameras) if needed."""
    if meta.total_episodes == 0:
        raise NoVideoFeaturesError(f"{meta.repo_id} at {meta.root} holds no episodes: there is nothing to enrich")
    if meta.video_keys:
        return
    images = [k for k, ft in meta.features.items() if ft["dtype"] == "image"]
    hint = (
        f" Its cameras {images} are stored as images: convert them with `lerobot-edit-dataset "
        f"--repo_id={meta.repo_id} --operation.type=convert_image_to_video` first."
        if images
        else ""
    )
    raise NoVideoFeaturesError(
        f"{meta.repo_id} has no video features (features: {sorted(meta.features)}); motion features are computed "
        f"from camera videos (`observation.images.<camera>` with dtype video).{hint}"
    )


def source_fingerprint(root: Path) -> str:
    """Hash of ``meta/info.json`` and the names and sizes of the metadata and data files."""
    digest = hashlib.sha1((root / "meta" / "info.json").read_bytes())
    for path in sorted([*root.glob("meta/**/*.parquet"), *root.glob("data/**/*.parquet")]):
        digest.update(f"{path.relative_to(root)}:{path.stat().st_size}".encode())
    return digest.hexdigest()[:16]


def output_features(meta: Any, settings: MotionSettings) -> dict[str, dict]:
    """Source features, then the motion columns, then LeRobot's bookkeeping columns."""
    from lerobot.utils.constants import DEFAULT_FEATURES

    features = {k: v for k, v in meta.features.items() if k not in DEFAULT_FEATURES}
    features.update(settings.feature_specs(meta.video_keys))
    features.update({k: v for k, v in meta.features.items() if k in DEFAULT_FEATURES})
    return features


def make_plan(cfg: EnrichMotionConfig, meta: Any) -> tuple[Plan, Any]:
    """The plan of this run and its episodes table (see :mod:`.shard_plan`)."""
    settings = cfg.motion_settings()
    episodes = episodes_table(meta)
    per_shard = cfg.episodes_per_shard or min(1000, math.ceil(len(episodes) / (4 * cfg.executor.local_workers())))
    root = Path(meta.root).resolve()
    source = {
        "repo_id": meta.repo_id,
        "root": str(root),
        "revision": getattr(meta, "revision", None),
        "fps": meta.fps,
        "robot_type": meta.robot_type,
        "video_keys": list(meta.video_keys),
        "total_episodes": meta.total_episodes,
        "total_frames": meta.total_frames,
        "chunks_size": meta.chunks_size,
        "data_files_size_in_mb": meta.data_files_size_in_mb,
        "video_files_size_in_mb": meta.video_files_size_in_mb,
    }
    settings_hash = hashlib.sha1(f"{settings.fingerprint()}:{cfg.tolerance_s}".encode()).hexdigest()[:16]
    plan = Plan(
        source=source,
        output={"repo_id": cfg.output.repo_id, "root": str(cfg.output_root().resolve())},
        settings=json.loads(json.dumps(settings.__dict__)),
        resolved_settings=settings.resolved(),
        fingerprint={"source": source_fingerprint(root), "settings": settings_hash},
        output_features=output_features(meta, settings),
        shards=split_ranges(len(episodes), per_shard),
        groups=video_file_groups(episodes, list(meta.video_keys)),
        tolerance_s=cfg.tolerance_s,
    )
    return plan, episodes


def prepare(cfg: EnrichMotionConfig) -> tuple[StagingLayout, Plan]:
    """Check the source and the output, then create the staging folder or resume the one there."""
    output_root = cfg.output_root()
    if output_root.exists():
        raise OutputExistsError(f"{output_root} already exists; delete it or choose another --output.root")
    meta = load_source(cfg.dataset)
    check_has_videos(meta)
    layout = cfg.staging_layout()
    plan, episodes = make_plan(cfg, meta)
    if layout.plan.is_file():
        staged = Plan.load(layout)
        plan.check_resumable(staged, layout)
        logging.info("Resuming %s: finished shards and groups are not recomputed", layout.root)
        return layout, staged
    if layout.root.exists() and any(layout.root.iterdir()):
        raise OutputExistsError(
            f"staging folder {layout.root} exists but holds no plan; delete it or pass --staging_dir"
        )
    plan.save(layout, episodes)
    return layout, plan


def _raise_decode_failure(layout: StagingLayout, error: BaseException) -> None:
    failures = sorted(layout.root.glob("failures/*.json"))
    if not failures:
        return
    first = json.loads(failures[0].read_text())
    raise EpisodeDecodeError(
        f"{first['error']}. No output was written; finished shards are kept in {layout.root}. Rerun with "
        "--on_decode_error=skip to leave the episode out, or repair the video and rerun: finished shards are not "
        "recomputed."
    ) from error


def run_local(cfg: EnrichMotionConfig, layout: StagingLayout, plan: Plan, extra: dict) -> tuple[Path, dict]:
    from lerobot_ahead.datasets.shard_merge import METADATA_FILE, merge_shards

    episodes = plan.episodes(layout)
    compute, assemble = local_executors(cfg.executor, layout, plan, cfg.on_decode_error)
    shutil.rmtree(layout.root / "failures", ignore_errors=True)  # a failing shard records itself again
    timings: dict[str, float] = {}
    began = time.perf_counter()
    try:
        with ProgressBar(layout, plan, int(episodes["length"].sum())):
            compute.run()
    except Exception as error:
        _raise_decode_failure(layout, error)
        raise
    timings["compute_s"] = time.perf_counter() - began
    assemble.run()
    timings["assemble_s"] = time.perf_counter() - began - timings["compute_s"]
    output = merge_shards(layout, plan, cfg.on_decode_error, {**extra, "timings_s": timings})
    timings["merge_s"] = time.perf_counter() - began - timings["compute_s"] - timings["assemble_s"]
    timings["total_s"] = time.perf_counter() - began
    metadata_path = output / METADATA_FILE  # add the merge's own time, known only now
    write_json_atomic(metadata_path, {**json.loads(metadata_path.read_text()), "timings_s": timings})
    return output, timings


def enrich_motion(cfg: EnrichMotionConfig, command: str | None = None) -> Path | None:
    """Run the enrichment; returns the output folder (None for a submitted Slurm run).

    ``command``: the command line to record in the metadata and the dataset card.
    """
    layout, plan = prepare(cfg)
    extra = {"command": command, "on_decode_error": cfg.on_decode_error}
    if cfg.executor.type == "slurm":
        *_, merge = slurm_executors(cfg.executor, layout, plan, cfg.on_decode_error, extra)
        merge.run()
        logging.info(
            "Submitted; the output appears at %s when the merge job ends (logs: %s)",
            plan.output["root"],
            layout.root / "logs",
        )
        return None
    output, timings = run_local(cfg, layout, plan, extra)
    metadata = json.loads((output / "meta" / "motion_features.json").read_text())
    for item in metadata["skipped_episodes"]:
        logging.warning("Skipped (not in the output): %s", item["error"])
    frames = sum(layout.read_report(s)["frames"] for s in range(len(plan.shards)))
    logging.info(
        "Wrote %s: %d episodes, %d frames in %.1f s (%.0f frames/s; compute %.1f s, assemble %.1f s, merge %.1f s)",
        output, len(metadata["source_episode_index"]), frames, timings["total_s"], frames / timings["total_s"],
        timings["compute_s"], timings["assemble_s"], timings["merge_s"],
    )  # fmt: skip
    if not cfg.keep_staging:
        shutil.rmtree(layout.root, ignore_errors=True)
    return output


def main() -> None:
    """Console entry point: LeRobot's draccus parser (``--config_path=...yaml`` works too)."""
    from lerobot.configs import parser
    from lerobot.utils.utils import init_logging

    def enrich_main(cfg: EnrichMotionConfig) -> Path | None:
        return enrich_motion(cfg, command=" ".join(["lerobot-ahead-enrich-motion", *sys.argv[1:]]))

    enrich_main.__annotations__["cfg"] = EnrichMotionConfig  # a class, not this module's postponed string
    init_logging()
    parser.wrap()(enrich_main)()


if __name__ == "__main__":
    main()
