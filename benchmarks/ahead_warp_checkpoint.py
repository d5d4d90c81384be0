"""Save an AHEAD checkpoint that predicts with the kinematic warp alone, around a frozen VLA.

    .venv/bin/python benchmarks/ahead_warp_checkpoint.py --backbone.path checkpoints/minivla_static \\
        --rollout-stride 9 --fixed-horizon 10 --out outputs/ahead_warp_s9_k10

Paper: Section 4.2 (the kinematic update ``V_k = V_0 + A k dt``) and Appendix A "Motion Estimation Details".
``--policy.predictor=kinematic_warp`` (``lerobot_ahead/policies/ahead/kinematic_warp.py``) forward-splats every
token of the current grid by its own measured constant-acceleration displacement over ``fixed_horizon *
rollout_stride / fps`` seconds and hands that grid to the frozen decoder: no learned part takes part in the
action (the world model is built with random weights only because the policy carries one; its prediction is
discarded), so the checkpoint needs no training data. It is a diagnostic of how far the measured motion alone
takes the frozen VLA at a given lead, between the VLA alone and the privileged ceiling of
``benchmarks/policy_success.py --oracle-object-lead-s``, not the paper's method. Evaluate it with
``benchmarks/policy_success.py --policy.path <out>`` like any checkpoint.
"""

import argparse
import json
from pathlib import Path

import torch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--backbone.path", dest="backbone_path", required=True, help="a minivla checkpoint")
    parser.add_argument("--rollout-stride", type=int, default=1, help="frames per rollout step")
    parser.add_argument("--fixed-horizon", type=int, default=10, help="rollout steps (lead = K * stride / fps)")
    parser.add_argument("--tau-flow", type=float, default=3.07, help="px/s (configs/ahead/calibrate_tau_flow.yaml)")
    parser.add_argument("--motion-estimator", default="dis", help="flow at inference (the policy's motion_estimator)")
    parser.add_argument(
        "--motion-estimator-params", type=json.loads, default=None, help='JSON, e.g. \'{"preset": "fast"}\' for dis'
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the (unused) random world-model weights")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if args.out.exists():
        raise SystemExit(f"{args.out} exists; choose another --out or remove it")

    from ahead_latency import build_policy

    import lerobot_ahead  # noqa: F401  (registers the policy types)
    from lerobot_ahead.policies.ahead.processor_ahead import make_ahead_pre_post_processors

    torch.manual_seed(args.seed)
    overrides = {
        "predictor": "kinematic_warp",
        "rollout_stride": args.rollout_stride,
        "fixed_horizon": args.fixed_horizon,
        "tau_flow": args.tau_flow,
        "motion_estimator": args.motion_estimator,
    }
    if args.motion_estimator_params is not None or args.motion_estimator != "dis":
        overrides["motion_estimator_params"] = args.motion_estimator_params or {}
    policy = build_policy(None, args.backbone_path, overrides, "cpu")
    for part in (policy, *make_ahead_pre_post_processors(policy.config)):
        part.save_pretrained(args.out)
    lead = args.fixed_horizon * policy.config.dt
    print(
        f"wrote {args.out}: AHEAD, kinematic-warp predictor, lead {lead:.2f} s, motion {args.motion_estimator}, "
        f"backbone {args.backbone_path}"
    )


if __name__ == "__main__":
    main()
