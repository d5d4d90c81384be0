"""Success rate of a trained LeRobot policy checkpoint per env cell (the paper's speed-table protocol).

    .venv/bin/python benchmarks/policy_success.py --policy.path PATH --label NAME \\
        --env dyn_conveyor --regime constant --speeds 0 10 20 30 40 --latency-ms 90 \\
        [--episodes 100] [--seed-base 100000] [--n-action-steps N] [--episode-length STEPS] \\
        [--train-seed K] [--device cpu] [--workers 2] [--out docs/benchmarks/policy_success.json] \\
        [--fresh] [--videos 2 --video-dir outputs/policy_success_videos] [--oracle-object-lead-s 0 0.5]
    .venv/bin/python benchmarks/policy_success.py --markdown docs/benchmarks/policy_success.json

Paper: Section 5 "Protocol and configuration" and Appendix B "Statistical Protocol" / "Success Criteria".
A cell is (label, training seed, env, regime, speed, latency, n_action_steps, episode length); every
combination of the ``--env``/``--regime``/``--speeds``/``--latency-ms`` values given is one cell and one
JSON record. Success is the env's own ``info["is_success"]`` (the paper's criteria, implemented in the
scenes), read by LeRobot's ``eval_policy``.

Protocol choices (the paper leaves them open):

* Episode ``i`` of a cell uses env seed ``seed_base + i`` (default 100000; training data used seeds
  below it). Every method and every cell sees the same seed schedule, as the paper requires. Before
  each episode the torch/numpy/python RNGs are seeded with the same number (LeRobot's ``set_seed``), so
  an episode's outcome depends on its seed only, never on how the cell was split across ``--workers``.
* Episodes run in-process through LeRobot's own machinery, as ``lerobot-eval`` does: ``make_env``,
  ``make_policy`` from the checkpoint, the checkpoint's pre/post processors (with lerobot-eval's
  device and rename overrides), the env's processors, and ``eval_policy`` (one episode per call, so
  that the per-episode seeding above holds). A gymnasium vector wrapper only counts steps to report
  episode lengths.
* The ± of one record is the binomial standard error sqrt(p(1-p)/n). The paper reports mean ± SE
  across 5 training seeds (100 rollouts each): run each checkpoint with its ``--train-seed`` under one
  label, and ``--markdown`` reports mean ± SE across the seed means for cells with several seeds.

``--oracle-object-lead-s L``: the privileged ceiling of predict-then-act (paper Sec. 4) for a policy: every
frame it sees shows the target object where the scene's motion law puts it ``L`` seconds ahead (its
rendered geoms moved, its physics untouched, the robot as it is; only while the object still follows that
law), a perfect prediction of the object. Off (0) by default; a cell with a lead is its own cell.
``--oracle-lead-full-distance-cm D`` makes that lead a horizon chosen per step: ``L * min(1, d / D)`` with
``d`` the hand's horizontal distance to the object, so the full lead while the hand is far and none once it
is on the object. ``--oracle-splice`` (an AHEAD policy, with a lead): the policy sees the real frame and
splices the oracle frame's tokens at its own selection instead of its prediction (the hand's tokens kept
current as it is configured), so the cell measures the closed-loop ceiling of AHEAD's splice: a perfect
prediction of the selected tokens. ``--oracle-splice-blend b`` splices ``current + b (oracle - current)``
there instead: how close to perfect a prediction must come before the VLA acts on it. ``--oracle-splice-copy``
splices, at each selected position, the current frame's token nearest to the oracle's there: the best a
prediction that only copies current tokens to new places can do.

Resumable: cells already in the JSON are skipped (``--fresh`` reruns the requested cells; other cells
in the file are kept). The JSON is rewritten atomically (temp file + ``os.replace``) after every finished
cell, merged under a file lock with what is on disk, so several runs (e.g. two methods) can share a file.
A stored cell measured with other ``--episodes``/``--seed-base``/policy path is kept (with a note) until
``--fresh``. Progress: a line per episode and per finished worker chunk on stdout; LeRobot's own tqdm
bars go to stderr (``2>/dev/null`` for a clean log).
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import hashlib
import itertools
import json
import logging
import math
import os
import sys
import tempfile
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor, as_completed
from datetime import UTC, datetime
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

DEFAULT_OUT = "docs/benchmarks/policy_success.json"
DEFAULT_SEED_BASE = 100_000
DEFAULT_VIDEO_DIR = "outputs/policy_success_videos"

log = logging.getLogger("policy_success")


class BenchmarkInputError(ValueError):
    """Bad command-line input: printed without a traceback, exit status 2."""


# --------------------------------------------------------------------------------------------- cells
def cell_key(cell: dict) -> str:
    """Unique key of a cell; everything that changes what is measured is in it."""
    seed = "-" if cell.get("train_seed") is None else cell["train_seed"]
    nas = "-" if cell.get("n_action_steps") is None else cell["n_action_steps"]
    return (
        f"{cell['label']}|train_seed={seed}|{cell['env']}|{cell['regime']}|{cell['speed_cm_s']:g}cm/s|"
        f"{cell['latency_ms']:g}ms|nas={nas}|len={cell['episode_length']}"
        + ("" if not cell.get("gripper_levels") else "|grip=" + ",".join(f"{v:g}" for v in cell["gripper_levels"]))
        + ("" if not cell.get("oracle_object_lead_s") else f"|oracle_lead={cell['oracle_object_lead_s']:g}s")
        + ("" if not cell.get("oracle_lead_full_distance_cm") else f"@{cell['oracle_lead_full_distance_cm']:g}cm")
        + ("|oracle_splice" if cell.get("oracle_splice") else "")
        + ("" if cell.get("oracle_splice_blend", 1.0) == 1.0 else f"@blend={cell['oracle_splice_blend']:g}")
        + ("@copy" if cell.get("oracle_splice_copy") else "")
        + ("@latent" if cell.get("oracle_splice_latent") else "")
    )


def chunk_ranges(episodes: int, workers: int) -> list[tuple[int, int]]:
    """Split episode indices ``0..episodes-1`` into at most ``workers`` contiguous ``[start, stop)`` ranges."""
    n = max(1, min(workers, episodes))
    bounds = [round(k * episodes / n) for k in range(n + 1)]
    return [(a, b) for a, b in itertools.pairwise(bounds) if b > a]


def make_env_config(env: str, speed_cm_s: float, regime: str, latency_ms: float | None, episode_length: int | None):
    """The scene's LeRobot env config; the config's own validation raises ``BenchmarkInputError``."""
    from lerobot.envs.configs import EnvConfig

    import lerobot_ahead  # noqa: F401  (registers the envs and policies)
    from lerobot_ahead.envs.configs import ENV_CONFIGS

    if env not in ENV_CONFIGS:
        raise BenchmarkInputError(f"unknown env {env!r}; valid envs: {', '.join(sorted(ENV_CONFIGS))}")
    kwargs = {"speed_cm_s": float(speed_cm_s), "regime": regime, "episode_length": episode_length}
    if latency_ms is not None:
        kwargs["latency_ms"] = float(latency_ms)
    try:
        return EnvConfig.get_choice_class(env)(**kwargs)
    except ValueError as err:
        raise BenchmarkInputError(str(err)) from err


def load_policy_config(path: str, n_action_steps: int | None = None, device: str | None = None):
    """``PreTrainedConfig.from_pretrained`` as lerobot-eval does, with the optional overrides checked."""
    import lerobot.policies  # noqa: F401  (registers LeRobot's built-in policy configs, as lerobot-eval's imports do)
    from lerobot.configs.policies import PreTrainedConfig

    import lerobot_ahead  # noqa: F401  (and ours)

    local = Path(path)
    if local.exists() and not (local / "config.json").is_file():
        raise BenchmarkInputError(f"--policy.path {path}: no config.json in this directory (not a policy checkpoint)")
    if not local.exists() and (path.startswith((".", "/", "~")) or path.count("/") != 1):
        raise BenchmarkInputError(f"--policy.path {path}: no such directory (and not a Hub repo id 'org/name')")
    try:
        policy_cfg = PreTrainedConfig.from_pretrained(path)
    except Exception as err:  # Hub/cache lookups raise many types; the message is what matters
        raise BenchmarkInputError(f"--policy.path {path}: cannot load the policy config: {err}") from err
    policy_cfg.pretrained_path = local if local.exists() else path
    if device is not None:
        policy_cfg.device = device
    if n_action_steps is not None:
        if not hasattr(policy_cfg, "n_action_steps"):
            raise BenchmarkInputError(f"--n-action-steps: policy type {policy_cfg.type!r} has no n_action_steps")
        chunk = getattr(policy_cfg, "chunk_size", None) or getattr(policy_cfg, "horizon", None)
        if n_action_steps < 1 or (chunk is not None and n_action_steps > chunk):
            raise BenchmarkInputError(f"--n-action-steps={n_action_steps} must be in [1, {chunk}] (the chunk size)")
        policy_cfg.n_action_steps = n_action_steps
    return policy_cfg


def build_cells(args: argparse.Namespace) -> list[dict]:
    """Validate the inputs and expand them into cells (one dict each, picklable for the workers)."""
    if not args.label or "|" in args.label:
        raise BenchmarkInputError("--label must be a non-empty name without '|'")
    if args.episodes < 1 or args.workers < 1 or args.videos < 0:
        raise BenchmarkInputError("--episodes and --workers must be >= 1, --videos >= 0")
    if args.seed_base < 0:
        raise BenchmarkInputError("--seed-base must be >= 0")
    if any(not (lead >= 0.0 and math.isfinite(lead)) for lead in args.oracle_object_lead_s):
        raise BenchmarkInputError("--oracle-object-lead-s: give finite leads >= 0 [s] (0: the real frame)")
    if any(not (d > 0.0 and math.isfinite(d)) for d in args.oracle_lead_full_distance_cm or []):
        raise BenchmarkInputError("--oracle-lead-full-distance-cm: give finite distances > 0 [cm]")
    if args.oracle_splice and not all(args.oracle_object_lead_s):
        raise BenchmarkInputError("--oracle-splice splices the oracle frame: give --oracle-object-lead-s > 0")
    if not (0.0 <= args.oracle_splice_blend <= 1.0):
        raise BenchmarkInputError("--oracle-splice-blend: give a fraction in [0, 1] (1: the oracle's tokens)")
    if args.oracle_splice_blend != 1.0 and not args.oracle_splice:
        raise BenchmarkInputError("--oracle-splice-blend blends the oracle splice: give --oracle-splice too")
    if args.oracle_splice_copy and (not args.oracle_splice or args.oracle_splice_blend != 1.0):
        raise BenchmarkInputError("--oracle-splice-copy copies for the oracle splice: give --oracle-splice, no blend")
    if args.oracle_splice_latent and (not args.oracle_splice or args.oracle_splice_copy):
        raise BenchmarkInputError("--oracle-splice-latent decodes the oracle splice: give --oracle-splice, no copy")
    if args.oracle_lead_full_distance_cm and not any(args.oracle_object_lead_s):
        raise BenchmarkInputError("--oracle-lead-full-distance-cm scales a lead: give --oracle-object-lead-s > 0")
    if not args.speeds:
        raise BenchmarkInputError("--speeds: give at least one speed [cm/s]")
    for env in args.env:  # unknown env names first: they make every other message moot
        make_env_config(env, 0.0, "constant", None, None)
    policy_cfg = load_policy_config(args.policy_path, args.n_action_steps, args.device)
    cells = []
    for env in args.env:
        for regime in args.regime:
            grid = itertools.product(
                args.latency_ms or [None], args.oracle_object_lead_s, args.oracle_lead_full_distance_cm or [None]
            )
            for latency, lead, full_distance in grid:
                for speed in args.speeds:
                    env_cfg = make_env_config(env, speed, regime, latency, args.episode_length)
                    cell = {
                        "label": args.label,
                        "train_seed": args.train_seed,
                        "policy_path": str(args.policy_path),
                        "policy_type": policy_cfg.type,
                        "device": args.device,
                        "env": env,
                        "regime": regime,
                        "speed_cm_s": float(speed),
                        "latency_ms": float(env_cfg.latency_ms),
                        "n_action_steps": getattr(policy_cfg, "n_action_steps", None),
                        "n_action_steps_override": args.n_action_steps,
                        "gripper_levels": args.gripper_levels,
                        "oracle_object_lead_s": lead,
                        "oracle_lead_full_distance_cm": full_distance if lead else None,
                        "oracle_splice": bool(args.oracle_splice),
                        "oracle_splice_blend": float(args.oracle_splice_blend),
                        "oracle_splice_copy": bool(args.oracle_splice_copy),
                        "oracle_splice_latent": bool(args.oracle_splice_latent),
                        "episode_length": env_cfg.gym_kwargs["max_episode_steps"],
                        "episode_length_override": args.episode_length,
                        "episodes": args.episodes,
                        "seed_base": args.seed_base,
                        "videos": args.videos,
                        "video_dir": str(args.video_dir),
                    }
                    cells.append(cell)
    # A lead of 0 with several full distances is one cell (the distance scales nothing): keep it once.
    return list({cell_key(cell): cell for cell in cells}.values())


# -------------------------------------------------------------------------------------------- worker
_POLICY_CACHE: dict = {}


def _episode_length_wrapper(vec_env):
    """A vector-env wrapper that counts the steps to the first terminated/truncated after each reset."""
    import gymnasium as gym
    import numpy as np

    class EpisodeLengths(gym.vector.VectorWrapper):
        # gymnasium's VectorWrapper does not forward these; LeRobot's rollout uses them.
        def call(self, name, *args, **kwargs):
            return self.env.call(name, *args, **kwargs)

        def get_attr(self, name):
            return self.env.get_attr(name)

        def set_attr(self, name, values):
            return self.env.set_attr(name, values)

        def reset(self, **kwargs):
            self.steps, self.length = 0, None
            return self.env.reset(**kwargs)

        def step(self, actions):
            out = self.env.step(actions)
            self.steps += 1
            if self.length is None and (np.any(out[2]) or np.any(out[3])):
                self.length = self.steps
            return out

    return EpisodeLengths(vec_env)


def _load_policy(cell: dict, env_cfg):
    """Policy, its processors and the env processors, built the way lerobot_eval.eval_main builds them."""
    from lerobot.envs.factory import make_env_pre_post_processors
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    levels = cell.get("gripper_levels")
    cache_key = (cell["policy_path"], cell["n_action_steps_override"], cell["device"], tuple(levels or ()))
    if cache_key not in _POLICY_CACHE:
        policy_cfg = load_policy_config(cell["policy_path"], cell["n_action_steps_override"], cell["device"])
        policy = make_policy(cfg=policy_cfg, env_cfg=env_cfg, rename_map={})
        policy.eval()
        preprocessor, postprocessor = make_pre_post_processors(
            policy_cfg=policy_cfg,
            pretrained_path=str(policy_cfg.pretrained_path),
            preprocessor_overrides={
                "device_processor": {"device": str(policy.config.device)},
                "rename_observations_processor": {"rename_map": {}},
            },
        )
        if levels:  # --gripper-levels: snap the gripper as a checkpoint trained with gripper_levels would
            postprocessor = with_gripper_levels(postprocessor, policy_cfg, levels)
        _POLICY_CACHE[cache_key] = (policy_cfg, policy, preprocessor, postprocessor)
    policy_cfg, policy, preprocessor, postprocessor = _POLICY_CACHE[cache_key]
    env_preprocessor, env_postprocessor = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=policy_cfg)
    return policy_cfg, policy, preprocessor, postprocessor, env_preprocessor, env_postprocessor


def with_gripper_levels(postprocessor, policy_cfg, levels: list[float]):
    """The checkpoint's postprocessor with its gripper snapped to ``levels`` just before the CPU step (a
    ``gripper_levels_processor`` step it already has is replaced)."""
    from lerobot_ahead.policies.processor_pipelines import GripperLevelsProcessorStep, gripper_index

    names = getattr(policy_cfg, "action_feature_names", None)
    step = GripperLevelsProcessorStep(index=gripper_index(names, policy_cfg.action_feature.shape[0]), levels=levels)
    steps = [s for s in postprocessor.steps if not isinstance(s, GripperLevelsProcessorStep)]
    postprocessor.steps = [*steps[:-1], step, steps[-1]]
    return postprocessor


def video_subdir(cell: dict) -> Path:
    return Path(cell["video_dir"]) / "".join(c if c.isalnum() or c in "-_.=" else "_" for c in cell_key(cell))


def run_chunk(cell: dict, start: int, stop: int) -> dict:
    """Episodes ``start..stop-1`` of a cell (env seeds ``seed_base + i``) in this process."""
    import numpy as np
    import torch
    from lerobot.envs.factory import make_env
    from lerobot.scripts.lerobot_eval import eval_policy
    from lerobot.utils.random_utils import set_seed

    env_cfg = make_env_config(
        cell["env"], cell["speed_cm_s"], cell["regime"], cell["latency_ms"], cell["episode_length_override"]
    )
    policy_cfg, policy, pre, post, env_pre, env_post = _load_policy(cell, env_cfg)
    if cell.get("oracle_splice") and not hasattr(policy, "privileged_future_frames"):
        raise BenchmarkInputError(f"--oracle-splice needs an AHEAD policy; {cell['policy_path']} is not one")
    envs = make_env(env_cfg, n_envs=1)
    vec_env = envs[env_cfg.type][0]
    for scene_env in vec_env.envs:  # the privileged oracle render (0: off, the real frame)
        scene_env.unwrapped.oracle_object_lead_s = float(cell.get("oracle_object_lead_s") or 0.0)
        scene_env.unwrapped.oracle_lead_full_distance_m = float(cell.get("oracle_lead_full_distance_cm") or 0.0) / 100
        scene_env.unwrapped.oracle_frame_aside = bool(cell.get("oracle_splice"))

    def oracle_frames() -> torch.Tensor:
        frames = np.stack([scene_env.unwrapped.oracle_frame for scene_env in vec_env.envs])
        return torch.from_numpy(frames).permute(0, 3, 1, 2).float().div(255.0).to(policy.config.device)

    if hasattr(policy, "privileged_future_frames"):  # the loaded policy is cached across cells: set it each time
        policy.privileged_future_frames = oracle_frames if cell.get("oracle_splice") else None
        policy.privileged_future_blend = float(cell.get("oracle_splice_blend", 1.0))
        policy.privileged_future_copy = bool(cell.get("oracle_splice_copy"))
        policy.privileged_future_latent = bool(cell.get("oracle_splice_latent"))
    env = _episode_length_wrapper(vec_env)
    amp = torch.autocast(device_type=policy.config.device) if policy_cfg.use_amp else contextlib.nullcontext()
    t0, episodes = time.time(), []
    try:
        for i in range(start, stop):
            seed = cell["seed_base"] + i
            render = i < cell["videos"]
            if render:
                video_subdir(cell).mkdir(parents=True, exist_ok=True)
                tmp_videos = Path(tempfile.mkdtemp(prefix=".tmp_", dir=video_subdir(cell)))
            else:
                tmp_videos = None
            set_seed(seed)
            t_ep = time.perf_counter()
            with torch.no_grad(), amp:
                info = eval_policy(
                    env=env,
                    policy=policy,
                    env_preprocessor=env_pre,
                    env_postprocessor=env_post,
                    preprocessor=pre,
                    postprocessor=post,
                    n_episodes=1,
                    max_episodes_rendered=1 if render else 0,
                    videos_dir=tmp_videos,
                    start_seed=seed,
                )
            episode = info["per_episode"][0]
            assert episode["seed"] == seed, (episode["seed"], seed)
            record = {
                "seed": seed,
                "success": bool(episode["success"]),
                "length": env.length or env.steps,
                "seconds": time.perf_counter() - t_ep,
            }
            if render and info.get("video_paths"):
                outcome = "success" if record["success"] else "fail"
                target = video_subdir(cell) / f"episode_{i:03d}_seed_{seed}_{outcome}.mp4"
                os.replace(info["video_paths"][0], target)
                os.rmdir(tmp_videos)
                record["video"] = str(target)
            episodes.append(record)
            print(
                f"  {cell['label']} {cell['env']} {cell['regime']} {cell['speed_cm_s']:g} cm/s seed {seed}: "
                f"{'success' if record['success'] else 'fail'} after {record['length']} steps "
                f"({record['seconds']:.1f} s)",
                flush=True,
            )
    finally:
        env.close()
    device = str(policy.config.device)
    return {"start": start, "stop": stop, "t0": t0, "t1": time.time(), "device": device, "episodes": episodes}


def _worker_init() -> None:
    import torch

    torch.set_num_threads(1)
    logging.basicConfig(level=logging.WARNING)


# --------------------------------------------------------------------------------------------- merge
def make_record(cell: dict, chunks: list[dict]) -> dict:
    """One JSON record from a cell's finished chunks."""
    import lerobot

    episodes = sorted((e for c in chunks for e in c["episodes"]), key=lambda e: e["seed"])
    n = len(episodes)
    successes = sum(e["success"] for e in episodes)
    rate = successes / n
    steps = sum(e["length"] for e in episodes)
    worker_seconds = sum(e["seconds"] for e in episodes)
    record = {k: v for k, v in cell.items() if k not in ("videos", "video_dir")}
    record.update(
        {
            "key": cell_key(cell),
            "device": chunks[0]["device"],
            "episodes": n,
            "successes": successes,
            "rate": rate,
            "stderr": math.sqrt(rate * (1 - rate) / n),
            "pc_success": 100 * rate,
            "pc_stderr": 100 * math.sqrt(rate * (1 - rate) / n),
            "mean_episode_length": steps / n,
            "steps": steps,
            "seconds": max(c["t1"] for c in chunks) - min(c["t0"] for c in chunks),
            "worker_seconds": worker_seconds,
            "seconds_per_step": worker_seconds / max(steps, 1),
            "seed_range": [episodes[0]["seed"], episodes[-1]["seed"]],  # inclusive: seed_base .. seed_base + n - 1
            "successes_by_seed": [int(e["success"]) for e in episodes],
            "episode_lengths": [e["length"] for e in episodes],
            "videos": [e["video"] for e in episodes if "video" in e],
            "workers": len(chunks),
            "lerobot_version": getattr(lerobot, "__version__", "unknown"),
            "finished_at": datetime.now(UTC).isoformat(timespec="seconds"),
        }
    )
    return record


