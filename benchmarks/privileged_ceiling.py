"""Ceiling of behaviour cloning on the static demonstrations: a decoder given the *true* cup-to-TCP offset.

    .venv/bin/python benchmarks/privileged_ceiling.py --dataset.repo_id local/static_jitter_4scenes_rel \\
        --dataset.root data/static_jitter_4scenes_rel --env dyn_conveyor --inputs tcp_zyg tcp_xy joints \\
        --bias-cm 0 1 2 --episodes 50 [--steps 4000] [--seed-base 100000] \\
        [--out docs/benchmarks/privileged_ceiling.json]

Paper: Section 3 (the frozen VLA maps what it perceives to an action chunk) and Appendix B (success
criteria). `minivla` grasps in a few percent of static episodes (docs/minivla.md); this separates what
its action decoder can learn from what its vision gives it. A small MLP is cloned, by the same relative
8-step chunk L1 as `minivla` (x, y, z, yaw offsets from the TCP, gripper absolute), from the recorded
frames of one scene, with the privileged offset ``observation.privileged.object_position - TCP`` in
place of the image, plus one of these proprioceptive inputs:

* ``tcp_zyg``: TCP z, yaw and gripper opening (what the shipped `minivla` reads, ``state_dims: [2, 3, 4]``);
* ``tcp_xy``: those plus the TCP's x, y;
* ``joints``: those plus the seven joint angles (the full ``observation.state``).

It then drives the env in closed loop (re-queried every step, the env's default 158 ms latency), reading
the true offset every step, optionally displaced by a constant per-episode bias of ``--bias-cm`` in a
seeded random horizontal direction: how precisely the vision must locate the cup. Success is the env's
``is_success``; the +- is the binomial standard error. Episode ``i`` uses seed ``seed_base + i``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch
from torch import nn

CHUNK = 8
INPUTS = {"tcp_zyg": [2, 3, 4], "tcp_xy": [0, 1, 2, 3, 4], "joints": list(range(12))}
EPISODE_S = 10.0  # the envs' 300-step episode at 30 Hz


def wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def load_frames(repo_id: str, root: str, task: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(state (n, 12), object position (n, 3), relative chunk (n, 8 * 5)) of every frame of ``task``."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset(repo_id, root=root)
    if "observation.privileged.object_position" not in dataset.meta.features:
        raise SystemExit(
            f"privileged_ceiling: {root} has no observation.privileged.object_position; expose it with "
            "lerobot-ahead-expose-privileged (scripts/make_static_vla_data.sh does)"
        )
    tasks = dataset.meta.tasks
    if task not in tasks.index:
        raise SystemExit(f"privileged_ceiling: task {task!r} not in {root}; its tasks: {list(tasks.index)}")
    columns = ["observation.state", "action", "observation.privileged.object_position", "episode_index", "task_index"]
    table = dataset.hf_dataset.select_columns(columns).with_format("numpy")[:]  # one batch, not row by row
    keep = table["task_index"].reshape(-1) == int(tasks.loc[task, "task_index"])
    state, action = table["observation.state"][keep], table["action"][keep]
    cup, episode = table["observation.privileged.object_position"][keep], table["episode_index"][keep].reshape(-1)
    return state.astype(np.float32), cup.astype(np.float32), relative_chunks(state, action, episode)


def relative_chunks(state: np.ndarray, action: np.ndarray, episode: np.ndarray) -> np.ndarray:
    """(n, 8 * 5): each frame's next 8 actions, x, y, z, yaw relative to its TCP, gripper absolute."""
    n = len(state)
    ahead = np.minimum(np.arange(n)[:, None] + np.arange(CHUNK)[None], n - 1)
    last = np.zeros(n, dtype=int)  # the chunk is padded with the episode's last action, as LeRobot pads it
    for e in np.unique(episode):
        rows = np.flatnonzero(episode == e)
        last[rows] = rows[-1]
    ahead = np.where(episode[ahead] == episode[:, None], ahead, last[:, None])
    chunk = action[ahead].astype(np.float32)
    chunk[..., :3] -= state[:, None, :3]
    chunk[..., 3] = wrap(chunk[..., 3] - state[:, None, 3])
    return chunk.reshape(n, -1)


