"""The two launcher tasks: hit the projectile away with a paddle, catch it in a soft net.

Paper: Section 5 "Physical platform" tasks (iii) and (v), Appendix B "Projectile launcher" (a
spring-loaded launcher 2 m from the robot base firing soft foam balls, "launch angle and velocity
manually varied between trials"), "Gripper attachments" and "Success Criteria / Physical tasks":

- ``xarm_paddle_projectile``: "deflecting the projectile so that it travels away from the robot".
  Success: after the ball's first contact with the paddle (or any part of the gripper), its
  horizontal velocity points away from the robot base at more than ``AWAY_SPEED_M_S`` within
  ``JUDGE_WINDOW_S``. Failure: it lands or passes the robot untouched, or is not sent away in time.
- ``xarm_ballistic_catch``: "the ball to remain inside the net after first contact, without
  bouncing out". Success: from its first contact with the net the ball is inside the net within
  ``ENTRY_GRACE_S`` and stays inside for ``HOLD_S``. Failure: it bounces out, or is never caught.

A trial draws where the ball crosses the plane ``x = CROSSING_X_M`` in front of the robot (to the
left or right of the ready pose, so a robot that does not move misses) and the flight time to it;
the launch velocity follows from ballistics, and the launch angle and speed it implies are what
the lab operator varied by hand. Air drag is not modelled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_ahead.envs.xarm_tasks.props import (
    FOAM_BALL_MASS_KG,
    FOAM_BALL_RADIUS_M,
    LAUNCHER_DISTANCE_M,
    LAUNCHER_MUZZLE_Z_M,
    PING_PONG_MASS_KG,
    PING_PONG_RADIUS_M,
    ball_prop,
    launcher_prop,
)
from lerobot_ahead.envs.xarm_tasks.task import Attachment, XArmTask, XArmTaskSpec, free_joint_addresses
from lerobot_ahead.sim.scene_builder import Prop, SceneBuilder
from lerobot_ahead.sim.xarm7 import NET_BODY, NET_DEPTH_M, NET_RIM_RADIUS_M

GRAVITY = np.array([0.0, 0.0, -9.81])
CROSSING_X_M = 0.45
CROSSING_Y_M = (0.1, 0.28)  # |y| of the crossing point, either side of the ready pose
CROSSING_Z_M = (0.15, 0.35)
FLIGHT_TIME_S = (0.45, 0.65)  # launcher to crossing plane
LAUNCH_DELAY_S = (0.5, 1.0)  # the ball sits in the launcher this long after the trial starts
AWAY_SPEED_M_S = 0.2
JUDGE_WINDOW_S = 1.0
ENTRY_GRACE_S = 0.15
HOLD_S = 1.0


@dataclass(frozen=True)
class LaunchTrial:
    muzzle: np.ndarray  # (3,)
    velocity: np.ndarray  # (3,) launch velocity
    launch_time_s: float
    crossing: np.ndarray  # (3,) where the ball crosses x = CROSSING_X_M (privileged)

    @property
    def launch_speed_m_s(self) -> float:
        return float(np.linalg.norm(self.velocity))

    @property
    def launch_angle_deg(self) -> float:
        return math.degrees(math.atan2(self.velocity[2], float(np.linalg.norm(self.velocity[:2]))))


def launch_velocity(muzzle: np.ndarray, crossing: np.ndarray, flight_time_s: float) -> np.ndarray:
    """Velocity at ``muzzle`` that puts a drag-free ball at ``crossing`` after ``flight_time_s``."""
    return (crossing - muzzle) / flight_time_s - 0.5 * GRAVITY * flight_time_s


class _LauncherTask(XArmTask):
    ball_radius_m = 0.0

    def build_props(self, builder: SceneBuilder) -> None:
        builder.add(launcher_prop())
        builder.add(self.ball())

    def ball(self) -> Prop:
        raise NotImplementedError

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        self._ball = model.body("ball").id
        self._ball_qpos, self._ball_dof = free_joint_addresses(model, "ball_free")
        self.first_contact_s: float | None = None
        self._launched = False

    def target_body(self) -> int:
        return self._ball

    def sample_trial(self, rng: np.random.Generator, speed_cm_s: float | None) -> LaunchTrial:
        del speed_cm_s  # the launcher has no speed setting; validated by the spec
        muzzle = np.array([LAUNCHER_DISTANCE_M, 0.0, LAUNCHER_MUZZLE_Z_M])
        side = float(rng.choice([-1.0, 1.0]))
        crossing = np.array([CROSSING_X_M, side * rng.uniform(*CROSSING_Y_M), rng.uniform(*CROSSING_Z_M)])
        velocity = launch_velocity(muzzle, crossing, float(rng.uniform(*FLIGHT_TIME_S)))
        return LaunchTrial(muzzle, velocity, float(rng.uniform(*LAUNCH_DELAY_S)), crossing)

    def place(self, model: mujoco.MjModel, data: mujoco.MjData, trial: LaunchTrial) -> None:
        self.first_contact_s, self._launched = None, False
        self._hold_in_launcher(data)

    def _hold_in_launcher(self, data: mujoco.MjData) -> None:
        data.qpos[self._ball_qpos : self._ball_qpos + 3] = self.trial.muzzle
        data.qpos[self._ball_qpos + 3 : self._ball_qpos + 7] = [1.0, 0.0, 0.0, 0.0]
        data.qvel[self._ball_dof : self._ball_dof + 6] = 0.0

    def drive(self, data: mujoco.MjData, t: float) -> None:
        if t < self.trial.launch_time_s:
            self._hold_in_launcher(data)
        elif not self._launched:
            data.qvel[self._ball_dof : self._ball_dof + 3] = self.trial.velocity
            self._launched = True

    def on_substep(self, data: mujoco.MjData, t: float) -> None:
        if self.first_contact_s is None and self._launched and self.touched_by_gripper(data, self._ball):
            self.first_contact_s = t

    def ball_velocity(self, data: mujoco.MjData) -> np.ndarray:
        return data.qvel[self._ball_dof : self._ball_dof + 3].copy()

    def missed(self, data: mujoco.MjData) -> str | None:
        """Why an untouched ball can no longer be played, else None."""
        x, _, z = data.xpos[self._ball]
        if z < self.ball_radius_m + 0.005:
            return "the ball landed without touching the robot"
        if x < -0.1:
            return "the ball passed the robot untouched"
        return None


class PaddleProjectileTask(_LauncherTask):
    spec = XArmTaskSpec(
        env_type="xarm_paddle_projectile",
        gym_task="XArmPaddleProjectile-v0",
        task_description="hit the flying ball away with the paddle",
        attachment=Attachment.PADDLE,
        episode_length=120,
    )
    ball_radius_m = PING_PONG_RADIUS_M

    def ball(self) -> Prop:
        bounce = 'solref="0.004 0.1" friction="0.6 0.005 0.0001"'
        return ball_prop("ball", PING_PONG_RADIUS_M, PING_PONG_MASS_KG, "0.98 0.6 0.1 1", contact=bounce)

    def away_speed(self, data: mujoco.MjData) -> float:
        """Horizontal speed of the ball away from the robot base (negative: towards it)."""
        position = data.xpos[self._ball][:2]
        radial = position / max(float(np.linalg.norm(position)), 1e-9)
        return float(self.ball_velocity(data)[:2] @ radial)

    def update(self, data: mujoco.MjData, t: float, dt: float) -> None:
        if self.first_contact_s is None:
            why = self.missed(data) if self._launched else None
            if why:
                self.fail(why)
        elif self.away_speed(data) > AWAY_SPEED_M_S:
            self.succeed("the paddle sent the ball away from the robot")
        elif t - self.first_contact_s > JUDGE_WINDOW_S:
            self.fail("the ball was touched but not sent away from the robot")


class BallisticCatchTask(_LauncherTask):
    spec = XArmTaskSpec(
        env_type="xarm_ballistic_catch",
        gym_task="XArmBallisticCatch-v0",
        task_description="catch the flying ball with the net",
        attachment=Attachment.NET,
        episode_length=120,
    )
    ball_radius_m = FOAM_BALL_RADIUS_M

    def ball(self) -> Prop:
        foam = 'solref="0.01 1" friction="1.2 0.02 0.005"'
        return ball_prop("ball", FOAM_BALL_RADIUS_M, FOAM_BALL_MASS_KG, "0.9 0.2 0.6 1", contact=foam)

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        self._net = model.body(NET_BODY).id
        self._inside_since: float | None = None

    def place(self, model: mujoco.MjModel, data: mujoco.MjData, trial: LaunchTrial) -> None:
        super().place(model, data, trial)
        self._inside_since = None

    def in_net(self, data: mujoco.MjData) -> bool:
        """The ball's centre is within the rim's cylinder, between the mouth plane and the bottom."""
        local = data.xmat[self._net].reshape(3, 3).T @ (data.xpos[self._ball] - data.xpos[self._net])
        radial = float(np.linalg.norm(local[:2]))
        return bool(radial <= NET_RIM_RADIUS_M and -NET_DEPTH_M - 0.01 <= local[2] <= 0.0)

    def update(self, data: mujoco.MjData, t: float, dt: float) -> None:
        if self.first_contact_s is None:
            why = self.missed(data) if self._launched else None
            if why:
                self.fail(why)
            return
        if self.in_net(data):
            self._inside_since = t if self._inside_since is None else self._inside_since
            if t - self._inside_since >= HOLD_S - 1e-9:
                self.succeed("the ball stayed in the net after first contact")
        elif self._inside_since is not None:
            self.fail("the ball bounced out of the net")
        elif t - self.first_contact_s > ENTRY_GRACE_S:
            self.fail("the ball touched the gripper but never entered the net")
