"""Prediction quality of a trained AHEAD world model on held-out episodes, against two baselines.

    .venv/bin/python benchmarks/ahead_prediction.py --policy.path PATH \\
        --dataset.repo_id local/conveyor_ahead --dataset.root data/conveyor_ahead --episodes 3 7 11 \\
        [--k-max 10] [--frames-per-episode 0] [--seed 0] [--batch-size 32] [--device cpu] \\
        [--per-sample] [--out docs/benchmarks/ahead_prediction.json]

Paper: Section 4.2 (the world model predicts ``v_{t+k}`` in the VLA's token space) and Appendix A
(Eq. grid-reassembly). Issue target: AHEAD's error on the tokens it predicts is below the persistence
baseline at every ``k <= 5``.

Input: an AHEAD checkpoint and a token-cached (``lerobot-ahead-cache-tokens``) and motion-enriched
(``lerobot-ahead-enrich-motion``) LeRobotDataset. ``--episodes`` are the held-out episodes: the caller
guarantees that the checkpoint was not trained on them (nothing here can check that). Per episode,
every frame ``t`` (``--frames-per-episode 0``, the default) or that many evenly spaced ones, with
``2 <= t`` (acceleration valid) and ``t + k_max * s`` inside the episode, where ``s`` is the checkpoint's
``rollout_stride`` (frames per rollout step, 1 in the paper: step ``k`` is compared with frame
``t + k * s``). For each sample, from ``v_t``, ``V_t``, ``A_t`` and the frame's task:

* **AHEAD**: one world-model rollout to ``k_max`` without halting (``rollout_latents`` with
  ``tau_u=None``, the checkpoint's ``n_samples``); each step's sample-mean latent is decoded, aligned
  and spliced into ``v_t``. This is exactly ``predict(..., fixed_horizon=k)`` for every ``k`` at once
  (same random stream; tested).
* **persistence**: ``v_t`` (the frozen VLA acting on the stale observation).
* **flow-shift**: each token moves by its own measured displacement ``V_i k dt + A_i (k dt)^2 / 2``
  (px -> patches: divided by the patch size; ``dt`` = 1 / the dataset's fps) by *forward splatting* to
  the nearest patch (rounded); where several tokens land on one patch the one with the larger
  displacement wins (ties: the larger grid index), tokens that leave the grid are dropped, and patches
  where nothing lands keep ``v_t``. Static tokens land on themselves, so a mover overwrites the
  background where it arrives and leaves its old content where it was. Forward splatting fits
  motion measured at the *source* token (a backward warp would need the flow at the destination);
  the price is quantisation: a displacement under half a patch (8 px) leaves the grid unchanged.

Errors against the actual ``v_{t+k}``, each the per-sample mean of the squared error over the token
dimension and over (a) ``selected``: the tokens AHEAD selected at ``t`` (where the prediction matters;
a sample with an empty selection is left out of (a)); (b) ``changed``: the tokens that actually change,
``|v_{t+k,i} - v_{t,i}| > 5% |v_{t,i}|`` (L2 over the token; samples where none change are left out);
(c) ``full``: the whole grid. Reported per ``k``: mean ± standard error (sample std / sqrt(n)) over
the samples, ``n``, the fraction of samples where AHEAD's error is strictly below persistence's, and
the paired difference persistence - AHEAD (mean ± SE). PASS/FAIL: mean AHEAD < mean persistence on
metric (a) at every ``k <= min(5, k_max)``. Also reported, because AHEAD's gain is concentrated where the
scene moves most (the reach: measured 2026-12-23, docs/ahead.md): metric (a)'s paired difference by episode
phase (the eligible range cut in five; each sample's ``phase`` is in the JSON).

The world model's random draws come from one generator seeded with ``--seed``; samples are batched
per episode (``--batch-size``), so results depend on the seed and the batching. Output: a table on
stdout, the JSON at ``--out`` (settings, dataset, episodes, per-k numbers; ``--per-sample`` adds
every sample's errors) and a plot next to it (same name, ``.png``).
"""

import argparse
import json
import logging
import math
import os
import platform
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from lerobot_ahead.policies.ahead.kinematic_warp import flow_shift

