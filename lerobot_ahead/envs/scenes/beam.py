"""Beam + cup (`dyn_beam`).

Paper: Appendix B "Beam + cup": a red cup slides along a horizontal beam at a randomized speed
between 5 and 20 cm/s; the robot must grasp it from above. Randomized per episode, as Appendix B lists:
beam orientation (yaw within +-30 degrees of the robot's lateral axis), beam position on the table, the
cup's starting position. The beam's height is fixed (10 cm): Appendix B randomizes the conveyor's belt
height but not the beam's. (Until 2026-12-23 the beam's top was also drawn from 6-14 cm; the embedded VLA
read that height about 1 cm off from one camera and missed grasps on it: docs/minivla.md, "The shipped
checkpoint".) The cup rides a thin carriage that slides along the top of the beam. The beam
stands on posts down to the table.
"""

from __future__ import annotations

import math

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

BEAM_HALF_LENGTH_M = 0.6
BEAM_TOP_M = 0.10  # the middle of the 6-14 cm range drawn until 2026-12-23
BEAM_YAW_RANGE_RAD = (-math.radians(30), math.radians(30))
CARRIAGE_HALF_THICKNESS_M = 0.004
POSTS = 9  # 14 cm apart: one within 7 cm of the cup wherever it is
POST_HALF_HEIGHT_M = 0.09  # reaches below the table top


class BeamScene(CarriedCupScene):
    spec = SceneSpec(
        env_type="dyn_beam",
        gym_task="DynBeam-v0",
        task_description="grasp the red cup sliding along the beam",
        nominal_speed_cm_s=(5.0, 20.0),
        max_speed_cm_s=30.0,
        regimes=(Regime.CONSTANT, Regime.ACCELERATE, Regime.DECELERATE),
        episode_length=300,
    )
    carrier_joint = "carriage_slide"
    track_body = "beam_track"
    support_geom_prefix = "beam_post_"

    def build(self, builder: SceneBuilder) -> None:
        # The track origin is the top surface of the carriage; the beam hangs below it.
        beam = (
            f'<geom name="beam_geom" type="box" size="0.018 {BEAM_HALF_LENGTH_M} 0.015" '
            f'pos="0 0 {-2 * CARRIAGE_HALF_THICKNESS_M - 0.015}" rgba="0.62 0.64 0.68 1" {VISUAL_ONLY}/>'
        )
        # posts from the beam down through the table top (which hides the rest)
        post_z = -2 * CARRIAGE_HALF_THICKNESS_M - 0.03 - POST_HALF_HEIGHT_M
        beam += "".join(
            f'<geom name="beam_post_{i}" type="box" size="0.007 0.007 {POST_HALF_HEIGHT_M}" '
            f'pos="0 {y:.3f} {post_z}" rgba="0.33 0.45 0.62 1" {VISUAL_ONLY}/>'
            for i, y in enumerate(np.linspace(-BEAM_HALF_LENGTH_M + 0.03, BEAM_HALF_LENGTH_M - 0.03, POSTS))
        )
        carriage = (
            '<body name="beam_carriage"><joint name="carriage_slide" type="slide" axis="0 1 0" damping="0"/>'
            f'<geom name="carriage_geom" type="box" size="0.04 0.04 {CARRIAGE_HALF_THICKNESS_M}" '
            f'pos="0 0 {-CARRIAGE_HALF_THICKNESS_M}" mass="1" rgba="0.2 0.25 0.55 1" friction="1.2 0.01 0.001" '
            f"{OBJECT_COLLISION}/></body>"
        )
        builder.add(Prop("beam", f'<body name="beam_track" pos="0.5 0 0.1">{beam}{carriage}</body>'))
        builder.add(Prop("cup", CUP_XML))

    def sample_episode(self, rng: np.random.Generator, speed_m_s: float, regime: Regime) -> CarriedCupEpisode:
        direction = float(rng.choice([-1.0, 1.0]))
        position = np.array([rng.uniform(0.45, 0.58), rng.uniform(-0.04, 0.04), BEAM_TOP_M])
        return CarriedCupEpisode(
            track_position=position,
            track_yaw=float(rng.uniform(*BEAM_YAW_RANGE_RAD)),
            direction=direction,
            cup_start_s=sample_cup_start(rng, direction, speed_m_s, static_half_range=0.22),
            cup_lateral_m=0.0,
            profile=sample_profile(rng, speed_m_s, regime),
        )

    def carrier_offset_at_start(self) -> float:
        """The carriage starts under the cup."""
        assert self.episode is not None
        return self.episode.cup_start_s

    def support_height(self) -> float:
        assert self.episode is not None
        return float(self.episode.track_position[2])
