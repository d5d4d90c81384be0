"""Stage 3 of the enrichment: merge the groups with LeRobot's ``aggregate_datasets``, record how the
motion features were made, check the result and move it into place in one rename.

The merged dataset is built in ``<staging>/output`` and only renamed to the output folder once it
is complete and its metadata checks out, so the output folder either does not exist or holds a
finished dataset; never a half-written one. Aggregation computes the dataset stats from the
groups' stats (``aggregate_stats``: exact mean, std, min and max; count-weighted quantiles), so the
motion columns have stats like every other feature.

``meta/motion_features.json`` and the dataset card (``README.md``) say which estimator, with which
parameters, produced the features, their units and layout, and which episodes were left out.
"""

from __future__ import annotations

import datetime
import json
import os
import shutil
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
from datatrove.pipeline.base import PipelineStep

from lerobot_ahead.datasets.motion_errors import EpisodeDecodeError, OutputExistsError, ShardIncompleteError
from lerobot_ahead.datasets.motion_features import MOTION_METADATA_FILE, motion_keys
from lerobot_ahead.datasets.shard_plan import Plan, StagingLayout, write_json_atomic

METADATA_FILE = MOTION_METADATA_FILE


def collect_reports(layout: StagingLayout, plan: Plan) -> list[dict]:
    """Every shard's report; :class:`ShardIncompleteError` naming the first unfinished shard."""
    missing = [shard for shard in range(len(plan.shards)) if not layout.shard_done(shard)]
    if missing:
        raise ShardIncompleteError(
            f"{len(missing)} of {len(plan.shards)} shards of {layout.root} are not finished (first: shard "
            f"{missing[0]}); run the compute stage again, it resumes"
        )
    return [layout.read_report(shard) for shard in range(len(plan.shards))]


