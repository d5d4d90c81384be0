"""Per-component latency of one AHEAD action step (paper Appendix A, Table "latency-breakdown").

    .venv/bin/python benchmarks/ahead_latency.py --backbone.path PATH [--steps 200] [--threads 2]
    .venv/bin/python benchmarks/ahead_latency.py --policy.path PATH   # a trained ahead checkpoint

Batch 1, on this machine's CPU (``--device``). Each measured step replicates
``AheadPolicy.predict_action_chunk`` call by call on the same tensors, under ``torch.no_grad``, with
``time.perf_counter`` around each part:

- motion: the motion buffer update (one flow ``o_{t-1} -> o_t`` + patch pooling; the previous
  velocity is kept, so this is the paper's "RAFT x2 + pooling" at one flow per step);
- VLA instruction: the frozen language encoder (MiniLM, cached per instruction after the first step);
- VLA encode: the frozen vision encoder (``preprocess_images`` + ``encode_patches``);
- saliency + encoder: ``AheadWorldModel.select`` + ``encoder`` on the selected tokens;
- dynamics rollout: ``rollout_latents`` with ``tau_u=None``, so every step runs all ``K_max`` steps of
  ``n_samples`` chains of ``euler_steps`` Euler steps (the worst case; the policy's ``tau_u`` is set to
  None for the whole step too, so both see the same work), executed by ``dynamics_runtime`` (ONNX
  Runtime by default, whose one-time export falls in the warmup; ``--config-override
  dynamics_runtime=torch`` times eager torch);
- decoder + alignment + splice;
- VLA decode: the frozen action decoder on the spliced grid.

Then, in the same loop, the whole ``predict_action_chunk`` on the same frame (its own motion buffer
sees the same frame sequence); overhead = whole step minus the sum of the parts (per step; can be
slightly negative from noise). The frames are synthetic 224x224 RGB: a fixed smooth random background
and a textured red square moving sinusoidally (up to ~7 px/frame, so velocity and acceleration are
non-zero) for the motion buffer and the motion floor. ``--backbone.path`` builds AHEAD at the paper
defaults (``tau_flow=3.0``) with random world-model weights: with K forced to K_max the latency does
not depend on the weights (|S| does, within ``max_selected_tokens``; it is reported).

Prints a table and writes JSON (default ``docs/benchmarks/ahead_latency.json``); checks the issue's
target "AHEAD added p50 <= 40 ms" (prints PASS/FAIL, does not fail the command).
"""

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

TARGET_AHEAD_ADDED_MS = 40.0
PARTS = ("motion", "vla_instruction", "vla_encode", "saliency_encoder", "dynamics", "decoder_alignment", "vla_decode")
GROUPS = {
    "ahead_added": ("motion", "saliency_encoder", "dynamics", "decoder_alignment"),
    "world_model": ("saliency_encoder", "dynamics"),
    "vla_forward": ("vla_instruction", "vla_encode", "vla_decode"),
}
LABELS = {
    "motion": "motion (flow + pooling)",
    "saliency_encoder": "saliency + encoder",
    "dynamics": "dynamics rollout (S={S}, {E} Euler, K={K})",
    "decoder_alignment": "decoder + alignment + splice",
    "vla_instruction": "VLA instruction (cached MiniLM)",
    "vla_encode": "VLA encode (frozen vision encoder)",
    "vla_decode": "VLA decode (frozen action decoder)",
    "overhead": "overhead (step - sum of parts)",
    "ahead_added": "AHEAD added (motion+sal/enc+dyn+dec)",
    "world_model": "  world model (sal/enc + dynamics)",
    "vla_forward": "  VLA forward (instr + enc + dec)",
    "total": "total (predict_action_chunk)",
}
# Table "latency-breakdown" (H100, bf16, OpenVLA-OFT): RAFT x2 20, pooling 2, world model 40,
# decoder + alignment 6, VLA forward 70, overhead 20 ms. The paper does not split the world model
# (saliency/encoder vs dynamics) nor the VLA (encode vs decode).
PAPER_MS = {
    "motion": 22.0,
    "decoder_alignment": 6.0,
    "overhead": 20.0,
    "world_model": 40.0,
    "vla_forward": 70.0,
    "ahead_added": 68.0,
    "total": 158.0,
}
ROW_ORDER = (
    "motion",
    "saliency_encoder",
    "dynamics",
    "decoder_alignment",
    "vla_instruction",
    "vla_encode",
    "vla_decode",
    "overhead",
    None,
    "ahead_added",
    "world_model",
    "vla_forward",
    "total",
)


