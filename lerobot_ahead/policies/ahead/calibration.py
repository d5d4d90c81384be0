"""`lerobot-ahead-calibrate`: the two thresholds AHEAD stores in its checkpoint.

Paper: Appendix A "Language-and-Motion Saliency Details" (tau_flow: 99th percentile of per-token
velocity magnitude on static scenes under camera noise alone) and Section 4.3 (tau_u: 90th
percentile of the rollout uncertainty u on the training set).

    # tau_flow: static scene, robot holding still, flow from the policy's estimator
    lerobot-ahead-calibrate --what=tau_flow --env_type=dyn_conveyor --out=outputs/calibration/tau_flow.json
    # tau_u: a trained world model over its own (token-cached) training dataset; written into the checkpoint
    lerobot-ahead-calibrate --what=tau_u --policy_path=outputs/train/ahead_wm/checkpoints/last/pretrained_model \\
        --dataset_repo_id=local/conveyor_ahead --dataset_root=data/conveyor_ahead
    # prediction_shrinkage (our addition, not in the paper): per-horizon least-squares blend with persistence
    lerobot-ahead-calibrate --what=prediction_shrinkage --policy_path=<checkpoint> \\
        --dataset_repo_id=local/conveyor_ahead --dataset_root=data/conveyor_ahead

tau_u and prediction_shrinkage read training frames only: the episodes of ``dataset_episodes``, else those of
the checkpoint's ``train_config.json`` (what ``lerobot-train`` trained it on, so episodes held out there stay
out), else all. prediction_shrinkage fits, for every rollout step ``k`` (no halting), the factor ``alpha_k`` in
[0, 1] that minimizes the squared error of ``v_t + alpha_k (v^_{t+k} - v_t)`` against the true ``v_{t+k}``,
averaged over each frame's selected tokens and then over frames (every frame counts once, as in the prediction
benchmark's metric (a); pooling all tokens would let the frames with the most selected tokens decide):
``alpha_k = sum_f <v^ - v_t, v_{t+k} - v_t>_f / n_f / sum_f |v^ - v_t|^2_f / n_f`` (clipped), the predictions
taken without any shrinkage; the record also gives the fitted frames' errors (same averaging) of persistence,
the raw and the shrunk prediction per k.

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
    what: str = "tau_flow"  # tau_flow | tau_u | prediction_shrinkage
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
    dataset_episodes: list[int] | None = None  # training episodes (default: the checkpoint's train_config.json)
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


def training_episodes(cfg: CalibrateConfig) -> list[int] | None:
    """The episodes calibration may read: ``dataset_episodes``, else the checkpoint's training episodes
    (``train_config.json`` next to it, as ``lerobot-train`` saves it), else None (all)."""
    if cfg.dataset_episodes is not None:
        if not cfg.dataset_episodes:
            raise CalibrationError("--dataset_episodes is empty: list the training episodes, or leave it unset")
        return [int(e) for e in cfg.dataset_episodes]
    train_config = Path(cfg.policy_path or "") / "train_config.json"
    if cfg.policy_path and train_config.is_file():
        episodes = json.loads(train_config.read_text()).get("dataset", {}).get("episodes")
        return None if episodes is None else [int(e) for e in episodes]
    return None


def load_token_dataset(cfg: CalibrateConfig, what: str):
    """The trained policy at ``policy_path`` and the token-cached dataset's training episodes."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    from lerobot_ahead.policies.ahead.modeling_ahead import OBS_VLA_TOKENS, AheadPolicy

    if not cfg.policy_path or not cfg.dataset_repo_id:
        raise CalibrationError(f"--what={what} needs --policy_path=<trained ahead checkpoint> and --dataset_repo_id")
    policy = AheadPolicy.from_pretrained(cfg.policy_path).eval()
    meta = LeRobotDatasetMetadata(cfg.dataset_repo_id, root=cfg.dataset_root)
    if OBS_VLA_TOKENS not in meta.features:
        raise CalibrationError(f"{cfg.dataset_repo_id} has no {OBS_VLA_TOKENS}: run lerobot-ahead-cache-tokens first")
    episodes = training_episodes(cfg)
    bad = [e for e in episodes or [] if not 0 <= e < meta.total_episodes]
    if bad:
        raise CalibrationError(f"episodes {bad} are not in {cfg.dataset_repo_id} (0..{meta.total_episodes - 1})")
    return policy, LeRobotDataset(cfg.dataset_repo_id, root=cfg.dataset_root, episodes=episodes, download_videos=False)


