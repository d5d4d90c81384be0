"""`lerobot-rollout --policy.path=<checkpoint>`, LeRobot's own deployment CLI, runs a policy on the xArm 7 twin.

A tiny untrained ACT is built with exactly the robot's features (derived from `XArm7.observation_features` /
`action_features` as `lerobot-record` derives a dataset's), its normalizer is given statistics of the twin at
home, and `lerobot-rollout --strategy.type=episodic` (the strategy of configs/xarm7/rollout_*.yaml) drives the
MuJoCo twin with it for one short episode. The episode it records must hold the policy's own actions, and the
arm must have moved.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType
from lerobot.datasets import aggregate_pipeline_dataset_features, create_initial_features
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.factory import make_pre_post_processors
from lerobot.policies.utils import prepare_observation_for_inference
from lerobot.processor import make_default_processors
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE
from lerobot.utils.feature_utils import combine_feature_dicts, dataset_to_policy_features

from lerobot_ahead.robots.xarm7 import XArm7, XArm7Config, XArm7TwinCameraConfig
from lerobot_ahead.robots.xarm7.mujoco_sdk import release_twin

BIN = Path(sys.executable).parent
TASK = "stop the rolling ball before it falls off the table"
ROBOT_IP = "twin?scene=xarm_rolling_ball"
STATS_IP = "rollout_stats?scene=xarm_rolling_ball"  # a twin of this process, for the normalizer's statistics
CAMERA = "{front: {type: xarm7_twin}}"
IMAGE_KEY = f"{OBS_IMAGES}.front"
EPISODE_S = 2.0
FPS = 30
STATE_STD, ACTION_STD = 0.1, 0.1  # a unit of the untrained net's output moves a joint by 0.1 rad


def twin_robot(ip: str, calibration: Path) -> XArm7:
    cameras = {"front": XArm7TwinCameraConfig()}
    return XArm7(XArm7Config(ip=ip, sdk_backend="mujoco", cameras=cameras, calibration_dir=calibration))


def robot_dataset_features(robot: XArm7) -> dict[str, dict]:
    """The dataset features `lerobot-record` (and `lerobot-rollout`) derive from the robot, default pipelines."""
    teleop_action_processor, _, robot_observation_processor = make_default_processors()
    return combine_feature_dicts(
        aggregate_pipeline_dataset_features(
            pipeline=teleop_action_processor,
            initial_features=create_initial_features(action=robot.action_features),
            use_videos=True,
        ),
        aggregate_pipeline_dataset_features(
            pipeline=robot_observation_processor,
            initial_features=create_initial_features(observation=robot.observation_features),
            use_videos=True,
        ),
    )


def home_stats(robot: XArm7, features: dict[str, dict]) -> dict[str, dict[str, np.ndarray]]:
    """Mean/std statistics centred on the twin at home (what a recording starting there would give)."""
    robot.connect()
    try:
        observation = robot.get_observation()
    finally:
        robot.disconnect()
        release_twin(robot.config.ip)
    state = np.array([observation[k] for k in features[OBS_STATE]["names"]])
    action = np.array([observation[k] for k in features[ACTION]["names"]])
    pixels = observation["front"].reshape(-1, 3) / 255.0
    return {
        OBS_STATE: {"mean": state, "std": np.full_like(state, STATE_STD)},
        ACTION: {"mean": action, "std": np.full_like(action, ACTION_STD)},
        IMAGE_KEY: {
            "mean": pixels.mean(axis=0).reshape(3, 1, 1),
            "std": np.maximum(pixels.std(axis=0), 1e-2).reshape(3, 1, 1),
        },
    }


def save_tiny_act_policy(path: Path, features: dict[str, dict], stats: dict) -> None:
    """A small untrained ACT (no pretrained backbone download) with the robot's features and `stats`."""
    policy_features = dataset_to_policy_features(features)
    cfg = ACTConfig(
        pretrained_backbone_weights=None,
        dim_model=32,
        n_heads=2,
        dim_feedforward=64,
        n_encoder_layers=1,
        n_decoder_layers=1,
        chunk_size=5,
        n_action_steps=5,
        use_vae=False,
        device="cpu",
        push_to_hub=False,
        input_features={k: v for k, v in policy_features.items() if v.type is not FeatureType.ACTION},
        output_features={k: v for k, v in policy_features.items() if v.type is FeatureType.ACTION},
    )
    torch.manual_seed(0)
    policy = ACTPolicy(cfg)
    preprocessor, postprocessor = make_pre_post_processors(cfg, dataset_stats=stats)
    for part in (policy, preprocessor, postprocessor):
        part.save_pretrained(path)