DEFAULT_OUT = "docs/benchmarks/ahead_prediction.json"
CHANGE_THRESHOLD = 0.05
CRITERION_K = 5
PHASE_BINS = 5
METRICS = ("selected", "changed", "full")
METHODS = ("ahead", "persistence", "flow_shift")
METRIC_LABELS = {
    "selected": "(a) tokens AHEAD selected at t",
    "changed": f"(b) tokens that change (> {CHANGE_THRESHOLD:.0%} of |v_t|)",
    "full": "(c) full grid",
}

log = logging.getLogger("ahead_prediction")


class BenchmarkInputError(ValueError):
    """Bad command-line input: printed without a traceback, exit status 2."""


# ------------------------------------------------------------------------------------------ predictions
@torch.no_grad()
def ahead_predictions(
    model,
    tokens: Tensor,
    velocity: Tensor,
    acceleration: Tensor,
    instruction,
    k_max: int,
    generator: torch.Generator | None = None,
) -> tuple[Tensor, Tensor]:
    """AHEAD's spliced grids at ``k = 1..k_max`` from one rollout without halting.

    ``tokens (B, N, d)``, ``velocity/acceleration (B, N, 2)`` -> predicted grids ``(B, k_max, N, d)`` and
    the selected mask ``(B, N)``. Step ``k`` equals ``model.predict(..., fixed_horizon=k)`` with the same
    generator state (``AheadWorldModel.aligned_rollout``), the calibrated shrinkage included.
    """
    from lerobot_ahead.policies.ahead.decoder import splice

    predicted, _, selection = model.aligned_rollout(tokens, velocity, acceleration, instruction, k_max, generator)
    index, keep = selection.index, selection.keep
    grids = [splice(tokens, predicted[:, k], index, keep) for k in range(predicted.shape[1])]
    selected = torch.zeros(tokens.shape[:2], dtype=torch.bool, device=tokens.device)
    selected.scatter_(1, index, keep)
    return torch.stack(grids, 1), selected


def masked_mse(predicted: Tensor, actual: Tensor, mask: Tensor) -> Tensor:
    """Mean over the masked tokens and the token dimension, per sample ``(B,)``; NaN where the mask is empty."""
    error = (predicted.double() - actual.double()).pow(2).mean(-1)  # (B, N)
    count = mask.sum(1)
    total = (error * mask).sum(1)
    return torch.where(count > 0, total / count.clamp(min=1), torch.full_like(total, float("nan")))


def changed_tokens(current: Tensor, future: Tensor, threshold: float = CHANGE_THRESHOLD) -> Tensor:
    """``|v_{t+k,i} - v_{t,i}| > threshold |v_{t,i}|`` per token (L2 over the token dimension), ``(B, N)``."""
    change = (future.double() - current.double()).norm(dim=-1)
    return change > threshold * current.double().norm(dim=-1)


# ---------------------------------------------------------------------------------------------- data
def load_policy(path: str, device: str | None):
    import lerobot.policies  # noqa: F401  (LeRobot's built-in policy configs)
    from lerobot.configs.policies import PreTrainedConfig

    import lerobot_ahead  # noqa: F401  (registers `ahead`)
    from lerobot_ahead.policies.ahead.modeling_ahead import AheadPolicy

    local = Path(path)
    if local.exists() and not (local / "config.json").is_file():
        raise BenchmarkInputError(f"--policy.path {path}: no config.json in this directory (not a policy checkpoint)")
    try:
        config = PreTrainedConfig.from_pretrained(path)
    except Exception as err:  # Hub/cache lookups raise many types; the message is what matters
        raise BenchmarkInputError(f"--policy.path {path}: cannot load the policy config: {err}") from err
    if config.type != "ahead":
        raise BenchmarkInputError(f"--policy.path {path} is a {config.type!r} checkpoint, not 'ahead'")
    if device is not None:
        config.device = device
    return AheadPolicy.from_pretrained(path, config=config).eval()


