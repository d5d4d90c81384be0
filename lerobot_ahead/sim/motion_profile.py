"""Speed profiles of the driven objects (belt, beam carriage, pusher pole).

Paper: Appendix B "Constant-velocity scenarios" and "Acceleration / deceleration scenarios":
constant speed, a linearly increasing or decreasing belt speed over the episode, and frictional
(constant) deceleration of the pushed cup. The profile is a closed form, so the privileged expert
knows the object's future exactly and the env drives its actuators from the same law.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class Regime(StrEnum):
    CONSTANT = "constant"
    ACCELERATE = "accelerate"
    DECELERATE = "decelerate"


@dataclass(frozen=True)
class SpeedProfile:
    """Speed ``v(t) = v0 + a t`` (accelerate) or ``max(v0 - a t, 0)`` (decelerate), in m/s.

    A decelerating object stops and stays put; it never reverses.
    """

    initial_speed_m_s: float
    regime: Regime = Regime.CONSTANT
    acceleration_m_s2: float = 0.0

    def speed(self, t: float) -> float:
        t = max(t, 0.0)
        if self.regime is Regime.ACCELERATE:
            return self.initial_speed_m_s + self.acceleration_m_s2 * t
        if self.regime is Regime.DECELERATE:
            return max(self.initial_speed_m_s - self.acceleration_m_s2 * t, 0.0)
        return self.initial_speed_m_s

    def distance(self, t: float) -> float:
        """Distance travelled since t = 0."""
        t = max(t, 0.0)
        v0, a = self.initial_speed_m_s, self.acceleration_m_s2
        if self.regime is Regime.ACCELERATE:
            return v0 * t + 0.5 * a * t * t
        if self.regime is Regime.DECELERATE:
            if a <= 0.0:
                return v0 * t
            t_stop = v0 / a
            t_eff = min(t, t_stop)
            return v0 * t_eff - 0.5 * a * t_eff * t_eff
        return v0 * t
