"""`lerobot-ahead-calibrate`: the two thresholds AHEAD stores in its checkpoint.

Paper: Appendix A "Language-and-Motion Saliency Details" (tau_flow: 99th percentile of per-token
velocity magnitude on static scenes under camera noise alone) and Section 4.3 (tau_u: 90th
percentile of the rollout uncertainty u on the training set).

    # tau_flow: static scene, robot holding still, flow from the policy's estimator
    lerobot-ahead-calibrate --what=tau_flow --env_type=dyn_conveyor --out=outputs/calibration/tau_flow.json
    # tau_u: a trained world model over its own (token-cached) training dataset; written into the checkpoint
    lerobot-ahead-calibrate --what=tau_u --policy_path=outputs/train/ahead_wm/checkpoints/last/pretrained_model \\
        --dataset_repo_id=local/conveyor_ahead --dataset_root=data/conveyor_ahead

tau_flow is measured under the deployment camera's noise. Simulated renders have none, so for the sim
scenes the default ``camera_noise_std=0`` measures what the policy will see there (the residual of the
estimator and of the arm's servo settling: p99 about 3 px/s with DIS, below the ~9 px/s of a cup at
5 cm/s). ``camera_noise_std`` (8-bit levels) adds Gaussian sensor noise; note that DIS turns even
sigma = 0.5 into spurious flow of ~100 px/s on textureless surfaces (measured), which would hide every
mover below ~60 cm/s behind the floor: a real camera wants RAFT (the paper's estimator) for this. Seeds for tau_flow are
training-side seeds (< 100000), never evaluation seeds. With ``policy_path`` given, the value is
written into that checkpoint's ``config.json`` and a ``calibration.json`` next to it records how.
"""

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import draccus
import numpy as np
import torch
from tqdm import tqdm

CALIBRATION_FILE = "calibration.json"


@dataclass
class CalibrateConfig:
    what: str = "tau_flow"  # tau_flow | tau_u
    policy_path: str | None = None  # checkpoint folder to update (required for tau_u)
    # tau_flow
    env_type: str = "dyn_conveyor"
    episodes: int = 8
    frames: int = 30
    camera_noise_std: float = 0.0
    estimator: str = "dis"
    seed: int = 90_000
    # tau_u
    dataset_repo_id: str | None = None
    dataset_root: str | None = None
    samples: int = 512
    batch_size: int = 32
    percentile: float | None = None  # default: 99 for tau_flow, 90 for tau_u (paper)
    out: str | None = None  # also write the record here


class CalibrationError(ValueError):
    """Bad calibration input; the message says what to pass."""


def static_scene_speeds(cfg: CalibrateConfig) -> np.ndarray:
    """Per-token |V| (px/s) over static-scene frames with the robot holding still."""
    import gymnasium as gym
    from lerobot.envs.configs import EnvConfig

    import lerobot_ahead  # noqa: F401  (registers the envs)
    from lerobot_ahead.motion import PatchMotionTracker, make_flow_estimator

    try:
        env_cfg = EnvConfig.get_choice_class(cfg.env_type)(speed_cm_s=0.0)
    except KeyError as err:
        raise CalibrationError(f"unknown --env_type={cfg.env_type!r}") from err
    env = gym.make(env_cfg.gym_id, disable_env_checker=True, **env_cfg.gym_kwargs)
    estimator = make_flow_estimator(cfg.estimator)
    rng = np.random.default_rng(cfg.seed)
    speeds = []
    for episode in tqdm(range(cfg.episodes), desc="static frames"):
        observation, _ = env.reset(seed=cfg.seed + episode)
        hold = np.concatenate([observation["agent_pos"][:4], [0.0]]).astype(np.float32)
        tracker = PatchMotionTracker(estimator, env_cfg.fps, (env_cfg.image_size, env_cfg.image_size))
        for frame_index in range(cfg.frames):
            frame = observation["pixels"]["front"].astype(np.float32)
            noisy = np.clip(frame + rng.normal(0.0, cfg.camera_noise_std, frame.shape), 0, 255).astype(np.uint8)
            velocity, _ = tracker.update(noisy)
            if frame_index >= 1:
                speeds.append(np.linalg.norm(velocity, axis=-1))
            observation, *_ = env.step(hold)
    env.close()
    return np.concatenate(speeds)


