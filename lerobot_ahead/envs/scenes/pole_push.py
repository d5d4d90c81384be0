"""Pole push + cup (`dyn_pole_push`).

Paper: Appendix B "Pole push + cup": a pole pushes a cup laterally across the workspace at a
randomized speed between 8 and 22 cm/s; the robot must intercept the cup. Randomized per episode:
push direction (lateral, +-25 degrees) and starting offset. The acceleration regime is "frictional
deceleration": the pusher slows at a constant rate, as a cup sliding under friction would.
The pusher is a low horizontal pole ending in a flat plate (3.6 cm tall), so the gripper's fingers
close on the cup above it.
"""

from __future__ import annotations

import math

import numpy as np

from lerobot_ahead.envs.scene import SceneSpec
from lerobot_ahead.envs.scenes.carried_cup import (
    CUP_RADIUS_M,
    CUP_XML,
    CarriedCupEpisode,
    CarriedCupScene,
    sample_cup_start,
)
from lerobot_ahead.sim.motion_profile import Regime, SpeedProfile
from lerobot_ahead.sim.scene_builder import OBJECT_COLLISION, Prop, SceneBuilder

PLATE_HALF_THICKNESS_M = 0.006
POLE_HALF_LENGTH_M = 0.35
DECELERATION_RANGE_M_S2 = (0.02, 0.05)
PUSH_YAW_JITTER_RAD = math.radians(25)


class PolePushScene(CarriedCupScene):
    spec = SceneSpec(
        env_type="dyn_pole_push",
        gym_task="DynPolePush-v0",
        task_description="intercept the red cup pushed by the pole",
        nominal_speed_cm_s=(8.0, 22.0),
        max_speed_cm_s=30.0,
        regimes=(Regime.CONSTANT, Regime.DECELERATE),
        episode_length=300,
    )
    carrier_joint = "pusher_slide"
    track_body = "push_track"
    cup_rides_on_top = False

    def build(self, builder: SceneBuilder) -> None:
        # Pusher frame: local +y is the push direction; the plate's front face is at y = 0.
        pusher = (
            '<body name="pusher"><joint name="pusher_slide" type="slide" axis="0 1 0" damping="0"/>'
            f'<geom name="pusher_plate" type="box" size="0.05 {PLATE_HALF_THICKNESS_M} 0.016" '
            f'pos="0 {-PLATE_HALF_THICKNESS_M} 0.02" mass="1" rgba="0.25 0.45 0.3 1" friction="0.3 0.01 0.001" '
            f"{OBJECT_COLLISION}/>"
            f'<geom name="pusher_pole" type="capsule" size="0.01 {POLE_HALF_LENGTH_M}" '
            f'pos="0 {-2 * PLATE_HALF_THICKNESS_M - POLE_HALF_LENGTH_M} 0.013" quat="0.7071068 0.7071068 0 0" '
            f'mass="0.5" rgba="0.75 0.6 0.2 1" {OBJECT_COLLISION}/></body>'
        )
        builder.add(Prop("pole_push", f'<body name="push_track" pos="0.5 0 0">{pusher}</body>'))
        builder.add(Prop("cup", CUP_XML, contact_xml='<exclude body1="pusher" body2="world"/>'))

    def sample_episode(self, rng: np.random.Generator, speed_m_s: float, regime: Regime) -> CarriedCupEpisode:
        lateral_sign = float(rng.choice([-1.0, 1.0]))  # push toward +y or -y in the world
        yaw = float(rng.uniform(-PUSH_YAW_JITTER_RAD, PUSH_YAW_JITTER_RAD)) + (0.0 if lateral_sign > 0 else math.pi)
        deceleration = float(rng.uniform(*DECELERATION_RANGE_M_S2)) if regime is Regime.DECELERATE else 0.0
        return CarriedCupEpisode(
            track_position=np.array([rng.uniform(0.45, 0.58), rng.uniform(-0.04, 0.04), 0.0]),
            track_yaw=yaw,
            direction=1.0,
            cup_start_s=sample_cup_start(rng, 1.0, speed_m_s, static_half_range=0.22),
            cup_lateral_m=0.0,
            profile=SpeedProfile(speed_m_s, regime, deceleration),
        )

    def carrier_offset_at_start(self) -> float:
        """The plate's front face touches the cup's back at t = 0."""
        assert self.episode is not None
        return self.episode.cup_start_s - CUP_RADIUS_M - 0.001

    def support_height(self) -> float:
        return 0.0
