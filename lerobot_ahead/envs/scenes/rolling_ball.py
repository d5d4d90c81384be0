"""Rolling ball (`dyn_rolling_ball`).

Paper: Appendix B "Rolling ball": a ball rolls across the table at a constant horizontal velocity
between 10 and 30 cm/s and the robot must stop it; in the acceleration regime it rolls down an
incline whose slope is randomized between 5 and 15 degrees. The ball rolls on a board lying on the
table (flat for the constant regime, tilted about its downhill end for the incline), so the
slope changes nothing else in the scene. Randomized per episode: the path's distance from the robot,
its heading (lateral +-15 degrees), the ball's start and speed, the slope.

Success (Appendix B "Rolling ball"): the ball's speed drops after its first contact with the gripper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_ahead.envs.scene import DynamicScene, SceneSpec, StopBallSuccess
from lerobot_ahead.sim.motion_profile import Regime
from lerobot_ahead.sim.scene_builder import OBJECT_COLLISION, Prop, SceneBuilder

BALL_RADIUS_M = 0.032
BOARD_HALF_LENGTH_M = 0.6
BOARD_HALF_THICKNESS_M = 0.005
BOARD_LIFT_M = 0.004  # the board's surface sits this far above the table (no coplanar faces to flicker)
SLOPE_RANGE_RAD = (math.radians(5), math.radians(15))
HEADING_JITTER_RAD = math.radians(15)
GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class RollingBallEpisode:
    board_center: np.ndarray  # (3,) the board's centre on its surface plane, before tilting
    heading: float  # roll direction in the world xy plane [rad]
    slope_rad: float  # 0 for the constant regime
    start_s: float  # ball start along the roll direction, relative to the board centre [m]
    speed_m_s: float


class RollingBallScene(DynamicScene):
    spec = SceneSpec(
        env_type="dyn_rolling_ball",
        gym_task="DynRollingBall-v0",
        task_description="stop the rolling ball",
        nominal_speed_cm_s=(10.0, 30.0),
        max_speed_cm_s=40.0,
        regimes=(Regime.CONSTANT, Regime.ACCELERATE),
        episode_length=150,
    )

    def build(self, builder: SceneBuilder) -> None:
        board = (
            '<body name="roll_board" pos="0.5 0 0">'
            f'<geom name="board_geom" type="box" size="0.16 {BOARD_HALF_LENGTH_M} {BOARD_HALF_THICKNESS_M}" '
            f'pos="0 0 {-BOARD_HALF_THICKNESS_M}" rgba="0.35 0.5 0.62 1" friction="1.0 0.005 0.0001" '
            f"{OBJECT_COLLISION}/></body>"
        )
        ball = (
            '<body name="ball" pos="0.5 0 0.5"><freejoint name="ball_free"/>'
            f'<geom name="ball_geom" type="sphere" size="{BALL_RADIUS_M}" mass="0.06" rgba="0.95 0.55 0.05 1" '
            f'friction="1.0 0.005 0.0001" {OBJECT_COLLISION}/></body>'
        )
        builder.add(Prop("roll_board", board, contact_xml='<exclude body1="roll_board" body2="world"/>'))
        builder.add(Prop("ball", ball))

    def bind(self, model: mujoco.MjModel) -> None:
        self._board = model.body("roll_board").id
        self._ball = model.body("ball").id
        joint = model.joint("ball_free")
        self._ball_qpos, self._ball_dof = joint.qposadr[0], joint.dofadr[0]
        self.episode: RollingBallEpisode | None = None

    def sample_episode(self, rng: np.random.Generator, speed_m_s: float, regime: Regime) -> RollingBallEpisode:
        heading = float(rng.uniform(-HEADING_JITTER_RAD, HEADING_JITTER_RAD)) + float(rng.choice([0.5, -0.5])) * math.pi
        slope = float(rng.uniform(*SLOPE_RANGE_RAD)) if regime is Regime.ACCELERATE else 0.0
        start = float(rng.uniform(-0.45, -0.35)) if speed_m_s > 0 else float(rng.uniform(-0.2, 0.2))
        center = np.array([rng.uniform(0.45, 0.6), rng.uniform(-0.04, 0.04), BOARD_LIFT_M])
        return RollingBallEpisode(center, heading, slope, start, speed_m_s)

    # ---------------------------------------------------------------------------- board geometry
    def roll_direction(self) -> np.ndarray:
        """Unit vector down the board along the roll direction (has a -z part on the incline)."""
        assert self.episode is not None
        e = self.episode
        return np.array(
            [
                math.cos(e.heading) * math.cos(e.slope_rad),
                math.sin(e.heading) * math.cos(e.slope_rad),
                -math.sin(e.slope_rad),
            ]
        )

    def board_normal(self) -> np.ndarray:
        assert self.episode is not None
        e = self.episode
        return np.array(
            [
                math.cos(e.heading) * math.sin(e.slope_rad),
                math.sin(e.heading) * math.sin(e.slope_rad),
                math.cos(e.slope_rad),
            ]
        )

    def board_point(self, s: float) -> np.ndarray:
        """Point on the board surface at distance ``s`` along the roll direction from the centre.

        The tilted board pivots about its downhill end, which stays at the table.
        """
        assert self.episode is not None
        e = self.episode
        downhill_end = e.board_center + np.array([math.cos(e.heading), math.sin(e.heading), 0.0]) * BOARD_HALF_LENGTH_M
        return downhill_end + self.roll_direction() * (s - BOARD_HALF_LENGTH_M)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, params: RollingBallEpisode) -> None:
        self.episode = params
        # Board frame: local +y along the roll direction, local +z the board normal.
        y_axis, z_axis = self.roll_direction(), self.board_normal()
        rotation = np.stack([np.cross(y_axis, z_axis), y_axis, z_axis], axis=1)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rotation.flatten())
        model.body_pos[self._board] = self.board_point(0.0)
        model.body_quat[self._board] = quat
        velocity = self.roll_direction() * params.speed_m_s
        data.qpos[self._ball_qpos : self._ball_qpos + 3] = self.board_point(params.start_s) + z_axis * BALL_RADIUS_M
        data.qpos[self._ball_qpos + 3 : self._ball_qpos + 7] = [1.0, 0.0, 0.0, 0.0]
        data.qvel[self._ball_dof : self._ball_dof + 3] = velocity
        data.qvel[self._ball_dof + 3 : self._ball_dof + 6] = np.cross(z_axis, velocity) / BALL_RADIUS_M  # rolling

    def rolling_acceleration(self) -> float:
        """A solid sphere rolling without slipping: a = 5/7 g sin(slope)."""
        assert self.episode is not None
        return 5.0 / 7.0 * GRAVITY_M_S2 * math.sin(self.episode.slope_rad)

    # -------------------------------------------------------------------------------- privileged
    def target_body(self) -> int:
        return self._ball

    def predict_object_position(self, time_s: float) -> np.ndarray:
        assert self.episode is not None
        e = self.episode
        t = max(time_s, 0.0)
        s = e.start_s + e.speed_m_s * t + 0.5 * self.rolling_acceleration() * t * t
        return self.board_point(s) + self.board_normal() * BALL_RADIUS_M

    def motion_direction(self) -> np.ndarray:
        assert self.episode is not None
        return np.array([math.cos(self.episode.heading), math.sin(self.episode.heading), 0.0])

    def out_of_workspace(self, data: mujoco.MjData) -> bool:
        assert self.episode is not None
        ball = data.xpos[self._ball]
        along = float(np.dot(ball - self.board_point(0.0), self.motion_direction()))
        return abs(along) > BOARD_HALF_LENGTH_M * math.cos(self.episode.slope_rad) or ball[2] < -0.05

    def new_success_tracker(self, model: mujoco.MjModel) -> StopBallSuccess:
        return StopBallSuccess(model, self._ball, self._ball_dof)