def sample_frames(length: int, k_max: int, count: int) -> list[int]:
    """``count`` evenly spaced frame indices ``t`` with ``2 <= t`` and ``t + k_max <= length - 1`` (all such
    frames when ``count`` is 0)."""
    first, last = 2, length - 1 - k_max
    if last < first:
        return []
    if count == 0:
        return list(range(first, last + 1))
    spaced = np.rint(np.linspace(first, last, min(count, last - first + 1))).astype(int)
    return sorted({int(t) for t in spaced})


def load_dataset(repo_id: str, root: str | None, episodes: list[int], policy):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    from lerobot_ahead.datasets.token_cache import OBS_VLA_TOKENS
    from lerobot_ahead.policies.ahead.modeling_ahead import AheadInputError, check_training_dataset

    try:
        meta = LeRobotDatasetMetadata(repo_id, root=root)
    except Exception as err:  # missing folder, Hub lookups, old format: the message is what matters
        raise BenchmarkInputError(f"--dataset.repo_id {repo_id} (root {root}): cannot load: {err}") from err
    bad = [e for e in episodes if not 0 <= e < meta.total_episodes]
    if bad:
        raise BenchmarkInputError(f"--episodes {bad}: the dataset has episodes 0..{meta.total_episodes - 1}")
    if OBS_VLA_TOKENS not in meta.features:
        raise BenchmarkInputError(f"{repo_id} has no {OBS_VLA_TOKENS}: run lerobot-ahead-cache-tokens on it first")
    try:
        check_training_dataset(policy.config, meta, policy.backbone)
    except AheadInputError as err:
        raise BenchmarkInputError(str(err)) from err
    n, d = policy.backbone.grid.num_patches, policy.backbone.token_dim
    if tuple(meta.features[OBS_VLA_TOKENS]["shape"]) != (n * d,):
        raise BenchmarkInputError(
            f"{OBS_VLA_TOKENS} has shape {meta.features[OBS_VLA_TOKENS]['shape']} but the policy's backbone gives "
            f"{n} x {d} tokens: the tokens were cached with another backbone"
        )
    return LeRobotDataset(repo_id, root=root, episodes=episodes, download_videos=False)  # tokens only: no frames


def episode_rows(dataset) -> dict[int, np.ndarray]:
    """Row positions in ``dataset.hf_dataset`` of each loaded episode, ordered by frame index."""
    columns = dataset.hf_dataset.select_columns(["episode_index", "frame_index"]).with_format("numpy")[:]
    episode, frame = np.asarray(columns["episode_index"]).ravel(), np.asarray(columns["frame_index"]).ravel()
    rows = {}
    for e in np.unique(episode):
        where = np.flatnonzero(episode == e)
        ordered = where[np.argsort(frame[where], kind="stable")]
        if not np.array_equal(frame[ordered], np.arange(len(ordered))):
            raise BenchmarkInputError(f"episode {int(e)}: frame_index is not 0..{len(ordered) - 1}")
        rows[int(e)] = ordered
    return rows


# ------------------------------------------------------------------------------------------- benchmark
def _summary(values: np.ndarray) -> dict:
    finite = values[np.isfinite(values)]
    n = int(finite.size)
    mean = float(finite.mean()) if n else None
    se = float(finite.std(ddof=1) / math.sqrt(n)) if n > 1 else None
    return {"mean": mean, "se": se, "n": n}


def summarize(errors: dict[str, dict[str, np.ndarray]], k_max: int) -> list[dict]:
    """``errors[metric][method]`` of shape ``(samples, k_max)`` -> one record per ``k``."""
    per_k = []
    for k in range(1, k_max + 1):
        record: dict = {"k": k}
        for metric in METRICS:
            cols = {m: errors[metric][m][:, k - 1] for m in METHODS}
            both = np.isfinite(cols["ahead"]) & np.isfinite(cols["persistence"])
            entry = {m: _summary(cols[m]) for m in METHODS}
            entry["n"] = int(both.sum())
            beats = cols["ahead"][both] < cols["persistence"][both]
            entry["ahead_beats_persistence"] = float(beats.mean()) if both.any() else None
            entry["persistence_minus_ahead"] = _summary(cols["persistence"][both] - cols["ahead"][both])
            record[metric] = entry
        per_k.append(record)
    return per_k


