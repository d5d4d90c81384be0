"""configs/xarm7: the recording and rollout configs parse, and carry the task strings of their twin tasks.

One config of each kind goes through LeRobot's own parser (draccus: slow, ~1-2 s each); the others
must have exactly the same keys, so a typo anywhere still fails here.
"""

from pathlib import Path

import draccus
import lerobot.scripts.lerobot_rollout  # noqa: F401  (registers the camera types the rollout CLI knows)
import yaml
from lerobot.rollout.configs import RolloutConfig
from lerobot.scripts.lerobot_record import RecordConfig

from lerobot_ahead.envs.xarm_tasks import XARM_TASKS
from lerobot_ahead.robots.xarm7.twin_options import parse_twin_address

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "xarm7"
DESCRIPTIONS = {cls.spec.task_description: name for name, cls in XARM_TASKS.items()}


def keys(tree: dict, prefix: str = "") -> set[str]:
    """Every key path of a YAML tree, e.g. ``robot.cameras.front.type``."""
    out = set()
    for key, value in tree.items():
        out.add(prefix + key)
        if isinstance(value, dict):
            out |= keys(value, prefix + key + ".")
    return out


def load(path: Path) -> dict:
    return yaml.safe_load(path.read_text())


def test_recording_configs_for_the_lab_and_the_twin():
    lab = draccus.parse(RecordConfig, config_path=str(CONFIGS / "record_rolling_ball.yaml"), args=[])
    assert lab.robot.type == "xarm7" and lab.robot.teach_mode and lab.teleop.type == "xarm7_kinesthetic"
    assert lab.robot.cameras["front"].type == "intelrealsense" and tuple(lab.robot.image_size) == (224, 224)
    twin = draccus.parse(RecordConfig, config_path=str(CONFIGS / "twin" / "record_rolling_ball.yaml"), args=[])
    assert twin.robot.sdk_backend == twin.teleop.sdk_backend == "mujoco" and twin.robot.ip == twin.teleop.ip
    for env_type, task in XARM_TASKS.items():
        short = env_type.removeprefix("xarm_")
        lab_yaml, twin_yaml = load(CONFIGS / f"record_{short}.yaml"), load(CONFIGS / "twin" / f"record_{short}.yaml")
        assert keys(lab_yaml) == keys(load(CONFIGS / "record_rolling_ball.yaml"))
        assert keys(twin_yaml) == keys(load(CONFIGS / "twin" / "record_rolling_ball.yaml"))
        assert lab_yaml["dataset"]["single_task"] == twin_yaml["dataset"]["single_task"] == task.spec.task_description
        assert parse_twin_address(twin_yaml["robot"]["ip"]).scene == env_type


def test_rollout_configs_parse_once_given_a_policy_and_follow_the_papers_attempt_counts():
    paths = sorted(CONFIGS.glob("rollout_*.yaml"))
    assert len(paths) == len(XARM_TASKS) + 1  # one per task and the conveyor speed sweep
    for name in ("rollout_rolling_ball.yaml", "rollout_conveyor_speed_sweep.yaml"):
        config = draccus.parse(RolloutConfig, config_path=str(CONFIGS / name), args=["--policy.type=act"])
        assert config.strategy.type == "episodic" and config.robot.type == "xarm7" and config.task in DESCRIPTIONS
    for path in paths:
        tree = load(path)
        assert keys(tree) == keys(load(CONFIGS / "rollout_rolling_ball.yaml"))
        assert tree["task"] == tree["dataset"]["single_task"] and tree["task"] in DESCRIPTIONS
        assert tree["dataset"]["num_episodes"] == (10 if "sweep" in path.name else 30)  # Section 5 protocol