# ----- inputs -----
def moving_square_frames(n: int = 120, size: int = 224, seed: int = 0) -> torch.Tensor:
    """``(n, 3, size, size)`` float in [0, 1]: smooth static background, textured red square on a sine path."""
    g = torch.Generator().manual_seed(seed)
    coarse = torch.rand(1, 3, size // 16, size // 16, generator=g)
    background = torch.nn.functional.interpolate(coarse, size=(size, size), mode="bilinear", align_corners=False)[0]
    background = 0.25 + 0.5 * background
    side, amplitude, period = 40, 70.0 * size / 224, 60.0  # peak speed 2*pi*70/60 ~ 7.3 px/frame at 224
    yy, xx = torch.meshgrid(torch.arange(side), torch.arange(side), indexing="ij")
    checker = (((yy // 5) + (xx // 5)) % 2).float()
    square = torch.stack([0.7 + 0.3 * checker, 0.1 * checker, 0.1 * checker])  # red, textured for the flow
    frames = background.expand(n, -1, -1, -1).clone()
    for i in range(n):
        x = round(size / 2 - side / 2 + amplitude * math.sin(2 * math.pi * i / period))
        y = round(size / 2 - side / 2 + 0.3 * amplitude * math.cos(2 * math.pi * i / period))
        frames[i, :, y : y + side, x : x + side] = square
    return frames


# ----- the policy -----
def parse_override(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"--config-override expects KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def build_policy(policy_path: str | None, backbone_path: str | None, overrides: dict, device: str):
    """A trained AHEAD checkpoint, or AHEAD at the paper defaults (random world model) around a minivla."""
    from lerobot.configs import FeatureType, PolicyFeature
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.utils.constants import ACTION, OBS_STATE

    from lerobot_ahead.datasets.motion_features import motion_keys
    from lerobot_ahead.datasets.token_cache import OBS_VLA_TOKENS
    from lerobot_ahead.policies.ahead.configuration_ahead import AheadConfig
    from lerobot_ahead.policies.ahead.modeling_ahead import AheadPolicy

    if policy_path:
        config = PreTrainedConfig.from_pretrained(policy_path)
        for key, value in (overrides | {"device": device}).items():
            setattr(config, key, value)
        return AheadPolicy.from_pretrained(policy_path, config=config)
    vla = PreTrainedConfig.from_pretrained(backbone_path)
    if vla.type != "minivla":
        raise SystemExit(f"--backbone.path {backbone_path} is a {vla.type!r} checkpoint; expected minivla")
    camera_key = next(iter(vla.image_features))
    n = (vla.image_size // vla.patch_size) ** 2
    velocity_key, acceleration_key = motion_keys(camera_key)
    features = {
        OBS_VLA_TOKENS: PolicyFeature(type=FeatureType.STATE, shape=(n * vla.dim_model,)),
        velocity_key: PolicyFeature(type=FeatureType.STATE, shape=(2 * n,)),
        acceleration_key: PolicyFeature(type=FeatureType.STATE, shape=(2 * n,)),
        OBS_STATE: vla.robot_state_feature,
    }
    config = AheadConfig(
        **(
            {
                "backbone_path": backbone_path,
                "camera_key": camera_key,
                "tau_flow": 3.0,
                "device": device,
                "push_to_hub": False,
                "input_features": features,
                "output_features": {ACTION: vla.output_features[ACTION]},
            }
            | overrides
        )
    )
    return AheadPolicy(config).to(device)


# ----- measurement -----
def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


@torch.no_grad()
def measure(policy, frames: torch.Tensor, warmup: int, steps: int, task: str, seed: int = 0) -> dict:
    """Per-step times in ms of every part and of the whole step, plus what the steps selected."""
    from lerobot.utils.constants import OBS_STATE

    from lerobot_ahead.policies.ahead.decoder import splice
    from lerobot_ahead.policies.ahead.motion_buffer import BatchedMotionBuffer
    from lerobot_ahead.policies.ahead.saliency import gather_tokens

    cfg, model, backbone = policy.config, policy.model, policy.backbone
    device = next(model.parameters()).device
    policy.eval()
    policy.reset()
    buffer = BatchedMotionBuffer(cfg.motion_estimator, cfg.motion_estimator_params, cfg.fps, backbone.grid.patch_size)
    g = torch.Generator().manual_seed(seed)
    state = torch.randn(1, cfg.robot_state_feature.shape[0], generator=g).to(device)
    times = {name: [] for name in (*PARTS, "total")}
    selected, horizons, moving = [], [], []
    torch.manual_seed(seed)
    for step in range(warmup + steps):
        images = frames[step % len(frames)][None].to(device)
        batch = {cfg.camera_key: images, OBS_STATE: state, "task": task}
        stamps = [time.perf_counter()]
        velocity, acceleration = buffer.update(images)
        _sync(device)
        stamps.append(time.perf_counter())
        instruction = policy.instruction(batch)
        _sync(device)
        stamps.append(time.perf_counter())
        tokens = backbone.encode_patches(backbone.preprocess_images(images))
        _sync(device)
        stamps.append(time.perf_counter())
        enriched, _, selection = model.select(tokens, velocity, acceleration, instruction)
        index, keep = selection.index, selection.keep
        z = model.encoder(gather_tokens(enriched, index), index, keep)
        _sync(device)
        stamps.append(time.perf_counter())
        means, _, horizon = model.rollout_latents(
            z, gather_tokens(velocity, index), gather_tokens(acceleration, index), selection, cfg.k_max, None
        )
        _sync(device)
        stamps.append(time.perf_counter())
        final = means[torch.arange(z.shape[0], device=z.device), horizon - 1]
        predicted = model.alignment(model.decoder(final, gather_tokens(tokens, index), index))
        spliced = splice(tokens, predicted, index, keep)
        _sync(device)
        stamps.append(time.perf_counter())
        actions = backbone.decode_actions(spliced, instruction, state)
        _sync(device)
        stamps.append(time.perf_counter())
        whole_start = time.perf_counter()
        whole = policy.predict_action_chunk(batch)
        _sync(device)
        whole_end = time.perf_counter()
        if not (torch.isfinite(actions).all() and torch.isfinite(whole).all()):
            raise FloatingPointError(f"step {step}: the decoded action is not finite")
        if step < warmup:
            continue
        for name, start, end in zip(PARTS, stamps[:-1], stamps[1:], strict=True):
            times[name].append(1000 * (end - start))
        times["total"].append(1000 * (whole_end - whole_start))
        selected.append(int(selection.counts[0]))
        horizons.append(int(horizon[0]))
        moving.append(int((velocity[0].norm(dim=-1) > (cfg.tau_flow or 0.0)).sum()))
    times = {k: np.asarray(v) for k, v in times.items()}
    times["overhead"] = times["total"] - sum(times[p] for p in PARTS)
    for group, members in GROUPS.items():
        times[group] = sum(times[p] for p in members)
    return {"times_ms": times, "selected": selected, "horizon": horizons, "moving_tokens": moving}


def summarize(times_ms: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    return {
        name: {
            "p50": float(np.percentile(v, 50)),
            "p90": float(np.percentile(v, 90)),
            "mean": float(v.mean()),
        }
        for name, v in times_ms.items()
    }


def print_table(results: dict) -> None:
    s = results["settings"]
    m = results["machine"]
    print(
        f"\nAHEAD step latency, batch 1, {results['steps']} steps after {results['warmup']} warmup; "
        f"{m['device']} ({m['cpu_count']} cores, torch {m['torch']}, {m['torch_threads']} threads); "
        f"S={s['n_samples']}, {s['euler_steps']} Euler, K_max={s['k_max']} (forced), "
        f"rollout in {s['dynamics_runtime']}, |S| mean {s['selected_mean']:.1f}"
    )
    labels = {k: v.format(S=s["n_samples"], E=s["euler_steps"], K=s["k_max"]) for k, v in LABELS.items()}
    width = max(len(v) for v in labels.values())
    print(f"| {'component':<{width}} | {'p50 ms':>8} | {'p90 ms':>8} | {'paper (H100) ms':>15} |")
    print(f"|{'-' * (width + 2)}|{'-' * 10}|{'-' * 10}|{'-' * 17}|")
    for name in ROW_ORDER:
        if name is None:
            print(f"|{'-' * (width + 2)}|{'-' * 10}|{'-' * 10}|{'-' * 17}|")
            continue
        c = results["components"][name]
        paper = results["paper_ms"].get(name)
        paper_text = f"{paper:.0f}" if paper is not None else "-"
        print(f"| {labels[name]:<{width}} | {c['p50']:>8.2f} | {c['p90']:>8.2f} | {paper_text:>15} |")
    t = results["target"]
    verdict = "PASS" if t["pass"] else "FAIL"
    print(f"{verdict}: AHEAD added p50 {t['ahead_added_p50_ms']:.2f} ms <= {t['max_ms']:.0f} ms (issue target)")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--policy.path", dest="policy_path", help="a trained ahead checkpoint folder")
    source.add_argument("--backbone.path", dest="backbone_path", help="a minivla checkpoint (random world model)")
    parser.add_argument(
        "--config-override",
        type=parse_override,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="AheadConfig field (JSON value), repeatable, e.g. encoder_layers=1",
    )
    parser.add_argument("--threads", type=int, default=2, help="torch.set_num_threads (and OpenCV's)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--warmup", type=int, default=20)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--quick", action="store_true", help="3 warmup + 5 steps (for tests)")
    parser.add_argument("--task", default="pick up the red cube from the conveyor belt")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("docs/benchmarks/ahead_latency.json"))
    args = parser.parse_args(argv)
    if args.quick:
        args.warmup, args.steps = 3, 5

    torch.set_num_threads(args.threads)
    try:
        import cv2

        cv2.setNumThreads(args.threads)
    except ImportError:
        pass
    overrides = dict(args.config_override)
    torch.manual_seed(args.seed)
    policy = build_policy(args.policy_path, args.backbone_path, overrides, args.device)
    cfg = policy.config
    tau_u = cfg.tau_u
    cfg.tau_u = None  # K = K_max in the whole step too (the model shares this config)
    size = policy.backbone.grid.image_size
    frames = moving_square_frames(size=size[0], seed=args.seed)
    raw = measure(policy, frames, args.warmup, args.steps, args.task, args.seed)
    cfg.tau_u = tau_u
    components = summarize(raw["times_ms"])
    device = torch.device(args.device)
    results = {
        "machine": {
            "device": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
            "torch": torch.__version__,
            "torch_threads": torch.get_num_threads(),
            "python": platform.python_version(),
            "load_avg_1min": os.getloadavg()[0],
        },
        "source": {"policy_path": args.policy_path, "backbone_path": args.backbone_path, "overrides": overrides},
        "settings": {
            "n_samples": cfg.n_samples,
            "euler_steps": cfg.euler_steps,
            "k_max": cfg.k_max,
            "dynamics_runtime": cfg.dynamics_runtime,
            "horizon_mean": float(np.mean(raw["horizon"])),
            "tau_u_checkpoint": tau_u,
            "tau_flow": cfg.tau_flow,
            "max_selected_tokens": cfg.max_selected_tokens,
            "selected_mean": float(np.mean(raw["selected"])),
            "selected_min": int(np.min(raw["selected"])),
            "selected_max": int(np.max(raw["selected"])),
            "moving_tokens_mean": float(np.mean(raw["moving_tokens"])),
            "motion_estimator": cfg.motion_estimator,
            "motion_estimator_params": cfg.motion_estimator_params,
            "image_size": list(size),
            "grid": [policy.backbone.grid.rows, policy.backbone.grid.cols],
            "token_dim": policy.backbone.token_dim,
            "parameters": policy.model.component_parameters(),
            "frames": "synthetic: smooth random background, 40 px textured red square on a sine path (<=7.3 px/frame)",
        },
        "warmup": args.warmup,
        "steps": args.steps,
        "components": components,
        "paper_ms": PAPER_MS,
        "target": {
            "ahead_added_p50_ms": components["ahead_added"]["p50"],
            "max_ms": TARGET_AHEAD_ADDED_MS,
            "pass": components["ahead_added"]["p50"] <= TARGET_AHEAD_ADDED_MS,
        },
    }
    print_table(results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
