"""benchmarks/small_gemm.py: torch and numpy variants time the same linear layer."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import small_gemm


def test_the_torch_and_numpy_variants_compute_the_same_layer():
    assert small_gemm.check_same_result(16, 8) < 1e-4


def test_every_variant_is_timed_in_every_round():
    samples = small_gemm.measure(rounds=2, calls=3, width_in=16, width_out=8)
    assert len(samples) == 9  # float32 / bfloat16 torch and numpy, at batch 1, 5 and 64
    assert all(len(times) == 2 and min(times) > 0 for times in samples.values())
