"""Open-loop replay: a policy's action on recorded frames vs the recorded (expert) action.

Why: a policy that imitates well on its own training frames but fails in closed loop has a
distribution-shift problem; one that is already wrong on those frames has a learning problem. The
error is reported per action dimension and split by episode phase (the first ``--early`` frames, when
the arm is still at home and the target can only come from the object in the image, vs the rest).

    python benchmarks/policy_replay.py --policy.path checkpoints/minivla_static \
        --dataset.repo_id local/static_expert_4scenes --dataset.root data/static_expert_4scenes \
        --episodes 0 250 450 650 --stride 5 --out docs/benchmarks/policy_replay.json

Frames go through the checkpoint's own pre/post processors and ``select_action`` (the policy is reset
before each frame, so every action is a fresh query), exactly as in evaluation.
"""

import argparse
import json
from pathlib import Path

import numpy as np
import torch


def replay(args: argparse.Namespace) -> dict:
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    import lerobot_ahead  # noqa: F401  (registers minivla and ahead)

    torch.set_num_threads(args.threads)
    config = PreTrainedConfig.from_pretrained(args.policy_path)
    config.device = "cpu"
    policy = get_policy_class(config.type).from_pretrained(args.policy_path, config=config).eval()
    preprocess, postprocess = make_pre_post_processors(config, pretrained_path=args.policy_path)
    total = LeRobotDatasetMetadata(args.dataset_repo_id, root=args.dataset_root).total_episodes
    missing = [e for e in args.episodes if not 0 <= e < total]
    if missing:
        raise SystemExit(
            f"policy_replay: episode {missing[0]} is not in {args.dataset_repo_id} (it has episodes 0..{total - 1})"
        )
    dataset = LeRobotDataset(args.dataset_repo_id, root=args.dataset_root, episodes=args.episodes)
    episode_of = np.asarray(dataset.hf_dataset["episode_index"])
    rows = []
    for episode in args.episodes:
        frames = np.flatnonzero(episode_of == episode)
        for offset in range(0, len(frames), args.stride):
            item = dataset[int(frames[offset])]
            batch = {k: v.unsqueeze(0) if isinstance(v, torch.Tensor) else [v] for k, v in item.items()}
            policy.reset()
            with torch.no_grad():
                action = postprocess(policy.select_action(preprocess(batch)))[0]
            error = (action.cpu() - item["action"]).abs().numpy()
            rows.append({"episode": int(episode), "frame": offset, "early": offset < args.early, "error": error})
    names = dataset.meta.features["action"].get("names") or [f"a{i}" for i in range(len(rows[0]["error"]))]
    result = {"policy_path": args.policy_path, "dataset": args.dataset_repo_id, "episodes": args.episodes,
              "stride": args.stride, "early_frames": args.early, "action_names": list(names), "phases": {}}  # fmt: skip
    for phase, keep in (("early", True), ("rest", False)):
        errors = [r["error"] for r in rows if r["early"] == keep]
        if not errors:
            continue
        errors = np.stack(errors)
        stderr = errors.std(0, ddof=1) / np.sqrt(len(errors)) if len(errors) > 1 else np.full(errors.shape[1], np.nan)
        result["phases"][phase] = {
            "frames": len(errors),
            "mean_abs_error": errors.mean(0).round(4).tolist(),
            "stderr": [None if np.isnan(v) else round(float(v), 4) for v in stderr],
        }
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy.path", dest="policy_path", required=True)
    parser.add_argument("--dataset.repo_id", dest="dataset_repo_id", required=True)
    parser.add_argument("--dataset.root", dest="dataset_root", default=None)
    parser.add_argument("--episodes", type=int, nargs="+", required=True)
    parser.add_argument("--stride", type=int, default=5)
    parser.add_argument("--early", type=int, default=10, help="frames from the episode start counted as early")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    result = replay(args)
    names = result["action_names"]
    print(f"| phase | frames | {' | '.join(names)} |\n|---|---:|{'---:|' * len(names)}")
    for phase, stats in result["phases"].items():
        cells = " | ".join(
            f"{m:.3f}" + ("" if s is None else f" ± {s:.3f}")
            for m, s in zip(stats["mean_abs_error"], stats["stderr"], strict=True)
        )
        print(f"| {phase} | {stats['frames']} | {cells} |")
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
