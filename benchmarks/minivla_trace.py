"""One closed-loop episode of a `minivla` checkpoint (or AHEAD around one), traced: what it sees, reads, does.

    .venv/bin/python benchmarks/minivla_trace.py --policy.path CKPT --env dyn_conveyor --seed 50000 \\
        [--speed 0] [--every 10] [--steps 300] [--oracle-object-lead-s 0] [--out trace.json]

Paper: Section 3 (the frozen VLA's perception -> action path). Every ``--every`` control steps it prints the
TCP, the true cup-to-TCP offset (privileged, for this diagnosis only), the object head's reading of it from
the patch tokens, keypoints 0 and 1 (or the voting head's voted points) against the patches the cup and the
TCP project to through the checkpoint's ``keypoint_camera_*`` (when it has them), and the executed target
relative to the TCP and the gripper command (and, with the camera readout, its voted object height). The
policy runs through the checkpoint's processors exactly as in
``benchmarks/policy_success.py``; use probe seeds (not the evaluation seeds 100000..) for diagnosis.

For an ``ahead`` checkpoint (paper Section 4) the head's reading is that of the spliced, predicted grid the
frozen decoder is given; the trace adds what the VLA alone reads from the current frame, the realized
horizon ``K`` and ``|S|``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import policy_success


def trace(args: argparse.Namespace) -> list[dict]:
    from lerobot.envs.utils import preprocess_observation

    from lerobot_ahead.envs.factory import make_dynamic_scene_env
    from lerobot_ahead.policies.minivla.modeling_minivla import ObjectVotingHead

    torch.set_num_threads(1)
    cell = {"policy_path": args.policy_path, "n_action_steps_override": None, "device": "cpu"}
    env_cfg = policy_success.make_env_config(args.env, args.speed, "constant", None, None)
    _, policy, pre, post, env_pre, _ = policy_success._load_policy(cell, env_cfg)
    ahead = policy.name == "ahead"
    model = policy.backbone.policy.model if ahead else getattr(policy, "model", None)
    if policy.name not in ("minivla", "ahead") or model.object_head is None:
        raise SystemExit(
            f"minivla_trace: {args.policy_path} is neither a minivla checkpoint with an object head nor an ahead "
            "checkpoint around one"
        )
    seen: dict[str, np.ndarray] = {}
    decode, encode = model.decode_actions, model.encode_patches

    def encoding(images):  # AHEAD: the current frame's tokens, before the world model replaces some
        seen["current_tokens"] = encode(images)
        return seen["current_tokens"]

    def reading(tokens, instruction, state, located=None):  # what the decoder is given, recorded on the way
        seen["head"] = model.locate_object(tokens, state)[0].numpy()
        if ahead:  # what the frozen VLA alone would read from the current frame
            seen["head_current"] = model.locate_object(seen["current_tokens"], state)[0].numpy()
        if isinstance(model.object_head, ObjectVotingHead):  # its voted cup and TCP positions
            seen["keypoints"] = model.object_head.points(tokens)[0].numpy()
            if model.object_head.geometric:  # the camera readout's voted object height
                seen["height"] = float(model.object_head.object_height(tokens)[0])
        elif model.n_keypoints >= 2:
            seen["keypoints"] = ((model.keypoints(tokens)[0, :2] + 1) / 2 * (model.grid.rows - 1)).numpy()
        return decode(tokens, instruction, state, located)

    model.decode_actions = reading
    if ahead:
        model.encode_patches = encoding
    env = make_dynamic_scene_env(args.env, speed_cm_s=args.speed)
    env.unwrapped.oracle_object_lead_s = args.oracle_object_lead_s  # privileged ceiling render (0: off)
    observation, _ = env.reset(seed=args.seed)
    policy.reset()
    rows = []
    try:
        for step in range(args.steps):
            batch = preprocess_observation(
                {"pixels": {"front": observation["pixels"]["front"][None]}, "agent_pos": observation["agent_pos"][None]}
            )
            batch["task"] = [env.task]
            with torch.no_grad():
                action = post(policy.select_action(pre(env_pre(batch))))[0].numpy()
            state = env.privileged_state()
            if step % args.every == 0:
                row = {
                    "step": step,
                    "tcp": state.tcp_position.round(4).tolist(),
                    "true_offset": (state.object_position - state.tcp_position).round(4).tolist(),
                    "head_offset": seen["head"].round(4).tolist(),
                    "target_minus_tcp": (action[:3] - state.tcp_position).round(4).tolist(),
                    "gripper_command": round(float(action[4]), 3),
                    "gripper_width_m": round(state.gripper_width_m, 4),
                }
                line = (
                    f"{step:3d} tcp {np.round(state.tcp_position, 3)} true {np.round(row['true_offset'], 3)} "
                    f"head {np.round(seen['head'], 3)} target-tcp {np.round(row['target_minus_tcp'], 3)} "
                    f"grip {action[4]:.2f} width {state.gripper_width_m:.3f}"
                )
                if "keypoints" in seen and model.keypoint_camera is not None:
                    points = torch.tensor(np.stack([state.object_position, state.tcp_position]), dtype=torch.float32)
                    projected = model.keypoint_camera(points).numpy()
                    row["keypoints_patches"] = seen["keypoints"].round(3).tolist()
                    row["projections_patches"] = projected.round(3).tolist()
                    line += (
                        f"\n    kp0 {np.round(seen['keypoints'][0], 2)} cup at {np.round(projected[0], 2)}"
                        f"  kp1 {np.round(seen['keypoints'][1], 2)} tcp at {np.round(projected[1], 2)} (row, col)"
                    )
                if ahead:
                    diagnostics = policy.last_diagnostics
                    row["head_offset_current"] = seen["head_current"].round(4).tolist()
                    row["horizon"] = int(diagnostics.horizon[0])
                    row["selected"] = int(diagnostics.selected[0])
                    line += (
                        f"\n    VLA alone reads {np.round(seen['head_current'], 3)}; predicted K={row['horizon']}, "
                        f"|S|={row['selected']}"
                    )
                if "height" in seen:
                    row["head_height_m"] = round(seen["height"], 4)
                    line += f"\n    height {seen['height']:.3f} true {state.object_position[2]:.3f}"
                print(line, flush=True)
                rows.append(row)
            observation, _, terminated, _, info = env.step(action)
            if terminated:
                print(f"terminated at step {step}: success={info['is_success']}", flush=True)
                break
    finally:
        env.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy.path", dest="policy_path", required=True)
    parser.add_argument("--env", default="dyn_conveyor")
    parser.add_argument("--seed", type=int, default=50000)
    parser.add_argument("--speed", type=float, default=0.0)
    parser.add_argument("--every", type=int, default=10)
    parser.add_argument(
        "--oracle-object-lead-s",
        type=float,
        default=0.0,
        help="the policy sees the target rendered this far ahead (privileged; benchmarks/policy_success.py)",
    )
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    rows = trace(args)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"policy": args.policy_path, "seed": args.seed, "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
