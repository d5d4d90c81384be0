"""Per-pair cost of each flow estimator at 224x224: ``python -m lerobot_ahead.motion.benchmark``.

The motion step must fit the paper's latency budget (Appendix "Latency Breakdown": RAFT x2 ~20 ms
on an H100). This measures the estimators on the machine at hand, on synthetic translating frames,
as the median wall time over ``--pairs`` pairs after one warm-up pair. RAFT runs with random
weights (``--raft-weights`` to use real ones): its cost does not depend on the weights' values.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import torch

from lerobot_ahead.motion.ego_motion import EgoMotionCompensation
from lerobot_ahead.motion.estimators import make_flow_estimator
from lerobot_ahead.motion.patch_motion import pool_flow_to_patches
from lerobot_ahead.motion.synthetic import translating_sequence


def median_ms(run: Callable[[int], object], repeats: int) -> float:
    """Median wall time in ms of ``run(i)`` for ``i`` in ``range(repeats)``, after one warm-up."""
    run(0)
    times = []
    for i in range(repeats):
        start = time.perf_counter()
        run(i)
        times.append(time.perf_counter() - start)
    return 1000.0 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=10)
    parser.add_argument("--raft-pairs", type=int, default=3)
    parser.add_argument("--size", type=int, default=224)
    parser.add_argument("--device", default="cpu", help="torch device for RAFT")
    parser.add_argument("--raft-weights", default=None, help="local .pth; default random weights")
    args = parser.parse_args()

    displacements = [(1.5 * t, 0.5 * t) for t in range(max(args.pairs, args.raft_pairs) + 1)]
    frames = translating_sequence(args.size, args.size, displacements)  # (T, S, S, 3)
    setups: list[tuple[str, dict, int]] = [
        ("dis", {"preset": "ultrafast"}, args.pairs),
        ("dis", {"preset": "fast"}, args.pairs),
        ("dis", {"preset": "medium"}, args.pairs),
        ("farneback", {}, args.pairs),
        ("frame_diff", {}, args.pairs),
    ]
    raft_weights = {"weights_path": args.raft_weights} if args.raft_weights else {"random_init": True}
    for variant in ("small", "large"):
        setups.append(("raft", {"variant": variant, "device": args.device, **raft_weights}, args.raft_pairs))

    print(f"per-pair time at {args.size}x{args.size} (median), torch threads {torch.get_num_threads()}")
    for name, params, repeats in setups:
        estimator = make_flow_estimator(name, **params)
        ms = median_ms(lambda i, e=estimator: e.estimate(frames[i], frames[i + 1]), repeats)
        label = f"{name} " + " ".join(f"{k}={v}" for k, v in params.items() if k != "device")
        print(f"  {label:<50} {ms:8.2f} ms")
    flow = make_flow_estimator("dis").estimate(frames[0], frames[1])
    ego = EgoMotionCompensation()
    print(f"  {'ego-motion compensation (homography RANSAC)':<70} {median_ms(lambda i: ego(flow), 10):8.2f} ms")
    print(f"  {'pool_flow_to_patches':<70} {median_ms(lambda i: pool_flow_to_patches(flow), 10):8.2f} ms")


if __name__ == "__main__":
    main()
