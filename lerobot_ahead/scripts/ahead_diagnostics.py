"""`lerobot-ahead-diagnostics`: watch what AHEAD does, step by step, in a dynamic scene.

Paper: Section 4 (saliency S, adaptive horizon K from the rollout uncertainty u_k) and Figure
"architecture". Runs episodes of an AHEAD checkpoint in a ``dyn_*`` scene and writes, per episode,

* an mp4: the camera frame the policy saw, upscaled (``--video_size``, default 448), with the saliency
  ``M`` (Eq. motion-saliency) as a heat overlay on the patch grid, the selected patches ``S`` outlined,
  the text ``step``, ``K``, ``|S|``, ``u_K`` (and ``tau_u``), success so far, and a small plot of the
  ``u_k`` curve (the dashed line is ``tau_u``);
* a JSON with one entry per control step: ``horizon`` (K), ``selected`` (|S|), ``uncertainty`` (the
  u_k curve of the rollout), ``u_K``, whether the step queried the world model (``queried``; the
  other execution modes reuse a queued action and the diagnostics of the last query), ``fallback``,
  the action sent to the env, reward and success (``--save_saliency=true`` adds M and S per step);

and ``summary.json`` over the episodes::

    lerobot-ahead-diagnostics --policy.path=outputs/train/ahead/checkpoints/last/pretrained_model \\
        --env.type=dyn_conveyor --env.speed_cm_s=20 [--env.regime=constant --env.latency_ms=158] \\
        [--env.episode_length=300] --episodes=1 --seed=100000 --output_dir=outputs/ahead_diagnostics

Episode ``i`` uses env seed ``seed + i`` and seeds torch/numpy/python with it first (as
benchmarks/policy_success.py does; 100000 and up are the evaluation seeds). The policy, its pre/post
processors and the env processors are built the way ``lerobot-eval`` builds them; observations go
through LeRobot's ``preprocess_observation``. ``--policy.<field>=...`` overrides the checkpoint's
config (e.g. ``--policy.device=cpu``, ``--policy.tau_u=...``).

The selected set S is read from the world model's prediction of the step (the policy's
``last_diagnostics`` holds only |S|): this script wraps the policy's ``model.predict`` to keep the
last :class:`~lerobot_ahead.policies.ahead.world_model.Prediction`; nothing else changes.
"""

import dataclasses
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from lerobot.configs import parser
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION
from lerobot.utils.import_utils import register_third_party_plugins
from lerobot.utils.utils import init_logging

from lerobot_ahead.datasets.motion_features import camera_name
from lerobot_ahead.envs.configs import DynamicSceneEnvConfig, DynConveyorEnvConfig

log = logging.getLogger("ahead_diagnostics")


@dataclass
class DiagnosticsConfig:
    """Attributes:
    env: the scene (``--env.type=dyn_conveyor`` and its fields: speed_cm_s, regime, latency_ms,
        episode_length, ...).
    policy: the AHEAD checkpoint (``--policy.path=...``; ``--policy.<field>`` overrides).
    episodes: number of episodes.
    seed: env seed of the first episode; episode ``i`` uses ``seed + i``.
    output_dir: where the mp4s and JSONs go.
    video_size: side of the (square) video frame in pixels.
    overlay_alpha: opacity of the saliency heat map where M = 1 (it scales with M).
    save_saliency: also write M (N values) and S (grid indices) of every step into the JSON.
    """

    env: EnvConfig = field(default_factory=DynConveyorEnvConfig)
    policy: PreTrainedConfig | None = None
    episodes: int = 1
    seed: int = 100_000
    output_dir: str = "outputs/ahead_diagnostics"
    video_size: int = 448
    overlay_alpha: float = 0.5
    save_saliency: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.env, DynamicSceneEnvConfig):
            raise ValueError(
                f"--env.type={self.env.type} is not one of this package's dynamic scenes; use one of "
                "dyn_conveyor, dyn_beam, dyn_pole_push, dyn_rolling_ball"
            )
        policy_path = parser.get_path_arg("policy")
        if policy_path:
            cli_overrides = parser.get_cli_overrides("policy") or []
            self.policy = PreTrainedConfig.from_pretrained(policy_path, cli_overrides=cli_overrides)
            self.policy.pretrained_path = Path(policy_path)
        if self.policy is None:
            raise ValueError("--policy.path is required: an AHEAD checkpoint folder (.../pretrained_model)")
        if self.policy.type != "ahead":
            raise ValueError(f"--policy.path is a {self.policy.type!r} checkpoint; this tool shows AHEAD's internals")
        if self.episodes <= 0:
            raise ValueError(f"--episodes={self.episodes} must be a positive number of episodes")
        if self.video_size < 64:
            raise ValueError(f"--video_size={self.video_size} must be at least 64 pixels")

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]


