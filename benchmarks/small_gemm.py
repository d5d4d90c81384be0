"""Time of one linear layer at the dynamics network's shapes, torch against numpy (paper Appendix A latency).

    .venv/bin/python benchmarks/small_gemm.py [--rounds 7] [--calls 1000] [--weights 1] \\
        [--out docs/benchmarks/small_gemm.json]

The dynamics rollout is most of AHEAD's added time on CPU (docs/ahead.md, "Latency"): 50 sequential
evaluations of a 256-384 wide MLP at batch ``n_samples`` = 5. Its products are tiny (5 x 384 x 384), so what
they cost is the BLAS library's small-matrix path, not arithmetic. This times ``F.linear`` at batch 1, 5 and
64 (float32 and bfloat16) against numpy's ``x @ W.T + b`` on the same arrays (numpy ships its own OpenBLAS;
torch's CPU wheel calls MKL), one thread each, in interleaved rounds so a noisy machine slows all of them
alike; the table gives each variant's median over rounds in microseconds per call, and its ratio to numpy.
``--weights N`` cycles N distinct weight matrices, one per call, as a network's layers do: past the 1 MB L2
cache of a core the weights stream from further away (the dynamics MLP holds about 3.7 MB).
"""

from __future__ import annotations

import argparse
import itertools
import json
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812


def time_call(function: Callable[[], object], calls: int) -> float:
    """Mean microseconds per call over ``calls`` calls, after a tenth as many warm-up calls."""
    for _ in range(max(1, calls // 10)):
        function()
    start = time.perf_counter()
    for _ in range(calls):
        function()
    return 1e6 * (time.perf_counter() - start) / calls


def variants(width_in: int, width_out: int, n_weights: int = 1, seed: int = 0) -> dict[str, Callable[[], object]]:
    """The timed calls: ``torch <dtype> batch <n>`` and ``numpy float32 batch <n>`` for n in 1, 5, 64; each
    call applies the next of ``n_weights`` weight matrices (in turn) and returns the layer's output."""
    generator = torch.Generator().manual_seed(seed)
    weights = [torch.randn(width_out, width_in, generator=generator) / width_in**0.5 for _ in range(n_weights)]
    bias = torch.randn(width_out, generator=generator)
    weights_t, bias_np = [w.numpy().T.copy() for w in weights], bias.numpy()
    weights_16, bias_16 = [w.bfloat16() for w in weights], bias.bfloat16()
    turn = itertools.count()
    calls: dict[str, Callable[[], object]] = {}
    for batch in (1, 5, 64):
        x = torch.randn(batch, width_in, generator=generator)
        x_np, x_16 = x.numpy(), x.bfloat16()
        calls[f"torch float32 batch {batch}"] = lambda x=x: F.linear(x, weights[next(turn) % n_weights], bias)
        calls[f"torch bfloat16 batch {batch}"] = lambda x=x_16: F.linear(x, weights_16[next(turn) % n_weights], bias_16)
        calls[f"numpy float32 batch {batch}"] = lambda x=x_np: x @ weights_t[next(turn) % n_weights] + bias_np
    return calls


def check_same_result(width_in: int = 384, width_out: int = 384) -> float:
    """Largest difference between the float32 torch and numpy outputs of :func:`variants` (they time one
    computation, so it must be float rounding only)."""
    timed = variants(width_in, width_out)  # one weight: both calls of a batch use the same matrix
    worst = 0.0
    with torch.no_grad():
        for batch in (1, 5, 64):
            torch_out = timed[f"torch float32 batch {batch}"]().numpy()
            worst = max(worst, float(np.abs(torch_out - timed[f"numpy float32 batch {batch}"]()).max()))
    return worst


def measure(
    rounds: int, calls: int, width_in: int = 384, width_out: int = 384, n_weights: int = 1
) -> dict[str, list[float]]:
    """Per variant, its microseconds per call in each round (all variants once per round, in turn)."""
    torch.set_num_threads(1)
    timed = variants(width_in, width_out, n_weights)
    samples: dict[str, list[float]] = {name: [] for name in timed}
    with torch.no_grad():
        for _ in range(rounds):
            for name, function in timed.items():
                samples[name].append(time_call(function, calls))
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--calls", type=int, default=1000)
    parser.add_argument("--weights", type=int, default=1, help="distinct weight matrices cycled over the calls")
    parser.add_argument("--out", type=Path, default=Path("docs/benchmarks/small_gemm.json"))
    args = parser.parse_args()
    if min(args.rounds, args.calls, args.weights) < 1:
        parser.error(f"--rounds {args.rounds}, --calls {args.calls} and --weights {args.weights} must all be >= 1")
    difference = check_same_result()
    if difference > 1e-3:
        raise SystemExit(f"torch and numpy disagree by {difference:.2e}: the variants do not compute the same thing")
    samples = measure(args.rounds, args.calls, n_weights=args.weights)
    medians = {name: float(np.median(values)) for name, values in samples.items()}
    print(f"| variant (384 -> 384, {args.weights} weights) | median us/call | x numpy at the same batch |")
    print("|---|---:|---:|")
    rows = []
    for name, median in medians.items():
        batch = name.rsplit(" ", 1)[1]
        ratio = median / medians[f"numpy float32 batch {batch}"]
        rows.append({"variant": name, "median_us": median, "ratio_to_numpy": ratio, "rounds_us": samples[name]})
        print(f"| {name} | {median:.1f} | {ratio:.2f} |")
    record = {
        "rounds": args.rounds,
        "calls": args.calls,
        "weights": args.weights,
        "torch": torch.__version__,
        "numpy": np.__version__,
        "machine": platform.processor() or platform.machine(),
        "rows": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
