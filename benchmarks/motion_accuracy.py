"""Accuracy of each flow estimator against the simulator's true flow, in the four dynamic scenes.

    .venv/bin/python benchmarks/motion_accuracy.py [--steps 45] [--out docs/benchmarks/motion_accuracy.json]

Paper: the motion-estimator ablation (Appendix "Motion Estimator": RAFT > CoTracker3 > Farneback > frame
differencing > no velocity). Each scene runs at three speeds (the low and high ends of its nominal
range and its maximum) for ``--steps`` control steps, the privileged expert driving and
``ground_truth_flow=True``; after an early success the next seed continues. For every step ``t >= 1``
the true flow is the env's, *from the previous frame to the current one*, so each estimator is run
as ``estimate(frame[t-1], frame[t])``: the very pair behind ``V_t``.

End-point error (EPE, px per frame), pooled over all pairs of all runs:

- dense, over all pixels, and over moving pixels only (``|true flow| > 0.5 px``);
- per 16x16 patch (the estimator's flow average-pooled, against the env's pooled true flow), over
  all patches, over moving patches (``|true patch flow| > 0.5 px``, also per scene) and over the
  other, static ones: the spurious motion that sets the saliency threshold ``tau_flow`` (Section 4.1).

Frames are scored twice: as rendered, and after an AV1 round trip with LeRobot's default encoder
settings (libsvtav1, crf 30, g 2, yuv420p), i.e. as an enriched dataset's decoder sees them. Also
reports the per-pair time of each estimator at 224x224 (median, this process, one core). RAFT runs
only if its weights are on disk (torchvision's cache); otherwise the output says so.
"""

import argparse
import io
import json
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import av
import gymnasium as gym
import numpy as np

import lerobot_ahead  # noqa: F401  (registers the scenes)
from lerobot_ahead.envs.scenes import SCENES
from lerobot_ahead.experts import make_expert
from lerobot_ahead.motion import make_flow_estimator, pool_flow_to_patches

MOVING_PX = 0.5
ESTIMATORS = [
    ("dis ultrafast", "dis", {"preset": "ultrafast"}),
    ("dis fast", "dis", {"preset": "fast"}),
    ("dis medium", "dis", {"preset": "medium"}),
    ("farneback", "farneback", {}),
    ("frame_diff", "frame_diff", {}),
    ("none", "none", {}),
]


def scene_speeds(env_type: str) -> list[float]:
    spec = SCENES[env_type].spec
    return [spec.nominal_speed_cm_s[0], spec.nominal_speed_cm_s[1], spec.max_speed_cm_s]


def rollout(env_type: str, speed: float, steps: int, seed: int) -> dict[str, np.ndarray]:
    """Frames ``(T, H, W, 3)`` and true flows into each frame: dense ``(T, H, W, 2)``, patch ``(T, 14, 14, 2)``.

    Entry ``t`` of the flows is from frame ``t-1`` to ``t``; entries at an episode start are NaN (no pair).
    """
    spec = SCENES[env_type].spec
    env = gym.make(
        f"lerobot_ahead/{spec.gym_task}",
        disable_env_checker=True,
        speed_cm_s=speed,
        latency_ms=0.0,
        ground_truth_flow=True,
    )
    scene = env.unwrapped
    frames, dense, patch = [], [], []
    observation, _ = env.reset(seed=seed)
    expert, first = make_expert(scene), True
    expert.reset(scene)
    while len(frames) < steps:
        frames.append(observation["pixels"]["front"].copy())
        nan = np.full((*frames[-1].shape[:2], 2), np.nan, np.float32)
        dense.append(nan if first else scene.ground_truth_dense_flow().copy())
        patch.append(nan[::16, ::16] if first else scene.ground_truth_patch_flow().copy())
        observation, _, terminated, truncated, _ = env.step(expert.act(scene))
        first = False
        if terminated or truncated:
            seed += 1000
            observation, _ = env.reset(seed=seed)
            expert, first = make_expert(scene), True
            expert.reset(scene)
    env.close()
    return {"frames": np.stack(frames), "dense": np.stack(dense), "patch": np.stack(patch)}


