"""MJCF of the lab's props: belt conveyor, open box, rubber ducky, projectile launcher, balls.

Paper: Appendix B "Physical Robot Setup" ("Conveyor": a custom belt conveyor at 0-25 cm/s in
5 cm/s steps; "Projectile launcher": a spring-loaded launcher 2 m from the robot base firing soft
foam balls) and "Physical tasks" (a ducky and a box on or beside the conveyor). Sizes are the
twin's choice where the paper gives none; each constant says what it stands for.

The belt is a long slab on a slide joint, driven kinematically (position and velocity set every
substep), so contact never slows it and it carries a resting object by friction, as a motorised
belt does (DESIGN.md: a mocap belt would not carry anything). A box that rides the conveyor is a
child body of the belt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_ahead.sim.scene_builder import OBJECT_COLLISION, VISUAL_ONLY, Prop

# Conveyor: the belt runs along the world y axis in front of the robot.
BELT_TOP_Z_M = 0.05  # the lab conveyor's belt surface above the robot's mount plane
BELT_HALF_WIDTH_M = 0.08
BELT_HALF_LENGTH_M = 4.0  # the belt's ends never come into view over a trial
BELT_START_OFFSET_M = -3.0  # slide position at t = 0; the belt can run 6 m before its far end shows
CONVEYOR_X_M = 0.5  # belt centre line, in front of the base
CONVEYOR_SPAN_M = 0.9  # the conveyor frame's half length (visible part)

# Open box (interior half sizes) and ducky.
BOX_INNER_HALF_M = (0.07, 0.07)
BOX_WALL_HEIGHT_M = 0.07
BOX_WALL_M = 0.006
DUCKY_HALF_HEIGHT_M = 0.033  # the ducky's body origin sits this far above its support

# Launcher: its muzzle 2 m from the robot base (Appendix B), above the floor on a stand.
LAUNCHER_DISTANCE_M = 2.0
LAUNCHER_MUZZLE_Z_M = 0.15
PING_PONG_RADIUS_M, PING_PONG_MASS_KG = 0.02, 0.0027
FOAM_BALL_RADIUS_M, FOAM_BALL_MASS_KG = 0.03, 0.012
ROLLING_BALL_RADIUS_M, ROLLING_BALL_MASS_KG = 0.032, 0.06


def conveyor_prop(carried_box: bool = False) -> Prop:
    """The belt conveyor; with ``carried_box`` an open box rides on the belt (body ``belt_box``)."""
    frame = (
        f'<geom type="box" size="{BELT_HALF_WIDTH_M + 0.02} {CONVEYOR_SPAN_M} 0.02" pos="0 0 -0.026" '
        f'rgba="0.5 0.52 0.56 1" {VISUAL_ONLY}/>'
        f'<geom type="box" size="0.008 {CONVEYOR_SPAN_M} 0.018" pos="{BELT_HALF_WIDTH_M + 0.012} 0 -0.004" '
        f'rgba="0.5 0.52 0.56 1" {VISUAL_ONLY}/>'
        f'<geom type="box" size="0.008 {CONVEYOR_SPAN_M} 0.018" pos="{-BELT_HALF_WIDTH_M - 0.012} 0 -0.004" '
        f'rgba="0.5 0.52 0.56 1" {VISUAL_ONLY}/>'
    )
    box = open_box_body("belt_box", pos=(0.0, 0.0, 0.0), rgba="0.75 0.55 0.3 1") if carried_box else ""
    belt = (
        '<body name="conveyor_belt"><joint name="belt_slide" type="slide" axis="0 1 0" damping="0"/>'
        f'<geom name="belt_geom" type="box" size="{BELT_HALF_WIDTH_M} {BELT_HALF_LENGTH_M} 0.005" pos="0 0 -0.005" '
        f'mass="5" rgba="0.12 0.12 0.13 1" friction="1.2 0.01 0.001" {OBJECT_COLLISION}/>{box}</body>'
    )
    body = f'<body name="conveyor" pos="{CONVEYOR_X_M} 0 {BELT_TOP_Z_M}">{frame}{belt}</body>'
    return Prop("conveyor", body)


def open_box_body(name: str, pos: tuple[float, float, float], rgba: str) -> str:
    """An open-top box whose body origin is the centre of its floor's top face."""
    hx, hy = BOX_INNER_HALF_M
    w, h = BOX_WALL_M, BOX_WALL_HEIGHT_M
    geoms = [
        ((hx + 2 * w, hy + 2 * w, w / 2), (0.0, 0.0, -w / 2)),
        ((w, hy + 2 * w, h / 2), (hx + w, 0.0, h / 2)),
        ((w, hy + 2 * w, h / 2), (-hx - w, 0.0, h / 2)),
        ((hx, w, h / 2), (0.0, hy + w, h / 2)),
        ((hx, w, h / 2), (0.0, -hy - w, h / 2)),
    ]
    xml = "".join(
        f'<geom type="box" size="{_fmt(size)}" pos="{_fmt(p)}" rgba="{rgba}" mass="0.05" friction="0.9 0.01 0.001" '
        f"{OBJECT_COLLISION}/>"
        for size, p in geoms
    )
    return f'<body name="{name}" pos="{_fmt(pos)}">{xml}</body>'


