"""How close AHEAD's latent can bring the decoded tokens to the real future at all: the autoencoding ceiling.

    .venv/bin/python benchmarks/ahead_autoencoding_ceiling.py --policy.path PATH \\
        --dataset.repo_id local/conveyor_ahead --dataset.root data/conveyor_ahead --held-out 9 49 99 139 \\
        [--steps 0] [--batch-size 32] [--lr 3e-4] [--eval-every 100] [--eval-pairs 256] [--k-max 10] [--seed 0] \\
        [--out docs/benchmarks/ahead_autoencoding_ceiling.json]

Paper: Appendix A "Architecture Details" (Eqs. encoder and decoder: ``z = g_enc(v~^(S))`` one ``d_z`` vector
per scene, ``g_dec`` back to the selected tokens). The world model's prediction is ``g_dec`` of a *predicted*
latent; no dynamics can do better than ``g_dec`` of the encoder's latent of the *real* future selection (encoded
with the future frame's own motion features, as the training targets ``z*`` are), with the decoder reading what
it reads at inference (the current tokens, and with ``decoder_warp_proposal`` the warp at that horizon;
``decoder_difference`` as configured). This benchmark measures that ceiling on held-out frames against
persistence (the current tokens), and with ``--steps N`` trains the encoder and decoder alone on
that autoencoding error (AdamW, gradient clip 1.0; everything else frozen, the selection from the checkpoint's
saliency) to see how far the architecture itself goes (the checkpoint on disk is not touched).

Samples: pairs ``(t, t + k * s)`` with ``k`` uniform in ``1..k_max`` and ``s`` the checkpoint's
``rollout_stride``, ``t >= 2`` uniform within the episode; the held-out pairs are drawn once from
``--held-out`` episodes (``--seed``), the training pairs from every other episode of the dataset. Error: the
squared error per selected token (mean over the token dimension), averaged over the selected tokens of all
held-out pairs; reported with persistence's on the same tokens and their ratio (the number to compare with
``policy_success.py --oracle-splice-blend``: a blend ``b`` of the real future has ratio ``(1 - b)^2``).
Output: a table on stdout and the JSON at ``--out`` (settings and the curve).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ahead_prediction import (
    BenchmarkInputError,
    add_policy_and_dataset_arguments,
    episode_rows,
    load_dataset,
    load_policy,
    write_json,
)

DEFAULT_OUT = "docs/benchmarks/ahead_autoencoding_ceiling.json"


class PairSampler:
    """Draws ``(row_t, row_t+k*s, k)`` pairs from the token table of the given episodes."""

    def __init__(self, policy, dataset, k_max: int) -> None:
        from lerobot_ahead.datasets.token_cache import OBS_VLA_TOKENS

        self.policy, self.k_max = policy, k_max
        self.stride = policy.config.rollout_stride
        self.rows = episode_rows(dataset)
        self.tasks = dataset.meta.tasks
        self.keys = [OBS_VLA_TOKENS, policy.velocity_key, policy.acceleration_key]
        self.table = dataset.hf_dataset.select_columns([*self.keys, "task_index"]).with_format("numpy")
        self.span = k_max * self.stride

    def eligible(self, episodes: list[int]) -> list[int]:
        return [e for e in episodes if len(self.rows[e]) > 2 + self.span]

    def draw(self, episodes: list[int], count: int, rng: np.random.Generator) -> list[tuple[int, int, int]]:
        pairs = []
        for _ in range(count):
            rows = self.rows[episodes[int(rng.integers(len(episodes)))]]
            t, k = int(rng.integers(2, len(rows) - self.span)), int(rng.integers(1, self.k_max + 1))
            pairs.append((int(rows[t]), int(rows[t + k * self.stride]), k))
        return pairs

    def fetch(self, pairs: list[tuple[int, int, int]]) -> dict:
        backbone = self.policy.backbone
        n, d = backbone.grid.num_patches, backbone.token_dim
        shapes = dict(zip(self.keys, [(n, d), (n, 2), (n, 2)], strict=True))

        def frames(rows: list[int]) -> tuple[dict, list[int]]:
            values = self.table[rows]
            out = {
                key: torch.from_numpy(np.stack(values[key]).astype(np.float32)).view(len(rows), *shape)
                for key, shape in shapes.items()
            }
            return out, [int(i) for i in np.asarray(values["task_index"]).ravel()]

        now, task_index = frames([p[0] for p in pairs])
        future, _ = frames([p[1] for p in pairs])
        instruction = backbone.encode_instruction([str(self.tasks.iloc[i].name) for i in task_index])
        return {"now": now, "future": future, "instruction": instruction, "k": torch.tensor([p[2] for p in pairs])}


def autoencoding_errors(model, batch: dict, keys: list[str]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per selected token: ``g_dec(g_enc(future selection))``'s and persistence's squared error, and the mask."""
    from lerobot_ahead.policies.ahead.saliency import gather_tokens

    tokens_key, velocity_key, acceleration_key = keys
    now, future = batch["now"], batch["future"]
    tokens, velocity, acceleration = now[tokens_key], now[velocity_key], now[acceleration_key]
    with torch.no_grad():
        _, _, selection = model.select(tokens, velocity, acceleration, batch["instruction"])
    future_motion = (future[velocity_key], future[acceleration_key])
    decoded = model.decode_future_latent(
        tokens, velocity, acceleration, future[tokens_key], future_motion, selection, batch["k"]
    )
    current, target = gather_tokens(tokens, selection.index), gather_tokens(future[tokens_key], selection.index)
    return (decoded - target).pow(2).mean(-1), (current - target).pow(2).mean(-1), selection.keep


