"""``xarm_rolling_ball``: stop a ball rolling across the table before it falls off the edge.

Paper: Section 5 "Physical platform" task (iv) and "Success Criteria / Physical tasks": "the
rolling-ball task requires the gripper to stop the ball before it falls off the table edge". The
bare gripper is used (Appendix B "Gripper attachments").

The ball is released on one side of the table and rolls across the front of the robot towards the
opposite edge (``TABLE_EDGE_Y_M``) at 10-30 cm/s, the simulated benchmark's rolling-ball range (the
paper gives no speed for the lab ball), heading within +-10 deg of the table's y axis.

Success: after the gripper's first contact with the ball, the ball comes to rest (speed below
``STOP_SPEED_M_S``) while it is still on the table, held or blocked. Failure: its centre passes a
table edge, or it drops below the table top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_ahead.envs.xarm_tasks.props import ROLLING_BALL_MASS_KG, ROLLING_BALL_RADIUS_M, ball_prop
from lerobot_ahead.envs.xarm_tasks.task import Attachment, XArmTask, XArmTaskSpec, free_joint_addresses
from lerobot_ahead.sim.scene_builder import SceneBuilder

TABLE_EDGE_Y_M = 0.9  # the scene's table spans |y| <= 0.9 and -0.3 <= x <= 1.2 (SceneBuilder)
TABLE_X_RANGE_M = (-0.3, 1.2)
STOP_SPEED_M_S = 0.03
HEADING_JITTER_RAD = math.radians(10.0)


@dataclass(frozen=True)
class RollingBallTrial:
    speed_m_s: float
    start: np.ndarray  # (3,) ball centre
    heading: float  # roll direction in the world xy plane [rad]


class RollingBallTask(XArmTask):
    spec = XArmTaskSpec(
        env_type="xarm_rolling_ball",
        gym_task="XArmRollingBall-v0",
        task_description="stop the rolling ball before it falls off the table",
        attachment=Attachment.GRIPPER,
        episode_length=450,
        speed_range_cm_s=(10.0, 30.0),
    )

    def build_props(self, builder: SceneBuilder) -> None:
        builder.add(ball_prop("ball", ROLLING_BALL_RADIUS_M, ROLLING_BALL_MASS_KG, "0.95 0.5 0.05 1"))

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        self._ball = model.body("ball").id
        self._ball_qpos, self._ball_dof = free_joint_addresses(model, "ball_free")
        self.first_contact_s: float | None = None

    def target_body(self) -> int:
        return self._ball

    def sample_trial(self, rng: np.random.Generator, speed_cm_s: float | None) -> RollingBallTrial:
        speed = self.draw_speed(rng, speed_cm_s)
        direction = float(rng.choice([-1.0, 1.0]))
        start = np.array([rng.uniform(0.35, 0.55), -direction * rng.uniform(0.3, 0.4), ROLLING_BALL_RADIUS_M])
        heading = direction * math.pi / 2 + float(rng.uniform(-HEADING_JITTER_RAD, HEADING_JITTER_RAD))
        return RollingBallTrial(speed, start, heading)

    def place(self, model: mujoco.MjModel, data: mujoco.MjData, trial: RollingBallTrial) -> None:
        self.first_contact_s = None
        velocity = trial.speed_m_s * np.array([math.cos(trial.heading), math.sin(trial.heading), 0.0])
        data.qpos[self._ball_qpos : self._ball_qpos + 3] = trial.start
        data.qpos[self._ball_qpos + 3 : self._ball_qpos + 7] = [1.0, 0.0, 0.0, 0.0]
        data.qvel[self._ball_dof : self._ball_dof + 3] = velocity
        data.qvel[self._ball_dof + 3 : self._ball_dof + 6] = np.cross([0.0, 0.0, 1.0], velocity) / ROLLING_BALL_RADIUS_M

    def on_substep(self, data: mujoco.MjData, t: float) -> None:
        if self.first_contact_s is None and self.touched_by_gripper(data, self._ball):
            self.first_contact_s = t

    def ball_speed(self, data: mujoco.MjData) -> float:
        return float(np.linalg.norm(data.qvel[self._ball_dof : self._ball_dof + 3]))

    def off_table(self, data: mujoco.MjData) -> bool:
        x, y, z = data.xpos[self._ball]
        outside = abs(y) > TABLE_EDGE_Y_M or not TABLE_X_RANGE_M[0] <= x <= TABLE_X_RANGE_M[1]
        return bool(outside or z < 0.0)

    def update(self, data: mujoco.MjData, t: float, dt: float) -> None:
        if self.off_table(data):
            self.fail("the ball fell off the table edge")
        elif self.first_contact_s is not None and self.ball_speed(data) < STOP_SPEED_M_S:
            self.succeed("the gripper stopped the ball on the table")
