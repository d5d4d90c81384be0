"""What the frozen VLA reads from AHEAD's predicted grid, against the current and the real future grid.

    .venv/bin/python benchmarks/ahead_readout_probe.py --policy.path CKPT \\
        --dataset.repo_id local/dyn_conveyor_ahead_tokens --dataset.root data/dyn_conveyor_ahead_tokens \\
        --episodes 9 29 49 69 89 109 [--horizon 8] [--every 12] [--out docs/benchmarks/ahead_readout_probe.json]

Paper: Section 4 (the predicted tokens are spliced into the grid the frozen decoder reads) and Appendix A
"Feature Alignment Layer". For a backbone whose decoder locates the object from the tokens (`minivla` with an
object head, ``locate_object``), on token-cached frames ``t`` of held-out episodes, four grids go through
that reading: the current tokens ``v_t``, the real future tokens ``v_{t+K}``, AHEAD's grid predicted ``K``
steps ahead before the alignment layer, and after it. Each reading (object minus TCP, metres) is compared
with the true offset at ``t`` from the dataset's ``privileged.object_position`` and the state's TCP, and with
the *lead target*: the object at ``t+K`` (``K`` rollout steps, ``K * rollout_stride`` frames) minus the TCP at
``t``, what a perfect prediction of the object alone would show (the frame ``--oracle-object-lead-s`` renders
in ``benchmarks/policy_success.py``, the ceiling docs/ahead.md measures). A fifth grid, a diagnostic of what the
prediction does to the VLA's reading of its own hand: the unaligned prediction spliced everywhere but within
``--hand-radius`` patches of the TCP's patch (the TCP from the state, projected through the VLA's nominal
camera, ``keypoint_camera_*``), where the current tokens stay. Two more grids bound what any world model of
this architecture could give: the real future's tokens spliced at the selected positions (``S_t``, the
current tokens elsewhere), and the same with the hand's patches kept current: a perfect prediction of the
selected tokens, the target the world model trains towards. With that camera the probe also counts how
often the object's patch now and ``K`` steps later is in the selected set ``S_t``: a prediction can only
move the object to where ``S_t`` reaches (unselected tokens keep ``v_t``). The
alignment stage trains towards the decoder's output on ``v_{t+K}`` with the state at ``t``; for a VLA that
reads its own hand from the image, that target carries the hand's motion over the horizon, and this probe
shows how much of it the alignment layer learned. Prints a table, writes JSON (mean absolute error per axis
with its standard error over frames, and the mean reading).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

GRIDS = (
    "current",
    "real_future",
    "real_future_selected",
    "real_future_selected_hand_kept",
    "predicted_unaligned",
    "predicted_aligned",
    "predicted_hand_kept",
)
OBJECT_KEY = "privileged.object_position"
COVERAGE = ("object_selected_now", "object_selected_later")


def hand_kept(selection, tcp: torch.Tensor, camera, cols: int, radius: int) -> torch.Tensor:
    """``selection.keep`` without the selected tokens within ``radius`` patches (Chebyshev) of the TCP's patch."""
    row, col = camera(tcp[None].float())[0].round()
    token_row, token_col = selection.index // cols, selection.index % cols
    near = ((token_row - row).abs() <= radius) & ((token_col - col).abs() <= radius)
    return selection.keep & ~near


def patch_selected(selection, point: torch.Tensor, camera, cols: int) -> bool:
    """Whether the patch ``point`` (world, (3,)) projects to is among the kept selected tokens (batch of 1)."""
    row, col = camera(point[None].float())[0].round().long()
    return bool(((selection.index[0] == row * cols + col) & selection.keep[0]).any())


