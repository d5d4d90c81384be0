"""`lerobot-record` end to end on the scripted xArm backend: kinesthetic teaching into a dataset."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

IP = "192.168.1.185"


@pytest.mark.slow
def test_lerobot_record_with_kinesthetic_teaching_writes_a_dataset(tmp_path: Path):
    root = tmp_path / "dataset"
    argv = [
        "lerobot-record",
        "--robot.type=xarm7",
        f"--robot.ip={IP}",
        "--robot.sdk_backend=scripted",
        "--robot.teach_mode=true",
        f"--robot.calibration_dir={tmp_path / 'calibration'}",
        "--teleop.type=xarm7_kinesthetic",
        f"--teleop.ip={IP}",
        "--teleop.sdk_backend=scripted",
        f"--teleop.calibration_dir={tmp_path / 'calibration'}",
        "--dataset.repo_id=local/xarm7_smoke",
        f"--dataset.root={root}",
        "--dataset.single_task=hand-guided reach",
        "--dataset.num_episodes=1",
        "--dataset.episode_time_s=1",
        "--dataset.reset_time_s=0",
        "--dataset.fps=30",
        "--dataset.push_to_hub=false",
        "--display_data=false",
    ]
    # Registration by import: the package __init__ (not this session's file) wires plugin discovery.
    script = textwrap.dedent(
        f"""
        import sys
        import lerobot_ahead.robots, lerobot_ahead.teleoperators
        from lerobot.scripts.lerobot_record import main
        sys.argv = {argv!r}
        main()
        """
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["robot_type"] == "xarm7" and info["total_frames"] > 0
    names = info["features"]["action"]["names"]
    assert names == [f"joint_{i}.pos" for i in range(1, 8)] + ["gripper.pos"]
    assert "ee.x.pos" in info["features"]["observation.state"]["names"]
