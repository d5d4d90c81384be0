"""datatrove executors for the three enrichment stages, and the frames/s progress bar.

The stages are plain datatrove pipeline steps (:class:`~.shard_compute.MotionShardStep`,
:class:`~.shard_assembly.AssembleGroupsStep`, :class:`~.shard_merge.MergeShardsStep`), so any
datatrove executor runs them; this module builds the two that the CLI offers:

- ``local``: ``LocalPipelineExecutor`` on this machine's cores; the driver runs the stages one
  after the other and merges in its own process;
- ``slurm``: three ``SlurmPipelineExecutor`` job arrays chained with ``depends=``, submitted at
  once; the merge job leaves the staging folder for you to delete.

(Ray: ``RayPipelineExecutor`` with the same steps, see ``docs/motion_features.md``.)

One datatrove task per shard (and per group): a task is the unit a rerun skips, and the pool
balances uneven shards. Local workers are forked from the driver (``start_method="fork"``), so they
start at once with LeRobot already imported; ``forkserver`` starts clean processes instead and
pays the ~10-15 s import of ``lerobot_ahead`` (LeRobot, torch) once, in the server. Forking next to
the progress thread is made safe by pausing it around every fork (``os.register_at_fork``): the
child never inherits a lock held mid-update.
"""

from __future__ import annotations

import json
import os
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from lerobot_ahead.datasets.shard_assembly import AssembleGroupsStep
from lerobot_ahead.datasets.shard_compute import MotionShardStep
from lerobot_ahead.datasets.shard_merge import MergeShardsStep
from lerobot_ahead.datasets.shard_plan import Plan, StagingLayout

EXECUTOR_TYPES = ("local", "slurm")
PRELOAD = ["lerobot_ahead.datasets.shard_compute", "lerobot_ahead.datasets.shard_assembly"]


@dataclass
class ExecutorConfig:
    """Where the stages run.

    Attributes:
        type: ``local`` (this machine) or ``slurm`` (job arrays on a cluster).
        workers: local: tasks run at once (0: one per CPU core); slurm: array tasks at once (-1: all).
        start_method: local: how workers start (``fork``: at once; ``forkserver``: clean processes, ~15 s).
        decoder_threads: FFmpeg threads per video decoder (1 when every core runs a worker; 0: FFmpeg's choice).
        partition, time, cpus_per_task, mem_per_cpu_gb, qos, venv_path, sbatch_args: slurm job settings,
            passed to datatrove's ``SlurmPipelineExecutor``.
    """

    type: str = "local"
    workers: int = 0
    start_method: str = "fork"
    decoder_threads: int = 1
    # Slurm
    partition: str | None = None
    time: str = "04:00:00"
    cpus_per_task: int = 1
    mem_per_cpu_gb: int = 2
    qos: str = "normal"
    venv_path: str | None = None
    sbatch_args: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.type not in EXECUTOR_TYPES:
            raise ValueError(f"--executor.type={self.type!r}; use one of {EXECUTOR_TYPES}")
        if self.type == "slurm" and not self.partition:
            raise ValueError("--executor.type=slurm needs --executor.partition=<slurm partition>")

    def local_workers(self) -> int:
        return self.workers if self.workers > 0 else (os.cpu_count() or 1)


def local_executors(cfg: ExecutorConfig, layout: StagingLayout, plan: Plan, on_decode_error: str) -> tuple[Any, Any]:
    """``(compute, assemble)`` LocalPipelineExecutors; the driver merges itself."""
    from datatrove.executor import LocalPipelineExecutor

    workers = cfg.local_workers()
    if cfg.start_method == "forkserver":
        import multiprocess.forkserver

        multiprocess.forkserver.set_forkserver_preload(PRELOAD)
    compute = LocalPipelineExecutor(
        [MotionShardStep(str(layout.root), on_decode_error, cfg.decoder_threads)],
        tasks=len(plan.shards),
        workers=min(workers, len(plan.shards)),
        logging_dir=str(layout.logs("compute")),
        start_method=cfg.start_method,
    )
    assemble = LocalPipelineExecutor(
        [AssembleGroupsStep(str(layout.root))],
        tasks=len(plan.groups),
        workers=min(workers, len(plan.groups)),
        logging_dir=str(layout.logs("assemble")),
        start_method=cfg.start_method,
    )
    return compute, assemble