def motion_metadata(plan: Plan, reports: list[dict], extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The content of ``meta/motion_features.json``."""
    settings, fps = plan.resolved_settings, float(plan.source["fps"])
    size, patch = settings["image_size"], settings["patch_size"]
    rows = size // patch
    skipped = sorted((item for r in reports for item in r["skipped"]), key=lambda item: item["episode_index"])
    kept = sorted(index for r in reports for index in r["done"])
    features = {}
    for video_key in plan.video_keys:
        velocity, acceleration = motion_keys(video_key)
        features[video_key] = {"velocity": velocity, "acceleration": acceleration}
    return {
        "paper": "AHEAD, Section 4.1 and Appendix A (Motion Estimation Details; Training Protocol, Phase 1)",
        "features": features,
        "layout": f"flat float32 ({rows * rows * 2},): {rows}x{rows} patches row-major, (x, y) per patch; "
        f"reshape to ({rows * rows}, 2). x right, y down.",
        "grid_shape": [rows, rows],
        "image_size": size,
        "patch_size": patch,
        "resize": f"frames of another size are resized to {size}x{size} before the flow (OpenCV INTER_AREA "
        "when shrinking, INTER_LINEAR when enlarging; aspect ratio not kept); pixels are pixels of that image",
        "units": {"velocity": "px/s", "acceleration": "px/s^2", "fps": fps, "dt_s": 1.0 / fps},
        "definition": "V_t = AvgPool_16x16(flow(frame t-1 -> frame t)) * fps; A_t = (V_t - V_{t-1}) * fps. "
        "Frame 0: V = A = 0; frame 1: A = 0 (velocity valid from frame_index 1, acceleration from 2).",
        "estimator": {"name": settings["estimator"], "params": settings["estimator_params"]},
        "ego_motion": {"enabled": settings["ego_motion"], "params": settings["ego_motion_params"]},
        "source": {k: plan.source[k] for k in ("repo_id", "root", "revision", "total_episodes", "total_frames")},
        "skipped_episodes": skipped,
        "source_episode_index": kept,  # episode i of this dataset is source episode kept[i]
        "tolerance_s": plan.tolerance_s,
        "compute_seconds": sum(r.get("seconds", 0.0) for r in reports),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        **(extra or {}),
    }


def dataset_card(plan: Plan, metadata: dict[str, Any]) -> str:
    """The dataset card (``README.md``) text of the enriched dataset."""
    estimator = metadata["estimator"]
    params = ", ".join(f"{k}={v}" for k, v in estimator["params"].items()) or "defaults"
    lines = [
        f"# {plan.output['repo_id']}",
        "",
        f"`{plan.source['repo_id']}` with per-patch motion features for every camera, computed by "
        "`lerobot-ahead-enrich-motion` (AHEAD, Section 4.1 and Appendix A). Frames, videos and all other "
        "features are the source's, unchanged (videos are copied, not re-encoded).",
        "",
        "| camera | velocity (px/s) | acceleration (px/s^2) |",
        "| --- | --- | --- |",
    ]
    for video_key, keys in metadata["features"].items():
        lines.append(f"| `{video_key}` | `{keys['velocity']}` | `{keys['acceleration']}` |")
    lines += [
        "",
        f"- Flow estimator: **{estimator['name']}** ({params}); ego-motion compensation: "
        f"{'on' if metadata['ego_motion']['enabled'] else 'off'}.",
        f"- Layout: {metadata['layout']}",
        f"- Definition: {metadata['definition']} fps = {metadata['units']['fps']:g}.",
        f"- Resizing: {metadata['resize']}.",
        f"- Episodes: {len(metadata['source_episode_index'])} of {plan.source['total_episodes']}; "
        f"skipped (video could not be decoded): {[s['episode_index'] for s in metadata['skipped_episodes']]}.",
        f"- Everything above, machine-readable: `{METADATA_FILE}`.",
    ]
    if metadata.get("command"):
        lines += ["", "Command:", "", "```", metadata["command"], "```"]
    return "\n".join(lines) + "\n"


def finished_groups(layout: StagingLayout, plan: Plan) -> list[Path]:
    """Folders of the assembled groups, in episode order (groups with no kept episode have none)."""
    folders = []
    for group in range(len(plan.groups)):
        if layout.group(group).is_dir():
            folders.append(layout.group(group))
        elif not layout.group_empty(group).exists():
            raise ShardIncompleteError(f"group {group} of {layout.root} is not assembled: run the assemble stage")
    return folders


def check_output(root: Path, plan: Plan, episodes: int, frames: int) -> None:
    """Check the merged metadata: counts as expected, motion features and their stats present.

    Reads ``info.json``, ``stats.json`` and the episode tables' row counts directly: loading them
    through ``LeRobotDatasetMetadata`` costs seconds for the wide per-episode stats tables.
    """
    info = json.loads((root / "meta" / "info.json").read_text())
    stats = json.loads((root / "meta" / "stats.json").read_text())
    episode_rows = sum(pq.read_metadata(p).num_rows for p in (root / "meta" / "episodes").glob("*/*.parquet"))
    found = (info["total_episodes"], episode_rows, info["total_frames"])
    if found != (episodes, episodes, frames):
        raise ShardIncompleteError(
            f"merged dataset holds {found[0]} episodes ({found[1]} episode rows) and {found[2]} frames, expected "
            f"{episodes} and {frames}; the staged groups in {root.parent} are inconsistent: delete that folder"
        )
    for video_key in plan.video_keys:
        for key in motion_keys(video_key):
            if key not in info["features"] or not {"mean", "std", "min", "max"} <= set(stats.get(key, {})):
                raise ShardIncompleteError(f"merged dataset at {root} lacks the feature or the stats of {key}")


def merge_shards(
    layout: StagingLayout, plan: Plan, on_decode_error: str = "fail", extra_metadata: dict | None = None
) -> Path:
    """Aggregate the groups into ``<staging>/output``, check it, rename it to the output root."""
    from lerobot.datasets.aggregate import aggregate_datasets

    reports = collect_reports(layout, plan)
    skipped = [item for report in reports for item in report["skipped"]]
    if skipped and on_decode_error == "fail":
        raise EpisodeDecodeError(
            f"{len(skipped)} staged episode(s) were skipped by an earlier --on_decode_error=skip run, first: "
            f"{skipped[0]['error']}. Rerun with --on_decode_error=skip to accept that, or delete {layout.root}."
        )
    groups = finished_groups(layout, plan)
    if not groups:
        raise EpisodeDecodeError(f"no episode of {plan.source['repo_id']} could be decoded: {skipped[0]['error']}")
    final = Path(plan.output["root"])
    if final.exists():
        raise OutputExistsError(f"{final} already exists; delete it or choose another --output.root")
    shutil.rmtree(layout.output, ignore_errors=True)  # a previous merge that did not finish
    aggregate_datasets(
        repo_ids=[f"{plan.output['repo_id']}_{folder.name}" for folder in groups],
        aggr_repo_id=plan.output["repo_id"],
        roots=groups,
        aggr_root=layout.output,
        data_files_size_in_mb=plan.source["data_files_size_in_mb"],
        video_files_size_in_mb=plan.source["video_files_size_in_mb"],
        chunk_size=plan.source["chunks_size"],
    )
    metadata = motion_metadata(plan, reports, extra_metadata)
    write_json_atomic(layout.output / METADATA_FILE, metadata)
    (layout.output / "README.md").write_text(dataset_card(plan, metadata))
    frames = sum(report["frames"] for report in reports)
    check_output(layout.output, plan, len(metadata["source_episode_index"]), frames)
    final.parent.mkdir(parents=True, exist_ok=True)
    os.replace(layout.output, final)  # atomic on one file system: the staging folder sits next to it
    return final


class MergeShardsStep(PipelineStep):
    """datatrove step of stage 3 (run it with ``tasks=1``, after stages 1 and 2)."""

    name = "motion features (merge)"
    type = "AHEAD"

    def __init__(self, staging_dir: str, on_decode_error: str = "fail", extra_metadata: dict | None = None) -> None:
        super().__init__()
        self.staging_dir = str(staging_dir)
        self.on_decode_error = on_decode_error
        self.extra_metadata = json.loads(json.dumps(extra_metadata or {}))

    def run(self, data: Any = None, rank: int = 0, world_size: int = 1) -> None:
        if rank != 0:
            return
        layout = StagingLayout(Path(self.staging_dir))
        merge_shards(layout, Plan.load(layout), self.on_decode_error, self.extra_metadata)
