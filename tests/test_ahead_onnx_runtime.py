"""The dynamics rollout step under ONNX Runtime equals the torch module (onnx_runtime.py, paper App. A latency)."""

import copy
import logging

import pytest
import torch

from lerobot_ahead.policies.ahead import onnx_runtime
from lerobot_ahead.policies.ahead.dynamics import FlowMatchingDynamics, RolloutStep

LATENT, STEPS = 16, 5


def small_dynamics(seed: int = 0) -> FlowMatchingDynamics:
    torch.manual_seed(seed)
    return FlowMatchingDynamics(latent_dim=LATENT, grid=(14, 14), hidden=32, blocks=2, condition_dim=16).eval()


def step_inputs(chains: int, selected: int, seed: int = 1) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    keep = torch.rand(chains, selected, generator=g) > 0.3
    keep[0] = False  # a chain whose selection is empty (padding only)
    return (
        torch.randn(chains, LATENT, generator=g),
        torch.randn(chains, LATENT, generator=g),
        torch.randn(chains, selected, 4, generator=g),
        torch.randint(0, 196, (chains, selected), generator=g),
        keep,
    )


def assert_matches_torch(runner, dynamics: FlowMatchingDynamics, chains: int, selected: int) -> None:
    """``runner`` gives what the torch ``RolloutStep`` of ``dynamics`` gives, to float32 rounding."""
    times = dynamics.euler_times(STEPS, torch.zeros(1))
    inputs = step_inputs(chains, selected)
    expected = RolloutStep(dynamics)(*inputs, times)
    got = runner(*inputs, times)
    assert got.shape == (chains, LATENT)
    assert torch.allclose(got, expected, atol=1e-5, rtol=1e-5), (chains, selected)


@torch.no_grad()
def test_onnx_step_equals_torch_at_any_batch_and_selection_size():
    dynamics = small_dynamics()
    runner = onnx_runtime.onnx_rollout_step(dynamics, STEPS)
    for chains, selected in ((5, 7), (10, 1), (1, 30), (15, 64)):
        assert_matches_torch(runner, dynamics, chains, selected)


@torch.no_grad()
def test_exported_step_is_reused_from_disk_and_reexported_when_weights_change(monkeypatch, onnx_rollout_cache):
    dynamics = small_dynamics(seed=3)
    times = dynamics.euler_times(STEPS, torch.zeros(1))
    inputs = step_inputs(5, 9)
    first = onnx_runtime.onnx_rollout_step(dynamics, STEPS)
    assert onnx_runtime.onnx_rollout_step(dynamics, STEPS) is first  # in memory
    fingerprint = onnx_runtime.weights_fingerprint(dynamics, STEPS)
    assert (onnx_rollout_cache / f"rollout_step_{fingerprint}.onnx").is_file()

    def no_export(*_):
        raise AssertionError("exported again although the weights are on disk")

    monkeypatch.setattr(onnx_runtime, "export_rollout_step", no_export)
    twin = copy.deepcopy(dynamics)  # another module, the same weights: read from the cache file
    assert torch.equal(onnx_runtime.onnx_rollout_step(twin, STEPS)(*inputs, times), first(*inputs, times))
    monkeypatch.undo()

    other = small_dynamics(seed=4)
    dynamics.load_state_dict(other.state_dict())  # in place: the version counters change
    updated = onnx_runtime.onnx_rollout_step(dynamics, STEPS)
    assert updated is not first
    assert_matches_torch(updated, other, 5, 9)


@torch.no_grad()
def test_an_unreadable_cache_file_is_exported_again(onnx_rollout_cache, caplog):
    dynamics = small_dynamics(seed=5)
    path = onnx_rollout_cache / f"rollout_step_{onnx_runtime.weights_fingerprint(dynamics, STEPS)}.onnx"
    path.write_bytes(b"not an onnx model")
    with caplog.at_level(logging.WARNING):
        runner = onnx_runtime.onnx_rollout_step(dynamics, STEPS)
    assert "unreadable" in caplog.text
    assert_matches_torch(runner, dynamics, 5, 3)
    assert path.stat().st_size > 1000  # replaced by the real export


def test_missing_onnxruntime_names_the_fix(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def without_onnxruntime(name, *args, **kwargs):
        if name == "onnxruntime":
            raise ImportError("No module named 'onnxruntime'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", without_onnxruntime)
    with pytest.raises(ImportError, match="dynamics_runtime=torch"):
        onnx_runtime.OnnxRolloutStep(b"")


def test_the_cache_keeps_the_most_recently_used_exports(tmp_path):
    import os

    for age, name in enumerate(("old", "middle", "new")):
        path = tmp_path / f"rollout_step_{name}.onnx"
        path.write_bytes(b"x")
        os.utime(path, (1000 + age, 1000 + age))
    (tmp_path / "unrelated.txt").write_text("kept")
    onnx_runtime.prune_cache(tmp_path, keep=2)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "rollout_step_middle.onnx",
        "rollout_step_new.onnx",
        "unrelated.txt",
    ]


@torch.no_grad()
def test_a_cache_that_cannot_be_written_only_costs_the_next_export(tmp_path, monkeypatch, caplog):
    blocked = tmp_path / "a_file"
    blocked.write_text("not a folder")
    monkeypatch.setenv("LEROBOT_AHEAD_ONNX_CACHE", str(blocked / "ahead_onnx"))
    dynamics = small_dynamics(seed=6)
    with caplog.at_level(logging.WARNING):
        runner = onnx_runtime.onnx_rollout_step(dynamics, STEPS)
    assert "could not keep" in caplog.text
    assert_matches_torch(runner, dynamics, 5, 4)
