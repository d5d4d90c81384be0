"""benchmarks/support_height_readability.py: does one camera show how high the cup's support is?"""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import support_height_readability as readability


def test_hiding_the_supports_changes_only_the_support_pixels_and_keeps_the_heights():
    """``hidden`` renders the same episodes with the housing transparent: same heights, same cup, the band
    under the belt gone (the look before the supports)."""
    shown, heights_shown = readability.cup_crops("dyn_conveyor", range(300_000, 300_003), hidden=False)
    hidden, heights_hidden = readability.cup_crops("dyn_conveyor", range(300_000, 300_003), hidden=True)
    np.testing.assert_array_equal(heights_shown, heights_hidden)
    assert shown.shape == hidden.shape == (3, 3, 48, 48)
    changed = np.abs(shown - hidden).sum(axis=1) > 0.1  # (n, 48, 48)
    assert changed.any(axis=(1, 2)).all()  # every crop shows some of the housing
    cup = (shown[:, 0] > 100 / 255) & (shown[:, 1] < 60 / 255) & (shown[:, 2] < 60 / 255)
    assert not (changed & cup).any()  # and none of it is the cup


def test_the_benchmark_writes_a_row_per_scene_and_support(tmp_path):
    out = tmp_path / "readability.json"
    readability.main(["--env", "dyn_conveyor", "--train", "6", "--test", "3", "--steps", "2", "--out", str(out)])
    rows = json.loads(out.read_text())["results"]
    assert [(r["env"], r["supports"]) for r in rows] == [("dyn_conveyor", "hidden"), ("dyn_conveyor", "shown")]
    assert all(r["test_crops"] == 3 and np.isfinite(r["height_mae_cm"]) for r in rows)
    # a second run for one setting replaces its row and keeps the other
    shown_only = ["--env", "dyn_conveyor", "--supports", "shown"]
    readability.main([*shown_only, "--train", "4", "--test", "2", "--steps", "1", "--out", str(out)])
    rows = json.loads(out.read_text())["results"]
    assert [(r["env"], r["supports"], r["test_crops"]) for r in rows] == [
        ("dyn_conveyor", "hidden", 3),
        ("dyn_conveyor", "shown", 2),
    ]
