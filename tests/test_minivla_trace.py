"""benchmarks/minivla_trace.py: a traced closed-loop episode of a (tiny, untrained) minivla checkpoint."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import minivla_trace


def test_trace_records_what_the_decoder_reads_every_few_steps(backbone_path, tmp_path, capsys):
    out = tmp_path / "trace.json"
    minivla_trace.main(["--policy.path", backbone_path, "--steps", "5", "--every", "2", "--out", str(out)])
    rows = json.loads(out.read_text())["rows"]
    assert [r["step"] for r in rows] == [0, 2, 4]
    assert all(len(r["head_offset"]) == 3 and len(r["true_offset"]) == 3 for r in rows)
    assert "head" in capsys.readouterr().out


def test_a_policy_that_is_not_minivla_is_named(tiny_act_policy):
    with pytest.raises(SystemExit, match="neither a minivla checkpoint"):
        minivla_trace.main(["--policy.path", str(tiny_act_policy), "--steps", "1"])


def test_an_ahead_checkpoint_is_traced_with_the_vla_alone_reading_and_the_horizon(backbone_path, tmp_path):
    from test_ahead import ahead_config

    from lerobot_ahead.policies.ahead.modeling_ahead import AheadPolicy
    from lerobot_ahead.policies.ahead.processor_ahead import make_ahead_pre_post_processors

    config = ahead_config(backbone_path, tau_u=1e-3)
    path = tmp_path / "ahead"
    for part in (AheadPolicy(config), *make_ahead_pre_post_processors(config)):
        part.save_pretrained(path)
    out = tmp_path / "trace.json"
    minivla_trace.main(["--policy.path", str(path), "--steps", "4", "--every", "2", "--out", str(out)])
    rows = json.loads(out.read_text())["rows"]
    assert [r["step"] for r in rows] == [0, 2]
    for row in rows:
        assert len(row["head_offset_current"]) == 3 and 1 <= row["horizon"] <= config.k_max and row["selected"] >= 0
