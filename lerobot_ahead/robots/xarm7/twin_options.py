"""How an xArm 7 twin is built and clocked, and how its address (`--robot.ip`) spells that.

Paper: Section 5 "Physical platform". The address is `<name>[?key=value&key=value...]`; the name is
free (it only tells twins apart) and the keys are the fields of `TwinOptions` (aliases `speed` for
`speed_cm_s`, `image` for `image_size`). See `mujoco_sdk` for examples.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qsl

_ALIASES = {"speed": "speed_cm_s", "image": "image_size"}


@dataclass(frozen=True)
class TwinOptions:
    """How a twin is built and clocked (the `"mujoco"` backend reads them from the address).

    scene: an `xarm_*` task env type, or None for the bare cell (table, arm, camera).
    seed: seeds the trial schedule (the n-th trial of a seed is always the same).
    clock: "lockstep", "realtime" or "external" (`twin.py` explains each).
    fps: control rate; one lock-step command advances 1 / fps seconds.
    image_size: side of the twin camera's square image (the paper's 224).
    hand: "none", or "sway" for a scripted hand that moves the arm in teaching mode (dry runs).
    rearm: start the next trial ``REARM_PAUSE_S`` after one ends (False for the env types).
    speed_cm_s: fixed conveyor or ball speed; None draws it per trial.
    collision_force_n: contact force of an arm link on a fixture that raises C31.
    """

    scene: str | None = None
    seed: int = 0
    clock: str = "lockstep"
    fps: int = 30
    image_size: int = 224
    hand: str = "none"
    rearm: bool = True
    speed_cm_s: float | None = None
    collision_force_n: float = 60.0

    def __post_init__(self) -> None:
        if self.clock not in ("lockstep", "realtime", "external"):
            raise ValueError(f"clock={self.clock!r}; valid clocks: lockstep, realtime, external")
        if self.hand not in ("none", "sway"):
            raise ValueError(f"hand={self.hand!r}; valid hands: none, sway")
        if self.fps <= 0 or self.image_size < 16:
            raise ValueError(f"fps={self.fps} must be > 0 and image_size={self.image_size} >= 16")


def parse_twin_address(address: str) -> TwinOptions:
    """`"name?scene=...&seed=3"` -> `TwinOptions`; the error lists the valid keys."""
    _, _, query = address.partition("?")
    fields = {f.name: f for f in dataclasses.fields(TwinOptions)}
    values: dict[str, Any] = {}
    for key, raw in parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query)):
        key = _ALIASES.get(key, key)
        if key not in fields:
            raise ValueError(f"Unknown twin option {key!r} in {address!r}; valid options: {sorted(fields)}")
        values[key] = _convert(key, raw)
    return TwinOptions(**values)


def _convert(key: str, raw: str) -> Any:
    if key in ("seed", "fps", "image_size"):
        return int(raw)
    if key in ("speed_cm_s", "collision_force_n"):
        return None if raw.lower() in ("", "none") else float(raw)
    if key == "rearm":
        return raw.lower() in ("1", "true", "yes", "on")
    if key == "scene":
        return None if raw.lower() in ("", "none") else raw
    return raw
