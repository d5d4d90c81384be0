"""How much of a small object's image motion survives average-pooling to 16x16 patches.

    .venv/bin/python benchmarks/object_flow_dilution.py [--env dyn_conveyor dyn_rolling_ball] [--speed 20] \\
        [--episodes 10] [--frames 30] [--out docs/benchmarks/object_flow_dilution.json]

Paper: Appendix A "Motion Estimation Details", Eq. velocity-pool: ``V_i = AvgPool_i(F)`` over each 16x16
patch, justified by "task-relevant objects span multiple patches; interior patches receive clean velocity
signals". Whether that holds in our scenes decides whether the per-token velocity that the dynamics are
conditioned on (and the kinematic warp moves tokens by) is the object's speed or a fraction of it.

Per frame, with the arm held still and privileged ground truth (``DynamicSceneEnv(ground_truth_flow=True)``):
the target object's pixels in the previous frame (the renderer's segmentation), its true image speed (median
over those pixels of the true dense flow), the largest pooled true patch speed among the patches it covers
(what a perfect flow estimator would hand AHEAD) and the largest estimated patch speed there (DIS fast: what the
policy's default estimator hands it). Reports means over frames with at least 20 object pixels, and the ratios
pooled / true. Seeds 300000.. (used for this measurement only). Prints a table and writes JSON.
"""

import argparse
import json
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

MIN_PIXELS = 20
PATCH = 16


def measure(
    env_type: str, speed_cm_s: float, episodes: int, frames: int, seed_base: int, estimator: str, params: dict
) -> dict:
    from lerobot_ahead.envs.dynamic_scene_env import DynamicSceneEnv
    from lerobot_ahead.envs.scenes import SCENES
    from lerobot_ahead.motion import PatchMotionTracker, make_flow_estimator

    env = DynamicSceneEnv(SCENES[env_type](), speed_cm_s=speed_cm_s, ground_truth_flow=True)
    fps = 1.0 / env.control_dt
    rows: list[dict] = []
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed_base + episode)
        tracker = PatchMotionTracker(make_flow_estimator(estimator, **params), fps=fps)
        tracker.update(observation["pixels"]["front"])
        state = env.privileged_state()
        hold = np.array([*state.tcp_position, 0.0, 0.0], np.float32)  # the arm holds still: only the object moves
        target = env.scene.target_body()
        for _ in range(frames):
            previous = env._flow_capture.body_id == target  # the object's pixels in the frame the flow starts at
            observation, *_ = env.step(hold)
            velocity, _ = tracker.update(observation["pixels"]["front"])  # estimated, px/s per patch (N, 2)
            if previous.sum() < MIN_PIXELS:
                continue
            dense = env.ground_truth_dense_flow() * fps  # px/s at the previous frame's pixels
            pooled = np.linalg.norm(env.ground_truth_patch_flow(), axis=-1) * fps  # (14, 14)
            ys, xs = np.nonzero(previous)
            patches = np.unique((ys // PATCH) * pooled.shape[1] + xs // PATCH)
            rows.append(
                {
                    "pixels": int(previous.sum()),
                    "patches": len(patches),
                    "true_px_s": float(np.median(np.linalg.norm(dense[previous], axis=-1))),
                    "pooled_true_px_s": float(pooled.ravel()[patches].max()),
                    "pooled_estimated_px_s": float(np.linalg.norm(velocity, axis=-1)[patches].max()),
                }
            )
    env.close()
    if not rows:
        raise SystemExit(f"{env_type}: the object covered fewer than {MIN_PIXELS} pixels in every frame")
    mean = {key: float(np.mean([r[key] for r in rows])) for key in rows[0]}
    true = np.array([r["true_px_s"] for r in rows])
    moving = true > 1.0
    pooled_true = np.array([r["pooled_true_px_s"] for r in rows])
    pooled_estimated = np.array([r["pooled_estimated_px_s"] for r in rows])
    return {
        "env": env_type,
        "speed_cm_s": speed_cm_s,
        "episodes": episodes,
        "frames_used": len(rows),
        "mean": mean,
        "ratio_pooled_true": float(np.mean(pooled_true[moving] / true[moving])),
        "estimator": estimator,
        "estimator_params": params,
        "ratio_pooled_estimated": float(np.mean(pooled_estimated[moving] / true[moving])),
        "seed_range": [seed_base, seed_base + episodes - 1],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", nargs="+", default=["dyn_conveyor", "dyn_rolling_ball"])
    parser.add_argument("--speed", type=float, default=20.0, help="cm/s")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--frames", type=int, default=30, help="control steps per episode")
    parser.add_argument("--seed-base", type=int, default=300_000)
    parser.add_argument("--estimator", nargs="+", default=["dis"], help="flow estimators (lerobot_ahead.motion)")
    parser.add_argument("--estimator-params", type=json.loads, default='{"preset": "fast"}', help="JSON, for dis")
    parser.add_argument("--out", type=Path, default=Path("docs/benchmarks/object_flow_dilution.json"))
    args = parser.parse_args()

    import lerobot_ahead  # noqa: F401

    results = [
        measure(e, args.speed, args.episodes, args.frames, args.seed_base, estimator, params)
        for e in args.env
        for estimator in args.estimator
        for params in [args.estimator_params if estimator == "dis" else {}]
    ]
    print("| scene | estimator | object px | patches | true px/s | pooled true | pooled estimated | ratios to true |")
    print("|---|---|---:|---:|---:|---:|---:|---|")
    for r in results:
        m = r["mean"]
        print(
            f"| {r['env']} | {r['estimator']} {r['estimator_params'] or ''} | {m['pixels']:.0f} | {m['patches']:.1f} "
            f"| {m['true_px_s']:.1f} | {m['pooled_true_px_s']:.1f} | {m['pooled_estimated_px_s']:.1f} "
            f"| {r['ratio_pooled_true']:.2f} / {r['ratio_pooled_estimated']:.2f} |"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"settings": vars(args) | {"out": str(args.out)}, "results": results}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