def readings(policy, pre, item: dict, horizon: int, hand_radius: int = 2) -> dict[str, np.ndarray]:
    """The object head's offset reading of the grids (``GRIDS``) of one dataset item (module docstring), and with the
    VLA's camera whether the object's patch at t and at t+K is selected (``object_selected_now/_later``)."""
    from lerobot_ahead.policies.ahead.decoder import splice
    from lerobot_ahead.policies.ahead.modeling_ahead import OBS_VLA_TOKENS

    backbone, model = policy.backbone, policy.model
    n, d = backbone.grid.num_patches, backbone.token_dim
    tokens = item[OBS_VLA_TOKENS].view(2, n, d)
    velocity = item[policy.velocity_key].view(1, n, 2)
    acceleration = item[policy.acceleration_key].view(1, n, 2)
    state = pre({"observation.state": item["observation.state"][None], "task": [item["task"]]})["observation.state"]
    instruction = backbone.encode_instruction([item["task"]])
    with torch.no_grad():
        decoded, selection = model.decoded_rollout(tokens[:1], velocity, acceleration, instruction, horizon)
        final = decoded[:, horizon - 1]
        # what a perfect world model would splice: the real future's tokens at the selected positions
        perfect = tokens[1:].gather(1, selection.index[..., None].expand(-1, -1, d))
        grids = {
            "current": tokens[:1],
            "real_future": tokens[1:],
            "real_future_selected": splice(tokens[:1], perfect, selection.index, selection.keep),
            "predicted_unaligned": splice(tokens[:1], final, selection.index, selection.keep),
            "predicted_aligned": splice(tokens[:1], model.alignment(final), selection.index, selection.keep),
        }
        camera = backbone.policy.model.keypoint_camera
        if camera is not None:
            keep = hand_kept(selection, item["observation.state"][:3], camera, backbone.grid.cols, hand_radius)
            grids["predicted_hand_kept"] = splice(tokens[:1], final, selection.index, keep)
            grids["real_future_selected_hand_kept"] = splice(tokens[:1], perfect, selection.index, keep)
            cols = backbone.grid.cols
            coverage = [patch_selected(selection, item[OBJECT_KEY][j], camera, cols) for j in (0, 1)]
        read = {name: backbone.policy.model.locate_object(grid, state)[0].numpy() for name, grid in grids.items()}
        if camera is not None:
            read["object_selected_now"], read["object_selected_later"] = (np.array(float(c)) for c in coverage)
        return read


def probe(args: argparse.Namespace) -> dict:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_ahead.policies.ahead.modeling_ahead import OBS_VLA_TOKENS, AheadPolicy
    from lerobot_ahead.policies.ahead.processor_ahead import make_ahead_pre_post_processors

    torch.set_num_threads(1)
    policy = AheadPolicy.from_pretrained(args.policy_path).eval()
    vla = policy.backbone.policy.model if hasattr(policy.backbone, "policy") else None
    if vla is None or getattr(vla, "object_head", None) is None:
        raise SystemExit(f"ahead_readout_probe: the backbone of {args.policy_path} has no object head to read with")
    meta_probe = LeRobotDataset(args.repo_id, root=args.root)
    if OBJECT_KEY not in meta_probe.meta.features or OBS_VLA_TOKENS not in meta_probe.meta.features:
        raise SystemExit(
            f"ahead_readout_probe: {args.repo_id} needs {OBS_VLA_TOKENS} (lerobot-ahead-cache-tokens) and {OBJECT_KEY} "
            "(recorded by lerobot-ahead-sim-record)"
        )
    fps, frames_ahead = meta_probe.meta.fps, args.horizon * policy.config.rollout_stride
    both = [0.0, frames_ahead / fps]
    dataset = LeRobotDataset(args.repo_id, root=args.root, delta_timestamps={OBS_VLA_TOKENS: both, OBJECT_KEY: both})
    pre, _ = make_ahead_pre_post_processors(policy.config)
    torch.manual_seed(args.seed)  # the rollout's noise and velocity samples
    frames, read, true, lead = [], {name: [] for name in (*GRIDS, *COVERAGE)}, [], []
    for episode in args.episodes:
        row = dataset.meta.episodes[episode]
        first, stop = int(row["dataset_from_index"]), int(row["dataset_to_index"])
        for index in range(first + 2, stop - frames_ahead, args.every):  # 2 past frames for motion, K steps future
            item = dataset[index]
            if args.still_hand_cm is not None:  # only frames whose real future is the oracle's picture
                later = torch.as_tensor(dataset.hf_dataset[index + frames_ahead]["observation.state"])[:3]
                if float(torch.linalg.norm(later - item["observation.state"][:3])) > args.still_hand_cm / 100:
                    continue
            for name, value in readings(policy, pre, item, args.horizon, args.hand_radius).items():
                read[name].append(value)
            tcp = item["observation.state"][:3]
            true.append((item[OBJECT_KEY][0] - tcp).numpy())
            lead.append((item[OBJECT_KEY][1] - tcp).numpy())
            frames.append({"episode": episode, "frame_index": int(item["frame_index"])})
    if not frames:
        raise SystemExit(
            "ahead_readout_probe: no frame of these episodes has the horizon inside the episode"
            + ("" if args.still_hand_cm is None else f" and the hand within {args.still_hand_cm} cm over it")
        )
    truth, lead_truth = np.stack(true), np.stack(lead)

    def mae(error: np.ndarray) -> tuple[list[float], list[float]]:
        se = error.std(0, ddof=1) / np.sqrt(len(error)) if len(error) > 1 else np.zeros(3)
        return error.mean(0).tolist(), se.tolist()

    results = {}
    for name in (g for g in GRIDS if read[g]):
        values = np.stack(read[name])
        (mean_error, se), (lead_error, lead_se) = mae(np.abs(values - truth)), mae(np.abs(values - lead_truth))
        results[name] = {
            "mae_m": mean_error,
            "se_m": se,
            "lead_mae_m": lead_error,
            "lead_se_m": lead_se,
            "mean_reading_m": values.mean(0).tolist(),
        }
    return {
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "policy": args.policy_path,
        "dataset": args.repo_id,
        "episodes": args.episodes,
        "horizon": args.horizon,
        "frames_ahead": frames_ahead,
        "n_frames": len(frames),
        "still_hand_cm": args.still_hand_cm,
        "true_mean_offset_m": truth.mean(0).tolist(),
        "lead_mean_offset_m": lead_truth.mean(0).tolist(),
        "grids": results,
        # share of frames whose object patch is in S_t, at t and at t+K (needs the VLA's camera; else null)
        "object_selected": {name: float(np.mean(read[name])) if read[name] else None for name in COVERAGE},
        "frames": frames,
    }