def training_uncertainty(cfg: CalibrateConfig) -> np.ndarray:
    """All ``u_k`` (k = 1..K_max, no halting) of the world model over sampled training frames."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_ahead.policies.ahead.modeling_ahead import OBS_VLA_TOKENS, AheadPolicy
    from lerobot_ahead.policies.ahead.saliency import gather_tokens

    if not cfg.policy_path or not cfg.dataset_repo_id:
        raise CalibrationError("--what=tau_u needs --policy_path=<trained ahead checkpoint> and --dataset_repo_id")
    policy = AheadPolicy.from_pretrained(cfg.policy_path).eval()
    dataset = LeRobotDataset(cfg.dataset_repo_id, root=cfg.dataset_root)
    if OBS_VLA_TOKENS not in dataset.meta.features:
        raise CalibrationError(f"{cfg.dataset_repo_id} has no {OBS_VLA_TOKENS}: run lerobot-ahead-cache-tokens first")
    rng = np.random.default_rng(0)
    indices = rng.choice(len(dataset), size=min(cfg.samples, len(dataset)), replace=False)
    model, backbone = policy.model, policy.backbone
    n, d = backbone.grid.num_patches, backbone.token_dim
    values = []
    generator = torch.Generator().manual_seed(0)
    for start in tqdm(range(0, len(indices), cfg.batch_size), desc="rollout uncertainty"):
        items = [dataset[int(i)] for i in indices[start : start + cfg.batch_size]]
        tokens = torch.stack([it[OBS_VLA_TOKENS] for it in items]).view(-1, n, d)
        velocity = torch.stack([it[policy.velocity_key] for it in items]).view(-1, n, 2)
        acceleration = torch.stack([it[policy.acceleration_key] for it in items]).view(-1, n, 2)
        instruction = backbone.encode_instruction([it["task"] for it in items])
        with torch.no_grad():
            enriched, _, selection = model.select(tokens, velocity, acceleration, instruction)
            z = model.encoder(gather_tokens(enriched, selection.index), selection.index, selection.keep)
            _, u, _ = model.rollout_latents(
                z,
                gather_tokens(velocity, selection.index),
                gather_tokens(acceleration, selection.index),
                selection,
                policy.config.k_max,
                None,
                generator,
            )
        values.append(u.flatten().numpy())
    return np.concatenate(values)


def write_into_checkpoint(policy_path: str, field_name: str, value: float, record: dict) -> None:
    folder = Path(policy_path)
    config_file = folder / "config.json"
    if not config_file.exists():
        raise CalibrationError(f"{policy_path} has no config.json: pass a checkpoint folder (.../pretrained_model)")
    config = json.loads(config_file.read_text())
    if config.get("type") != "ahead":
        raise CalibrationError(f"{policy_path} is a {config.get('type')!r} checkpoint, not 'ahead'")
    config[field_name] = value
    tmp = config_file.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(config, indent=4))
    tmp.replace(config_file)
    calibration_file = folder / CALIBRATION_FILE
    existing = json.loads(calibration_file.read_text()) if calibration_file.exists() else {}
    existing[field_name] = record
    calibration_file.write_text(json.dumps(existing, indent=2))


def calibrate(cfg: CalibrateConfig) -> dict:
    if cfg.what == "tau_flow":
        values, percentile = static_scene_speeds(cfg), cfg.percentile or 99.0
        source = {"env_type": cfg.env_type, "episodes": cfg.episodes, "frames": cfg.frames, "seed": cfg.seed}
        source |= {"camera_noise_std": cfg.camera_noise_std, "estimator": cfg.estimator}
    elif cfg.what == "tau_u":
        values, percentile = training_uncertainty(cfg), cfg.percentile or 90.0
        source = {"dataset_repo_id": cfg.dataset_repo_id, "dataset_root": cfg.dataset_root, "samples": cfg.samples}
    else:
        raise CalibrationError(f"--what={cfg.what!r}: choose tau_flow or tau_u")
    value = float(np.percentile(values, percentile))
    record = {"value": value, "percentile": percentile, "n_values": int(values.size), **source}
    if cfg.policy_path:
        write_into_checkpoint(cfg.policy_path, cfg.what, value, record)
    if cfg.out:
        Path(cfg.out).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.out).write_text(json.dumps({cfg.what: record}, indent=2))
    logging.info("%s = %.6g (%gth percentile of %d values)", cfg.what, value, percentile, values.size)
    print(json.dumps({cfg.what: record}, indent=2))
    return record


@draccus.wrap()
def _main(cfg: CalibrateConfig) -> None:
    try:
        calibrate(cfg)
    except CalibrationError as err:
        raise SystemExit(f"lerobot-ahead-calibrate: {err}") from None


def main() -> None:
    logging.basicConfig(level=logging.INFO)
    _main()


if __name__ == "__main__":
    main()
