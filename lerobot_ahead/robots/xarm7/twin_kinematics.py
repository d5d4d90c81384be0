"""Forward and inverse kinematics of the simulated xArm 7: the twin's stand-in for the controller's solver.

The real `get_forward_kinematics` / `get_inverse_kinematics` / `set_servo_cartesian` run on the
xArm controller, so offline they cannot help; the twin answers them from its own model
(:mod:`lerobot_ahead.sim.xarm7`, UFACTORY's DH table and the gripper's 172 mm TCP).

IK is damped least squares (Levenberg-Marquardt) on the TCP site from a seed configuration, with
the error ``e = [p_target - p, log(R_target R^T)]`` (world frame), a step
``dq = J^T (J J^T + lambda^2 I)^-1 e`` capped at ``MAX_STEP_RAD`` per iteration, joints clamped to
their ranges after every step. Started from the current joints it returns the nearby solution, the
least-change answer a 7-DoF arm's servo needs (the controller's own IK likewise tracks from the
current configuration). If that fails (a long jump past a singularity) it retries from the ready
pose; a pose it cannot reach within the tolerances returns None.
"""

from __future__ import annotations

import mujoco
import numpy as np

from lerobot_ahead.sim.scene_builder import SceneBuilder
from lerobot_ahead.sim.xarm7 import JOINT_NAMES, TCP_SITE, XARM7_HOME_Q, XArm7Limits, xarm7_mjcf

from .geometry import matrix_to_rpy, rotation_log, rpy_to_matrix

MAX_STEP_RAD = 0.3
POSITION_TOL_M = 1e-4
ROTATION_TOL_RAD = 1e-3


class XArm7Kinematics:
    """FK/IK on a robot-only copy of the twin's arm. Poses are ``[x, y, z (m), roll, pitch, yaw (rad)]``."""

    def __init__(self, limits: XArm7Limits | None = None) -> None:
        self.limits = limits or XArm7Limits()
        self.model = SceneBuilder(robot=xarm7_mjcf(self.limits)).build()
        self.data = mujoco.MjData(self.model)
        self._qpos = np.array([self.model.joint(n).qposadr[0] for n in JOINT_NAMES])
        self._dof = np.array([self.model.joint(n).dofadr[0] for n in JOINT_NAMES])
        self._site = self.model.site(TCP_SITE).id
        self.q_min, self.q_max = np.array(self.limits.q_min), np.array(self.limits.q_max)

    def _set(self, q: np.ndarray) -> None:
        self.data.qpos[self._qpos] = q
        mujoco.mj_kinematics(self.model, self.data)

    def tcp(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (3,) and rotation (3, 3) in the base frame at joint angles ``q`` (7,)."""
        self._set(np.asarray(q, dtype=float))
        return self.data.site_xpos[self._site].copy(), self.data.site_xmat[self._site].reshape(3, 3).copy()

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Pose (6,) of joint angles ``q``."""
        position, rotation = self.tcp(q)
        return np.concatenate([position, matrix_to_rpy(rotation)])

    def _jacobian(self) -> np.ndarray:
        mujoco.mj_comPos(self.model, self.data)
        jac_p, jac_r = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jac_p, jac_r, self._site)
        return np.vstack([jac_p, jac_r])[:, self._dof]

    def inverse(self, pose: np.ndarray, q_seed: np.ndarray, max_iterations: int = 100) -> np.ndarray | None:
        """Joint angles (7,) reaching ``pose`` from ``q_seed`` (else from the ready pose), or None."""
        for seed in (q_seed, XARM7_HOME_Q):
            q = self._solve(np.asarray(pose, dtype=float), np.asarray(seed, dtype=float), max_iterations)
            if q is not None:
                return q
        return None

    def _solve(self, pose: np.ndarray, q_seed: np.ndarray, max_iterations: int) -> np.ndarray | None:
        p_target, r_target = pose[:3], rpy_to_matrix(pose[3:6])
        q = np.clip(np.asarray(q_seed, dtype=float), self.q_min, self.q_max)
        for _ in range(max_iterations):
            position, rotation = self.tcp(q)
            error = np.concatenate([p_target - position, rotation_log(r_target @ rotation.T)])
            if np.linalg.norm(error[:3]) < POSITION_TOL_M and np.linalg.norm(error[3:]) < ROTATION_TOL_RAD:
                return q
            jac = self._jacobian()
            damping = 1e-4 + 1e-2 * float(error @ error)
            dq = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(6), error)
            step = float(np.max(np.abs(dq)))
            q = np.clip(q + dq * min(1.0, MAX_STEP_RAD / max(step, 1e-12)), self.q_min, self.q_max)
        return None