def by_phase(errors: dict[str, dict[str, np.ndarray]], samples: list[dict], bins: int = PHASE_BINS) -> list[dict]:
    """Metric (a)'s paired difference persistence - AHEAD (mean ± SE per ``k``) by where the frame lies in its
    episode (``bins`` equal parts of the eligible range): AHEAD's gain is not spread evenly over an episode, so
    a handful of evenly spaced frames per episode weighs its phases very differently from all frames."""
    phase = np.array([s["phase"] for s in samples])
    which = np.minimum((phase * bins).astype(int), bins - 1)
    return [{"phase": [b / bins, (b + 1) / bins], **_paired(errors, which == b)} for b in range(bins)]


def first_frame(errors: dict[str, dict[str, np.ndarray]], samples: list[dict]) -> dict:
    """The same for the samples at ``t = 2``, the first frame with motion features (velocity and acceleration
    from three frames), where the world model has the least history."""
    return _paired(errors, np.array([s["frame_index"] == 2 for s in samples], dtype=bool))


def _paired(errors: dict[str, dict[str, np.ndarray]], mask: np.ndarray) -> dict:
    ahead, persistence = errors["selected"]["ahead"][mask], errors["selected"]["persistence"][mask]
    difference = persistence - ahead  # (n, k_max)
    return {
        "n": int(mask.sum()),
        "persistence": [_summary(persistence[:, k]) for k in range(persistence.shape[1])],
        "persistence_minus_ahead": [_summary(difference[:, k]) for k in range(difference.shape[1])],
    }


def criterion(per_k: list[dict]) -> dict:
    """PASS iff mean AHEAD < mean persistence on metric (a) at every ``k <= 5`` (issue target)."""
    ks = [r["k"] for r in per_k if r["k"] <= CRITERION_K]
    failing = []
    for record in per_k[: len(ks)]:
        ahead, persistence = record["selected"]["ahead"]["mean"], record["selected"]["persistence"]["mean"]
        if ahead is None or persistence is None or not ahead < persistence:
            failing.append(record["k"])
    return {
        "statement": f"AHEAD < persistence at every k <= {CRITERION_K} on metric (a) (mean over samples)",
        "metric": "selected",
        "ks": ks,
        "failing_ks": failing,
        "pass": not failing,
    }


