"""`XArm7Twin`: a MuJoCo xArm 7 with the controller behaviour the driver relies on, and a task scene.

Paper: Section 5 "Physical platform" and Appendix B "Physical Robot Setup". The twin is what the
`"mujoco"` SDK backend (`mujoco_sdk.MujocoXArmAPI`) talks to, and what the `xarm_*` env types drive;
one twin is one controller, shared by every SDK client opened on its address (the robot, the
teleoperator and the twin camera all see the same arm).

Controller behaviour (as UFACTORY's controller, the scripted stand-in and the SDK docs describe it):

- modes 0 (position: holds), 1 (servo: streams `set_servo_angle_j` / `set_servo_cartesian`
  targets), 2 (joint teaching: a "hand" moves the arm, see `move_by_hand` and `TwinOptions.hand`);
- servo targets are tracked at constant velocity over one control period, capped at the xArm 7's
  180 deg/s; a target outside the manufacturer joint range is refused with -8;
- errors stop the arm (state 4) until `clean_error` + `set_state(0)`: C35 when a target or the TCP
  leaves the fence (`set_reduced_tcp_boundary` + `set_fence_mode(True)`), C23 for a target outside
  the reduced joint range (reduced mode), C21 for a Cartesian target its IK cannot reach, C31 when
  an arm link presses on the table or a fixture harder than `collision_force_n`;
- the gripper moves only after `set_gripper_enable(True)`, at a speed proportional to
  `set_gripper_speed` (5000 r/min = 0.1 m/s, an assumption).

Time: the world advances in whole physics steps of 1/480 s (16 per 30 Hz period) in one of three
ways (`TwinOptions.clock`):

- ``"lockstep"`` (default): while the arm accepts servo commands (mode 1, ready, no error) each
  accepted command advances the world by one control period, so `lerobot-record`, `lerobot-replay`
  and `lerobot-rollout` on the twin are deterministic: the same commands give the same run whatever
  the host's speed. In any other state (teaching, position mode, stopped) nobody streams, and the
  world follows the wall clock, caught up at each read (joints, pose, gripper, camera frame).
- ``"realtime"``: the world always follows the wall clock (commands only change the target), to feel
  a slow policy's latency; runs are not reproducible.
- ``"external"``: only `advance(seconds)` moves time (the env types, which model latency themselves).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from lerobot_ahead.sim.scene_builder import CAMERA_NAME, SceneBuilder
from lerobot_ahead.sim.xarm7 import (
    FINGER_JOINT_NAMES,
    JOINT_NAMES,
    LAB_CAMERA,
    XARM7_HOME_Q,
    XArm7Limits,
    robot_body_ids,
    xarm7_mjcf,
)

from .twin_kinematics import XArm7Kinematics
from .twin_options import TwinOptions

if TYPE_CHECKING:
    from lerobot_ahead.envs.xarm_tasks.task import XArmTask

logger = logging.getLogger(__name__)
SUBSTEPS_PER_PERIOD = 16
FENCE_SLACK_MM = 5.0  # the fence tolerates the servos' settling overshoot (~2 mm after a 0.5 m/s stop)
MAX_CATCH_UP_S = 1.0  # the wall clock never makes one read simulate more than this
REARM_PAUSE_S = 1.0  # the pause between two trials, as the operator resets the scene
SWAY_AMPLITUDE_RAD = np.array([0.35, 0.12, 0.0, 0.15, 0.0, 0.1, 0.0])
SWAY_PERIOD_S = 4.0
NOT_CONNECTED, HAS_ERROR, NOT_READY, OUT_OF_RANGE = -1, 1, 9, -8
C_KINEMATIC, C_JOINT_LIMIT, C_COLLISION, C_BOUNDARY = 21, 23, 31, 35


class XArm7Twin:
    """Simulated xArm 7 controller, arm and scene (see the module docstring)."""

    def __init__(
        self,
        options: TwinOptions | None = None,
        task: XArmTask | None = None,
        wall_clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.options = options or TwinOptions()
        if task is None and self.options.scene:
            from lerobot_ahead.envs.xarm_tasks.catalog import make_task

            task = make_task(self.options.scene)
        if task is not None:
            task.spec.check_speed(self.options.speed_cm_s)
        self.task = task
        self.limits = XArm7Limits()
        builder = SceneBuilder(robot=xarm7_mjcf(self.limits), camera=LAB_CAMERA, image_size=self.options.image_size)
        if task is not None:
            task.build(builder)
        self.model = builder.build()
        self.model.opt.timestep = 1.0 / self.options.fps / SUBSTEPS_PER_PERIOD
        self.data = mujoco.MjData(self.model)
        if task is not None:
            task.bind(self.model)
        self.kinematics = XArm7Kinematics(self.limits)
        self.lock = threading.RLock()
        self.period_s = 1.0 / self.options.fps
        self._wall_clock = wall_clock
        self._bind_ids()
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self.rng = np.random.default_rng(self.options.seed)
        self.reset()

    def _bind_ids(self) -> None:
        m = self.model
        self._arm_qpos = np.array([m.joint(n).qposadr[0] for n in JOINT_NAMES])
        self._arm_dof = np.array([m.joint(n).dofadr[0] for n in JOINT_NAMES])
        self._finger_qpos = np.array([m.joint(n).qposadr[0] for n in FINGER_JOINT_NAMES])
        self._arm_act = np.array([m.actuator(f"act_{n}").id for n in JOINT_NAMES])
        self._vel_act = np.array([m.actuator(f"act_vel_{n}").id for n in JOINT_NAMES])
        self._finger_act = np.array([m.actuator(f"act_{n}").id for n in FINGER_JOINT_NAMES])
        self._robot_body = np.zeros(m.nbody, dtype=bool)
        self._robot_body[robot_body_ids(m)] = True
        free_bodies = {int(m.jnt_bodyid[j]) for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE}
        self._fixture_body = ~self._robot_body
        self._fixture_body[list(free_bodies)] = False
        self.q_min, self.q_max = np.array(self.limits.q_min), np.array(self.limits.q_max)

    # ------------------------------------------------------------------ episode
    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Power-cycle: arm at home and at rest, controller defaults, a new trial from ``rng``."""
        with self.lock:
            mujoco.mj_resetData(self.model, self.data)
            home = np.array(XARM7_HOME_Q)
            self.data.qpos[self._arm_qpos] = home
            self.data.qpos[self._finger_qpos] = self.limits.gripper_stroke_m / 2
            self.q_ref, self.q_goal, self._q_step = home.copy(), home.copy(), np.zeros(7)
            self.gripper_ref_m = self.gripper_goal_m = self.limits.gripper_stroke_m
            self.enabled, self.mode, self.state, self.error_code, self.warn_code = False, 0, 4, 0, 0
            self.boundary_mm: list[int] | None = None
            self.fence_on = self.reduced_on = self.gripper_enabled = False
            self.reduced_joint_range: np.ndarray | None = None
            self.gripper_speed_rpm, self.gripper_mode = 5000.0, 0
            self.reduced_tcp_speed_mm_s: float | None = None  # stored only: the twin does not cap TCP speed
            self._teach_anchor: tuple[float, np.ndarray] | None = None
            self._wall_mark = self._wall_clock()
            self._done_at: float | None = None
            self.trial_start_s = 0.0
            if self.task is not None:
                self._place_trial(rng or self.rng)
            self._apply_controls(np.zeros(7))
            mujoco.mj_forward(self.model, self.data)

    def teleport_arm(self, q: np.ndarray) -> None:
        """Privileged (tests, experts): put the arm at rest at ``q`` (rad) and hold it there."""
        with self.lock:
            q = np.clip(np.asarray(q, dtype=float), self.q_min, self.q_max)
            self.data.qpos[self._arm_qpos] = q
            self.data.qvel[self._arm_dof] = 0.0
            self.q_ref, self.q_goal, self._q_step = q.copy(), q.copy(), np.zeros(7)
            self._apply_controls(np.zeros(7))
            mujoco.mj_forward(self.model, self.data)

    def _place_trial(self, rng: np.random.Generator) -> None:
        self.task.reset(self.model, self.data, self.task.sample_trial(rng, self.options.speed_cm_s))
        self.trial_start_s, self._done_at = float(self.data.time), None

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def trial_time(self) -> float:
        return float(self.data.time) - self.trial_start_s

    # ------------------------------------------------------------------ time
    def advance(self, seconds: float) -> None:
        """Step the world by ``seconds`` (rounded to whole physics steps)."""
        with self.lock:
            n = round(seconds / self.model.opt.timestep)
            for _ in range(n):
                self._servo_substep()
                self._gripper_substep()
                if self.task is not None:
                    self.task.drive(self.data, self.trial_time)
                mujoco.mj_step(self.model, self.data)
                if self.task is not None:  # every substep: a paddle bounce lasts only a few milliseconds
                    self.task.on_substep(self.data, self.trial_time)
            if n <= 0:
                return
            mujoco.mj_forward(self.model, self.data)
            self._controller_checks()
            if self.task is not None:
                self.task.update(self.data, self.trial_time, n * self.model.opt.timestep)
                self._rearm_if_done()

    @property
    def streaming(self) -> bool:
        """Servo commands move the arm now (mode 1, ready, no error)."""
        return self.mode == 1 and self.state != 4 and self.enabled and not self.error_code

    def sync(self) -> None:
        """Let the wall clock move the world where the clock mode says so (module docstring)."""
        clock = self.options.clock
        with self.lock:
            now = self._wall_clock()
            if clock == "external" or (clock == "lockstep" and self.streaming):
                self._wall_mark = now
                return
            periods = int((now - self._wall_mark) / self.period_s + 1e-6)  # whole periods, float-safe
            if periods <= 0:
                return
            behind_s = periods * self.period_s
            self.advance(min(behind_s, MAX_CATCH_UP_S))
            self._wall_mark = now if behind_s > MAX_CATCH_UP_S else self._wall_mark + behind_s  # a stall drops time

    def _after_command(self) -> None:
        if self.options.clock == "lockstep" and self.streaming:
            self.advance(self.period_s)
            self._wall_mark = self._wall_clock()
        else:
            self.sync()

    def _rearm_if_done(self) -> None:
        if not self.options.rearm:
            return
        if not self.task.done and self.trial_time > self.task.spec.episode_length / self.options.fps:
            self.task.fail("the trial ran out of time")
        if self.task.done:
            self._done_at = self.time if self._done_at is None else self._done_at
            if self.time - self._done_at >= REARM_PAUSE_S:
                logger.info("xArm twin trial ended (%s: %s); next trial.", self.task.outcome, self.task.reason)
                self._place_trial(self.rng)
                mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------ physics of the servos
    def _servo_substep(self) -> None:
        h = self.model.opt.timestep
        if self.state == 4 or self.error_code or not self.enabled or self.mode == 0:
            step = np.zeros(7)
        elif self.mode == 1:
            remaining = self.q_goal - self.q_ref
            step = np.clip(self._q_step, -np.abs(remaining), np.abs(remaining))
        else:  # joint teaching: follow the hand
            goal = self._hand_goal()
            step = np.clip(goal - self.q_ref, -np.pi * h, np.pi * h)
        self.q_ref = self.q_ref + step
        self._apply_controls(step / h)

    def _apply_controls(self, qd_ref: np.ndarray) -> None:
        self.data.ctrl[self._arm_act] = self.q_ref
        self.data.ctrl[self._vel_act] = qd_ref
        self.data.ctrl[self._finger_act] = self.gripper_ref_m / 2

    def _hand_goal(self) -> np.ndarray:
        if self.options.hand == "sway":
            if self._teach_anchor is None:
                self._teach_anchor = (self.time, self.q_ref.copy())
            start, anchor = self._teach_anchor
            return anchor + SWAY_AMPLITUDE_RAD * math.sin(2 * math.pi * (self.time - start) / SWAY_PERIOD_S)
        return self.q_goal

    def _gripper_substep(self) -> None:
        if not self.gripper_enabled:
            return
        rate = self.limits.gripper_speed_max_m_s * min(self.gripper_speed_rpm / 5000.0, 1.0)
        max_change = rate * self.model.opt.timestep
        delta = self.gripper_goal_m - self.gripper_ref_m
        self.gripper_ref_m += min(max(delta, -max_change), max_change)

    def _controller_checks(self) -> None:
        """Collision detection (C31) and the fence (C35) on the measured state."""
        if self.error_code:
            return
        if self.fence_on and self.boundary_mm and not self._inside_boundary(self.tcp_pose()[:3], FENCE_SLACK_MM):
            self.raise_error(C_BOUNDARY, "the TCP left the safety boundary")
            return
        d, m = self.data, self.model
        for i in range(d.ncon):
            b1, b2 = m.geom_bodyid[d.contact.geom[i]]
            if (self._robot_body[b1] and self._fixture_body[b2]) or (self._robot_body[b2] and self._fixture_body[b1]):
                force = np.zeros(6)
                mujoco.mj_contactForce(m, d, i, force)
                if force[0] > self.options.collision_force_n:
                    self.raise_error(C_COLLISION, f"{force[0]:.0f} N contact between the arm and a fixture")
                    return

    def _inside_boundary(self, position_m: np.ndarray, slack_mm: float = 0.0) -> bool:
        x_max, x_min, y_max, y_min, z_max, z_min = self.boundary_mm
        x, y, z = np.asarray(position_m) * 1000.0
        s = slack_mm
        return x_min - s <= x <= x_max + s and y_min - s <= y <= y_max + s and z_min - s <= z <= z_max + s

    def raise_error(self, code: int, why: str) -> None:
        """A controller error: stop where the arm is, until cleaned."""
        logger.warning("xArm twin controller error C%d: %s", code, why)
        self.error_code, self.state = code, 4
        self.q_goal = self.q_ref.copy()

    # ------------------------------------------------------------------ readings (SI units)
    def joints(self) -> np.ndarray:
        return self.data.qpos[self._arm_qpos].copy()

    def tcp_pose(self) -> np.ndarray:
        """Measured TCP pose [x, y, z (m), roll, pitch, yaw (rad)]."""
        return self.kinematics.forward(self.joints())

    def gripper_opening_m(self) -> float:
        return float(np.sum(self.data.qpos[self._finger_qpos]))

    # ------------------------------------------------------------------ commands (SDK codes)
    def motion_refusal(self) -> int | None:
        if self.error_code:
            return HAS_ERROR
        if self.state == 4 or not self.enabled:
            return NOT_READY
        return None

    def servo_joints(self, q: np.ndarray) -> int:
        """`set_servo_angle_j`: one joint target (rad); it moves the arm in servo mode (1) only."""
        with self.lock:
            q = np.asarray(q, dtype=float)
            code = self.motion_refusal()
            code = self._target_refusal(q) if code is None else code
            if code is not None:
                return code
            if self.mode == 1:
                max_step = np.pi * self.model.opt.timestep  # 180 deg/s
                self.q_goal = q
                self._q_step = np.clip((q - self.q_ref) / SUBSTEPS_PER_PERIOD, -max_step, max_step)
                self._after_command()
            return 0

    def _target_refusal(self, q: np.ndarray) -> int | None:
        """The SDK's range check (-8), then the controller's reduced-range (C23) and fence (C35) checks."""
        if np.any(q < self.q_min - 1e-9) or np.any(q > self.q_max + 1e-9):
            return OUT_OF_RANGE
        if self.reduced_on and self.reduced_joint_range is not None:
            lo, hi = self.reduced_joint_range[0::2], self.reduced_joint_range[1::2]
            if np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
                self.raise_error(C_JOINT_LIMIT, "a servo target is outside the reduced joint range")
                return HAS_ERROR
        tcp = self.kinematics.forward(q)[:3]
        if self.fence_on and self.boundary_mm and not self._inside_boundary(tcp, slack_mm=FENCE_SLACK_MM):
            self.raise_error(C_BOUNDARY, "a servo target puts the TCP outside the safety boundary")
            return HAS_ERROR
        return None

    def servo_pose(self, pose: np.ndarray) -> int:
        """`set_servo_cartesian`: one TCP target [m, rad], solved by the twin's IK from the last target."""
        with self.lock:
            code = self.motion_refusal()
            if code is not None:
                return code
            q = self.kinematics.inverse(pose, self.q_goal)
            if q is None:
                self.raise_error(C_KINEMATIC, f"no IK solution for {np.round(pose, 4).tolist()}")
                return HAS_ERROR
            return self.servo_joints(q)

    def move_by_hand(self, q: np.ndarray) -> None:
        """A human guides the arm towards ``q`` (rad); it follows in teaching mode (2) only."""
        with self.lock:
            self.q_goal = np.clip(np.asarray(q, dtype=float), self.q_min, self.q_max)

    def set_mode(self, mode: int) -> int:
        with self.lock:
            self.mode, self._teach_anchor = int(mode), None
            self.q_goal, self._q_step = self.q_ref.copy(), np.zeros(7)
            return 0

    def set_state(self, state: int) -> int:
        with self.lock:
            if state == 0 and (self.error_code or not self.enabled):
                return HAS_ERROR if self.error_code else NOT_READY
            self.state = 2 if state == 0 else int(state)
            if self.state == 4:
                self.q_goal, self._q_step = self.q_ref.copy(), np.zeros(7)
            self._wall_mark = self._wall_clock()
            return 0

    # ------------------------------------------------------------------ rendering
    def render(self, height: int, width: int, camera: str = CAMERA_NAME) -> np.ndarray:
        """An RGB frame (height, width, 3) uint8 of ``camera`` at the current simulated time."""
        with self.lock:
            self.sync()
            if height > self.model.vis.global_.offheight or width > self.model.vis.global_.offwidth:
                raise ValueError(
                    f"The twin renders at most {self.options.image_size} x {self.options.image_size}; asked "
                    f"{height} x {width}. Set the camera's width/height to 224 or the twin's image_size."
                )
            renderer = self._renderers.get((height, width))
            if renderer is None:  # created lazily, in the thread that renders (EGL contexts are per thread)
                renderer = self._renderers[(height, width)] = mujoco.Renderer(self.model, height, width)
            renderer.update_scene(self.data, camera=camera)
            return renderer.render().copy()

    def close(self) -> None:
        with self.lock:
            for renderer in self._renderers.values():
                renderer.close()
            self._renderers.clear()
