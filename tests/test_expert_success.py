"""benchmarks/expert_success.py: one tiny cell per kind of expert, and the table's late-plan accounting."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import expert_success


def test_cell_text_reports_late_plans_and_the_success_over_the_others():
    row = {
        "pc_success": 60.0,
        "stderr": 4.9,
        "episodes": 100,
        "successes": 60,
        "late_by_reach_model": 30,
        "late_successes": 4,
    }
    assert expert_success.cell_text(row) == "60 ± 4.9 (n=100); late 30 (4 stopped); on time 80 ± 4.8 (n=70)"
    on_time_only = dict(row, late_by_reach_model=0, late_successes=0)
    assert expert_success.cell_text(on_time_only) == "60 ± 4.9 (n=100)"
    searched = dict(row, searched=12, search_found=5)
    assert expert_success.cell_text(searched).endswith("; on time 80 ± 4.8 (n=70); searched 12 (found 5)")
    searched = dict(searched, search_unfound_rollouts=3500, search_unfound_touches=2)
    assert expert_success.cell_text(searched).endswith("searched 12 (found 5; a touch in 2 of the others' 3500 tries)")
    searched = dict(searched, search_unfound_min_gap_mm=[3.5, 0.8, 12.0])
    assert expert_success.cell_text(searched).endswith("tries, the hand 0.8-12 mm from the ball at closest)")


@pytest.mark.parametrize(
    ("env", "regime", "speed"), [("dyn_rolling_ball", "accelerate", 30.0), ("dyn_beam", "constant", 10.0)]
)
def test_run_cell_counts_successes_and_late_plans(env, regime, speed):
    row = expert_success.run_cell(env, regime, speed, 2)
    json.dumps(row)  # the benchmark writes its rows to JSON after every cell
    assert row["episodes"] == 2 and 0 <= row["successes"] <= 2
    assert 0 <= row["late_successes"] <= row["late_by_reach_model"] <= 2
    assert 0 <= row["search_found"] <= row["searched"] <= 2
    assert 0 <= row["search_unfound_touches"] <= row["search_unfound_rollouts"]
    assert len(row["search_unfound_min_gap_mm"]) == row["searched"] - row["search_found"]
    if env == "dyn_beam":  # a pick expert always has a plan it can reach
        assert row["late_by_reach_model"] == 0
