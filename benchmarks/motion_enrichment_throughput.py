"""End-to-end frames/s of `lerobot-ahead-enrich-motion` (decode, flow, pool, write; target >= 150 frames/s).

    .venv/bin/python benchmarks/motion_enrichment_throughput.py [--copies 8] [--workers 1 2] [--presets fast]

The source is a recorded conveyor dataset (the sim recorder, 224x224 AV1 video, ``--episodes`` episodes
of ``--episode-length`` steps) made larger by aggregating ``--copies`` copies of it with LeRobot's
``aggregate_datasets`` (no re-encoding), cached under ``--work-dir``. Each run enriches it from scratch
(fresh staging and output) with DIS at 224x224 and is timed from the call to the finished, moved output
(the ~10 s import of LeRobot excluded: it is paid once per command). Also measured, for the choice of
the write path (``--compare-paths``):

- the per-frame parts, in one process: decoding, DIS per preset, pooling;
- LeRobot's ``add_features`` + ``recompute_stats`` with the motion arrays already computed (copies the
  videos too, but gives no per-episode stats for the new columns and cannot drop an undecodable episode);
- re-encoding: ``LeRobotDataset.create`` + ``add_frame`` of the decoded frames (a lossy copy).

Prints a table and writes JSON (default ``docs/benchmarks/motion_enrichment_throughput.json``). The
1-minute load average is recorded with each run, since other processes on the machine slow it down,
and so is the CPU time the run used (this process and its workers): frames per CPU-second depends
much less on what else runs.
"""

import argparse
import itertools
import json
import os
import platform
import resource
import shutil
import time
from pathlib import Path

import numpy as np

REPO = "local/bench_conveyor"


def record_base(root: Path, episodes: int, length: int) -> None:
    from lerobot_ahead.envs.configs import DynConveyorEnvConfig
    from lerobot_ahead.scripts.sim_record import SimDatasetConfig, SimRecordConfig, record

    env = DynConveyorEnvConfig(speed_cm_s=15.0, latency_ms=0.0, episode_length=length)
    record(
        SimRecordConfig(
            env=env, dataset=SimDatasetConfig(repo_id=REPO, root=str(root)), episodes=episodes, keep_failed=True
        )
    )


def build_source(work: Path, episodes: int, length: int, copies: int) -> Path:
    """The benchmark source (recorded once, then reused)."""
    from lerobot.datasets.aggregate import aggregate_datasets

    base, source = work / f"base_{episodes}x{length}", work / f"source_{episodes}x{length}x{copies}"
    if not (base / "meta" / "info.json").exists():
        shutil.rmtree(base, ignore_errors=True)
        record_base(base, episodes, length)
    if not (source / "meta" / "info.json").exists():
        shutil.rmtree(source, ignore_errors=True)
        aggregate_datasets([REPO] * copies, REPO, roots=[base] * copies, aggr_root=source)
    return source


def cpu_seconds() -> float:
    """CPU time of this process and its finished children (the forked workers), user + system."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def run_enrichment(source: Path, out: Path, workers: int, preset: str) -> dict:
    from lerobot_ahead.datasets.motion_enrichment import (
        EnrichMotionConfig,
        OutputDatasetConfig,
        SourceDatasetConfig,
        enrich_motion,
    )
    from lerobot_ahead.datasets.shard_executors import ExecutorConfig

    shutil.rmtree(out, ignore_errors=True)
    shutil.rmtree(f"{out}.staging", ignore_errors=True)
    cfg = EnrichMotionConfig(
        dataset=SourceDatasetConfig(repo_id=REPO, root=str(source)),
        output=OutputDatasetConfig(root=str(out)),
        estimator="dis",
        estimator_params={"preset": preset},
        executor=ExecutorConfig(workers=workers),
    )
    load = os.getloadavg()[0]
    cpu_start = cpu_seconds()
    start = time.perf_counter()
    enrich_motion(cfg)
    seconds = time.perf_counter() - start
    cpu = cpu_seconds() - cpu_start
    metadata = json.loads((out / "meta" / "motion_features.json").read_text())
    frames = metadata["source"]["total_frames"]
    timings = metadata["timings_s"]
    return {
        "preset": preset,
        "workers": workers,
        "frames": frames,
        "seconds": seconds,
        "frames_per_s": frames / seconds,
        "compute_frames_per_s": frames / timings["compute_s"],
        "stages_s": {k: round(v, 2) for k, v in timings.items()},
        "cpu_s": cpu,
        "frames_per_cpu_s": frames / cpu,
        "load_avg_1min": load,
    }


def episode_frames(source: Path, episode: int = 0) -> np.ndarray:
    """Decoded uint8 frames of one episode, through the pipeline's own decoder."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    from lerobot_ahead.datasets.motion_video import VideoSegment, iter_segment_frames

    meta = LeRobotDatasetMetadata(REPO, root=source)
    row, key = meta.episodes[episode], meta.video_keys[0]
    times = row[f"videos/{key}/from_timestamp"] + np.arange(row["length"]) / meta.fps
    path = source / meta.video_path.format(
        video_key=key, chunk_index=row[f"videos/{key}/chunk_index"], file_index=row[f"videos/{key}/file_index"]
    )
    segment = VideoSegment(
        episode, key, path, row[f"videos/{key}/from_timestamp"], row[f"videos/{key}/to_timestamp"], times
    )
    return segment, np.stack(list(iter_segment_frames(segment)))