def evaluate(
    policy,
    dataset,
    episodes: list[int],
    k_max: int,
    frames_per_episode: int,
    seed: int,
    batch_size: int = 32,
    motion_scale: float = 1.0,
) -> tuple[dict[str, dict[str, np.ndarray]], list[dict]]:
    """All samples' errors ``errors[metric][method] (samples, k_max)`` and the samples' descriptions.

    ``motion_scale`` multiplies the velocity and acceleration that the world model is given (not the
    flow-shift baseline's): 0 asks whether the prediction uses its motion input at all.
    """
    from lerobot_ahead.datasets.token_cache import OBS_VLA_TOKENS

    backbone, model = policy.backbone, policy.model
    n, d = backbone.grid.num_patches, backbone.token_dim
    grid, patch = (backbone.grid.rows, backbone.grid.cols), backbone.grid.patch_size
    stride = policy.config.rollout_stride  # frames per rollout step (1 in the paper)
    dt = 1.0 / dataset.meta.fps
    device = next(model.parameters()).device
    generator = torch.Generator(device=device).manual_seed(seed)
    rows_of = episode_rows(dataset)
    columns = [OBS_VLA_TOKENS, policy.velocity_key, policy.acceleration_key, "task_index"]
    table = dataset.hf_dataset.select_columns(columns).with_format("numpy")
    tasks = dataset.meta.tasks

    def fetch(rows: np.ndarray, keys: tuple[str, ...]) -> dict:
        return table.select_columns(list(keys))[rows.tolist()]

    def frames(values, shape: tuple[int, int]) -> Tensor:
        values = np.stack(values).astype(np.float32)
        return torch.from_numpy(values).view(len(values), *shape).to(device)

    errors = {metric: {m: [] for m in METHODS} for metric in METRICS}
    samples: list[dict] = []
    for episode in episodes:
        rows = rows_of[episode]
        ts = sample_frames(len(rows), k_max * stride, frames_per_episode)
        if not ts:
            raise BenchmarkInputError(
                f"episode {episode} has {len(rows)} frames: too short for t >= 2 and t + k_max * rollout_stride "
                f"(= {k_max * stride}) inside it"
            )
        for start in range(0, len(ts), batch_size):
            batch_t = np.asarray(ts[start : start + batch_size])
            current = fetch(rows[batch_t], tuple(columns))
            tokens = frames(current[OBS_VLA_TOKENS], (n, d))
            velocity = frames(current[policy.velocity_key], (n, 2))
            acceleration = frames(current[policy.acceleration_key], (n, 2))
            task_index = np.asarray(current["task_index"]).ravel()
            task = [str(tasks.iloc[int(i)].name) for i in task_index]
            instruction = backbone.encode_instruction(task)
            predicted, selected = ahead_predictions(
                model, tokens, velocity * motion_scale, acceleration * motion_scale, instruction, k_max, generator
            )
            per_sample = {metric: {m: [] for m in METHODS} for metric in METRICS}
            for k in range(1, k_max + 1):
                future = frames(fetch(rows[batch_t + k * stride], (OBS_VLA_TOKENS,))[OBS_VLA_TOKENS], (n, d))
                guesses = {
                    "ahead": predicted[:, k - 1],
                    "persistence": tokens,
                    "flow_shift": flow_shift(tokens, velocity, acceleration, k * stride, dt, grid, patch),
                }
                masks = {
                    "selected": selected,
                    "changed": changed_tokens(tokens, future),
                    "full": torch.ones_like(selected),
                }
                for metric, mask in masks.items():
                    for method, guess in guesses.items():
                        per_sample[metric][method].append(masked_mse(guess, future, mask).cpu().numpy())
            for metric in METRICS:
                for method in METHODS:
                    errors[metric][method].append(np.stack(per_sample[metric][method], 1))  # (b, k_max)
            last = len(rows) - 1 - k_max * stride  # the episode's last eligible t
            for j, t in enumerate(batch_t):
                record = {"episode": int(episode), "frame_index": int(t), "task": task[j]}
                record["phase"] = round((int(t) - 2) / (last - 1), 4)  # [0, 1): where t lies in [2, last]
                record["selected_tokens"] = int(selected[j].sum())
                samples.append(record)
        log.info("episode %d: %d samples", episode, len(ts))
    stacked = {metric: {m: np.concatenate(errors[metric][m], 0) for m in METHODS} for metric in METRICS}
    return stacked, samples


