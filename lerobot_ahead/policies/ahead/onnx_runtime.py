"""The dynamics rollout step executed by ONNX Runtime on CPU (paper Appendix A, Table "latency-breakdown").

Why: the rollout is 50 sequential evaluations of the flow-matching network at the paper's defaults
(S = 5 samples, 5 Euler steps, K_max = 10), each a handful of batch-5 products of 384-wide matrices and
the layer norms and GELUs between them. Eager torch on a CPU pays its per-operator dispatch on every
one of those small operators and sends batch-5 products through a general matrix kernel; ONNX Runtime
runs the same graph with its operators fused and kernels for small products. Measured on this 2-core
VM (2026-12-22, ``benchmarks/ahead_latency.py``, docs/ahead.md): the whole rollout at the paper's defaults
13.6 ms p50 against 49.4 ms in torch.

What: :class:`~lerobot_ahead.policies.ahead.dynamics.RolloutStep` (the same torch module the torch
runtime calls) is exported once per set of weights with ``torch.onnx.export`` (the torch.export-based
exporter), dynamic in the number of chains and of selected tokens, and run by an ``InferenceSession``
with torch's own intra-op thread count. Exporting takes a few seconds, so the exported graph is kept
in memory per module (keyed by the parameters' storage and version counters, so an optimizer step or
``load_state_dict`` re-exports) and on disk under ``$LEROBOT_AHEAD_ONNX_CACHE`` (default
``$HF_LEROBOT_HOME/ahead_onnx``), named by the sha256 of the weights and the export's shapes, so a
checkpoint is exported once per machine. Files are written to a temporary name and renamed, so
parallel eval workers never read half a file; an unreadable cache file is exported again; the cache
keeps the ``CACHE_MAX_FILES`` most recently used exports (training with periodic evaluation makes one
per evaluation).

The noise (and from it the flow's start, ``FlowMatchingDynamics.start``) is drawn by the caller in
torch (from its generator), so both runtimes see the same random stream; outputs agree with torch's to
float32 rounding (tested). Used only for inference on CPU without gradients with float32 weights
(``AheadConfig.dynamics_runtime``); training, CUDA and other dtypes run torch.
"""

import contextlib
import hashlib
import logging
import os
import tempfile
import warnings
import weakref
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from lerobot_ahead.policies.ahead.dynamics import FlowMatchingDynamics, RolloutStep

INPUT_NAMES = ("start", "previous", "motion", "index", "keep", "times")
EXPORT_FORMAT = 2  # bump when RolloutStep's inputs or the export's settings change
CACHE_MAX_FILES = 32

_RUNNERS: "weakref.WeakKeyDictionary[FlowMatchingDynamics, tuple[tuple, OnnxRolloutStep]]" = weakref.WeakKeyDictionary()


def onnx_cache_dir() -> Path:
    """Where exported rollout steps are kept (``$LEROBOT_AHEAD_ONNX_CACHE`` or ``$HF_LEROBOT_HOME/ahead_onnx``)."""
    if os.environ.get("LEROBOT_AHEAD_ONNX_CACHE"):
        return Path(os.environ["LEROBOT_AHEAD_ONNX_CACHE"])
    from lerobot.utils.constants import HF_LEROBOT_HOME

    return Path(HF_LEROBOT_HOME) / "ahead_onnx"


def _import_onnxruntime():
    try:
        import onnxruntime
    except ImportError as error:
        raise ImportError(
            "AheadConfig.dynamics_runtime='onnxruntime' needs the onnxruntime, onnx and onnxscript packages, "
            "which `pip install -e .` installs with lerobot_policy_ahead; or run the rollout in torch with "
            "--policy.dynamics_runtime=torch"
        ) from error
    return onnxruntime


