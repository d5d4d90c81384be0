"""Can one camera show how high the cup's support is? A small CNN's height error, supports shown or hidden.

    .venv/bin/python benchmarks/support_height_readability.py [--env dyn_conveyor] [--train 1500] \\
        [--test 300] [--steps 800] [--out docs/benchmarks/support_height_readability.json]

Paper: Appendix B randomizes the conveyor's belt height per episode (the beam's height was drawn as
well until 2026-12-23 and is fixed now, as Appendix B has it; the JSON's `dyn_beam` rows are of that
scene); the frozen VLA (Section 3) sees it through one third-person camera whose pose is jittered per
episode. The embedded `minivla` read the height barely better than its mean on the old floating supports
(docs/minivla.md, "What the camera cannot see"), and one centimetre of height error moves the cup it
back-projects about 1.4 cm along the camera ray. The scenes now stand their supports on the table (the
conveyor's housing, the beam's posts); this measures whether that makes the height visible, independently
of any VLA: first frames of static episodes (train seeds 300000.., test seeds 400000..), a 48x48 crop
around the red cup (found by colour), a small CNN trained to regress the support height (L1, 0-3 px
shift augmentation), its error on the test crops. ``hidden`` renders the same episodes with the support
geoms transparent (the look before 2026-12-21). Prints a table and writes JSON after each row, keeping the
rows of other scenes or settings already in ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch
from torch import nn

DEFAULT_OUT = Path("docs/benchmarks/support_height_readability.json")
SUPPORT_SCENES = ("dyn_conveyor",)  # the scenes whose support height is drawn per episode
CROP_HALF_PX = 24
TRAIN_SEED_BASE, TEST_SEED_BASE = 300000, 400000


def cup_crops(env_name: str, seeds: range, hidden: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(n, 3, 48, 48)`` float crops around the red cup of each seed's first frame and the support heights."""
    from lerobot_ahead.envs.factory import make_dynamic_scene_env

    env = make_dynamic_scene_env(env_name, speed_cm_s=0.0)
    geoms = env.scene.support_geoms(env.model)
    if not geoms:
        raise SystemExit(f"support_height_readability: {env_name} has no support geoms to show or hide")
    if hidden:
        env.model.geom_rgba[geoms, 3] = 0.0
    crops, heights = [], []
    try:
        for seed in seeds:
            observation, _ = env.reset(seed=seed)
            image = observation["pixels"]["front"]
            red = (image[..., 0] > 100) & (image[..., 1] < 60) & (image[..., 2] < 60)
            rows, cols = np.nonzero(red)
            if rows.size == 0:
                continue  # the cup out of view: no crop to read (the row's test_crops says how many were used)
            r, c = int(rows.mean()), int(cols.mean())
            padded = np.pad(image, ((CROP_HALF_PX,) * 2, (CROP_HALF_PX,) * 2, (0, 0)))
            crop = padded[r : r + 2 * CROP_HALF_PX, c : c + 2 * CROP_HALF_PX]
            crops.append(crop.transpose(2, 0, 1).astype(np.float32) / 255.0)
            heights.append(env.scene.support_height())
    finally:
        env.close()
    return np.stack(crops), np.asarray(heights, dtype=np.float32)


def height_regressor() -> nn.Module:
    """Three 3x3 conv blocks with pooling and an MLP: 48x48 -> one number."""
    blocks = []
    for c_in, c_out in ((3, 32), (32, 64), (64, 64)):
        blocks += [nn.Conv2d(c_in, c_out, 3, padding=1), nn.GELU(), nn.MaxPool2d(2)]
    side = 2 * CROP_HALF_PX // 8
    return nn.Sequential(*blocks, nn.Flatten(), nn.Linear(64 * side * side, 128), nn.GELU(), nn.Linear(128, 1))


