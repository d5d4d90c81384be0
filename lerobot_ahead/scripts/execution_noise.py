"""DART execution noise for expert recordings (Laskey et al. 2017, "DART: Noise injection for robust
imitation learning"); used for the frozen VLA's training data (paper Appendix A, "Training Protocol").

The env executes the driver's x, y, z target plus a slowly varying offset (an Ornstein-Uhlenbeck
process of stationary std ``std_m`` and correlation time ``tau_s``) while the dataset keeps the clean
action as the label. The privileged expert reads the true state every step, so its labels show how to
come back from a hand that is off its path: states a policy trained on clean demonstrations never sees
and then cannot leave (measured for minivla: docs/minivla.md).

The offset is scaled by the driver's ``execution_noise_scale()`` (1 far from the object, fading to 0
as the hand reaches grasp height, 0 while closing and lifting: see the experts), so the final
few-millimetre grasp is executed cleanly and the demonstrations still succeed.

With ``reach_s`` set, the offset acts only during the reach: full for the episode's first ``reach_s``
seconds, then ramped to 0 over ``REACH_RAMP_S``. The hand then wanders centimetres off the object on its
way, and the expert, noise-free from then on, re-centres and grasps. Noise that lasts (measured: 3 cm with
the fade above keeps the expert only 15-20% of static episodes, since it descends only with the hand within
8 mm of the cup) spoils the grasp instead (docs/minivla.md, "Privileged ceiling").
"""

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

REACH_RAMP_S = 0.5  # after reach_s, the offset fades to 0 over this long (no step in the executed target)


@dataclass(frozen=True)
class NoiseSettings:
    """A recording's (or a benchmark cell's) execution noise: the offset's stationary std ``std_m`` [m] (0: no
    noise), its correlation time ``tau_s`` [s], and the reach window ``reach_s`` [s] (None: the whole episode)."""

    std_m: float = 0.0
    tau_s: float = 0.5
    reach_s: float | None = None

    def __post_init__(self) -> None:
        if self.std_m < 0 or self.tau_s <= 0:
            raise ValueError(f"execution noise std {self.std_m} must be >= 0 and its correlation time {self.tau_s} > 0")
        if self.reach_s is not None and self.reach_s < 0:
            raise ValueError(f"execution noise reach time {self.reach_s} s must be >= 0 (None: the whole episode)")

    def as_record(self) -> dict:
        """What a recording's state file keeps (``reach_s`` only when set: older recordings lack it)."""
        record = {"std_m": self.std_m, "tau_s": self.tau_s}
        return record if self.reach_s is None else {**record, "reach_s": self.reach_s}


class ExecutionNoise:
    """One episode's offset stream: reproducible from the episode's seed (so a resumed recording
    and a benchmark see the same noise)."""

    def __init__(self, settings: NoiseSettings, control_dt: float, seed: int) -> None:
        self.std_m = settings.std_m
        self.reach_s = settings.reach_s
        self._dt = control_dt
        self._elapsed_s = 0.0
        self._keep = math.exp(-control_dt / settings.tau_s)
        self._rng = np.random.default_rng([seed, 7919])
        self.offset = self._rng.normal(0.0, self.std_m, 3) if self.std_m > 0 else np.zeros(3)

    def perturb(self, action: np.ndarray, scale: Callable[[], float] | None = None) -> np.ndarray:
        """The action to execute: ``action`` with the next offset added to x, y, z, times ``scale()``
        (the driver's ``execution_noise_scale``, asked only when there is noise; None: 1)."""
        if self.std_m == 0:
            return action
        self.offset = self._keep * self.offset + math.sqrt(1.0 - self._keep**2) * self._rng.normal(0.0, self.std_m, 3)
        window = self.window_scale()
        self._elapsed_s += self._dt
        executed = action.copy()
        executed[:3] = executed[:3] + window * (1.0 if scale is None else scale()) * self.offset
        return executed

    def window_scale(self) -> float:
        """1 during the reach window (or always, without ``reach_s``), then a linear ramp to 0."""
        if self.reach_s is None or self._elapsed_s <= self.reach_s:
            return 1.0
        return max(0.0, 1.0 - (self._elapsed_s - self.reach_s) / REACH_RAMP_S)
