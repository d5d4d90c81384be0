"""Digest of the scripted expert's episodes per seed: did a code change alter the demonstrations it records?

    .venv/bin/python benchmarks/expert_action_digest.py --env dyn_rolling_ball --speed 0 --seeds 0 1 2 \\
        [--initial-pose-jitter-rad 0.2] [--out digest.json]

The static-scene recordings that train the frozen VLA (paper Section 3; ``scripts/make_static_vla_votes_data.sh``)
are the expert run without execution noise from seeds 0.. (clean) and 30000.. (jittered start poses), so
the expert's action sequence on those seeds is what a recording holds. Run this at two commits (e.g. from a
``git worktree`` of the older one with ``PYTHONPATH`` set to it) and compare the digests: equal digests mean
the change left those demonstrations as they were. Actions are rounded to 1e-5 before hashing, so only a
change that moves a command by more than that counts; the first and last camera frames are hashed as
rendered (a scene's look changes them, e.g. a new prop).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np


def camera_frame(observation: dict) -> np.ndarray:
    """A copy of the observation's camera image (H, W, 3) uint8: the env renders into one reused buffer."""
    pixels = observation["pixels"]
    if isinstance(pixels, dict):  # {camera name: image}: this env has one camera
        (pixels,) = pixels.values()
    return np.array(pixels, dtype=np.uint8, copy=True)


def digest_episodes(env_type: str, speed: float, seeds: list[int], initial_pose_jitter_rad: float = 0.0) -> list[dict]:
    """One row per seed: steps, success, md5s of the rounded action sequence and of the first and last frames."""
    from lerobot.envs.configs import EnvConfig

    import lerobot_ahead  # noqa: F401
    from lerobot_ahead.scripts.drivers import ExpertDriver

    cfg = EnvConfig.get_choice_class(env_type)(speed_cm_s=speed, initial_pose_jitter_rad=initial_pose_jitter_rad)
    driver = ExpertDriver(cfg)
    rows = []
    for seed in seeds:
        observation, _ = driver.reset(seed)
        first_frame = camera_frame(observation).tobytes()
        actions, done, info = [], False, {}
        while not done:
            action = np.asarray(driver.act(observation), dtype=np.float64)
            actions.append(action)
            observation, _, terminated, truncated, info = driver.step(action)
            done = terminated or truncated
        sequence = np.stack(actions).round(5)
        rows.append(
            {
                "seed": seed,
                "steps": len(sequence),
                "is_success": bool(info["is_success"]),
                "md5": hashlib.md5(sequence.tobytes()).hexdigest(),
                "first_frame_md5": hashlib.md5(first_frame).hexdigest(),
                "last_frame_md5": hashlib.md5(camera_frame(observation).tobytes()).hexdigest(),
                "last_action": sequence[-1].tolist(),
            }
        )
    driver.close()
    return rows


def code_commit() -> str:
    """The commit of the ``lerobot_ahead`` that ran (the checkout it is imported from), '' outside git."""
    import lerobot_ahead

    source = Path(lerobot_ahead.__file__).resolve().parent
    result = subprocess.run(["git", "rev-parse", "HEAD"], cwd=source, capture_output=True, text=True, check=False)
    return result.stdout.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", required=True, help="env type, e.g. dyn_rolling_ball")
    parser.add_argument("--speed", type=float, default=0.0, help="speed_cm_s (0: the static scene)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--initial-pose-jitter-rad", type=float, default=0.0, help="as the jittered recordings: 0.2")
    parser.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    args = parser.parse_args()
    rows = digest_episodes(args.env, args.speed, args.seeds, args.initial_pose_jitter_rad)
    print("| seed | steps | success | actions md5 | first frame md5 | last frame md5 |\n|---:|---:|---|---|---|---|")
    for row in rows:
        print(
            f"| {row['seed']} | {row['steps']} | {row['is_success']} | {row['md5']} | {row['first_frame_md5']} "
            f"| {row['last_frame_md5']} |"
        )
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        record = {"env": args.env, "speed_cm_s": args.speed, "commit": code_commit(), "rows": rows}
        args.out.write_text(json.dumps(record, indent=2) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
