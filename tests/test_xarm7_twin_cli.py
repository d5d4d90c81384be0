"""`lerobot-record` then `lerobot-replay`, LeRobot's own entry points, on the MuJoCo twin (no hardware)."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

TASK = "stop the rolling ball before it falls off the table"
CAMERA = "{front: {type: xarm7_twin}}"
RECORD_IP = "record?scene=xarm_rolling_ball&hand=sway"  # a scripted hand guides the arm in teaching mode
REPLAY_IPS = ("replay_a?scene=xarm_rolling_ball", "replay_b?scene=xarm_rolling_ball")  # two fresh twins


def record_argv(root: Path, calibration: Path) -> list[str]:
    return [
        "lerobot-record",
        "--robot.type=xarm7",
        f"--robot.ip={RECORD_IP}",
        "--robot.sdk_backend=mujoco",
        "--robot.teach_mode=true",
        f"--robot.cameras={CAMERA}",
        f"--robot.calibration_dir={calibration}",
        "--teleop.type=xarm7_kinesthetic",
        f"--teleop.ip={RECORD_IP}",
        "--teleop.sdk_backend=mujoco",
        f"--teleop.calibration_dir={calibration}",
        "--dataset.repo_id=local/xarm7_twin_smoke",
        f"--dataset.root={root}",
        f"--dataset.single_task={TASK}",
        "--dataset.num_episodes=1",
        "--dataset.episode_time_s=1",
        "--dataset.reset_time_s=0",
        "--dataset.fps=30",
        "--dataset.push_to_hub=false",
        "--display_data=false",
        "--play_sounds=false",
    ]


def replay_argv(ip: str, root: Path, calibration: Path) -> list[str]:
    return [
        "lerobot-replay",
        "--robot.type=xarm7",
        f"--robot.ip={ip}",
        "--robot.sdk_backend=mujoco",
        f"--robot.cameras={CAMERA}",
        f"--robot.calibration_dir={calibration}",
        "--dataset.repo_id=local/xarm7_twin_smoke",
        f"--dataset.root={root}",
        "--dataset.episode=0",
        "--play_sounds=false",
    ]


@pytest.mark.slow
def test_record_kinesthetic_demo_on_the_twin_then_replay_it_deterministically(tmp_path: Path):
    root, calibration = tmp_path / "dataset", tmp_path / "calibration"
    replays = {ip: replay_argv(ip, root, calibration) for ip in REPLAY_IPS}
    # One process for both CLIs (one LeRobot import); registration by import, as the plugin does.
    script = textwrap.dedent(
        f"""
        import json, sys
        import lerobot_ahead.robots, lerobot_ahead.teleoperators
        from lerobot.scripts.lerobot_record import main as record
        from lerobot.scripts.lerobot_replay import main as replay
        from lerobot_ahead.robots.xarm7.mujoco_sdk import find_twin
        sys.argv = {record_argv(root, calibration)!r}
        record()
        result = {{}}
        for ip, argv in {replays!r}.items():
            sys.argv = argv
            replay()
            result[ip] = find_twin(ip).joints().tolist()
        print("RESULT " + json.dumps(result))
        """
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    final_joints = [np.array(q) for q in json.loads(result.stdout.split("RESULT ", 1)[1]).values()]

    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["robot_type"] == "xarm7" and info["total_frames"] >= 25
    assert info["features"]["observation.images.front"]["shape"] == [224, 224, 3]
    assert TASK.encode() in (root / "meta" / "tasks.parquet").read_bytes()
    import pandas as pd

    actions = np.stack(pd.read_parquet(next((root / "data").rglob("*.parquet")))["action"].to_numpy())
    assert np.ptp(actions[:, 0]) > 0.05  # the hand moved joint 1
    assert np.array_equal(final_joints[0], final_joints[1])  # lock-step: the same commands, the same arm
    # the replay ends where the demo did (1e-2 rad: the real-time replay loop lags a little on a loaded CPU)
    assert final_joints[0] == pytest.approx(actions[-1, :7], abs=1e-2)