def static_box_prop() -> Prop:
    """The static box beside the conveyor (its pose is set per trial)."""
    return Prop("static_box", open_box_body("static_box", (0.3, 0.0, 0.001), "0.3 0.45 0.75 1"))


def ducky_prop() -> Prop:
    """A rubber ducky from primitives: body, head, beak; about 6 x 5 x 6.5 cm and 25 g."""
    body = (
        '<body name="ducky" pos="0.3 0 0.5"><freejoint name="ducky_free"/>'
        '<geom name="ducky_body" type="ellipsoid" size="0.03 0.024 0.021" pos="0 0 -0.012" mass="0.018" '
        f'rgba="0.98 0.85 0.1 1" friction="1.2 0.01 0.001" {OBJECT_COLLISION}/>'
        '<geom name="ducky_head" type="sphere" size="0.016" pos="0.016 0 0.017" mass="0.006" '
        f'rgba="0.98 0.85 0.1 1" friction="1.2 0.01 0.001" {OBJECT_COLLISION}/>'
        '<geom type="box" size="0.008 0.007 0.003" pos="0.034 0 0.015" mass="0.001" rgba="0.95 0.45 0.05 1" '
        f"{VISUAL_ONLY}/></body>"
    )
    return Prop("ducky", body)


def launcher_prop(y_m: float = 0.0) -> Prop:
    """A spring launcher on a stand, its muzzle at ``LAUNCHER_DISTANCE_M`` in front of the base (visual)."""
    muzzle = np.array([LAUNCHER_DISTANCE_M, y_m, LAUNCHER_MUZZLE_Z_M])
    body = (
        f'<body name="launcher" pos="{_fmt(muzzle)}">'
        f'<geom type="cylinder" size="0.03 0.1" pos="0.08 0 -0.04" quat="0.8 0 -0.6 0" rgba="0.2 0.2 0.25 1" '
        f"{VISUAL_ONLY}/>"
        f'<geom type="cylinder" size="0.015 {(LAUNCHER_MUZZLE_Z_M + 0.75) / 2}" '
        f'pos="0.12 0 {-(LAUNCHER_MUZZLE_Z_M + 0.75) / 2}" rgba="0.3 0.3 0.3 1" {VISUAL_ONLY}/></body>'
    )
    return Prop("launcher", body)


def ball_prop(name: str, radius_m: float, mass_kg: float, rgba: str, contact: str = "") -> Prop:
    """A free ball; ``contact`` adds solref/solimp/friction attributes (bounce of a ping-pong ball)."""
    body = (
        f'<body name="{name}" pos="0 0 1"><freejoint name="{name}_free"/>'
        f'<geom name="{name}_geom" type="sphere" size="{radius_m}" mass="{mass_kg}" rgba="{rgba}" '
        f"{contact or 'friction="1.0 0.005 0.0001"'} {OBJECT_COLLISION}/></body>"
    )
    return Prop(name, body)


@dataclass(frozen=True)
class BoxFrame:
    """Where an open box is: the centre of its floor's top face (world) and its heading."""

    floor_center: np.ndarray
    yaw: float = 0.0

    def contains(self, point: np.ndarray, margin_m: float = 0.0) -> bool:
        """True when ``point`` (an object's centre) is inside the box's walls and below the rim."""
        offset = np.asarray(point, float) - self.floor_center
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        local = np.array([c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1], offset[2]])
        hx, hy = BOX_INNER_HALF_M
        inside_walls = abs(local[0]) <= hx - margin_m and abs(local[1]) <= hy - margin_m
        return bool(inside_walls and -0.005 <= local[2] <= BOX_WALL_HEIGHT_M)


def _fmt(values: tuple[float, ...] | np.ndarray) -> str:
    return " ".join(f"{v:.6g}" for v in values)
