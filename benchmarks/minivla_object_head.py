"""Probe of `minivla`'s localization: object head, supervised keypoints, and what the keypoints carry.

On recorded frames (every ``--every``-th training episode, frames 0 and 2 as "early" plus one random
later frame), prints the object head's error on the cup-to-TCP offset (x, y), the keypoints' distance to
the cup's and the TCP's projections (patches; needs ``keypoint_camera_*``), and the test error of a
quadratic ridge regression fit on the keypoints (4 of 5 frames fit, the fifth tested), and of a fresh
head of the trained one's architecture fitted on the same frames (L1, AdamW 3e-4, batch 32, ``--refit-steps``):
how well the keypoints alone locate the cup relative to the hand, whatever the head learned in
training, where episode starts are ~3% of the frames instead of 2 in 3 here (docs/minivla.md). With
``keypoint_camera_*`` also the error of a readout with no learned part: keypoints 0 and 1 back-projected
through that camera onto the cup's and the TCP's heights (the cup's true height, and the probe frames' mean
cup height as a readout without it would have to assume).

    python benchmarks/minivla_object_head.py --policy.path CKPT \
        --dataset.repo_id local/static_expert_4scenes_rel --dataset.root data/static_expert_4scenes_rel
"""

import argparse
import json
from pathlib import Path

import numpy as np
import torch


def probe(args: argparse.Namespace) -> dict:
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_ahead.policies.minivla.modeling_minivla import MiniVLAPolicy

    torch.set_num_threads(1)
    config = PreTrainedConfig.from_pretrained(args.policy_path)
    policy = MiniVLAPolicy.from_pretrained(args.policy_path, config=config).eval()
    if policy.model.object_head is None:
        raise SystemExit(f"minivla_object_head: {args.policy_path} has no object head")
    preprocess, _ = make_pre_post_processors(config, pretrained_path=args.policy_path)
    dataset = LeRobotDataset(args.dataset_repo_id, root=args.dataset_root)
    starts = dataset.meta.episodes["dataset_from_index"]
    rng = np.random.default_rng(0)
    keypoints, offsets, head, early, kp_err, kp_grid, heights = [], [], [], [], [], [], []
    for episode in range(0, dataset.meta.total_episodes, args.every):
        for frame in (0, 2, int(rng.integers(10, 100))):
            item = dataset[int(starts[episode]) + frame]
            batch = {k: v.unsqueeze(0) if isinstance(v, torch.Tensor) else [v] for k, v in item.items()}
            batch.pop("action", None)
            with torch.no_grad():
                processed = preprocess(batch)
                tokens = policy._patch_tokens(processed)
                points = policy.model.keypoints(tokens)[0]
                head.append(policy.model.locate_object(tokens, processed["observation.state"])[0].numpy())
            cup, tcp = item["observation.privileged.object_position"].numpy(), item["observation.state"][:3].numpy()
            if policy.model.keypoint_camera is not None:
                grid = policy.model.keypoint_camera(torch.tensor(np.stack([cup, tcp]))).numpy()
                in_patches = (points[:2].numpy() + 1) / 2 * (policy.model.grid.rows - 1)
                kp_err.append(np.linalg.norm(in_patches - grid, axis=1))
                kp_grid.append(in_patches)
                heights.append([cup[2], tcp[2]])
            keypoints.append(points.flatten().numpy())
            offsets.append(cup - tcp)
            early.append(frame < 10)
    x, y, head, early = map(np.array, (keypoints, offsets, head, early))
    test = np.arange(len(x)) % 5 == 0
    features = np.concatenate([x, (x[:, :, None] * x[:, None, :]).reshape(len(x), -1), np.ones((len(x), 1))], 1)
    fit = features[~test]
    ridge = features @ np.linalg.solve(fit.T @ fit + 1e-3 * np.eye(fit.shape[1]), fit.T @ y[~test])

    refitted = refit_head(x, y, ~test, policy.config.dim_model, args.refit_steps)
    with torch.no_grad():
        refit = refitted(torch.tensor(x).float()).numpy()

    def err(pred: np.ndarray, rows: np.ndarray) -> list[float]:
        return [round(float(v), 4) for v in np.abs(pred - y)[rows][:, :2].mean(0)]

    result = {
        "policy_path": args.policy_path,
        "frames": len(x),
        "head_offset_error_xy_m": {"early": err(head, early & test), "rest": err(head, ~early & test)},
        "ridge_on_keypoints_error_xy_m": {"early": err(ridge, early & test), "rest": err(ridge, ~early & test)},
        f"refit_head_{args.refit_steps}_steps_error_xy_m": {
            "early": err(refit, early & test),
            "rest": err(refit, ~early & test),
        },
    }
    if args.save_refit is not None:
        save_refitted(policy, args, refit_head(x, y, np.ones(len(x), bool), policy.config.dim_model, args.refit_steps))
        result["refitted_checkpoint"] = str(args.save_refit)
    if kp_err:
        result["keypoint_error_patches_object_tcp"] = [round(float(v), 3) for v in np.array(kp_err)[early].mean(0)]
        camera, grid_points, z = policy.model.keypoint_camera, torch.tensor(np.array(kp_grid)), np.array(heights)
        for name, cup_z in (("true", z[:, 0]), ("mean", np.full(len(z), z[:, 0].mean()))):
            cup = camera.back_project(grid_points[:, 0].float(), torch.tensor(cup_z).float())
            tcp = camera.back_project(grid_points[:, 1].float(), torch.tensor(z[:, 1]).float())
            geometric = (cup - tcp).numpy()
            result[f"geometric_{name}_cup_height_error_xy_m"] = {
                "early": err(geometric, early & test),
                "rest": err(geometric, ~early & test),
            }
    return result