def run_benchmark(
    policy_path: str,
    repo_id: str,
    root: str | None,
    episodes: list[int],
    k_max: int = 10,
    frames_per_episode: int = 0,
    seed: int = 0,
    out: str | Path = DEFAULT_OUT,
    batch_size: int = 32,
    device: str | None = "cpu",
    per_sample: bool = False,
    command: str | None = None,
    motion_scale: float = 1.0,
) -> dict:
    """Run the benchmark, write the JSON and the plot, print the table; returns the JSON's content."""
    if not episodes:
        raise BenchmarkInputError("--episodes: give the held-out episode indices")
    if len(set(episodes)) != len(episodes):
        raise BenchmarkInputError(f"--episodes {episodes}: an episode is listed twice")
    if k_max < 1 or batch_size < 1:
        raise BenchmarkInputError("--k-max and --batch-size must be >= 1")
    if frames_per_episode < 0:
        raise BenchmarkInputError("--frames-per-episode must be >= 1, or 0 for every eligible frame")
    t0 = time.perf_counter()
    policy = load_policy(policy_path, device)
    dataset = load_dataset(repo_id, root, episodes, policy)
    errors, samples = evaluate(policy, dataset, episodes, k_max, frames_per_episode, seed, batch_size, motion_scale)
    per_k = summarize(errors, k_max)
    cfg = policy.config
    if abs(cfg.fps - dataset.meta.fps) > 1e-6:
        log.warning(
            "policy fps %s != dataset fps %s: the kinematic update uses the policy's", cfg.fps, dataset.meta.fps
        )
    result = {
        "meta": {
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
            "command": command or "python benchmarks/ahead_prediction.py",
            "machine": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
            "device": str(next(policy.model.parameters()).device),
            "torch": torch.__version__,
            "seconds": None,
        },
        "settings": {
            "k_max": k_max,
            "frames_per_episode": frames_per_episode,
            "seed": seed,
            "batch_size": batch_size,
            "motion_scale": motion_scale,  # times the world model's velocity and acceleration input
            "n_samples": cfg.n_samples,
            "euler_steps": cfg.euler_steps,
            "halting": "none (rollout to k_max, tau_u ignored)",
            "change_threshold": CHANGE_THRESHOLD,
            "frame_rule": "every t (frames_per_episode 0), else that many evenly spaced, with 2 <= t and "
            "t + k_max * rollout_stride inside the episode",
            "rollout_stride": policy.config.rollout_stride,  # frames per step k
            "flow_shift": "forward splat to the rounded destination patch of V k dt + A (k dt)^2 / 2; "
            "larger displacement wins collisions; patches nothing lands on keep v_t",
            "dt_s": 1.0 / dataset.meta.fps,
            "patch_size": policy.backbone.grid.patch_size,
            "grid": [policy.backbone.grid.rows, policy.backbone.grid.cols],
            "token_dim": policy.backbone.token_dim,
        },
        "policy": {
            "path": str(policy_path),
            "backbone_path": cfg.backbone_path,
            "tau_flow": cfg.tau_flow,
            "tau_u": cfg.tau_u,
            "k_max": cfg.k_max,
            "fps": cfg.fps,
        },
        "dataset": {
            "repo_id": repo_id,
            "root": None if root is None else str(root),
            "fps": dataset.meta.fps,
            "total_episodes": dataset.meta.total_episodes,
        },
        "episodes": [int(e) for e in episodes],
        "n_samples": len(samples),
        "metrics": METRIC_LABELS,
        "per_k": per_k,
        "criterion": criterion(per_k),
        "by_phase": by_phase(errors, samples),
        "first_frame": first_frame(errors, samples),
        "samples": samples,
    }
    if per_sample:
        for i, sample in enumerate(samples):
            sample["errors"] = {
                metric: {m: [None if not np.isfinite(v) else float(v) for v in errors[metric][m][i]] for m in METHODS}
                for metric in METRICS
            }
    result["meta"]["seconds"] = round(time.perf_counter() - t0, 2)
    out = Path(out)
    write_json(out, result)
    plot(result, out.with_suffix(".png"))
    print(render_table(result))
    print(f"\nwrote {out} and {out.with_suffix('.png')}")
    return result


# -------------------------------------------------------------------------------------------- output
def write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp_", suffix=".json", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)


def _fmt(entry: dict) -> str:
    if entry["mean"] is None:
        return "—"
    se = "" if entry["se"] is None else f" ± {entry['se']:.3g}"
    return f"{entry['mean']:.4g}{se}"