def run_cell(cell: dict, workers: int = 1, pool: ProcessPoolExecutor | None = None) -> dict:
    """All episodes of one cell: in this process (``workers == 1``) or split across ``pool``'s workers."""
    ranges = chunk_ranges(cell["episodes"], workers)
    if pool is None or len(ranges) == 1:
        return make_record(cell, [run_chunk(cell, a, b) for a, b in ranges])
    return make_record(cell, [f.result() for f in [pool.submit(run_chunk, cell, a, b) for a, b in ranges]])


# ---------------------------------------------------------------------------------------------- json
def read_results(path: Path) -> dict[str, dict]:
    if not path.exists():
        return {}
    try:
        rows = json.loads(path.read_text())["results"]
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise BenchmarkInputError(f"{path} exists but is not a policy_success JSON ({err}); not touching it") from err
    return {r["key"]: r for r in rows}


def save_records(path: Path, records: list[dict]) -> None:
    """Merge ``records`` into the JSON on disk (under a lock) and replace the file atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:16]
    with open(Path(tempfile.gettempdir()) / f"policy_success_{digest}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        results = read_results(path)
        results.update({r["key"]: r for r in records})
        meta = {
            "command": "python benchmarks/policy_success.py",
            "protocol": "episode i of a cell uses env seed seed_base + i; stderr = sqrt(p(1-p)/n)",
        }
        payload = json.dumps({"meta": meta, "results": [results[k] for k in sorted(results)]}, indent=2)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(payload + "\n")
            os.chmod(tmp, 0o644)  # mkstemp creates 0600
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise


# ------------------------------------------------------------------------------------------ markdown
def render_markdown(rows: list[dict]) -> str:
    """One row per cell; cells measured with several training seeds are merged (mean ± SE of seed means)."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        lead = r.get("oracle_object_lead_s")
        full = r.get("oracle_lead_full_distance_cm")
        label = r["label"]
        if lead:
            label += f" (oracle lead {lead:g} s" + (f", full at >= {full:g} cm)" if full else ")")
            label += " spliced at AHEAD's selection" if r.get("oracle_splice") else ""
            blend = r.get("oracle_splice_blend", 1.0)
            label += f", {blend:g} of the way from the current tokens" if blend != 1.0 else ""
            label += ", copied from the nearest current token" if r.get("oracle_splice_copy") else ""
            label += ", decoded from its own latent" if r.get("oracle_splice_latent") else ""
        groups[(label, r["env"], r["regime"], r["speed_cm_s"], r["latency_ms"], r.get("n_action_steps"))].append(r)
    lines = [
        "| method | env | regime | speed [cm/s] | latency [ms] | n_action_steps | episodes | success [%] | ± over |",
        "|---|---|---|---:|---:|---:|---:|---:|---|",
    ]
    order = sorted(groups, key=lambda g: (g[1], g[2], g[0], g[4], str(g[5]), g[3]))
    for group in order:
        members = groups[group]
        label, env, regime, speed, latency, nas = group
        episodes = sum(r["episodes"] for r in members)
        if len(members) > 1:
            rates = [r["rate"] for r in members]
            mean = sum(rates) / len(rates)
            se = math.sqrt(sum((x - mean) ** 2 for x in rates) / (len(rates) - 1) / len(rates))
            over = f"{len(members)} training seeds"
        else:
            mean, se, over = members[0]["rate"], members[0]["stderr"], "episodes (binomial)"
        lengths = {r["episode_length"] for r in members}
        note = "" if len(lengths) == 1 else f" (episode lengths {sorted(lengths)})"
        lines.append(
            f"| {label} | {env} | {regime} | {speed:g} | {latency:g} | {'—' if nas is None else nas} | {episodes} | "
            f"{100 * mean:.1f} ± {100 * se:.1f} | {over}{note} |"
        )
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------- main
def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--policy.path", "--policy-path", dest="policy_path", help="checkpoint dir or Hub repo id")
    parser.add_argument("--label", help="method name in the table (e.g. minivla, ahead)")
    parser.add_argument("--env", nargs="+", default=["dyn_conveyor"])
    parser.add_argument("--regime", nargs="+", default=["constant"])
    parser.add_argument("--speeds", nargs="+", type=float, default=[0.0, 10.0, 20.0, 30.0, 40.0])
    parser.add_argument("--latency-ms", nargs="+", type=float, default=None, help="default: the env's (158 ms)")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed-base", type=int, default=DEFAULT_SEED_BASE)
    parser.add_argument("--n-action-steps", type=int, default=None, help="override the checkpoint's")
    parser.add_argument(
        "--gripper-levels",
        nargs="+",
        type=float,
        default=None,
        help="snap the gripper command to the nearest of these (e.g. 0 0.2 1; policy's gripper_levels)",
    )
    parser.add_argument(
        "--oracle-object-lead-s",
        nargs="+",
        type=float,
        default=[0.0],
        help="privileged ceiling of predict-then-act: the policy sees the target object rendered where it will "
        "be this many seconds ahead, the robot as it is (0, the default: the real frame)",
    )
    parser.add_argument(
        "--oracle-lead-full-distance-cm",
        nargs="+",
        type=float,
        default=None,
        help="scale the oracle lead by the hand's horizontal distance to the object: the full lead at this "
        "distance or further, linearly less nearer, none at contact (default: a fixed lead)",
    )
    parser.add_argument(
        "--oracle-splice",
        action="store_true",
        help="an AHEAD policy splices the oracle frame's tokens at its own selection (the real frame observed): "
        "the closed-loop ceiling of its splice",
    )
    parser.add_argument(
        "--oracle-splice-blend",
        type=float,
        default=1.0,
        help="with --oracle-splice: splice current + b (oracle - current) at the selection, b in [0, 1]: how "
        "close to perfect a prediction must be for the VLA to act on it (default 1: the oracle's tokens)",
    )
    parser.add_argument(
        "--oracle-splice-copy",
        action="store_true",
        help="with --oracle-splice: at each selected position the current frame's token nearest to the oracle's: "
        "the ceiling of a prediction that only moves current tokens",
    )
    parser.add_argument(
        "--oracle-splice-latent",
        action="store_true",
        help="with --oracle-splice: the world model's decoding of the oracle tokens' own latent at the policy's "
        "horizon: the ceiling of any dynamics for its encoder and decoder",
    )
    parser.add_argument("--episode-length", type=int, default=None, help="control steps (default: the scene's)")
    parser.add_argument("--train-seed", type=int, default=None, help="training seed of this checkpoint")
    parser.add_argument("--device", default=None, help="default: the checkpoint's (falls back to an available one)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=DEFAULT_OUT)
    parser.add_argument("--fresh", action="store_true", help="rerun the requested cells even if in the JSON")
    parser.add_argument("--videos", type=int, default=0, help="save the first k episodes of each cell as mp4")
    parser.add_argument("--video-dir", default=DEFAULT_VIDEO_DIR)
    parser.add_argument("--markdown", metavar="JSON", default=None, help="only print the JSON's markdown table")
    args = parser.parse_args(argv)
    if args.markdown is None and (not args.policy_path or not args.label):
        parser.error("--policy.path and --label are required (or --markdown JSON)")
    return args


def _progress(record: dict) -> str:
    return (
        f"{record['label']} {record['env']} {record['regime']} {record['speed_cm_s']:g} cm/s "
        f"{record['latency_ms']:g} ms: {record['successes']}/{record['episodes']} = {record['pc_success']:.1f} ± "
        f"{record['pc_stderr']:.1f}%  (mean length {record['mean_episode_length']:.0f} steps, "
        f"{record['seconds']:.0f} s, {1000 * record['seconds_per_step']:.0f} ms/step)"
    )


def run(args: argparse.Namespace) -> list[dict]:
    out = Path(args.out)
    cells = build_cells(args)
    existing = read_results(out)
    todo = []
    for cell in cells:
        old = existing.get(cell_key(cell))
        if old is not None and not args.fresh:
            same = all(old.get(k) == cell[k] for k in ("episodes", "seed_base", "policy_path"))
            note = "" if same else " (recorded with a different episodes/seed_base/policy_path: --fresh to redo)"
            print(f"skip {cell_key(cell)}: in {out}{note}")
            continue
        todo.append(cell)
    print(f"{len(cells)} cells, {len(todo)} to run, {args.episodes} episodes each, seeds from {args.seed_base}")
    records: list[dict] = []
    if not todo:
        return records

    def finish(record: dict) -> None:
        records.append(record)
        save_records(out, [record])
        print(_progress(record), flush=True)

    if args.workers == 1:
        for cell in todo:
            finish(run_cell(cell))
        return records

    import multiprocessing

    chunks: dict[str, list[dict]] = defaultdict(list)
    expected = {cell_key(c): len(chunk_ranges(c["episodes"], args.workers)) for c in todo}
    by_key = {cell_key(c): c for c in todo}
    # spawn: CUDA-safe, and MuJoCo's EGL context is never inherited through a fork.
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=args.workers, mp_context=ctx, initializer=_worker_init) as pool:
        futures = {
            pool.submit(run_chunk, cell, a, b): cell_key(cell)
            for cell in todo
            for a, b in chunk_ranges(cell["episodes"], args.workers)
        }
        try:
            for future in as_completed(futures):
                key = futures[future]
                chunk = future.result()
                chunks[key].append(chunk)
                ok = sum(e["success"] for e in chunk["episodes"])
                cell = by_key[key]
                first, last = cell["seed_base"] + chunk["start"], cell["seed_base"] + chunk["stop"] - 1
                print(
                    f"chunk done: {key} seeds {first}-{last}: {ok}/{len(chunk['episodes'])} success "
                    f"({chunk['t1'] - chunk['t0']:.0f} s)",
                    flush=True,
                )
                if len(chunks[key]) == expected[key]:
                    finish(make_record(cell, chunks.pop(key)))
        except BaseException:
            for f in futures:
                f.cancel()
            raise
    return records


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if args.markdown is not None:
            path = Path(args.markdown)
            if not path.exists():
                raise BenchmarkInputError(f"{path}: no such file")
            print(render_markdown(list(read_results(path).values())))
            return 0
        logging.basicConfig(level=logging.WARNING)
        records = run(args)
    except BenchmarkInputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if records:
        print()
        print(render_markdown(records))
        print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