def refit_head(x: np.ndarray, y: np.ndarray, fit_rows: np.ndarray, width: int, steps: int) -> torch.nn.Sequential:
    """A fresh object head (keypoints -> MLP -> offset, as MiniVLA's ``object_head``) fitted by L1 in
    decimetres on ``fit_rows``."""
    torch.manual_seed(0)
    head = torch.nn.Sequential(torch.nn.Linear(x.shape[1], width), torch.nn.GELU(), torch.nn.Linear(width, 3))
    optimizer = torch.optim.AdamW(head.parameters(), lr=3e-4)
    inputs, targets = torch.tensor(x, dtype=torch.float32), torch.tensor(y, dtype=torch.float32)
    rows = torch.from_numpy(np.flatnonzero(fit_rows))
    for _ in range(steps):
        batch = rows[torch.randint(len(rows), (32,))]
        loss = 10.0 * (head(inputs[batch]) - targets[batch]).abs().mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return head.eval()


def save_refitted(policy, args: argparse.Namespace, head: torch.nn.Sequential) -> None:
    """The checkpoint with its object head replaced by one refitted on every probed frame (2 in 3 are
    episode starts), processors copied: a closed-loop test of whether the head's fit at the starts is
    what fails (docs/minivla.md)."""
    import shutil

    if not isinstance(policy.model.object_head, torch.nn.Sequential):
        raise SystemExit(
            "minivla_object_head: --save-refit refits a keypoint object head; this checkpoint's is "
            f"object_head_type={policy.config.object_head_type!r}"
        )
    if args.save_refit.exists():
        raise SystemExit(f"minivla_object_head: {args.save_refit} exists; choose a new --save-refit folder")
    shutil.copytree(args.policy_path, args.save_refit)
    policy.model.object_head.load_state_dict(head.state_dict())
    policy.save_pretrained(args.save_refit)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy.path", dest="policy_path", required=True)
    parser.add_argument("--dataset.repo_id", dest="dataset_repo_id", required=True)
    parser.add_argument("--dataset.root", dest="dataset_root", default=None)
    parser.add_argument("--every", type=int, default=4, help="probe every k-th episode")
    parser.add_argument("--refit-steps", type=int, default=600, help="steps of the fresh head's fit")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--save-refit",
        type=Path,
        default=None,
        help="also write the checkpoint with its object head refitted on all probed frames to this folder",
    )
    args = parser.parse_args(argv)
    result = probe(args)
    print(json.dumps(result, indent=1))
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