def render_table(result: dict) -> str:
    lines = [
        f"AHEAD prediction error (MSE per token value) on {result['n_samples']} samples of episodes "
        f"{result['episodes']}, {result['dataset']['repo_id']}"
    ]
    stride = result["settings"].get("rollout_stride", 1)
    lines[0] += "" if stride == 1 else f"; k in rollout steps of {stride} frames"
    for metric in METRICS:
        lines += ["", f"{METRIC_LABELS[metric]}", "| k | AHEAD | persistence | flow-shift | AHEAD < persistence | n |"]
        lines.append("|---|---|---|---|---|---|")
        for record in result["per_k"]:
            e = record[metric]
            frac = "—" if e["ahead_beats_persistence"] is None else f"{100 * e['ahead_beats_persistence']:.0f}%"
            lines.append(
                f"| {record['k']} | {_fmt(e['ahead'])} | {_fmt(e['persistence'])} | {_fmt(e['flow_shift'])} | "
                f"{frac} | {e['n']} |"
            )
    if "by_phase" in result:
        k_max = result["settings"]["k_max"]
        ks = sorted({k for k in (1, CRITERION_K, k_max) if k <= k_max})
        lines += ["", "(a) by episode phase: persistence - AHEAD (positive: AHEAD better), mean ± SE"]
        lines.append("| phase | n | " + " | ".join(f"k = {k}" for k in ks) + " |")
        lines.append("|---|---|" + "---|" * len(ks))
        for row in result["by_phase"]:
            cells = [_fmt(row["persistence_minus_ahead"][k - 1]) for k in ks]
            lines.append(f"| {row['phase'][0]:.1f}-{row['phase'][1]:.1f} | {row['n']} | " + " | ".join(cells) + " |")
        first = result.get("first_frame")
        if first and first["n"]:
            cells = [_fmt(first["persistence_minus_ahead"][k - 1]) for k in ks]
            lines.append(f"| t = 2 (first frame with motion) | {first['n']} | " + " | ".join(cells) + " |")
    crit = result["criterion"]
    verdict = "PASS" if crit["pass"] else f"FAIL (k = {crit['failing_ks']})"
    lines += ["", f"{verdict}: {crit['statement']}"]
    return "\n".join(lines)


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ks = np.array([r["k"] for r in result["per_k"]])
    names = {"ahead": "AHEAD", "persistence": "persistence", "flow_shift": "flow-shift"}
    fig, axes = plt.subplots(1, len(METRICS), figsize=(5 * len(METRICS), 4), squeeze=False)
    for ax, metric in zip(axes[0], METRICS, strict=True):
        for method in METHODS:
            entries = [r[metric][method] for r in result["per_k"]]
            mean = np.array([np.nan if e["mean"] is None else e["mean"] for e in entries])
            se = np.array([0.0 if e["se"] is None else e["se"] for e in entries])
            ax.plot(ks, mean, marker="o", label=names[method])
            ax.fill_between(ks, mean - se, mean + se, alpha=0.25)
        ax.set_title(METRIC_LABELS[metric], fontsize=10)
        ax.set_xlabel("k (steps ahead)")
        ax.set_ylabel("MSE vs actual v_{t+k}")
        ax.set_xticks(ks)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    verdict = "PASS" if result["criterion"]["pass"] else "FAIL"
    fig.suptitle(
        f"{result['dataset']['repo_id']}: {result['n_samples']} samples, episodes {result['episodes']} "
        f"({verdict}: AHEAD < persistence on (a) for k <= {CRITERION_K}); bands: ± SE",
        fontsize=10,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------- main
def add_policy_and_dataset_arguments(parser: argparse.ArgumentParser) -> None:
    """``--policy.path``, ``--dataset.repo_id``, ``--dataset.root``: the checkpoint and its token-cached data."""
    parser.add_argument("--policy.path", "--policy-path", dest="policy_path", required=True)
    parser.add_argument("--dataset.repo_id", "--dataset-repo-id", dest="repo_id", required=True)
    parser.add_argument("--dataset.root", "--dataset-root", dest="root", default=None)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_policy_and_dataset_arguments(parser)
    parser.add_argument("--episodes", nargs="+", type=int, required=True, help="held-out episode indices")
    parser.add_argument("--k-max", type=int, default=10)
    parser.add_argument("--frames-per-episode", type=int, default=0, help="0: every eligible frame")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--per-sample", action="store_true", help="also write every sample's errors")
    parser.add_argument(
        "--motion-scale",
        type=float,
        default=1.0,
        help="multiply the world model's velocity and acceleration input (0: does it use its motion at all?)",
    )
    parser.add_argument("--out", default=DEFAULT_OUT)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    command = "python benchmarks/ahead_prediction.py " + " ".join(sys.argv[1:] if argv is None else argv)
    try:
        run_benchmark(
            args.policy_path,
            args.repo_id,
            args.root,
            args.episodes,
            k_max=args.k_max,
            frames_per_episode=args.frames_per_episode,
            seed=args.seed,
            out=args.out,
            batch_size=args.batch_size,
            device=args.device,
            per_sample=args.per_sample,
            command=command,
            motion_scale=args.motion_scale,
        )
    except BenchmarkInputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
