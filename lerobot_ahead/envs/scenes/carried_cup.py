"""Shared layer of the three pick scenes: a red cup carried along a straight line by a driven body.

Paper: Appendix B "Constant-velocity scenarios" (conveyor + cup, beam + cup, pole push + cup) and
"Acceleration / deceleration scenarios". The carrier (belt, beam carriage, pusher pole) sits on a
slide joint inside a static *track* body whose pose is randomized per episode; the carrier is
driven kinematically (its slide position and velocity are set from the
:class:`~lerobot_ahead.sim.motion_profile.SpeedProfile` every physics substep), so contact with the
cup or the gripper never slows it, like a motorised belt. The cup itself is a free body moved by
friction or by the pusher's contact, so it can be grasped and lifted off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_ahead.envs.scene import DynamicScene, PickAndHoldSuccess
from lerobot_ahead.sim.motion_profile import Regime, SpeedProfile
from lerobot_ahead.sim.scene_builder import OBJECT_COLLISION

CUP_RADIUS_M = 0.027
CUP_HALF_HEIGHT_M = 0.045
CUP_XML = (
    '<body name="cup" pos="0.5 0 0.5"><freejoint name="cup_free"/>'
    f'<geom name="cup_geom" type="cylinder" size="{CUP_RADIUS_M} {CUP_HALF_HEIGHT_M}" mass="0.15" '
    f'rgba="0.85 0.08 0.08 1" friction="0.5 0.01 0.001" {OBJECT_COLLISION}/>'
    '<geom type="cylinder" size="0.023 0.002" pos="0 0 0.0445" rgba="0.45 0.02 0.02 1" '
    'contype="0" conaffinity="0" mass="0.001"/></body>'
)
ACCELERATION_RANGE_M_S2 = (0.02, 0.05)
UPSTREAM_START_M = (0.3, 0.45)  # distance of a moving cup's spawn before the workspace centre
WORKSPACE_HALF_LENGTH_M = 0.55  # the cup leaving |s| > this along the track ends the episode


@dataclass(frozen=True)
class CarriedCupEpisode:
    """One episode: the track's pose, the cup's start on it, and the carrier's speed profile."""

    track_position: np.ndarray  # (3,) world position of the track origin
    track_yaw: float  # heading of the track's local +y axis rotated from world +y [rad]
    direction: float  # +1 or -1 along the track's local y
    cup_start_s: float  # cup position along the track's local y [m]
    cup_lateral_m: float  # cup offset across the track [m]
    profile: SpeedProfile


def sample_profile(rng: np.random.Generator, speed_m_s: float, regime: Regime) -> SpeedProfile:
    acceleration = 0.0 if regime is Regime.CONSTANT else float(rng.uniform(*ACCELERATION_RANGE_M_S2))
    return SpeedProfile(speed_m_s, regime, acceleration)


def sample_cup_start(rng: np.random.Generator, direction: float, speed_m_s: float, static_half_range: float) -> float:
    """Moving cups spawn upstream so they cross the workspace; static cups anywhere reachable."""
    if speed_m_s == 0.0:
        return float(rng.uniform(-static_half_range, static_half_range))
    return float(-direction * rng.uniform(*UPSTREAM_START_M))


