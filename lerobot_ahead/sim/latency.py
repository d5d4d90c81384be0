"""Inference latency as part of the physics.

Paper: Section 3 "Problem Statement" (the loop from observation to action must complete within a
latency budget; predictions that arrive late are stale) and the latency table in Appendix A (one
AHEAD action step takes ~158 ms end to end, the OpenVLA forward ~70 ms of it).

An action computed from the observation taken at simulated time ``t`` reaches the arm only at
``t + latency``. Until then the arm keeps executing the command it had before (at the start of an
episode: hold the initial pose with the gripper open). One action per control step is accepted, as
a pipelined inference server would deliver them; with zero latency an action applies at once.
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Iterator

import numpy as np

_TIME_EPS = 1e-9


class ActionLatencyQueue:
    """Time-stamped commands: ``push`` at observation time, ``command_at`` at any later time."""

    def __init__(self, latency_s: float) -> None:
        if latency_s < 0 or not np.isfinite(latency_s):
            raise ValueError(f"latency must be a finite number of seconds >= 0, got {latency_s}")
        self.latency_s = float(latency_s)
        self._pending: deque[tuple[float, np.ndarray]] = deque()
        self._current: np.ndarray | None = None

    def reset(self, hold_command: np.ndarray) -> None:
        """Forget pending actions; ``hold_command`` is executed until the first action arrives."""
        self._pending.clear()
        self._current = np.asarray(hold_command, dtype=float).copy()

    def push(self, observation_time_s: float, action: np.ndarray) -> None:
        self._pending.append((observation_time_s + self.latency_s, np.asarray(action, dtype=float).copy()))

    def switch_times_within(self, start_s: float, end_s: float) -> list[float]:
        """Times in (start, end) at which a pending action takes effect (to split a control step)."""
        return [t for t, _ in self._pending if start_s + _TIME_EPS < t < end_s - _TIME_EPS]

    def command_at(self, time_s: float) -> np.ndarray:
        """The command in force at ``time_s``: the newest action whose effect time has come."""
        while self._pending and self._pending[0][0] <= time_s + _TIME_EPS:
            self._current = self._pending.popleft()[1]
        if self._current is None:
            raise RuntimeError("ActionLatencyQueue.reset(hold_command) must be called before use")
        return self._current


def control_segments(
    queue: ActionLatencyQueue, start_s: float, control_dt: float, timestep: float
) -> Iterator[tuple[np.ndarray, int]]:
    """The commands in force over one control step from ``start_s`` and their physics substep counts.

    An action taking effect inside the step splits it there; every substep runs under exactly one command.
    The env's step and any planner that replays it (the rolling-ball expert) iterate this, so both see the
    same segments.
    """
    boundaries = [start_s, *queue.switch_times_within(start_s, start_s + control_dt), start_s + control_dt]
    done = 0
    for seg_start, seg_end in itertools.pairwise(boundaries):
        command = queue.command_at(seg_start)
        n_sub = round((seg_end - start_s) / timestep) - done
        if n_sub > 0:
            yield command, n_sub
            done += n_sub
