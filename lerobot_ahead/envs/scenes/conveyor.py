"""Conveyor + cup (`dyn_conveyor`).

Paper: Appendix B "Conveyor + cup": a conveyor belt transports a red cup across the workspace at a
randomized speed between 5 and 25 cm/s (the speed sweep goes to 40 cm/s); the robot must pick the
cup before it leaves the workspace. Randomized per episode: belt speed, the cup's spawn position
along the belt, belt height (plus belt distance from the robot and running direction).

The belt stands on a housing down to the table, so its side shows how high the belt is: with one
jittered camera and a floating belt a small CNN read the height from the cup's surroundings no better
than 1.3 cm, with the housing to 0.2 cm (docs/minivla.md, "Supports that show their height").
"""

from __future__ import annotations

import numpy as np

from lerobot_ahead.envs.scene import SceneSpec
from lerobot_ahead.envs.scenes.carried_cup import (
    CUP_XML,
    CarriedCupEpisode,
    CarriedCupScene,
    sample_cup_start,
    sample_profile,
)
from lerobot_ahead.sim.motion_profile import Regime
from lerobot_ahead.sim.scene_builder import OBJECT_COLLISION, VISUAL_ONLY, Prop, SceneBuilder

BELT_HALF_LENGTH_M = 3.0  # long enough for 40 cm/s over a 10 s episode without its end coming into view
BELT_HALF_THICKNESS_M = 0.005
BELT_HEIGHT_RANGE_M = (0.03, 0.10)  # belt top above the table
BELT_X_RANGE_M = (0.45, 0.60)
FRAME_DEPTH_M = 0.022  # the frame under the belt top
HOUSING_HALF_HEIGHT_M = 0.07  # reaches below the table top at every belt height


class ConveyorScene(CarriedCupScene):
    spec = SceneSpec(
        env_type="dyn_conveyor",
        gym_task="DynConveyor-v0",
        task_description="pick up the red cup from the conveyor belt",
        nominal_speed_cm_s=(5.0, 25.0),
        max_speed_cm_s=40.0,
        regimes=(Regime.CONSTANT, Regime.ACCELERATE, Regime.DECELERATE),
        episode_length=300,
    )
    carrier_joint = "belt_slide"
    track_body = "conveyor_track"
    support_geom_prefix = "conveyor_housing"

    def build(self, builder: SceneBuilder) -> None:
        frame = (
            f'<geom type="box" size="0.1 0.75 0.01" pos="0 0 -0.012" rgba="0.55 0.56 0.6 1" {VISUAL_ONLY}/>'
            f'<geom type="box" size="0.006 0.75 0.018" pos="0.094 0 -0.004" rgba="0.55 0.56 0.6 1" {VISUAL_ONLY}/>'
            f'<geom type="box" size="0.006 0.75 0.018" pos="-0.094 0 -0.004" rgba="0.55 0.56 0.6 1" {VISUAL_ONLY}/>'
            # the housing, from the frame down through the table top (which hides the rest): its visible side
            # shows the belt's height, which one camera sees no other way (docs/minivla.md, "Supports")
            f'<geom name="conveyor_housing" type="box" size="0.095 0.75 {HOUSING_HALF_HEIGHT_M}" '
            f'pos="0 0 {-FRAME_DEPTH_M - HOUSING_HALF_HEIGHT_M}" rgba="0.33 0.45 0.62 1" {VISUAL_ONLY}/>'
        )
        belt = (
            '<body name="conveyor_belt"><joint name="belt_slide" type="slide" axis="0 1 0" damping="0"/>'
            f'<geom name="belt_geom" type="box" size="0.085 {BELT_HALF_LENGTH_M} {BELT_HALF_THICKNESS_M}" '
            f'pos="0 0 {-BELT_HALF_THICKNESS_M}" mass="5" rgba="0.12 0.12 0.13 1" friction="1.2 0.01 0.001" '
            f"{OBJECT_COLLISION}/></body>"
        )
        builder.add(Prop("conveyor", f'<body name="conveyor_track" pos="0.5 0 0.05">{frame}{belt}</body>'))
        builder.add(Prop("cup", CUP_XML))

    def sample_episode(self, rng: np.random.Generator, speed_m_s: float, regime: Regime) -> CarriedCupEpisode:
        direction = float(rng.choice([-1.0, 1.0]))
        height = float(rng.uniform(*BELT_HEIGHT_RANGE_M))
        return CarriedCupEpisode(
            track_position=np.array([rng.uniform(*BELT_X_RANGE_M), 0.0, height]),
            track_yaw=0.0,
            direction=direction,
            cup_start_s=sample_cup_start(rng, direction, speed_m_s, static_half_range=0.25),
            cup_lateral_m=float(rng.uniform(-0.02, 0.02)),
            profile=sample_profile(rng, speed_m_s, regime),
        )

    def support_height(self) -> float:
        assert self.episode is not None
        return float(self.episode.track_position[2])

    def carrier_offset_at_start(self) -> float:
        assert self.episode is not None
        return -self.episode.direction * 2.0  # the belt runs 4 m before its far end reaches the workspace
