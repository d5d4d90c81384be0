"""End-effector controller: absolute (x, y, z, yaw) targets to Panda joint references.

Paper: Appendix B (30 Hz control of a Franka Panda). The action of every scene is an absolute
end-effector target in the robot base frame plus a gripper command; this module turns it into joint
position references the way a Panda's Cartesian motion generator does, so the arm cannot teleport:

1. Cartesian reference velocity ``v = clip(k_p (p_target - p_ref))``, capped by the end-effector
   speed limit and by ``sqrt(a_max d)`` so it can brake before the target, then rate-limited by the
   end-effector acceleration limit (a trapezoidal-like profile). Yaw gets the same treatment.
2. Differential IK with `mink` on a robot-only model: a frame task for the TCP (position, and the
   orientation "pointing down, rotated by yaw"), a light posture task that keeps the elbow near the
   ready pose (7-DoF redundancy), joint-velocity damping (heavy on the upper-arm roll, whose axis
   nearly lines up with the base's: the torque-limited arm cannot follow a solution that trades
   the two from step to step), the joint position limits and the datasheet velocity limits as QP
   constraints, and the datasheet acceleration limits as a QP bound on the change of joint velocity
   (clipping after the solve instead makes the joint motion disagree with the Cartesian profile
   and overshoot).
3. The joint references are integrated from the reference state (not from the measured state), and
   MuJoCo's joint servos track them.

The gripper command in [0, 1] (0 open, 1 closed) maps to a finger-width reference moving at the
Franka Hand's speed; the finger servos are force limited, so closing on an object squeezes it with
the hand's continuous force instead of penetrating it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from lerobot_ahead.sim.panda import JOINT_NAMES, PANDA_HOME_Q, TCP_SITE, PandaLimits
from lerobot_ahead.sim.scene_builder import SceneBuilder

UPPER_ARM_ROLL_DAMPING_FACTOR = 10.0  # joint 3's share of the damping cost (see EndEffectorController)
ROTATION_TCP_DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z axis pointing at the table, yaw = 0


def rotation_down_with_yaw(yaw: float) -> np.ndarray:
    """World rotation of a TCP pointing down with its x axis at heading ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ ROTATION_TCP_DOWN


def yaw_of_rotation(rotation: np.ndarray) -> float:
    """Heading of the TCP x axis in the world xy plane."""
    return math.atan2(rotation[1, 0], rotation[0, 0])


