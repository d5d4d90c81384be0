"""Env steps per second with rendering, per scene (issue target: >= 200 steps/s for dyn_conveyor).

    .venv/bin/python benchmarks/env_throughput.py [--steps 600] [--out docs/benchmarks/env_throughput.json]

Each scene runs ``--steps`` control steps (30 Hz, 16 physics substeps, IK, a 224x224 render per step,
the default 158 ms latency) driven by a fixed action stream that moves the arm, in one process on one
core, after a warm-up. Prints a table (mean steps/s over 3 repeats ± their standard error) and writes
JSON. Also times the render alone.
"""

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np

import lerobot_ahead  # noqa: F401
from lerobot_ahead.envs.scenes import SCENES


def time_scene(env_type: str, steps: int, ground_truth_flow: bool) -> tuple[float, float]:
    spec = SCENES[env_type].spec
    env = gym.make(f"lerobot_ahead/{spec.gym_task}", disable_env_checker=True, ground_truth_flow=ground_truth_flow)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    targets = np.column_stack(
        [
            rng.uniform(0.35, 0.65, steps),
            rng.uniform(-0.3, 0.3, steps),
            rng.uniform(0.15, 0.4, steps),
            rng.uniform(-1, 1, steps),
            rng.uniform(0, 1, steps),
        ]
    ).astype(np.float32)
    for k in range(30):  # warm-up, renderer creation
        env.step(targets[k])
    start = time.perf_counter()
    for k in range(steps):
        _, _, terminated, truncated, _ = env.step(targets[k // 15 * 15])  # a new target every 0.5 s
        if terminated or truncated:
            env.reset(seed=k)
    elapsed = time.perf_counter() - start
    scene_env = env.unwrapped
    render_start = time.perf_counter()
    for _ in range(100):
        scene_env._render_frame()
    render_ms = (time.perf_counter() - render_start) * 10
    env.close()
    return steps / elapsed, render_ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default="docs/benchmarks/env_throughput.json")
    args = parser.parse_args()
    rows = []
    for env_type in SCENES:
        for flow in (False, True):
            runs = [time_scene(env_type, args.steps, flow) for _ in range(args.repeats)]
            rates = [r[0] for r in runs]
            mean = statistics.mean(rates)
            stderr = statistics.stdev(rates) / len(rates) ** 0.5 if len(rates) > 1 else 0.0
            rows.append(
                {
                    "env": env_type,
                    "ground_truth_flow": flow,
                    "steps_per_s": mean,
                    "stderr": stderr,
                    "render_ms": statistics.mean(r[1] for r in runs),
                }
            )
    print(f"{'env':<18} {'gt flow':>7} {'steps/s':>14} {'render ms':>10}")
    for r in rows:
        print(
            f"{r['env']:<18} {r['ground_truth_flow']!s:>7} {r['steps_per_s']:>8.1f} ± {r['stderr']:<4.1f} "
            f"{r['render_ms']:>10.2f}"
        )
    meta = {
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "steps": args.steps,
        "repeats": args.repeats,
        "command": "python benchmarks/env_throughput.py",
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"meta": meta, "results": rows}, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