# ---------------------------------------------------------------------------------------------- drawing
GRID_COLOR = (0, 255, 255)  # BGR (yellow): outline of the selected patches
TEXT_COLOR = (255, 255, 255)
TAU_COLOR = (80, 80, 255)
CURVE_COLOR = (80, 255, 80)


def saliency_overlay(
    frame_rgb: np.ndarray,
    scores: np.ndarray,
    selected: np.ndarray,
    grid: tuple[int, int],
    size: int,
    alpha: float = 0.5,
) -> np.ndarray:
    """Camera frame ``(H, W, 3)`` RGB upscaled to ``size``, saliency ``scores (N,)`` in [0, 1] as a heat map
    on the ``grid = (rows, cols)`` patches (opacity ``alpha * M``), ``selected`` grid indices outlined.
    Returns BGR ``(size, size, 3)`` uint8 (OpenCV's order)."""
    rows, cols = grid
    image = cv2.cvtColor(cv2.resize(frame_rgb, (size, size), interpolation=cv2.INTER_LINEAR), cv2.COLOR_RGB2BGR)
    m = np.clip(np.asarray(scores, np.float32).reshape(rows, cols), 0.0, 1.0)
    m = cv2.resize(m, (size, size), interpolation=cv2.INTER_NEAREST)  # one flat block per patch
    heat = cv2.applyColorMap((m * 255).astype(np.uint8), cv2.COLORMAP_JET).astype(np.float32)
    weight = (alpha * m)[..., None]
    out = (image.astype(np.float32) * (1.0 - weight) + heat * weight).round().astype(np.uint8)
    for index in np.asarray(selected, dtype=np.int64).ravel():
        r, c = divmod(int(index), cols)
        x0, y0 = c * size // cols, r * size // rows
        x1, y1 = (c + 1) * size // cols - 1, (r + 1) * size // rows - 1
        cv2.rectangle(out, (x0, y0), (x1, y1), GRID_COLOR, 1)
    return out


def draw_text(image: np.ndarray, lines: list[str]) -> None:
    """Lines of text on a dark band at the top of ``image`` (in place)."""
    scale = image.shape[1] / 900
    height = int(22 * scale * 2) + 4
    band = image[: height * len(lines) + 4]
    band[:] = (band.astype(np.float32) * 0.35).astype(np.uint8)
    for i, line in enumerate(lines):
        y = height * (i + 1) - 4
        cv2.putText(image, line, (6, y), cv2.FONT_HERSHEY_SIMPLEX, scale, TEXT_COLOR, 1, cv2.LINE_AA)


def draw_uncertainty(image: np.ndarray, u: list[float], tau_u: float | None, k_max: int) -> None:
    """A small plot of the ``u_k`` curve (and ``tau_u``, dashed) in the bottom-right corner (in place)."""
    size = image.shape[0]
    w, h, pad = size // 4, size // 8, 6
    x0, y0 = size - w - pad, size - h - pad
    box = image[y0 : y0 + h, x0 : x0 + w]
    box[:] = (box.astype(np.float32) * 0.35).astype(np.uint8)
    top = max([*u, tau_u or 0.0, 1e-12]) * 1.1

    def point(k: int, value: float) -> tuple[int, int]:
        x = x0 + 4 + int((w - 8) * (k - 1) / max(k_max - 1, 1))
        return x, y0 + h - 3 - int((h - 6) * value / top)

    if tau_u is not None:
        y = point(1, tau_u)[1]
        for x in range(x0 + 2, x0 + w - 2, 6):
            cv2.line(image, (x, y), (min(x + 3, x0 + w - 2), y), TAU_COLOR, 1)
    points = np.array([point(k, v) for k, v in enumerate(u, start=1)], np.int32)
    if len(points) > 1:
        cv2.polylines(image, [points], False, CURVE_COLOR, 1, cv2.LINE_AA)
    for p in points:
        cv2.circle(image, (int(p[0]), int(p[1])), 2, CURVE_COLOR, -1)
    cv2.putText(image, "u_k", (x0 + 4, y0 + 12), cv2.FONT_HERSHEY_SIMPLEX, size / 1400, TEXT_COLOR, 1, cv2.LINE_AA)


