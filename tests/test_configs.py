"""Every config file in configs/ parses into the CLI's config class."""

import sys
from pathlib import Path

import pytest
import yaml
from lerobot.configs import parser

from lerobot_ahead.scripts.sim_record import SimRecordConfig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.mark.parametrize("path", sorted((CONFIGS / "sim_record").glob("*.yaml")), ids=lambda p: p.name)
def test_sim_record_configs_parse(path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["lerobot-ahead-sim-record", f"--config_path={path}"])

    @parser.wrap()
    def parse(cfg: SimRecordConfig) -> SimRecordConfig:
        return cfg

    cfg = parse()
    assert cfg.env.type in path.name and cfg.dataset.repo_id.startswith("local/")


@pytest.mark.parametrize("path", sorted((CONFIGS / "minivla").glob("*.yaml")), ids=lambda p: p.name)
def test_train_configs_parse(path, monkeypatch, tmp_path):
    from lerobot.configs.train import TrainPipelineConfig

    import lerobot_ahead  # noqa: F401  (registers the policy type)

    # a fresh output dir: validate() refuses an existing one
    argv = ["lerobot-train", f"--config_path={path}", f"--output_dir={tmp_path / 'train'}"]
    if "policy" not in yaml.safe_load(path.read_text()):  # a fine-tune: the policy comes from --policy.path
        argv.append(f"--policy.path={CONFIGS.parent / 'checkpoints' / 'minivla_static'}")
    monkeypatch.setattr(sys, "argv", argv)

    @parser.wrap()
    def parse(cfg: TrainPipelineConfig) -> TrainPipelineConfig:
        cfg.validate()  # where lerobot-train loads a --policy.path
        return cfg

    cfg = parse()
    assert cfg.policy.type == "minivla" and cfg.steps > 0
