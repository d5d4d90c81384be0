"""benchmarks/ahead_latency.py in --quick mode around the tiny frozen minivla (paper Table latency-breakdown)."""

import importlib.util
import json
import math
from pathlib import Path

BENCHMARK = Path(__file__).resolve().parents[1] / "benchmarks" / "ahead_latency.py"
SMALL = {
    "encoder_layers": 1,
    "encoder_dim": 32,
    "encoder_heads": 2,
    "encoder_ff_dim": 64,
    "latent_dim": 16,
    "dynamics_hidden": 32,
    "motion_condition_dim": 16,
    "decoder_hidden": 32,
    "alignment_hidden": 16,
    "saliency_dim": 16,
    "saliency_heads": 2,
    "max_selected_tokens": 24,
    "n_samples": 3,
    "euler_steps": 2,
    "k_max": 4,
}


def load_benchmark():
    spec = importlib.util.spec_from_file_location("ahead_latency", BENCHMARK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_quick_run_reports_every_component(backbone_path, tmp_path):
    bench = load_benchmark()
    out = tmp_path / "ahead_latency.json"
    overrides = [arg for key, value in SMALL.items() for arg in ("--config-override", f"{key}={value}")]
    results = bench.main(["--backbone.path", backbone_path, "--quick", "--threads", "1", "--out", str(out), *overrides])
    assert json.loads(out.read_text()) == json.loads(json.dumps(results))

    components = results["components"]
    expected = {*bench.PARTS, "overhead", "total", *bench.GROUPS}
    assert expected <= set(components)
    for name in expected:
        c = components[name]
        assert all(math.isfinite(c[k]) for k in ("p50", "p90", "mean")), name
        assert c["p50"] <= c["p90"], name
        if name != "overhead":  # step minus parts: may dip below zero from timer noise
            assert c["p50"] > 0, name

    # no timing relations asserted here (a loaded CI machine makes them flaky): the benchmark reports them
    added = sum(components[p]["mean"] for p in bench.GROUPS["ahead_added"])
    assert math.isclose(components["ahead_added"]["mean"], added, rel_tol=1e-9)

    settings = results["settings"]
    assert (settings["n_samples"], settings["euler_steps"], settings["k_max"]) == (3, 2, 4)
    assert settings["horizon_mean"] == 4  # K forced to K_max
    assert settings["moving_tokens_mean"] > 0  # the moving square passes the motion floor
    assert 1 <= settings["selected_mean"] <= 24
    assert results["machine"]["torch_threads"] == 1 and results["machine"]["cpu_count"] >= 1
    assert results["paper_ms"]["total"] == 158.0
    assert results["target"]["max_ms"] == 40.0 and isinstance(results["target"]["pass"], bool)