def readability(env_name: str, hidden: bool, n_train: int, n_test: int, steps: int, seed: int = 0) -> dict:
    """Train the regressor on ``n_train`` crops, report its height error on ``n_test`` others."""
    start = time.perf_counter()
    x_train, y_train = cup_crops(env_name, range(TRAIN_SEED_BASE, TRAIN_SEED_BASE + n_train), hidden)
    x_test, y_test = cup_crops(env_name, range(TEST_SEED_BASE, TEST_SEED_BASE + n_test), hidden)
    mean, scale = float(y_train.mean()), float(y_train.std()) or 1.0
    x_train, x_test = torch.from_numpy(x_train), torch.from_numpy(x_test)
    target = torch.from_numpy((y_train - mean) / scale)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = height_regressor()
    optimizer = torch.optim.AdamW(net.parameters(), 1e-3, weight_decay=1e-4)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, 1e-3, total_steps=max(steps, 1))
    for _ in range(steps):
        batch = torch.from_numpy(rng.integers(0, len(x_train), 64))
        shift = tuple(int(s) for s in rng.integers(-3, 4, 2))
        loss = (net(torch.roll(x_train[batch], shift, (2, 3))).squeeze(1) - target[batch]).abs().mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        schedule.step()
    net.eval()
    with torch.no_grad():
        predicted = net(x_test).squeeze(1).numpy() * scale + mean
    error = np.abs(predicted - y_test)
    correlation = float(np.corrcoef(predicted, y_test)[0, 1]) if len(y_test) > 1 and predicted.std() > 0 else 0.0
    return {
        "env": env_name,
        "supports": "hidden" if hidden else "shown",
        "train_crops": len(y_train),
        "test_crops": len(y_test),
        "steps": steps,
        "height_mae_cm": float(error.mean() * 100),
        "height_mae_stderr_cm": float(error.std(ddof=1) / np.sqrt(len(error)) * 100) if len(error) > 1 else 0.0,
        "mean_predictor_mae_cm": float(np.abs(y_test - mean).mean() * 100),
        "true_height_std_cm": float(y_test.std() * 100),
        "correlation": correlation,
        "seconds": time.perf_counter() - start,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", nargs="+", default=list(SUPPORT_SCENES), choices=SUPPORT_SCENES)
    parser.add_argument("--supports", nargs="+", default=["hidden", "shown"], choices=["hidden", "shown"])
    parser.add_argument("--train", type=int, default=1500)
    parser.add_argument("--test", type=int, default=300)
    parser.add_argument("--steps", type=int, default=800)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    if args.train < 2 or args.test < 2:
        parser.error("--train and --test need at least 2 episodes each")
    torch.set_num_threads(args.threads)
    meta = {"machine": platform.machine(), "cpus": os.cpu_count()}
    # rows of other scenes or settings already in --out are kept (a run per scene adds to one file)
    rows = json.loads(args.out.read_text())["results"] if args.out.exists() else []
    for env_name in args.env:
        for supports in args.supports:
            row = readability(env_name, supports == "hidden", args.train, args.test, args.steps)
            row["command"] = (
                f"python benchmarks/support_height_readability.py --env {env_name} --supports {supports} "
                f"--train {args.train} --test {args.test} --steps {args.steps}"
            )
            rows = [r for r in rows if (r["env"], r["supports"]) != (env_name, supports)] + [row]
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps({"meta": meta, "results": rows}, indent=2) + "\n")
            print(
                f"{env_name} supports {supports}: height MAE {row['height_mae_cm']:.2f} ± "
                f"{row['height_mae_stderr_cm']:.2f} cm (the mean alone {row['mean_predictor_mae_cm']:.2f}), "
                f"correlation {row['correlation']:.2f} ({row['seconds']:.0f} s)",
                flush=True,
            )
    print("\n| scene | supports | height MAE [cm] | the mean alone [cm] | correlation |\n|---|---|---:|---:|---:|")
    for row in rows:
        print(
            f"| {row['env']} | {row['supports']} | {row['height_mae_cm']:.2f} ± {row['height_mae_stderr_cm']:.2f} | "
            f"{row['mean_predictor_mae_cm']:.2f} | {row['correlation']:.2f} |"
        )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
