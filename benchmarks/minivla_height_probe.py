"""How well a camera-readout `minivla` reads the object's height at episode starts, per scene.

    .venv/bin/python benchmarks/minivla_height_probe.py --policy.path CKPT [--env dyn_conveyor ...] \\
        [--episodes 30] [--seed-base 50000] [--out docs/benchmarks/minivla_height_probe.json]

Paper: Section 3 (the frozen VLA's perception). The camera readout (``vote_readout="camera"``,
docs/minivla.md) back-projects the cup's voted image point onto the plane at the cup's height, which the
tokens must give: one centimetre of height error moves the read offset about 1.4 cm along the camera ray.
For each scene this resets ``--episodes`` episodes at speed 0 (probe seeds, not the evaluation seeds
100000..), runs the checkpoint's preprocessor and encoder on the first frame and compares the head's height
with the true one (privileged, for this diagnosis only). Prints a table (mean absolute error, its standard
error, the true heights' spread, their correlation) and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import policy_success

DEFAULT_OUT = Path("docs/benchmarks/minivla_height_probe.json")


def probe(policy_path: str, env_name: str, episodes: int, seed_base: int) -> dict:
    """Head height vs true height on the first frame of ``episodes`` probe episodes of one scene."""
    from lerobot.envs.utils import preprocess_observation

    from lerobot_ahead.envs.factory import make_dynamic_scene_env
    from lerobot_ahead.policies.minivla.modeling_minivla import ObjectVotingHead

    cell = {"policy_path": policy_path, "n_action_steps_override": None, "device": "cpu"}
    env_cfg = policy_success.make_env_config(env_name, 0.0, "constant", None, None)
    _, policy, pre, _, env_pre, _ = policy_success._load_policy(cell, env_cfg)
    head = getattr(getattr(policy, "model", None), "object_head", None)
    if not (isinstance(head, ObjectVotingHead) and head.geometric):
        raise SystemExit(f"minivla_height_probe: {policy_path} is not a minivla with the camera readout")
    env = make_dynamic_scene_env(env_name, speed_cm_s=0.0)
    true, read = [], []
    try:
        for seed in range(seed_base, seed_base + episodes):
            observation, _ = env.reset(seed=seed)
            frame = {
                "pixels": {"front": observation["pixels"]["front"][None]},
                "agent_pos": observation["agent_pos"][None],
            }
            batch = preprocess_observation(frame)
            batch["task"] = [env.task]
            with torch.no_grad():
                read.append(float(head.object_height(policy._patch_tokens(pre(env_pre(batch))))[0]))
            true.append(float(env.privileged_state().object_position[2]))
    finally:
        env.close()
    true_m, read_m = np.array(true), np.array(read)
    error = np.abs(read_m - true_m)
    spread = float(true_m.std())
    return {
        "env": env_name,
        "episodes": episodes,
        "seed_range": [seed_base, seed_base + episodes - 1],
        "mae_cm": 100 * float(error.mean()),
        "mae_stderr_cm": 100 * float(error.std(ddof=1) / np.sqrt(len(error))),
        "true_std_cm": 100 * spread,
        "correlation": float(np.corrcoef(true_m, read_m)[0, 1]) if spread > 1e-6 else None,
        "true_m": true,
        "read_m": read,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy.path", dest="policy_path", required=True)
    parser.add_argument("--env", nargs="+", default=["dyn_conveyor", "dyn_beam", "dyn_pole_push", "dyn_rolling_ball"])
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--seed-base", type=int, default=50000)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    if args.episodes < 2:
        parser.error(f"--episodes={args.episodes}: need at least 2 for a standard error")
    torch.set_num_threads(1)
    rows = [probe(args.policy_path, env, args.episodes, args.seed_base) for env in args.env]
    print("| env | episodes | height MAE [cm] | true spread (std) [cm] | correlation |")
    print("|---|---:|---:|---:|---:|")
    for r in rows:
        corr = "-" if r["correlation"] is None else f"{r['correlation']:.2f}"
        mae = f"{r['mae_cm']:.2f} ± {r['mae_stderr_cm']:.2f}"
        print(f"| {r['env']} | {r['episodes']} | {mae} | {r['true_std_cm']:.2f} | {corr} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"policy_path": args.policy_path, "results": rows}, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