def table(report: dict) -> str:
    frames_ahead = report.get("frames_ahead", report["horizon"])
    lines = [
        f"object-minus-TCP reading, {report['n_frames']} frames, K = {report['horizon']} steps ({frames_ahead} "
        "frames): MAE against the true offset at t, and against the lead target (object at t+K minus TCP at t)",
        "| grid | MAE x [cm] | MAE y | MAE z | lead MAE x | lead MAE y | lead MAE z | mean reading x, y, z [cm] |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]

    def cells(means: list[float], ses: list[float]) -> str:
        return " | ".join(f"{100 * m:.1f} ± {100 * s:.1f}" for m, s in zip(means, ses, strict=True))

    for name, row in report["grids"].items():
        mean = ", ".join(f"{100 * v:.1f}" for v in row["mean_reading_m"])
        lead = cells(row["lead_mae_m"], row["lead_se_m"]) if "lead_mae_m" in row else " | | "
        lines.append(f"| {name} | {cells(row['mae_m'], row['se_m'])} | {lead} | {mean} |")
    truth = ", ".join(f"{100 * v:.1f}" for v in report["true_mean_offset_m"])
    lines.append(f"| (true at t) | | | | | | | {truth} |")
    if "lead_mean_offset_m" in report:
        lead_truth = ", ".join(f"{100 * v:.1f}" for v in report["lead_mean_offset_m"])
        lines.append(f"| (lead target) | | | | | | | {lead_truth} |")
    selected = report.get("object_selected") or {}
    if selected.get("object_selected_now") is not None:
        lines.append(
            f"object's patch in S_t: {100 * selected['object_selected_now']:.0f}% of frames now, "
            f"{100 * selected['object_selected_later']:.0f}% at t+K"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy.path", "--policy-path", dest="policy_path", required=True)
    parser.add_argument("--dataset.repo_id", "--dataset-repo-id", dest="repo_id", required=True)
    parser.add_argument("--dataset.root", "--dataset-root", dest="root", default=None)
    parser.add_argument("--episodes", nargs="+", type=int, required=True, help="held-out episode indices")
    parser.add_argument("--hand-radius", type=int, default=2, help="patches around the TCP kept current (grid 5)")
    parser.add_argument(
        "--horizon", type=int, default=8, help="K rollout steps (k_train); K * the checkpoint's rollout_stride frames"
    )
    parser.add_argument("--every", type=int, default=12, help="frame stride within an episode")
    parser.add_argument(
        "--still-hand-cm",
        type=float,
        default=None,
        help="only frames whose TCP moves at most this far over the horizon (hand-held recordings: there the "
        "real future frame is the oracle's picture, the object ahead and the hand where it is)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    report = probe(args)
    print(table(report), flush=True)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