def per_frame_costs(source: Path) -> dict:
    """ms per frame of decoding, of DIS per preset, and of pooling, in one process."""
    from lerobot_ahead.datasets.motion_video import iter_segment_frames
    from lerobot_ahead.motion import make_flow_estimator, pool_flow_to_patches

    segment, frames = episode_frames(source)
    costs = {}
    start = time.perf_counter()
    for _ in range(3):
        list(iter_segment_frames(segment))
    costs["decode_ms"] = 1000 * (time.perf_counter() - start) / (3 * len(frames))
    for preset in ("ultrafast", "fast", "medium"):
        estimator = make_flow_estimator("dis", preset=preset)
        start = time.perf_counter()
        flows = [estimator.estimate(a, b) for a, b in itertools.pairwise(frames)]
        costs[f"dis_{preset}_ms"] = 1000 * (time.perf_counter() - start) / len(flows)
    start = time.perf_counter()
    for flow in flows:
        pool_flow_to_patches(flow)
    costs["pool_ms"] = 1000 * (time.perf_counter() - start) / len(flows)
    return costs


def add_features_path(source: Path, enriched: Path, work: Path) -> dict:
    """LeRobot's add_features + recompute_stats with the motion columns already computed."""
    from lerobot.datasets.dataset_tools import add_features, recompute_stats
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    done = LeRobotDataset(REPO, root=enriched)
    keys = [k for k in done.meta.features if k.startswith("observation.motion.")]
    columns = {k: (np.stack(done.hf_dataset.with_format("numpy")[k]), done.meta.features[k]) for k in keys}
    out = work / "add_features_out"
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    dataset = add_features(LeRobotDataset(REPO, root=source), columns, output_dir=out, repo_id=REPO)
    recompute_stats(dataset)
    seconds = time.perf_counter() - start
    return {"seconds": seconds, "frames_per_s": dataset.meta.total_frames / seconds}


def reencode_path(source: Path, work: Path) -> dict:
    """Writing the frames again through LeRobot's recorder (AV1 encoding), one episode."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    _, frames = episode_frames(source)
    out = work / "reencode_out"
    shutil.rmtree(out, ignore_errors=True)
    features = {"observation.images.front": {"dtype": "video", "shape": (224, 224, 3), "names": None}}
    start = time.perf_counter()
    dataset = LeRobotDataset.create(REPO, fps=30, features=features, root=out)
    for frame in frames:
        dataset.add_frame({"observation.images.front": frame, "task": "benchmark"})
    dataset.save_episode()
    dataset.finalize()
    seconds = time.perf_counter() - start
    return {"seconds": seconds, "frames_per_s": len(frames) / seconds}


def print_table(results: dict) -> None:
    print(f"\nsource: {results['source_frames']} frames of 224x224 AV1 video, {results['cpus']} cores")
    columns = f"{'workers':>8}{'frames/s':>10}{'compute f/s':>13}{'f/cpu-s':>9}{'total s':>9}"
    print(f"{'DIS preset':<11}{columns}  stages (s)  load")
    for run in results["runs"]:
        stages = ", ".join(f"{k[:-2]} {v}" for k, v in run["stages_s"].items() if k != "total_s")
        print(
            f"{run['preset']:<11}{run['workers']:>8}{run['frames_per_s']:>10.0f}{run['compute_frames_per_s']:>13.0f}"
            f"{run['frames_per_cpu_s']:>9.0f}{run['seconds']:>9.1f}  {stages}  {run['load_avg_1min']:.1f}"
        )
    if "per_frame_ms" in results:
        print("per frame, one process: " + ", ".join(f"{k} {v:.2f}" for k, v in results["per_frame_ms"].items()))
    for name in ("add_features_path", "reencode_path"):
        if name in results:
            print(f"{name}: {results[name]['frames_per_s']:.0f} frames/s ({results[name]['seconds']:.1f} s)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work-dir", type=Path, default=Path("outputs/bench_motion"))
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--episode-length", type=int, default=150)
    parser.add_argument("--copies", type=int, default=8)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--presets", nargs="+", default=["fast"])
    parser.add_argument("--compare-paths", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--out", type=Path, default=Path("docs/benchmarks/motion_enrichment_throughput.json"))
    args = parser.parse_args()

    source = build_source(args.work_dir, args.episodes, args.episode_length, args.copies)
    results = {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(), "runs": []}
    results["source_frames"] = json.loads((source / "meta" / "info.json").read_text())["total_frames"]
    for preset in args.presets:
        for workers in args.workers:
            out = args.work_dir / f"enriched_{preset}_{workers}"
            results["runs"].append(run_enrichment(source, out, workers, preset))
    if args.compare_paths:
        results["per_frame_ms"] = per_frame_costs(source)
        results["add_features_path"] = add_features_path(source, out, args.work_dir)
        results["reencode_path"] = reencode_path(source, args.work_dir)
    print_table(results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