class CarriedCupScene(DynamicScene):
    """Base of conveyor, beam and pole push. Subclasses add the carrier geometry and sampling."""

    carrier_joint = ""  # name of the carrier's slide joint (set by subclasses)
    track_body = ""
    cup_rides_on_top = True  # False for the pusher, which pushes the cup from behind
    # name prefix of the visual geoms that stand the support on the table (conveyor, beam; none: "")
    support_geom_prefix = ""

    def bind(self, model: mujoco.MjModel) -> None:
        self.model = model
        self._cup = model.body("cup").id
        self._cup_qpos = model.joint("cup_free").qposadr[0]
        self._track = model.body(self.track_body).id
        joint = model.joint(self.carrier_joint)
        self._carrier_qpos, self._carrier_dof = joint.qposadr[0], joint.dofadr[0]
        self.episode: CarriedCupEpisode | None = None

    # ------------------------------------------------------------------------- geometry helpers
    def track_axis(self) -> np.ndarray:
        """World unit vector of the track's local +y axis."""
        assert self.episode is not None
        yaw = self.episode.track_yaw
        return np.array([-math.sin(yaw), math.cos(yaw), 0.0])

    def track_normal(self) -> np.ndarray:
        """World unit vector of the track's local +x axis (across the track)."""
        assert self.episode is not None
        yaw = self.episode.track_yaw
        return np.array([math.cos(yaw), math.sin(yaw), 0.0])

    def cup_rest_height(self) -> float:
        """Height of the cup's centre at rest on its support."""
        return self.support_height() + CUP_HALF_HEIGHT_M

    def support_geoms(self, model: mujoco.MjModel) -> list[int]:
        """Ids of the visual geoms whose visible length shows the support's height (none for the pusher)."""
        if not self.support_geom_prefix:
            return []
        return [g for g in range(model.ngeom) if (model.geom(g).name or "").startswith(self.support_geom_prefix)]

    def support_height(self) -> float:
        raise NotImplementedError

    def carrier_offset_at_start(self) -> float:
        """Slide position of the carrier at t = 0 (subclasses shift long belts to keep them in view)."""
        return 0.0

    # ------------------------------------------------------------------------------ episode flow
    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, params: CarriedCupEpisode) -> None:
        self.episode = params
        model.body_pos[self._track] = params.track_position
        model.body_quat[self._track] = [
            math.cos(params.track_yaw / 2),
            0.0,
            0.0,
            math.sin(params.track_yaw / 2),
        ]
        data.qpos[self._carrier_qpos] = self.carrier_offset_at_start()
        start = self.cup_start_position()
        data.qpos[self._cup_qpos : self._cup_qpos + 3] = start
        data.qpos[self._cup_qpos + 3 : self._cup_qpos + 7] = [1.0, 0.0, 0.0, 0.0]

    def cup_start_position(self) -> np.ndarray:
        assert self.episode is not None
        e = self.episode
        on_track = e.track_position + self.track_axis() * e.cup_start_s + self.track_normal() * e.cup_lateral_m
        return np.array([on_track[0], on_track[1], self.cup_rest_height()])

    def drive(self, data: mujoco.MjData, time_s: float) -> None:
        assert self.episode is not None
        e = self.episode
        data.qpos[self._carrier_qpos] = self.carrier_offset_at_start() + e.direction * e.profile.distance(time_s)
        data.qvel[self._carrier_dof] = e.direction * e.profile.speed(time_s)

    # -------------------------------------------------------------------------------- privileged
    def target_body(self) -> int:
        return self._cup

    def predict_object_position(self, time_s: float) -> np.ndarray:
        assert self.episode is not None
        e = self.episode
        return self.cup_start_position() + self.track_axis() * e.direction * e.profile.distance(time_s)

    def motion_direction(self) -> np.ndarray:
        assert self.episode is not None
        return self.track_axis() * self.episode.direction

    def out_of_workspace(self, data: mujoco.MjData) -> bool:
        assert self.episode is not None
        cup = data.xpos[self._cup]
        along = float(np.dot(cup - self.episode.track_position, self.track_axis()))
        fell = cup[2] < self.support_height() - 0.03
        carried_off = abs(along) > WORKSPACE_HALF_LENGTH_M and cup[2] < self.cup_rest_height() + 0.05
        return carried_off or fell  # a cup the robot has lifted may leave the track's span

    def new_success_tracker(self, model: mujoco.MjModel) -> PickAndHoldSuccess:
        return PickAndHoldSuccess(model, self._cup, self.support_height(), CUP_HALF_HEIGHT_M)