def weights_fingerprint(dynamics: FlowMatchingDynamics, euler_steps: int) -> str:
    """sha256 of the dynamics' weights (names, shapes, bytes) and of what the export depends on."""
    digest = hashlib.sha256(f"format {EXPORT_FORMAT} steps {euler_steps} torch {torch.__version__}".encode())
    for name, tensor in sorted(dynamics.state_dict().items()):
        array = tensor.detach().to("cpu", torch.float32).contiguous().numpy()
        digest.update(f"{name} {tuple(array.shape)}".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def export_rollout_step(dynamics: FlowMatchingDynamics, euler_steps: int) -> bytes:
    """The ONNX model of :class:`RolloutStep` for these weights (a few seconds)."""
    step = RolloutStep(dynamics).eval()
    chains, selected = 5, 7  # example sizes; both axes are exported dynamic
    latent_dim = dynamics.latent_dim
    device = next(dynamics.parameters()).device
    example = (
        torch.zeros(chains, latent_dim, device=device),
        torch.zeros(chains, latent_dim, device=device),
        torch.zeros(chains, selected, 4, device=device),
        torch.zeros(chains, selected, dtype=torch.long, device=device),
        torch.ones(chains, selected, dtype=torch.bool, device=device),
        dynamics.euler_times(euler_steps, torch.zeros(1, device=device)).detach(),
    )
    batch, tokens = torch.export.Dim("chains"), torch.export.Dim("selected")
    shapes = ({0: batch}, {0: batch}, {0: batch, 1: tokens}, {0: batch, 1: tokens}, {0: batch, 1: tokens}, None)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        program = torch.onnx.export(
            step, example, input_names=list(INPUT_NAMES), output_names=["next"], dynamo=True,
            dynamic_shapes=shapes, verbose=False, optimize=False,
        )  # fmt: skip
    return program.model_proto.SerializeToString()


class OnnxRolloutStep:
    """An ``InferenceSession`` over the exported :class:`RolloutStep`; call it like the torch module."""

    def __init__(self, model: bytes, threads: int | None = None) -> None:
        onnxruntime = _import_onnxruntime()
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = threads or torch.get_num_threads()
        options.inter_op_num_threads = 1
        options.log_severity_level = 3
        self.session = onnxruntime.InferenceSession(model, options, providers=["CPUExecutionProvider"])

    def __call__(
        self, start: Tensor, previous: Tensor, motion: Tensor, index: Tensor, keep: Tensor, times: Tensor
    ) -> Tensor:
        feeds = {
            "start": start.detach().cpu().float().numpy(),
            "previous": previous.detach().cpu().float().numpy(),
            "motion": motion.detach().cpu().float().numpy(),
            "index": index.detach().cpu().to(torch.long).numpy(),
            "keep": keep.detach().cpu().to(torch.bool).numpy(),
            "times": times.detach().cpu().float().numpy(),
        }
        (next_latent,) = self.session.run(None, feeds)
        return torch.from_numpy(np.ascontiguousarray(next_latent))


def _load_or_export(dynamics: FlowMatchingDynamics, euler_steps: int) -> OnnxRolloutStep:
    _import_onnxruntime()  # a missing package is its own clear error, before any export
    cache = onnx_cache_dir()
    path = cache / f"rollout_step_{weights_fingerprint(dynamics, euler_steps)}.onnx"
    if path.is_file():
        try:
            runner = OnnxRolloutStep(path.read_bytes())
        except Exception as error:  # a truncated or foreign file: export again and replace it
            logging.warning("AHEAD: cached ONNX rollout step %s unreadable (%s); exporting it again", path, error)
        else:
            with contextlib.suppress(OSError):  # most recently used: kept by prune_cache
                os.utime(path)
            return runner
    logging.info("AHEAD: exporting the dynamics rollout step to ONNX (once per set of weights)")
    model = export_rollout_step(dynamics, euler_steps)
    runner = OnnxRolloutStep(model)
    partial: str | None = None
    try:
        cache.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=cache, prefix=".rollout_step_", suffix=".tmp", delete=False) as handle:
            partial = handle.name
            handle.write(model)
        os.replace(partial, path)
        partial = None
        prune_cache(cache)
    except OSError as error:  # a read-only or full cache only costs the next process the export
        logging.warning("AHEAD: could not keep the ONNX rollout step in %s (%s)", cache, error)
        if partial is not None:
            with contextlib.suppress(OSError):
                os.unlink(partial)
    return runner


def prune_cache(cache: Path, keep: int = CACHE_MAX_FILES) -> None:
    """Delete all but the ``keep`` most recently used exports in ``cache``."""
    files = sorted(cache.glob("rollout_step_*.onnx"), key=lambda f: f.stat().st_mtime, reverse=True)
    for stale in files[keep:]:
        stale.unlink(missing_ok=True)


def onnx_rollout_step(dynamics: FlowMatchingDynamics, euler_steps: int) -> OnnxRolloutStep:
    """The ONNX Runtime rollout step for the dynamics' current weights (exported or loaded on first use)."""
    key = (euler_steps, tuple((p.data_ptr(), p._version) for p in dynamics.parameters()))
    cached = _RUNNERS.get(dynamics)
    if cached is not None and cached[0] == key:
        return cached[1]
    runner = _load_or_export(dynamics, euler_steps)
    _RUNNERS[dynamics] = (key, runner)
    return runner