# ----------------------------------------------------------------------------------------------- running
def load_policy(cfg: DiagnosticsConfig):
    """Policy, its processors and the env processors, built the way lerobot-eval builds them."""
    from lerobot.envs.factory import make_env_pre_post_processors
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    policy = make_policy(cfg=cfg.policy, env_cfg=cfg.env, rename_map={})
    policy.eval()
    preprocessor, postprocessor = make_pre_post_processors(
        policy_cfg=cfg.policy,
        pretrained_path=str(cfg.policy.pretrained_path),
        preprocessor_overrides={
            "device_processor": {"device": str(policy.config.device)},
            "rename_observations_processor": {"rename_map": {}},
        },
    )
    env_preprocessor, env_postprocessor = make_env_pre_post_processors(env_cfg=cfg.env, policy_cfg=cfg.policy)
    if not hasattr(policy, "last_diagnostics"):
        raise ValueError(f"the policy at {cfg.policy.pretrained_path} reports no AHEAD diagnostics")
    return policy, preprocessor, postprocessor, env_preprocessor, env_postprocessor


class PredictionRecorder:
    """Keeps the last world-model ``Prediction`` of ``policy.model.predict`` (for the exact set S)."""

    def __init__(self, model: Any) -> None:
        self.last = None
        original = model.predict

        def predict(*args: Any, **kwargs: Any):
            self.last = original(*args, **kwargs)
            return self.last

        model.predict = predict


def _as_list(x: torch.Tensor) -> list:
    return x.detach().float().cpu().tolist()


def episode_name(index: int, seed: int) -> str:
    return f"episode_{index:03d}_seed_{seed}"