def reinitialized_world_model(policy, overrides: list[str]):
    """The checkpoint's world model with a freshly initialized encoder and decoder built with ``overrides``
    (``field=value`` of AheadConfig, e.g. ``latent_dim=1024``); saliency (the selection) and the rest loaded."""
    import dataclasses

    from lerobot_ahead.policies.ahead.world_model import AheadWorldModel

    config, fields = policy.config, {f.name: f for f in dataclasses.fields(policy.config)}
    changes = {}
    for item in overrides:
        name, _, value = item.partition("=")
        if name not in fields or not value:
            raise BenchmarkInputError(f"--reinit {item}: give field=value with a field of the AHEAD config")
        kind = type(getattr(config, name))
        if kind is bool:
            changes[name] = value.lower() in ("1", "true", "yes")
        elif kind in (int, float, str):
            changes[name] = kind(value)
        else:
            raise BenchmarkInputError(f"--reinit {item}: only int, float, bool and str fields can be set here")
    old = policy.model
    torch.manual_seed(0)
    backbone = policy.backbone
    instruction_dim = old.saliency.key_value.in_features
    model = AheadWorldModel(
        dataclasses.replace(config, **changes), backbone.token_dim, instruction_dim, old.grid, old.patch_size
    )
    model.saliency.load_state_dict(old.saliency.state_dict())
    return model


def train_autoencoder(model, sampler: PairSampler, episodes: list[int], args, rng, record=None) -> None:
    """``args.steps`` AdamW steps (``args.lr``, weight decay 1e-2, clip 1.0) of the encoder and decoder alone on
    the autoencoding error of pairs from ``episodes``; ``record(step, loss)`` every ``args.eval_every``."""
    params = [*model.encoder.parameters(), *model.decoder.parameters()]
    optimizer = torch.optim.AdamW(params, lr=args.lr, weight_decay=1e-2)
    for step in tqdm(range(1, args.steps + 1), desc="autoencoder", disable=args.steps == 0):
        batch = sampler.fetch(sampler.draw(episodes, args.batch_size, rng))
        decoded, _, keep = autoencoding_errors(model, batch, sampler.keys)
        loss = decoded[keep].mean()
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        optimizer.step()
        if record is not None and (step % args.eval_every == 0 or step == args.steps):
            record(step, float(loss.detach()))


def held_out_error(model, batches: list[dict], keys: list[str]) -> dict:
    total = {"autoencoding": 0.0, "persistence": 0.0, "tokens": 0}
    with torch.no_grad():
        for batch in batches:
            decoded, persistence, keep = autoencoding_errors(model, batch, keys)
            total["autoencoding"] += float(decoded[keep].sum())
            total["persistence"] += float(persistence[keep].sum())
            total["tokens"] += int(keep.sum())
    if total["tokens"] == 0:
        raise BenchmarkInputError("no held-out pair selected any token: nothing moves in --held-out's episodes")
    ae, persistence = total["autoencoding"] / total["tokens"], total["persistence"] / total["tokens"]
    return {"autoencoding": ae, "persistence": persistence, "ratio": ae / persistence, "tokens": total["tokens"]}


