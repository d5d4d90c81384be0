"""Safety guards of the xArm 7 driver, as pure functions and small classes (no SDK, no I/O).

Paper, Appendix B "Physical Robot Setup": the robot operates inside a safety bounding box of
about 1.2 x 0.8 x 0.6 m in front of the base, "with joint-limit guards that halt motion if any
joint approaches the manufacturer limits or the workspace bound"; Section 5 reports that these
guards stopped 5 of the 19 failed projectile catches. `XArm7.send_action` applies, in order:

1. `action_vector`: every expected key present, numeric and finite, else `UnsafeActionError`.
2. `WorkspaceBox`: Cartesian targets outside the box are clipped, or refused (the arm holds);
   a target that brings an arm already outside the box closer to it is always accepted.
3. `JointLimitGuard`: a target that enters the band `margin` inside a manufacturer limit, or goes
   deeper into it, halts the arm (hold position); moving back out is allowed.
4. `motion_scale` / `cap_rotation_step` / `cap_joint_step`: end-effector speed, acceleration
   and per-action step caps. They only shorten a commanded step along its own direction and never
   add motion the command did not ask for, so a commanded stop is always honoured at once.
5. `StaleCommandWatchdog`: no fresh action within `timeout_s`, the arm holds position.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import UnsafeActionError
from .geometry import matrix_to_rpy, rotation_between, rotation_exp, rpy_to_matrix

# UFACTORY's published xArm 7 joint ranges (degrees). They match the SDK's own table for the
# xArm 7 types X3/X4 (`xarm.core.config.x_config.XCONF.Robot.JOINT_LIMITS`, checked by a test);
# the SDK lists a mirrored range for type X13 (J2 -120..118, J4 -225..11, J6 -180..97).
XARM7_JOINT_LIMITS_DEG: tuple[tuple[float, float], ...] = (
    (-360.0, 360.0),
    (-118.0, 120.0),
    (-360.0, 360.0),
    (-11.0, 225.0),
    (-360.0, 360.0),
    (-97.0, 180.0),
    (-360.0, 360.0),
)
_EPS = 1e-9
logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class GuardEvent:
    """One intervention of a guard on one action (kept in `XArm7.last_guard_events`)."""

    guard: str  # workspace_clip, workspace_refuse, joint_limit, motion_cap, rotation_cap, ...
    detail: str


def action_vector(action: Mapping[str, object], keys: Sequence[str]) -> np.ndarray:
    """The values of `keys` in `action` as floats; refuses missing, non-numeric or non-finite ones."""
    missing = [k for k in keys if k not in action]
    if missing:
        raise UnsafeActionError(f"Action lacks {missing}; this robot expects the keys {list(keys)}.")
    try:
        values = np.array([float(action[k]) for k in keys], dtype=float)  # type: ignore[arg-type]
    except (TypeError, ValueError) as e:
        raise UnsafeActionError(f"Action values must be numbers, got {dict(action)}: {e}") from e
    bad = [k for k, v in zip(keys, values, strict=True) if not math.isfinite(v)]
    if bad:
        raise UnsafeActionError(
            f"Refused an action with non-finite values for {bad}; the arm holds position. "
            "A NaN/inf action usually means a policy or normalization-statistics bug."
        )
    return values


@dataclass(frozen=True)
class WorkspaceBox:
    """Axis-aligned box for the tool centre point in the base frame, metres."""

    lower: tuple[float, float, float]
    upper: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not all(lo < hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise ValueError(f"Workspace box needs lower < upper per axis, got {self.lower} / {self.upper}.")

    def clip(self, position: np.ndarray) -> np.ndarray:
        return np.clip(position, self.lower, self.upper)

    def violation(self, position: np.ndarray) -> float:
        """Distance (m) from `position` to the box; 0 inside."""
        return float(np.linalg.norm(np.asarray(position) - self.clip(position)))

    def refuses(self, position_now: np.ndarray, position_target: np.ndarray) -> bool:
        """True when the target is outside and not closer to the box than the arm is now."""
        target = self.violation(position_target)
        return target > _EPS and target >= self.violation(position_now) - _EPS

    def controller_boundary_mm(self) -> list[int]:
        """`[x_max, x_min, y_max, y_min, z_max, z_min]` in whole mm, rounded inwards, for the SDK."""
        boundary: list[int] = []
        for lo, hi in zip(self.lower, self.upper, strict=True):
            boundary += [math.floor(hi * 1000.0), math.ceil(lo * 1000.0)]
        return boundary


@dataclass(frozen=True)
class JointLimitHit:
    """The joint whose target would approach its limit, for the halt message."""

    joint: int  # 1-based, like UFACTORY's J1..J7
    target_rad: float
    guard_rad: float
    limit_rad: float

    def describe(self) -> str:
        target, guard, limit = (math.degrees(a) for a in (self.target_rad, self.guard_rad, self.limit_rad))
        return (
            f"joint_{self.joint} target {target:.1f} deg passes its guard at {guard:.1f} deg "
            f"(manufacturer limit {limit:.1f} deg)"
        )


@dataclass(frozen=True)
class JointLimitGuard:
    """Halt motion that approaches a manufacturer joint limit closer than `margin_rad`."""

    lower_rad: tuple[float, ...]
    upper_rad: tuple[float, ...]
    margin_rad: float

    @classmethod
    def from_degrees(
        cls, limits_deg: Sequence[tuple[float, float]] = XARM7_JOINT_LIMITS_DEG, margin_deg: float = 5.0
    ) -> JointLimitGuard:
        return cls(
            lower_rad=tuple(math.radians(lo) for lo, _ in limits_deg),
            upper_rad=tuple(math.radians(hi) for _, hi in limits_deg),
            margin_rad=math.radians(margin_deg),
        )

    def __post_init__(self) -> None:
        if any(hi - lo <= 2 * self.margin_rad for lo, hi in zip(self.lower_rad, self.upper_rad, strict=True)):
            raise ValueError(f"Joint-limit margin {math.degrees(self.margin_rad):.1f} deg leaves no range.")

    def violation(self, q: np.ndarray) -> np.ndarray:
        """Per joint, how far (rad) `q` is inside the guard band; 0 in the free range."""
        below = np.asarray(self.lower_rad) + self.margin_rad - q
        above = q - (np.asarray(self.upper_rad) - self.margin_rad)
        return np.maximum(0.0, np.maximum(below, above))

    def check(self, q_now: np.ndarray, q_target: np.ndarray) -> JointLimitHit | None:
        """The worst joint moving into (or deeper into) its guard band, else None."""
        deeper = self.violation(q_target) - self.violation(q_now)
        worst = int(np.argmax(deeper))
        if deeper[worst] <= _EPS:
            return None
        upper_side = q_target[worst] > (self.lower_rad[worst] + self.upper_rad[worst]) / 2
        limit = self.upper_rad[worst] if upper_side else self.lower_rad[worst]
        guard = limit - self.margin_rad if upper_side else limit + self.margin_rad
        return JointLimitHit(worst + 1, float(q_target[worst]), guard, limit)


@dataclass(frozen=True)
class MotionCaps:
    """Caps on the end-effector's commanded translation; `dt` is one control period (s)."""

    max_speed: float  # m/s
    max_acc: float  # m/s^2
    max_step: float  # m per action
    dt: float