def collect_frames(
    env_type: str, episodes: int, seed_base: int, jitter_rad: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same arrays as :func:`load_frames`, from the scene's static expert rolled out in this process
    (no images, so a few hundred episodes take minutes instead of the recorder's hour). As the recorder
    does, only successful episodes are kept; seeds ``seed_base ..`` (training seeds, never evaluation)."""
    from lerobot.envs.configs import EnvConfig

    from lerobot_ahead.scripts.drivers import ExpertDriver

    cfg = EnvConfig.get_choice_class(env_type)(speed_cm_s=0.0, initial_pose_jitter_rad=jitter_rad)
    driver = ExpertDriver(cfg)
    states, actions, cups, episode_ids = [], [], [], []
    kept, seed = 0, seed_base
    try:
        while kept < episodes:
            observation, _ = driver.reset(seed)
            seed += 1
            rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
            done, info = False, {}
            while not done:
                action = driver.act(observation)
                rows.append((observation["agent_pos"], action, driver.env.privileged_state().object_position))
                observation, _, terminated, truncated, info = driver.step(action)
                done = terminated or truncated
            if not info.get("is_success"):
                continue
            for state, action, cup in rows:
                states.append(state)
                actions.append(action)
                cups.append(cup)
                episode_ids.append(kept)
            kept += 1
    finally:
        driver.close()
    state, action = np.asarray(states, np.float32), np.asarray(actions, np.float32)
    episode = np.asarray(episode_ids)
    print(f"collected {kept} successful expert episodes of {seed - seed_base} (seeds {seed_base}..{seed - 1})")
    return state, np.asarray(cups, np.float32), relative_chunks(state, action, episode)


class ClonedDecoder:
    """MLP (offset, proprio) -> relative chunk, mean-std normalized, L1, AdamW with cosine decay."""

    def __init__(self, state_dims: list[int], x: np.ndarray, y: np.ndarray, steps: int, seed: int) -> None:
        torch.manual_seed(seed)
        self.state_dims = state_dims
        self.x_mean, self.x_std = x.mean(0), x.std(0) + 1e-6
        self.y_mean, self.y_std = y.mean(0), y.std(0) + 1e-6
        inputs = torch.tensor((x - self.x_mean) / self.x_std)
        targets = torch.tensor((y - self.y_mean) / self.y_std)
        width = 256
        self.net = nn.Sequential(
            nn.Linear(x.shape[1], width), nn.GELU(), nn.Linear(width, width), nn.GELU(), nn.Linear(width, y.shape[1])
        )
        optimizer = torch.optim.AdamW(self.net.parameters(), 1e-3, weight_decay=1e-4)
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, steps)
        generator = torch.Generator().manual_seed(seed)
        for _ in range(steps):
            rows = torch.randint(0, len(inputs), (256,), generator=generator)
            loss = (self.net(inputs[rows]) - targets[rows]).abs().mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            schedule.step()
        self.final_l1 = float(loss.detach())
        self.net.eval()

    @staticmethod
    def features(state: np.ndarray, cup: np.ndarray, state_dims: list[int]) -> np.ndarray:
        return np.concatenate([cup - state[:, :3], state[:, state_dims]], axis=1).astype(np.float32)

    def act(self, state: np.ndarray, cup: np.ndarray) -> np.ndarray:
        x = (self.features(state[None], cup[None], self.state_dims) - self.x_mean) / self.x_std
        with torch.no_grad():
            chunk = self.net(torch.tensor(x, dtype=torch.float32)).numpy()[0] * self.y_std + self.y_mean
        first = chunk.reshape(CHUNK, -1)[0].astype(np.float64)
        first[:3] += state[:3]
        first[3] = wrap(first[3] + state[3])
        return first


def closed_loop(env_type: str, decoder: ClonedDecoder, episodes: int, seed_base: int, bias_cm: float) -> int:
    from lerobot_ahead.envs.factory import make_dynamic_scene_env

    env = make_dynamic_scene_env(env_type, speed_cm_s=0.0)
    successes = 0
    try:
        for i in range(episodes):
            observation, _ = env.reset(seed=seed_base + i)
            direction = np.random.default_rng(seed_base + i).normal(size=2)
            bias = np.zeros(3)
            bias[:2] = direction / np.linalg.norm(direction) * bias_cm / 100.0
            info: dict = {}
            done = False
            while not done:
                cup = (env.privileged_state().object_position + bias).astype(np.float32)
                observation, _, terminated, truncated, info = env.step(decoder.act(observation["agent_pos"], cup))
                done = terminated or truncated or env.data.time >= EPISODE_S
            successes += bool(info.get("is_success"))
    finally:
        env.close()
    return successes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset.repo_id", dest="repo_id", default="local/static_jitter_4scenes_rel")
    parser.add_argument("--dataset.root", dest="root", default="data/static_jitter_4scenes_rel")
    parser.add_argument(
        "--collect",
        type=int,
        default=0,
        help="train on this many successful expert episodes rolled out here instead of the dataset",
    )
    parser.add_argument("--collect-seed-base", type=int, default=0)
    parser.add_argument("--collect-jitter-rad", type=float, default=0.2, help="start-pose jitter of collected episodes")
    parser.add_argument("--env", default="dyn_conveyor")
    parser.add_argument("--inputs", nargs="+", default=list(INPUTS), choices=list(INPUTS))
    parser.add_argument("--bias-cm", nargs="+", type=float, default=[0.0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--seed", type=int, default=0, help="training seed of the MLP")
    parser.add_argument("--seed-base", type=int, default=100000)
    parser.add_argument("--out", default="docs/benchmarks/privileged_ceiling.json")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)

    import lerobot_ahead  # noqa: F401  (registers the env configs)
    from lerobot_ahead.envs.scenes import SCENES

    if args.env not in SCENES:
        raise SystemExit(f"privileged_ceiling: unknown --env {args.env!r}; scenes: {sorted(SCENES)}")
    task = SCENES[args.env]().spec.task_description
    if args.collect > 0:
        state, cup, chunk = collect_frames(args.env, args.collect, args.collect_seed_base, args.collect_jitter_rad)
        source = f"collected: {args.collect} expert episodes, seeds {args.collect_seed_base}.."
        source += f", start-pose jitter {args.collect_jitter_rad} rad"
    else:
        state, cup, chunk = load_frames(args.repo_id, args.root, task)
        source = args.root
    print(f"{args.env}: {len(state)} frames of {task!r}", flush=True)
    rows = []
    for name in args.inputs:
        start = time.perf_counter()
        decoder = ClonedDecoder(
            INPUTS[name], ClonedDecoder.features(state, cup, INPUTS[name]), chunk, args.steps, args.seed
        )
        for bias in args.bias_cm:
            wins = closed_loop(args.env, decoder, args.episodes, args.seed_base, bias)
            rate = wins / args.episodes
            row = {
                "env": args.env,
                "inputs": name,
                "state_dims": INPUTS[name],
                "bias_cm": bias,
                "episodes": args.episodes,
                "successes": wins,
                "pc_success": 100 * rate,
                "stderr": 100 * math.sqrt(rate * (1 - rate) / args.episodes),
                "seed_base": args.seed_base,
                "train_steps": args.steps,
                "train_seed": args.seed,
                "final_train_l1": decoder.final_l1,
                "frames": len(state),
                "dataset": source,
                "wall_s": time.perf_counter() - start,
            }
            rows.append(row)
            rate_text = f"{row['pc_success']:5.1f}% +- {row['stderr']:.1f} ({wins}/{args.episodes})"
            print(f"{name:8s} bias {bias:3.1f} cm: {rate_text}", flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    previous = json.loads(out.read_text())["results"] if out.exists() else []
    fresh = {(r["env"], r["inputs"], r["bias_cm"]) for r in rows}
    results = [r for r in previous if (r["env"], r["inputs"], r["bias_cm"]) not in fresh] + rows
    meta = {
        "command": "python benchmarks/privileged_ceiling.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    out.write_text(json.dumps({"meta": meta, "results": results}, indent=2) + "\n")
    print("\n| env | inputs | bias (cm) | episodes | success (+- s.e.) |\n|---|---|---:|---:|---:|")
    for r in results:
        rate_text = f"{r['pc_success']:.1f}% +- {r['stderr']:.1f}"
        print(f"| {r['env']} | {r['inputs']} | {r['bias_cm']:.0f} | {r['episodes']} | {rate_text} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
