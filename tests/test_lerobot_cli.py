"""LeRobot's own CLIs find the plugin by discovery alone (no --env.discover_packages_path)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent


@pytest.mark.slow
def test_lerobot_eval_runs_a_saved_policy_in_dyn_conveyor(tmp_path, tiny_act_policy):
    result = subprocess.run(
        [
            str(BIN / "lerobot-eval"),
            f"--policy.path={tiny_act_policy}",
            "--env.type=dyn_conveyor",
            "--env.episode_length=15",
            "--eval.n_episodes=4",
            "--eval.batch_size=2",
            "--policy.device=cpu",
            f"--output_dir={tmp_path / 'eval'}",
        ],
        capture_output=True,
        text=True,
        timeout=900,
        env={k: v for k, v in os.environ.items() if k != "MUJOCO_GL"},  # the plugin must pick EGL itself
    )
    log = result.stdout + result.stderr
    assert result.returncode == 0, log[-3000:]
    assert "Could not import third-party plugin" not in log
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 4
    assert len(list((tmp_path / "eval" / "videos").rglob("*.mp4"))) >= 1


def test_env_configs_are_registered_with_lerobot():
    from lerobot.envs.configs import EnvConfig

    import lerobot_ahead  # noqa: F401

    for name in ("dyn_conveyor", "dyn_beam", "dyn_pole_push", "dyn_rolling_ball"):
        cfg = EnvConfig.get_choice_class(name)()
        assert cfg.type == name and cfg.gym_id.startswith("lerobot_ahead/")