def slurm_executors(
    cfg: ExecutorConfig, layout: StagingLayout, plan: Plan, on_decode_error: str, extra_metadata: dict
) -> tuple[Any, Any, Any]:
    """``(compute, assemble, merge)`` SlurmPipelineExecutors, chained; ``merge.run()`` submits all three."""
    from datatrove.executor import SlurmPipelineExecutor

    common = {
        "time": cfg.time,
        "partition": cfg.partition,
        "cpus_per_task": cfg.cpus_per_task,
        "mem_per_cpu_gb": cfg.mem_per_cpu_gb,
        "qos": cfg.qos,
        "venv_path": cfg.venv_path,
        "sbatch_args": cfg.sbatch_args,
        "workers": cfg.workers if cfg.workers > 0 else -1,
    }
    compute = SlurmPipelineExecutor(
        [MotionShardStep(str(layout.root), on_decode_error, cfg.decoder_threads)],
        tasks=len(plan.shards),
        job_name="ahead-motion-compute",
        logging_dir=str(layout.logs("compute")),
        **common,
    )
    assemble = SlurmPipelineExecutor(
        [AssembleGroupsStep(str(layout.root))],
        tasks=len(plan.groups),
        job_name="ahead-motion-assemble",
        logging_dir=str(layout.logs("assemble")),
        depends=compute,
        **common,
    )
    merge = SlurmPipelineExecutor(
        [MergeShardsStep(str(layout.root), on_decode_error, extra_metadata)],
        tasks=1,
        job_name="ahead-motion-merge",
        logging_dir=str(layout.logs("merge")),
        depends=assemble,
        **common,
    )
    return compute, assemble, merge


_ACTIVE_BARS: list[ProgressBar] = []  # bars whose thread runs; paused around forks


def _pause_bars() -> None:
    for bar in _ACTIVE_BARS:
        bar.lock.acquire()


def _resume_bars() -> None:
    for bar in _ACTIVE_BARS:
        bar.lock.release()


def _forget_bars_in_child() -> None:
    _resume_bars()  # the child's copies of the locks; its copy of the thread does not exist
    _ACTIVE_BARS.clear()


os.register_at_fork(before=_pause_bars, after_in_parent=_resume_bars, after_in_child=_forget_bars_in_child)


class ProgressBar:
    """A tqdm bar of frames (and frames/s) fed by the shards' progress files, polled in a thread.

    Context manager: ``with ProgressBar(layout, plan, total_frames): executor.run()``.
    """

    def __init__(self, layout: StagingLayout, plan: Plan, total_frames: int, interval_s: float = 0.5) -> None:
        self.layout, self.plan, self.interval_s = layout, plan, interval_s
        done = sum(layout.read_report(s)["frames"] for s in range(len(plan.shards)) if layout.shard_done(s))
        self.bar = tqdm(total=total_frames, initial=done, unit="frame", desc="motion features", dynamic_ncols=True)
        self.lock = threading.Lock()  # held while the thread works; taken by _pause_bars before a fork
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)

    def frames_done(self) -> int:
        frames = 0
        for shard in range(len(self.plan.shards)):
            path = self.layout.part(shard, "report") if self.layout.shard_done(shard) else self.layout.progress(shard)
            try:
                frames += int(json.loads(Path(path).read_text())["frames"])
            except (OSError, ValueError, KeyError):
                continue  # not started yet, or being replaced right now
        return frames

    def _poll(self) -> None:
        while not self._stop.wait(self.interval_s):
            with self.lock:
                self._refresh()

    def _refresh(self) -> None:
        frames = self.frames_done()
        if frames > self.bar.n:
            self.bar.update(frames - self.bar.n)

    def __enter__(self) -> ProgressBar:
        _ACTIVE_BARS.append(self)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        _ACTIVE_BARS.remove(self)
        self._refresh()
        self.bar.close()
