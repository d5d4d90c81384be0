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
"""

import math
from collections.abc import Callable

import numpy as np


class ExecutionNoise:
    """One episode's offset stream: reproducible from the episode's seed (so a resumed recording
    and a benchmark see the same noise)."""

    def __init__(self, std_m: float, tau_s: float, control_dt: float, seed: int) -> None:
        if std_m < 0 or tau_s <= 0:
            raise ValueError(f"execution noise std {std_m} must be >= 0 and its correlation time {tau_s} > 0")
        self.std_m = std_m
        self._keep = math.exp(-control_dt / tau_s)
        self._rng = np.random.default_rng([seed, 7919])
        self.offset = self._rng.normal(0.0, std_m, 3) if std_m > 0 else np.zeros(3)

    def perturb(self, action: np.ndarray, scale: Callable[[], float] | None = None) -> np.ndarray:
        """The action to execute: ``action`` with the next offset added to x, y, z, times ``scale()``
        (the driver's ``execution_noise_scale``, asked only when there is noise; None: 1)."""
        if self.std_m == 0:
            return action
        self.offset = self._keep * self.offset + math.sqrt(1.0 - self._keep**2) * self._rng.normal(0.0, self.std_m, 3)
        executed = action.copy()
        executed[:3] = executed[:3] + (1.0 if scale is None else scale()) * self.offset
        return executed