def motion_scale(step: np.ndarray, velocity_prev: np.ndarray, caps: MotionCaps) -> float:
    """Largest `s` in [0, 1] such that the step `s * step` respects `caps`.

    Servo mode reaches each target within one period, so the commanded velocity is
    `u = s * step / dt`. Speed and step caps bound `|u|`; the acceleration cap asks
    `|u - velocity_prev| <= max_acc * dt`, a quadratic in `s` whose feasible interval is
    `[s_lo, s_hi]`. When no `s` in [0, 1] satisfies it, `s` is the one that comes closest
    (a commanded stop or reversal is honoured rather than overshot).
    """
    distance = float(np.linalg.norm(step))
    if distance < 1e-12:
        return 1.0
    u = step / caps.dt
    s = min(1.0, caps.max_step / distance, caps.max_speed * caps.dt / distance)
    uu, uw, ww = float(u @ u), float(u @ velocity_prev), float(velocity_prev @ velocity_prev)
    radius = caps.max_acc * caps.dt
    discriminant = uw * uw - uu * (ww - radius * radius)
    closest = min(1.0, max(0.0, uw / uu))
    if discriminant >= 0:
        s_lo, s_hi = (uw - math.sqrt(discriminant)) / uu, (uw + math.sqrt(discriminant)) / uu
        s_acc = min(1.0, s_hi) if (s_hi >= 0 and s_lo <= 1) else closest
    else:
        s_acc = closest
    return max(0.0, min(s, s_acc))


def cap_rotation_step(rpy_now: np.ndarray, rpy_target: np.ndarray, max_angle: float) -> tuple[np.ndarray, float]:
    """Turn at most `max_angle` (rad) from `rpy_now` towards `rpy_target`; returns (rpy, angle asked)."""
    axis_angle = rotation_between(rpy_now, rpy_target)
    angle = float(np.linalg.norm(axis_angle))
    if angle <= max_angle:
        return np.asarray(rpy_target, dtype=float), angle
    partial = rotation_exp(axis_angle * (max_angle / angle)) @ rpy_to_matrix(rpy_now)
    return matrix_to_rpy(partial), angle


def cap_joint_step(q_now: np.ndarray, q_target: np.ndarray, max_step: float) -> np.ndarray:
    """Clip each joint's step to `max_step` rad with LeRobot's own `ensure_safe_goal_position`."""
    from lerobot.robots.utils import ensure_safe_goal_position

    pairs = {str(i): (float(t), float(n)) for i, (t, n) in enumerate(zip(q_target, q_now, strict=True))}
    safe = ensure_safe_goal_position(pairs, float(max_step))
    return np.array([safe[str(i)] for i in range(len(q_now))])


class StaleCommandWatchdog:
    """Trips once when no fresh action arrived for `timeout_s` since the last one.

    Armed by `feed()` (each accepted action), disarmed by `poll()` when it trips and by `disarm()`
    (faults, disconnect), so an idle robot that never received an action is never "stale".
    """

    def __init__(self, timeout_s: float, clock: Callable[[], float] = time.monotonic):
        if timeout_s <= 0:
            raise ValueError(f"Watchdog timeout must be positive, got {timeout_s} s.")
        self.timeout_s = timeout_s
        self._clock = clock
        self._last_feed: float | None = None

    @property
    def armed(self) -> bool:
        return self._last_feed is not None

    def feed(self) -> None:
        self._last_feed = self._clock()

    def disarm(self) -> None:
        self._last_feed = None

    def poll(self) -> bool:
        """True exactly once per stale episode: the caller then holds the arm."""
        if self._last_feed is None or self._clock() - self._last_feed <= self.timeout_s:
            return False
        self._last_feed = None
        return True


class PeriodicCheck:
    """Runs `check()` every `period_s` on a daemon thread until `stop()`; logs what it raises.

    The xArm driver runs its watchdog check on one, so a stalled control loop still holds the arm.
    """

    def __init__(self, check: Callable[[], None], period_s: float, name: str):
        self._check, self._period_s = check, period_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout_s)

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            try:
                self._check()
            except Exception as e:  # the caller latched it; its next call raises it
                logger.error("%s: %s", self._thread.name, e)