def rollout_argv(policy: Path, root: Path, calibration: Path) -> list[str]:
    return [
        str(BIN / "lerobot-rollout"),
        "--strategy.type=episodic",
        f"--policy.path={policy}",
        "--robot.type=xarm7",
        f"--robot.ip={ROBOT_IP}",
        "--robot.sdk_backend=mujoco",
        f"--robot.cameras={CAMERA}",
        f"--robot.calibration_dir={calibration}",
        "--dataset.repo_id=local/rollout_xarm7_twin_smoke",
        f"--dataset.root={root}",
        "--dataset.no_stamp=true",
        f"--dataset.single_task={TASK}",
        "--dataset.num_episodes=1",
        f"--dataset.episode_time_s={EPISODE_S}",
        "--dataset.reset_time_s=0",
        f"--dataset.fps={FPS}",
        "--dataset.video=false",  # PNG frames: the exact images the policy saw, to re-run it on
        "--dataset.push_to_hub=false",
        f"--fps={FPS}",
        "--device=cpu",
        "--return_to_initial_position=false",
        "--display_data=false",
        "--play_sounds=false",
    ]


def recorded_frames(root: Path) -> dict[str, np.ndarray]:
    import io

    import pandas as pd
    from PIL import Image

    table = pd.concat([pd.read_parquet(f) for f in sorted((root / "data").rglob("*.parquet"))])
    table = table.sort_values("frame_index")
    images = [np.array(Image.open(io.BytesIO(cell["bytes"])).convert("RGB")) for cell in table[IMAGE_KEY]]
    return {
        OBS_STATE: np.stack(table[OBS_STATE].to_numpy()).astype(np.float32),
        ACTION: np.stack(table[ACTION].to_numpy()),
        IMAGE_KEY: np.stack(images),
    }


def replay_policy(policy_path: Path, frames: dict[str, np.ndarray]) -> np.ndarray:
    """The actions the checkpoint gives on the recorded observations, called as lerobot-rollout calls it."""
    policy = ACTPolicy.from_pretrained(policy_path).eval()
    preprocessor, postprocessor = make_pre_post_processors(policy.config, pretrained_path=str(policy_path))
    policy.reset()
    actions, threads = [], torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with torch.inference_mode():
            for state, image in zip(frames[OBS_STATE], frames[IMAGE_KEY], strict=True):
                observation = {OBS_STATE: state.copy(), IMAGE_KEY: image.copy()}
                batch = prepare_observation_for_inference(observation, torch.device("cpu"), TASK, "xarm7")
                actions.append(postprocessor(policy.select_action(preprocessor(batch))).squeeze(0).numpy())
    finally:
        torch.set_num_threads(threads)
    return np.stack(actions)


@pytest.mark.slow
def test_lerobot_rollout_runs_a_saved_act_policy_on_the_twin(tmp_path: Path):
    calibration, policy_path, root = tmp_path / "calibration", tmp_path / "policy", tmp_path / "rollout"
    robot = twin_robot(STATS_IP, calibration)
    features = robot_dataset_features(robot)
    assert features[OBS_STATE]["shape"] == (14,) and features[ACTION]["shape"] == (8,)
    assert features[IMAGE_KEY]["shape"] == (224, 224, 3)
    assert {"ee.x.pos", "ee.yaw.pos", "gripper.pos"} <= set(features[OBS_STATE]["names"])  # lerobot-rollout keeps .pos
    save_tiny_act_policy(policy_path, features, home_stats(robot, features))

    # One intra-op thread: on a small, busy CI box torch's thread pool makes each ACT step ~10x slower.
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_LEROBOT_HOME": str(tmp_path / "hf"), "OMP_NUM_THREADS": "1"}
    result = subprocess.run(
        rollout_argv(policy_path, root, calibration), capture_output=True, text=True, timeout=300, env=env
    )
    log = result.stdout + result.stderr
    assert result.returncode == 0, log[-4000:]
    assert "Could not import third-party plugin" not in log
    assert "Rollout finished" in log

    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["robot_type"] == "xarm7" and info["total_episodes"] == 1
    for key in (OBS_STATE, ACTION, IMAGE_KEY):  # the robot's features, names and all, as the policy has them
        assert info["features"][key]["shape"] == list(features[key]["shape"])
        assert info["features"][key]["names"] == features[key]["names"]
    assert TASK.encode() in (root / "meta" / "tasks.parquet").read_bytes()

    frames = recorded_frames(root)
    n = len(frames[ACTION])
    assert n >= 10, f"only {n} frames in {EPISODE_S} s at {FPS} fps"
    assert np.isfinite(frames[ACTION]).all()
    # The recorded actions are the checkpoint's: re-running it on the recorded observations gives them back.
    np.testing.assert_allclose(frames[ACTION], replay_policy(policy_path, frames), atol=1e-4)
    # ... and they moved the arm: the twin's joints leave home for where the policy sends them.
    joints, commanded = frames[OBS_STATE][:, :7], frames[ACTION][-1, :7]
    assert np.abs(joints[-1] - joints[0]).max() > 0.02
    assert np.linalg.norm(joints[-1] - commanded) < 0.5 * np.linalg.norm(joints[0] - commanded)
