"""benchmarks/object_flow_dilution.py: how much of the target object's image motion reaches its patches."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import object_flow_dilution as dilution


def test_a_carried_cup_keeps_its_speed_in_the_pool_and_a_small_ball_loses_most_of_it():
    """The belt moves with the cup, so its patches carry the cup's speed; the ball (a few dozen pixels) rolls
    over a static board, so average-pooling dilutes it (paper Eq. velocity-pool assumes objects span patches)."""
    cup = dilution.measure("dyn_conveyor", 20.0, 1, 4, 300_000, "frame_diff", {})
    ball = dilution.measure("dyn_rolling_ball", 20.0, 1, 4, 300_000, "frame_diff", {})
    assert cup["frames_used"] == ball["frames_used"] == 4
    assert cup["ratio_pooled_true"] > 0.8 and ball["ratio_pooled_true"] < 0.5
    assert ball["mean"]["true_px_s"] > 20.0 and ball["mean"]["pixels"] >= dilution.MIN_PIXELS
    assert cup["estimator"] == "frame_diff" and cup["seed_range"] == [300_000, 300_000]
