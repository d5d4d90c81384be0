"""benchmarks/expert_action_digest.py: per-seed digests of the expert's episodes (actions and frames)."""

import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import expert_action_digest as digest


def test_a_seed_digests_the_same_twice_and_another_seed_differently():
    first, second, same_again = digest.digest_episodes("dyn_rolling_ball", 0.0, [0, 1, 0])
    assert first == same_again
    assert first["is_success"] and first["steps"] > 0
    assert first["md5"] != second["md5"]
    assert first["first_frame_md5"] != second["first_frame_md5"]
    # the first frame is copied at reset, not read back from the renderer's reused buffer at the end
    assert first["first_frame_md5"] != first["last_frame_md5"]


def test_the_commit_names_this_checkout():
    """The commit recorded is the one git reports for the checkout the package is imported from ('' outside git)."""
    root = Path(__file__).resolve().parents[1]
    expected = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=False)
    assert digest.code_commit() == expected.stdout.strip()