def run_episode(
    cfg: DiagnosticsConfig, env: Any, parts: tuple, recorder: PredictionRecorder, index: int, out: Path
) -> dict:
    """One episode: the mp4 and the JSON of its steps; returns the episode record."""
    from lerobot.envs.utils import preprocess_observation
    from lerobot.utils.random_utils import set_seed

    policy, preprocessor, postprocessor, env_preprocessor, env_postprocessor = parts
    seed = cfg.seed + index
    set_seed(seed)
    policy.reset()
    observation, info = env.reset(seed=seed)
    episode_speed = info.get("speed_cm_s")
    scene = env.unwrapped
    task = scene.task_description
    camera = camera_name(policy.config.camera_key)
    grid = (policy.backbone.grid.rows, policy.backbone.grid.cols)
    max_steps = cfg.env.gym_kwargs["max_episode_steps"]
    video_tmp = out / f".{episode_name(index, seed)}.tmp.mp4"
    writer = cv2.VideoWriter(
        str(video_tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(cfg.env.fps), (cfg.video_size, cfg.video_size)
    )
    if not writer.isOpened():
        raise RuntimeError(f"OpenCV cannot write {video_tmp} with the mp4v codec")
    steps, success, previous, t0 = [], False, None, time.perf_counter()
    tau_u, k_max = policy.config.tau_u, policy.config.k_max
    try:
        for step in range(max_steps):
            frame = np.asarray(observation["pixels"][camera])
            batch = preprocess_observation(observation)
            batch["task"] = [task]
            batch = preprocessor(env_preprocessor(batch))
            with torch.inference_mode():
                action = policy.select_action(batch)
            diagnostics = policy.last_diagnostics
            queried = diagnostics is not previous
            previous = diagnostics
            action = env_postprocessor({ACTION: postprocessor(action)})[ACTION]
            action_np = action.to("cpu").numpy()
            observation, reward, terminated, truncated, info = env.step(action_np[0])
            success = success or bool(info.get("is_success", False))

            horizon = int(diagnostics.horizon[0])
            u = _as_list(diagnostics.uncertainty[0])
            u_k = u[horizon - 1] if horizon <= len(u) else None
            scores = diagnostics.saliency[0].detach().float().cpu().numpy()
            prediction = recorder.last
            if prediction is not None:
                keep = prediction.selection.keep[0].cpu()
                selected = prediction.selection.index[0].cpu()[keep].numpy()
            else:  # the most salient |S| tokens: what select_tokens keeps (up to ties at the cap)
                selected = np.argsort(-scores, kind="stable")[: int(diagnostics.selected[0])]
            record = {
                "step": step,
                "queried": queried,
                "horizon": horizon,
                "selected": int(diagnostics.selected[0]),
                "uncertainty": u,
                "u_K": u_k,
                "fallback": bool(diagnostics.fallback),
                "action": [float(a) for a in action_np[0]],
                "reward": float(reward),
                "success": success,
            }
            if cfg.save_saliency:
                record["saliency"] = [round(float(s), 5) for s in scores]
                record["selected_index"] = [int(i) for i in selected]
            steps.append(record)

            image = saliency_overlay(frame, scores, selected, grid, cfg.video_size, cfg.overlay_alpha)
            tau = "" if tau_u is None else f" (tau_u {tau_u:.3g})"
            u_text = "-" if u_k is None else f"{u_k:.3g}"
            draw_text(
                image,
                [
                    f"step {step}  K={horizon}  |S|={record['selected']}",
                    f"u_K={u_text}{tau}",
                    f"success: {'yes' if success else 'no'}{'' if queried else '  (queued action)'}",
                ],
            )
            draw_uncertainty(image, u, tau_u, k_max)
            writer.write(image)
            if terminated or truncated:
                break
    finally:
        writer.release()
    name = f"{episode_name(index, seed)}_{'success' if success else 'fail'}"
    video = out / f"{name}.mp4"
    os.replace(video_tmp, video)
    horizons = [s["horizon"] for s in steps if s["queried"]]
    counts = [s["selected"] for s in steps if s["queried"]]
    result = {
        "episode": index,
        "seed": seed,
        "policy_path": str(cfg.policy.pretrained_path),
        "env": {
            "type": cfg.env.type,
            **{k: getattr(cfg.env, k) for k in ("speed_cm_s", "regime", "latency_ms", "episode_length")},
            "episode_speed_cm_s": None if episode_speed is None else float(episode_speed),
        },
        "task": task,
        "success": success,
        "length": len(steps),
        "seconds": round(time.perf_counter() - t0, 2),
        "video": str(video),
        "policy": {
            "tau_u": tau_u,
            "tau_flow": policy.config.tau_flow,
            "k_max": k_max,
            "n_samples": policy.config.n_samples,
            "execution_mode": policy.config.execution_mode,
        },
        "mean_horizon": float(np.mean(horizons)) if horizons else None,
        "mean_selected": float(np.mean(counts)) if counts else None,
        "steps": steps,
    }
    json_path = out / f"{name}.json"
    json_path.write_text(json.dumps(result, indent=1) + "\n")
    result["json"] = str(json_path)
    return result


def run_diagnostics(cfg: DiagnosticsConfig) -> list[dict]:
    """All episodes; returns their records (without the per-step lists) as written to ``summary.json``."""
    import gymnasium as gym

    out = Path(cfg.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    parts = load_policy(cfg)
    recorder = PredictionRecorder(parts[0].model)
    env = gym.make(cfg.env.gym_id, disable_env_checker=True, **cfg.env.gym_kwargs)
    summary = []
    try:
        for index in range(cfg.episodes):
            record = run_episode(cfg, env, parts, recorder, index, out)
            summary.append({k: v for k, v in record.items() if k != "steps"})
            log.info(
                "episode %d (seed %d): %s after %d steps, mean K %s, mean |S| %s -> %s",
                index,
                record["seed"],
                "success" if record["success"] else "fail",
                record["length"],
                record["mean_horizon"],
                record["mean_selected"],
                record["video"],
            )
    finally:
        env.close()
    settings = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg) if f.name not in ("env", "policy")}
    (out / "summary.json").write_text(
        json.dumps({"settings": settings, "env_type": cfg.env.type, "episodes": summary}, indent=1, default=str) + "\n"
    )
    return summary


@parser.wrap()
def diagnostics_main(cfg: DiagnosticsConfig) -> list[dict]:
    return run_diagnostics(cfg)


def main() -> None:
    init_logging()
    register_third_party_plugins()
    diagnostics_main()


if __name__ == "__main__":
    main()