def av1_roundtrip(frames: np.ndarray) -> np.ndarray:
    """Encode with LeRobot's default video settings and decode again."""
    buffer = io.BytesIO()
    with av.open(buffer, "w", format="mp4") as container:
        stream = container.add_stream("libsvtav1", rate=30)
        stream.width, stream.height, stream.pix_fmt = frames.shape[2], frames.shape[1], "yuv420p"
        stream.options = {"crf": "30", "g": "2", "preset": "12"}
        for frame in frames:
            container.mux(stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")))
        container.mux(stream.encode())
    buffer.seek(0)
    with av.open(buffer) as container:
        return np.stack([f.to_ndarray(format="rgb24") for f in container.decode(video=0)])


class ErrorSums:
    """Running sums of end-point errors and counts, per kind (dense/patch x all/moving)."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.counts: dict[str, int] = {}

    def add(self, kind: str, error: np.ndarray, truth: np.ndarray) -> None:
        moving = np.linalg.norm(truth, axis=-1) > MOVING_PX
        for suffix, mask in (("all", np.ones_like(moving)), ("moving", moving), ("static", ~moving)):
            key = f"{kind}_{suffix}"
            self.sums[key] = self.sums.get(key, 0.0) + float(error[mask].sum())
            self.counts[key] = self.counts.get(key, 0) + int(mask.sum())

    def means(self) -> dict[str, float]:
        return {k: self.sums[k] / max(self.counts[k], 1) for k in self.sums}


def score(estimator, runs: dict[str, dict], frames_key: str) -> tuple[dict, dict, float]:
    """Pooled EPE (overall and per scene) and the median ms per pair."""
    overall, per_scene, times = ErrorSums(), {}, []
    for name, run in runs.items():
        scene = per_scene.setdefault(name.split("@")[0], ErrorSums())
        frames = run[frames_key]
        for t in range(1, len(frames)):
            if np.isnan(run["dense"][t]).any():
                continue  # an episode start: no previous frame
            start = time.perf_counter()
            flow = estimator.estimate(frames[t - 1], frames[t])  # (H, W, 2): previous -> current
            times.append(time.perf_counter() - start)
            dense_error = np.linalg.norm(flow - run["dense"][t], axis=-1)  # (H, W)
            patch_error = np.linalg.norm(pool_flow_to_patches(flow) - run["patch"][t], axis=-1)  # (14, 14)
            for sums in (overall, scene):
                sums.add("dense", dense_error, run["dense"][t])
                sums.add("patch", patch_error, run["patch"][t])
    scenes = {k: v.means()["patch_moving"] for k, v in per_scene.items()}
    return overall.means(), scenes, 1000 * statistics.median(times)


def estimators_to_run(raft_pairs: int) -> tuple[list, str]:
    """The estimator list, plus RAFT variants whose weights are on disk; and a note on RAFT."""
    from lerobot_ahead.motion.raft import torchvision_cache_file

    found = [v for v in ("large", "small") if torchvision_cache_file(v).is_file()]
    if not found:
        files = ", ".join(str(torchvision_cache_file(v)) for v in ("large", "small"))
        return ESTIMATORS, f"RAFT not run: its weights are not available on this machine (looked for {files})"
    extra = [(f"raft {v}", "raft", {"variant": v}) for v in found]
    return ESTIMATORS + extra, f"RAFT run with the weights found ({', '.join(found)}), {raft_pairs} pairs per run"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=45, help="frames per (scene, speed) run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--raft-pairs", type=int, default=10)
    parser.add_argument("--out", type=Path, default=Path("docs/benchmarks/motion_accuracy.json"))
    args = parser.parse_args()

    runs = {}
    for env_type in SCENES:
        for speed in scene_speeds(env_type):
            run = rollout(env_type, speed, args.steps, args.seed)
            run["frames_av1"] = av1_roundtrip(run["frames"])
            runs[f"{env_type}@{speed:g}"] = run
    estimators, raft_note = estimators_to_run(args.raft_pairs)
    results = {"runs": list(runs), "steps_per_run": args.steps, "moving_threshold_px": MOVING_PX, "raft": raft_note}
    results["estimators"] = {}
    for label, name, params in estimators:
        estimator = make_flow_estimator(name, **params)
        keep = len(next(iter(runs.values()))["frames"]) if name != "raft" else args.raft_pairs + 1  # RAFT: slow on CPU
        subset = {run: {k: v[:keep] for k, v in arrays.items()} for run, arrays in runs.items()}
        entry = {}
        for frames_key in ("frames", "frames_av1"):
            overall, scenes, ms = score(estimator, subset, frames_key)
            entry["rendered" if frames_key == "frames" else "av1"] = {**overall, "patch_moving_by_scene": scenes}
            entry["ms_per_pair"] = ms
        results["estimators"][label] = entry
    print_table(results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")


def print_table(results: dict) -> None:
    scenes = list(next(iter(results["estimators"].values()))["rendered"]["patch_moving_by_scene"])
    print(
        f"\nEPE in px/frame, {len(results['runs'])} runs x {results['steps_per_run']} frames; moving: |true| > 0.5 px"
    )
    for frames in ("rendered", "av1"):
        print(f"\n[{frames} frames] EPE: d = dense, p = per patch; ms per pair; patch moving EPE per scene")
        columns = "".join(f"{name:>7}" for name in ("d.all", "d.mov", "p.all", "p.mov", "p.stat", "ms"))
        header = f"{'estimator':<14}{columns}  " + " ".join(f"{s[4:]:>12}" for s in scenes)
        print(header)
        for label, entry in results["estimators"].items():
            e = entry[frames]
            by_scene = " ".join(f"{e['patch_moving_by_scene'][s]:>12.3f}" for s in scenes)
            print(
                f"{label:<14}{e['dense_all']:>7.3f}{e['dense_moving']:>7.3f}{e['patch_all']:>7.3f}"
                f"{e['patch_moving']:>7.3f}{e['patch_static']:>7.3f}{entry['ms_per_pair']:>7.2f}  {by_scene}"
            )
    print(f"\n{results['raft']}")


if __name__ == "__main__":
    main()