def run(args: argparse.Namespace) -> dict:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if args.steps < 0 or args.batch_size < 1 or args.eval_every < 1 or args.eval_pairs < 1 or args.k_max < 1:
        raise BenchmarkInputError("--steps >= 0, --batch-size, --eval-every, --eval-pairs and --k-max >= 1")
    if args.save and Path(args.save).exists():
        raise BenchmarkInputError(f"--save {args.save} exists: this tool never overwrites; give a new folder")
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    policy = load_policy(args.policy_path, "cpu")
    load_dataset(args.repo_id, args.root, args.held_out, policy)  # the same checks (tokens, cut, shape)
    dataset = LeRobotDataset(args.repo_id, root=args.root, download_videos=False)
    sampler = PairSampler(policy, dataset, args.k_max)
    held_out = sampler.eligible(args.held_out)
    training = sampler.eligible([e for e in sampler.rows if e not in set(args.held_out)])
    if not held_out or (args.steps and not training):
        raise BenchmarkInputError(
            f"episodes longer than 2 + k_max * rollout_stride = {2 + sampler.span} frames: held out {held_out}, "
            f"training {len(training)}; lower --k-max or choose other --held-out episodes"
        )
    model = policy.model
    if args.reinit:  # a fresh encoder and decoder of another size; the checkpoint's saliency keeps the selection
        model = reinitialized_world_model(policy, args.reinit)
    pairs = sampler.draw(held_out, args.eval_pairs, rng)
    batches = [sampler.fetch(pairs[i : i + 64]) for i in range(0, len(pairs), 64)]
    curve = [{"step": 0, "seconds": 0.0, **held_out_error(model, batches, sampler.keys)}]
    tqdm.write(progress_line(curve[-1]))
    start = time.time()

    def record(step: int, loss: float) -> None:
        row = {"step": step, "seconds": round(time.time() - start, 1), "train_loss": loss}
        curve.append({**row, **held_out_error(model, batches, sampler.keys)})
        tqdm.write(progress_line(curve[-1]))

    train_autoencoder(model, sampler, training, args, rng, record)
    if args.save:  # the checkpoint with these encoder and decoder weights (its dynamics were trained on the old ones)
        shutil.copytree(args.policy_path, args.save)
        policy.model, policy.config = model, model.config
        policy.save_pretrained(args.save)
    return {
        "benchmark": "ahead_autoencoding_ceiling",
        "command": "python benchmarks/ahead_autoencoding_ceiling.py " + " ".join(args.argv),
        "policy_path": args.policy_path,
        "dataset": {"repo_id": args.repo_id, "root": args.root},
        "held_out_episodes": args.held_out,
        "training_episodes": len(training),
        "reinit": args.reinit,
        "saved_to": args.save,
        "settings": {
            k: getattr(args, k) for k in ("steps", "batch_size", "lr", "eval_every", "eval_pairs", "k_max", "seed")
        },
        "config": {
            k: getattr(model.config, k)
            for k in (
                "backbone_adapter",
                "latent_dim",
                "decoder_hidden",
                "decoder_difference",
                "decoder_warp_proposal",
                "rollout_stride",
                "motion_estimator",
            )
        },
        "curve": curve,
    }


def progress_line(row: dict) -> str:
    return (
        f"step {row['step']} ({row['seconds']:g} s): held-out autoencoding {row['autoencoding']:.4f}, "
        f"persistence {row['persistence']:.4f}, ratio {row['ratio']:.3f}"
    )


def render_table(result: dict) -> str:
    lines = ["| step | seconds | autoencoding | persistence | ratio |", "|---:|---:|---:|---:|---:|"]
    for r in result["curve"]:
        lines.append(
            f"| {r['step']} | {r['seconds']:g} | {r['autoencoding']:.4f} | {r['persistence']:.4f} | {r['ratio']:.3f} |"
        )
    return "\n".join(lines)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_policy_and_dataset_arguments(parser)
    parser.add_argument("--held-out", nargs="+", type=int, required=True, help="held-out episode indices")
    parser.add_argument("--steps", type=int, default=0, help="train the encoder and decoder this many steps (0: none)")
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--lr", type=float, default=3e-4)
    parser.add_argument("--eval-every", type=int, default=100)
    parser.add_argument("--eval-pairs", type=int, default=256)
    parser.add_argument("--k-max", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--reinit",
        nargs="+",
        default=None,
        metavar="FIELD=VALUE",
        help="train a fresh encoder and decoder of this size instead (e.g. latent_dim=1024 decoder_hidden=1024)",
    )
    parser.add_argument(
        "--save", default=None, help="a new folder: the checkpoint with the trained encoder and decoder (a probe)"
    )
    parser.add_argument("--out", default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        result = run(args)
    except BenchmarkInputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    write_json(Path(args.out), result)
    print(render_table(result))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
