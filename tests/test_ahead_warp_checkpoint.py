"""benchmarks/ahead_warp_checkpoint.py: an AHEAD checkpoint that acts on the kinematic warp alone."""

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import ahead_warp_checkpoint

from lerobot_ahead.policies.ahead.modeling_ahead import AheadPolicy


def test_the_checkpoint_loads_with_the_warp_settings_and_acts(backbone_path, tmp_path, monkeypatch, capsys):
    out = tmp_path / "warp"
    argv = ["ahead_warp_checkpoint.py", f"--backbone.path={backbone_path}", "--rollout-stride=6"]
    argv += ["--fixed-horizon=10", "--motion-estimator=farneback", f"--out={out}"]
    monkeypatch.setattr(sys, "argv", argv)
    ahead_warp_checkpoint.main()
    assert "lead 2.00 s" in capsys.readouterr().out
    policy = AheadPolicy.from_pretrained(out)
    config = policy.config
    assert (config.predictor, config.rollout_stride, config.fixed_horizon) == ("kinematic_warp", 6, 10)
    assert config.motion_estimator == "farneback" and config.backbone_path == backbone_path
    policy.reset()
    g = torch.Generator().manual_seed(0)
    for _ in range(3):  # the motion buffer needs frames before it measures motion
        batch = {
            "observation.images.front": torch.rand(1, 3, 224, 224, generator=g),
            "observation.state": torch.randn(1, 12, generator=g),
            "task": ["pick up the red cup"],
        }
        action = policy.select_action(batch)
    assert action.shape == (1, 5) and torch.isfinite(action).all()
    assert int(policy.last_diagnostics.horizon[0]) == 10

    with pytest.raises(SystemExit, match="exists"):  # never overwrites a checkpoint
        ahead_warp_checkpoint.main()