def wrap_angle(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _clip_norm(vector: np.ndarray, max_norm: float) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    return vector if norm <= max_norm or norm == 0.0 else vector * (max_norm / norm)


@dataclass
class ControllerGains:
    """Position gain of the Cartesian reference [1/s], yaw gain [1/s], posture and damping costs."""

    position_gain: float = 12.0
    yaw_gain: float = 10.0
    posture_cost: float = 1e-3
    damping_cost: float = 1e-2


class JointAccelerationLimit(mink.Limit):
    """QP bound on the change of joint velocity per step: |qd - qd_previous| <= qdd_max dt.

    mink ships position and velocity limits; this adds the Panda's datasheet acceleration limits
    as the same kind of linear inequality on the displacement ``dq = qd dt``.
    """

    def __init__(self, model: mujoco.MjModel, dof_indices: np.ndarray, qdd_max: np.ndarray) -> None:
        self._projection = np.eye(model.nv)[dof_indices]  # (7, nv)
        self._qdd_max = np.asarray(qdd_max, float)
        self.qd_previous = np.zeros(len(dof_indices))

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.Constraint:
        del configuration  # the bound does not depend on the configuration
        upper = (self.qd_previous + self._qdd_max * dt) * dt
        lower = (self.qd_previous - self._qdd_max * dt) * dt
        return mink.Constraint(G=np.vstack([self._projection, -self._projection]), h=np.hstack([upper, -lower]))


class EndEffectorController:
    """Rate-limited differential-IK controller for the Panda (see the module docstring)."""

    def __init__(self, limits: PandaLimits | None = None, gains: ControllerGains | None = None) -> None:
        self.limits = limits or PandaLimits()
        self.gains = gains or ControllerGains()
        self._model = SceneBuilder(limits=self.limits).build()  # robot-only: nq = 7 arm + 2 fingers
        self._arm_qpos_adr = np.array([self._model.joint(n).qposadr[0] for n in JOINT_NAMES])
        self._arm_dof_adr = np.array([self._model.joint(n).dofadr[0] for n in JOINT_NAMES])
        self._configuration = mink.Configuration(self._model)
        self._frame_task = mink.FrameTask(TCP_SITE, "site", position_cost=1.0, orientation_cost=0.5)
        # The posture task holds the redundant elbow/shoulder twist near the ready pose; joint 7 (the
        # wrist roll that realises yaw) and the fingers are left free.
        posture_cost = np.full(self._model.nv, self.gains.posture_cost)
        posture_cost[self._arm_dof_adr[6]] = 0.0
        posture_cost[np.setdiff1d(np.arange(self._model.nv), self._arm_dof_adr)] = 0.0
        self._posture_task = mink.PostureTask(self._model, cost=posture_cost)
        # Joint-velocity damping, light on the wrist roll: yaw comes from joint 7 rather than from
        # an elbow/shoulder twist whose braking would overshoot the TCP position. Heavy on the upper-arm
        # roll (joint 3): near the ready pose its axis nearly lines up with the base's (joint 1), and
        # without it the solution swings between the two from step to step, faster than the 87 N m
        # those joints have can follow (measured: both saturated, the hand at 24 cm/s against a 31 cm/s
        # reference while grasping a carried cup).
        damping_cost = np.full(self._model.nv, self.gains.damping_cost)
        damping_cost[self._arm_dof_adr[6]] = self.gains.damping_cost * 0.01
        damping_cost[self._arm_dof_adr[2]] = self.gains.damping_cost * UPPER_ARM_ROLL_DAMPING_FACTOR
        self._damping_task = mink.DampingTask(self._model, cost=damping_cost)
        self._limits = [
            mink.ConfigurationLimit(self._model),
            mink.VelocityLimit(self._model, dict(zip(JOINT_NAMES, self.limits.qd_max, strict=True))),
        ]
        self._acceleration_limit = JointAccelerationLimit(self._model, self._arm_dof_adr, np.array(self.limits.qdd_max))
        self._limits.append(self._acceleration_limit)
        self._qd_max = np.array(self.limits.qd_max)
        self.reset(np.array(PANDA_HOME_Q))

    def reset(self, q_arm: np.ndarray) -> None:
        """Start from rest at joint configuration ``q_arm`` (7,)."""
        self.q_ref = np.asarray(q_arm, dtype=float).copy()  # (7,)
        self.qd_ref = np.zeros(7)
        self.v_ee_ref = np.zeros(3)
        self.yaw_rate_ref = 0.0
        self._last_position: np.ndarray | None = None
        self._last_dt = 1.0
        q_full = self._configuration.q.copy()
        q_full[self._arm_qpos_adr] = self.q_ref
        self._configuration.update(q_full)
        self._posture_task.set_target(q_full)

    def tcp_pose(self, q_arm: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics: TCP position (3,) and rotation (3, 3) at ``q_arm`` (default: reference)."""
        if q_arm is not None:
            q_full = self._configuration.q.copy()
            q_full[self._arm_qpos_adr] = q_arm
            self._configuration.update(q_full)
        transform = self._configuration.get_transform_frame_to_world(TCP_SITE, "site")
        return transform.translation().copy(), transform.rotation().as_matrix().copy()

    def step(self, target_position: np.ndarray, target_yaw: float, dt: float) -> np.ndarray:
        """Advance the reference by ``dt`` seconds toward the target; returns the joint references (7,)."""
        position, rotation = self.tcp_pose(self.q_ref)
        if self._last_position is not None:  # the velocity the joints achieved, not the one asked for
            self.v_ee_ref = (position - self._last_position) / self._last_dt
        self._last_position, self._last_dt = position, dt
        self.v_ee_ref = self._next_linear_velocity(np.asarray(target_position, float) - position, dt)
        yaw = yaw_of_rotation(rotation)
        self.yaw_rate_ref = self._next_yaw_rate(wrap_angle(target_yaw - yaw), dt)
        goal = mink.SE3.from_rotation_and_translation(
            mink.SO3.from_matrix(rotation_down_with_yaw(yaw + self.yaw_rate_ref * dt)),
            position + self.v_ee_ref * dt,
        )
        self._frame_task.set_target(goal)
        self._acceleration_limit.qd_previous = self.qd_ref
        tasks = [self._frame_task, self._posture_task, self._damping_task]
        try:
            qd_full = mink.solve_ik(self._configuration, tasks, dt, solver="daqp", damping=1e-4, limits=self._limits)
        except mink.NoSolutionFound:  # braking at a joint limit can conflict with the acceleration bound
            qd_full = mink.solve_ik(
                self._configuration, tasks, dt, solver="daqp", damping=1e-4, limits=self._limits[:2]
            )
        self.qd_ref = np.clip(qd_full[self._arm_dof_adr], -self._qd_max, self._qd_max)
        self.q_ref = np.clip(self.q_ref + self.qd_ref * dt, np.array(self.limits.q_min), np.array(self.limits.q_max))
        return self.q_ref

    def _next_linear_velocity(self, error: np.ndarray, dt: float) -> np.ndarray:
        distance = float(np.linalg.norm(error))
        # Braking curve with half the acceleration budget, so the rate-limited velocity can follow it
        # down to the target without overshooting.
        speed_cap = min(self.limits.ee_speed_max_m_s, math.sqrt(self.limits.ee_accel_max_m_s2 * distance))
        desired = _clip_norm(self.gains.position_gain * error, speed_cap)
        return self.v_ee_ref + _clip_norm(desired - self.v_ee_ref, self.limits.ee_accel_max_m_s2 * dt)

    def _next_yaw_rate(self, yaw_error: float, dt: float) -> float:
        cap = self.limits.ee_yaw_rate_max_rad_s
        desired = float(np.clip(self.gains.yaw_gain * yaw_error, -cap, cap))
        max_change = 4.0 * cap * dt  # reach the yaw-rate cap in 0.25 s
        return self.yaw_rate_ref + float(np.clip(desired - self.yaw_rate_ref, -max_change, max_change))


class GripperReference:
    """Finger-width reference that moves at the hand's speed toward the commanded opening."""

    def __init__(self, limits: PandaLimits | None = None) -> None:
        self.limits = limits or PandaLimits()
        self.width = self.limits.gripper_width_max_m

    def reset(self, width: float | None = None) -> None:
        self.width = self.limits.gripper_width_max_m if width is None else width

    def step(self, command: float, dt: float) -> float:
        """Command in [0, 1] (0 open, 1 closed); returns the per-finger position reference [m]."""
        target = (1.0 - min(max(command, 0.0), 1.0)) * self.limits.gripper_width_max_m
        max_change = self.limits.gripper_speed_m_s * dt
        self.width += min(max(target - self.width, -max_change), max_change)  # plain floats: runs per substep
        return self.width / 2


def mujoco_arm_indices(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """qpos and dof addresses of the seven arm joints in a scene model."""
    qpos = np.array([model.joint(n).qposadr[0] for n in JOINT_NAMES])
    dof = np.array([model.joint(n).dofadr[0] for n in JOINT_NAMES])
    return qpos, dof
