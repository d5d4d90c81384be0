"""`--policy.path=<org/name>` for AHEAD: the checkpoint and its frozen-backbone reference resolve from the
Hugging Face cache with no network (DESIGN.md: a snapshot under $HF_HOME/hub plus HF_HUB_OFFLINE=1), and
the model card states the backbone, the data and the measured results."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import torch
from test_ahead import ahead_config, policy  # noqa: F401  (fixture)

from lerobot_ahead.policies.ahead.modeling_ahead import MEASURED_RESULTS_FILE, AheadPolicy
from lerobot_ahead.policies.ahead.processor_ahead import make_ahead_pre_post_processors

BACKBONE_ID, AHEAD_ID = "lerobot-ahead-test/minivla-tiny", "lerobot-ahead-test/ahead-tiny"


def put_in_hub_cache(folder: Path, repo_id: str, hf_home: Path) -> None:
    """Lay ``folder`` out as the cached snapshot of model ``repo_id`` (what a download leaves behind)."""
    repo = hf_home / "hub" / f"models--{repo_id.replace('/', '--')}"
    commit = "0" * 40
    shutil.copytree(folder, repo / "snapshots" / commit)
    (repo / "refs").mkdir(parents=True)
    (repo / "refs" / "main").write_text(commit)


def test_policy_path_resolves_checkpoint_and_backbone_offline(backbone_path, tmp_path):
    hf_home = tmp_path / "hf"
    put_in_hub_cache(Path(backbone_path), BACKBONE_ID, hf_home)
    torch.manual_seed(0)
    config = ahead_config(backbone_path)
    ahead = AheadPolicy(config)
    processors = make_ahead_pre_post_processors(config)  # reads the backbone's statistics from the local copy
    local = tmp_path / "ahead"
    config.backbone_path = BACKBONE_ID  # published checkpoints reference the backbone by Hub id
    for part in (ahead, *processors):
        part.save_pretrained(local)
    put_in_hub_cache(local, AHEAD_ID, hf_home)

    script = f"""
import torch
import lerobot_ahead
from lerobot.policies.factory import make_pre_post_processors
from lerobot_ahead.policies.ahead.modeling_ahead import AheadPolicy
policy = AheadPolicy.from_pretrained("{AHEAD_ID}")
assert policy.config.backbone_path == "{BACKBONE_ID}"
pre, post = make_pre_post_processors(policy.config, pretrained_path="{AHEAD_ID}")
obs = {{"observation.images.front": torch.rand(1, 3, 224, 224), "observation.state": torch.randn(1, 12),
       "task": "pick up the red cup"}}
action = post(policy.select_action(pre(obs)))
assert action.shape == (1, 5) and torch.isfinite(action).all()
print("resolved", policy.backbone.reference())
"""
    env = {**os.environ, "HF_HOME": str(hf_home), "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert f"path='{BACKBONE_ID}'" in result.stdout


def test_model_card_states_backbone_data_and_results(policy, tmp_path, monkeypatch):  # noqa: F811
    from types import SimpleNamespace

    from lerobot.policies.pretrained import PreTrainedPolicy

    (tmp_path / MEASURED_RESULTS_FILE).write_text("| speed | success |\n|---|---|\n| 20 | 97.0 +- 1.7 |")
    # LeRobot's own card validates against the Hub (no network here): stand in for its base card only
    monkeypatch.setattr(PreTrainedPolicy, "generate_model_card", lambda *a, **k: SimpleNamespace(text="base card"))
    policy.config.pretrained_path = tmp_path
    try:
        card = policy.generate_model_card("local/dyn_conveyor_ahead_tokens", "ahead", None, None)
    finally:
        policy.config.pretrained_path = None
    assert card.text.startswith("base card")
    assert policy.config.backbone_path in card.text and "local/dyn_conveyor_ahead_tokens" in card.text
    assert "tau_flow" in card.text and "| 20 | 97.0 +- 1.7 |" in card.text