def fit_prediction_shrinkage(cfg: CalibrateConfig) -> tuple[list[float], dict]:
    """Per-step factors ``alpha_k`` (module docstring) over ``samples`` training frames, and the fit's record."""
    from lerobot_ahead.policies.ahead.modeling_ahead import OBS_VLA_TOKENS
    from lerobot_ahead.policies.ahead.saliency import gather_tokens

    policy, dataset = load_token_dataset(cfg, "prediction_shrinkage")
    policy.config.prediction_shrinkage = None  # fit on the raw predictions
    model, backbone, k_max = policy.model, policy.backbone, policy.config.k_max
    stride = policy.config.rollout_stride
    n, d = backbone.grid.num_patches, backbone.token_dim
    table = dataset.hf_dataset.with_format("numpy")
    columns = table.select_columns(["episode_index", "frame_index"])[:]
    episode, frame = np.asarray(columns["episode_index"]).ravel(), np.asarray(columns["frame_index"]).ravel()
    starts = []  # rows t whose episode holds t + k_max * stride, t >= 2 (motion from three frames)
    for e in np.unique(episode):
        rows = np.flatnonzero(episode == e)
        rows = rows[np.argsort(frame[rows], kind="stable")]
        starts += [rows[i] for i in range(2, len(rows) - k_max * stride)]
    if not starts:
        raise CalibrationError(f"no episode of {cfg.dataset_repo_id} is longer than k_max * rollout_stride + 2 frames")
    chosen = np.random.default_rng(0).choice(np.asarray(starts), size=min(cfg.samples, len(starts)), replace=False)
    keys = [OBS_VLA_TOKENS, policy.velocity_key, policy.acceleration_key, "task_index"]
    tasks = dataset.meta.tasks
    # per k: sums over frames of <d, D>, |d|^2, |D|^2 (d = v^ - v_t, D = v_{t+k} - v_t), each frame's taken over its
    # selected token values and divided by their number, so that every frame weighs the same
    cross, predicted_sq, change_sq = np.zeros(k_max), np.zeros(k_max), np.zeros(k_max)
    frames_used = 0
    generator = torch.Generator().manual_seed(0)

    def grid(rows: np.ndarray, key: str, width: int) -> torch.Tensor:
        values = np.stack(table.select_columns([key])[rows.tolist()][key]).astype(np.float32)
        return torch.from_numpy(values).view(len(rows), n, width)

    for start in tqdm(range(0, len(chosen), cfg.batch_size), desc="prediction shrinkage"):
        rows = np.sort(chosen[start : start + cfg.batch_size])
        task_index = np.asarray(table.select_columns(["task_index"])[rows.tolist()]["task_index"]).ravel()
        instruction = backbone.encode_instruction([str(tasks.iloc[int(i)].name) for i in task_index])
        tokens = grid(rows, keys[0], d)
        velocity, acceleration = grid(rows, keys[1], 2), grid(rows, keys[2], 2)
        with torch.no_grad():
            predicted, current, selection = model.aligned_rollout(
                tokens, velocity, acceleration, instruction, k_max, generator
            )
        mask = selection.keep[..., None].double()
        values = mask.sum((1, 2)) * d  # (B,) selected token values per frame
        weight = torch.where(values > 0, 1.0 / values.clamp(min=1), torch.zeros_like(values))
        frames_used += int((values > 0).sum())
        for k in range(k_max):
            future = gather_tokens(grid(rows + (k + 1) * stride, keys[0], d), selection.index)
            change = (future - current).double() * mask
            step = (predicted[:, k] - current).double() * mask
            cross[k] += float(((step * change).sum((1, 2)) * weight).sum())
            predicted_sq[k] += float((step.pow(2).sum((1, 2)) * weight).sum())
            change_sq[k] += float((change.pow(2).sum((1, 2)) * weight).sum())
    if frames_used == 0:
        raise CalibrationError("no sampled frame has a selected token: the saliency selects nothing on this dataset")
    alpha = np.clip(cross / np.maximum(predicted_sq, 1e-12), 0.0, 1.0)
    raw = change_sq - 2 * cross + predicted_sq
    shrunk = change_sq - 2 * alpha * cross + alpha**2 * predicted_sq
    record = {
        "value": [float(a) for a in alpha],
        "fitted_frames": frames_used,
        "weighting": "every frame once (mean over its selected tokens, then over frames)",
        "rollout_stride": stride,
        "mse_persistence": (change_sq / frames_used).tolist(),
        "mse_prediction": (raw / frames_used).tolist(),
        "mse_shrunk": (shrunk / frames_used).tolist(),
    }
    return [float(a) for a in alpha], record


def training_uncertainty(cfg: CalibrateConfig) -> np.ndarray:
    """All ``u_k`` (k = 1..K_max, no halting) of the world model over sampled training frames."""
    from lerobot_ahead.policies.ahead.modeling_ahead import OBS_VLA_TOKENS
    from lerobot_ahead.policies.ahead.saliency import gather_tokens

    policy, dataset = load_token_dataset(cfg, "tau_u")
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


def write_into_checkpoint(policy_path: str, field_name: str, value: float | list[float], record: dict) -> None:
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
    elif cfg.what == "prediction_shrinkage":
        factors, record = fit_prediction_shrinkage(cfg)
        record |= {"dataset_repo_id": cfg.dataset_repo_id, "dataset_root": cfg.dataset_root}
        record["episodes"] = training_episodes(cfg) or "all"
        return finish(cfg, factors, record)
    else:
        raise CalibrationError(f"--what={cfg.what!r}: choose tau_flow, tau_u or prediction_shrinkage")
    value = float(np.percentile(values, percentile))
    record = {"value": value, "percentile": percentile, "n_values": int(values.size), **source}
    logging.info("%s = %.6g (%gth percentile of %d values)", cfg.what, value, percentile, values.size)
    return finish(cfg, value, record)


def finish(cfg: CalibrateConfig, value: float | list[float], record: dict) -> dict:
    """Write ``value`` into the checkpoint (with ``policy_path``) and ``record`` to ``out``; print the record."""
    if cfg.policy_path:
        write_into_checkpoint(cfg.policy_path, cfg.what, value, record)
    if cfg.out:
        Path(cfg.out).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.out).write_text(json.dumps({cfg.what: record}, indent=2))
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
