"""`XArmTwinEnv`: a physical xArm 7 task as a gymnasium env, driven through the real driver on the twin.

Paper: Section 5 "Physical platform", Appendix B "Physical Robot Setup" and "Success Criteria /
Physical tasks". The env does not re-implement the robot: every action goes through `XArm7`
(`--robot.type=xarm7`) with its guards (workspace box, joint-limit halt, step and speed caps) and
the `"mujoco"` SDK backend, so a policy evaluated here meets the same guards the paper reports
stopping 5 of its 19 failed catches, and observations come out of the driver's own conversions.

* **Action**: the driver's action features as a vector, in `XArm7.action_features` order:
  ``control_mode="joint"`` (8,) = joint_1.pos .. joint_7.pos [rad], gripper.pos [0 closed, 1 open];
  ``"ee"`` (7,) = ee.x, ee.y, ee.z [m], ee.roll, ee.pitch, ee.yaw [rad], gripper.pos. Values are
  clipped to the action box; NaN or inf raises.
* **Observation**: ``agent_pos`` (14,) float32 = joint_1.pos .. joint_7.pos, ee.x .. ee.yaw,
  gripper.pos (the driver's observation order, i.e. LeRobot's ``observation.state`` of a dataset
  recorded on the real arm), ``pixels = {"front": (224, 224, 3) uint8}`` from the twin camera.
* **Latency** is part of the physics (DESIGN.md): the action computed from the observation at
  simulated time t reaches the driver at t + ``latency_ms``; until then the arm keeps its last
  target. Exactly one action reaches the driver per control period, as from a pipelined server.
* ``info["is_success"]`` is the task's criterion; the episode terminates when the trial is judged or
  the controller faults (``info["fault"]``: a C31/C35 stop, as on the real arm), and is truncated by
  the gym registration's TimeLimit.
* Per episode (Appendix B, simulation randomization): the key light's direction and a small
  camera pose jitter, besides the task's own trial draw; ``randomize_cell=False`` keeps the lab's.
"""

from __future__ import annotations

import itertools
import math
import tempfile
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np

from lerobot_ahead.envs.xarm_tasks.catalog import make_task
from lerobot_ahead.robots.xarm7 import EE_KEYS, GRIPPER_KEY, JOINT_KEYS, XArm7, XArm7Config, XArm7TwinCameraConfig
from lerobot_ahead.robots.xarm7.errors import XArm7Error
from lerobot_ahead.robots.xarm7.mujoco_sdk import register_twin, release_twin
from lerobot_ahead.robots.xarm7.twin import TwinOptions, XArm7Twin
from lerobot_ahead.sim.latency import ActionLatencyQueue
from lerobot_ahead.sim.scene_builder import CAMERA_NAME, KEY_LIGHT_NAME

STATE_KEYS = JOINT_KEYS + EE_KEYS + (GRIPPER_KEY,)
CAMERA_KEY = "front"
CAMERA_JITTER_POS_M = 0.01
CAMERA_JITTER_ROT_RAD = math.radians(1.0)
_HOLD = np.full(1, np.nan)  # "no action has arrived yet": the arm holds its reset pose


class XArmTwinEnv(gym.Env):
    """One physical task on the twin (see the module docstring)."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        task: str,
        control_mode: str = "joint",
        latency_ms: float = 158.0,
        speed_cm_s: float | None = None,
        image_size: int = 224,
        randomize_cell: bool = True,
        render_mode: str = "rgb_array",
    ) -> None:
        self.task_layer = make_task(task)
        self.spec_task = self.task_layer.spec
        self.task = self.task_description = self.spec_task.task_description
        self.render_mode = render_mode
        self.randomize_cell = randomize_cell
        options = TwinOptions(clock="external", rearm=False, speed_cm_s=speed_cm_s, image_size=image_size)
        self.twin = XArm7Twin(options, task=self.task_layer)
        self.address = f"xarm_twin_env_{id(self)}"
        register_twin(self.address, self.twin)
        config = XArm7Config(
            ip=self.address,
            sdk_backend="mujoco",
            control_mode=control_mode,  # type: ignore[arg-type]
            cameras={CAMERA_KEY: XArm7TwinCameraConfig(ip=self.address, width=image_size, height=image_size)},
            image_size=(image_size, image_size),
            watchdog_thread=False,
            calibration_dir=Path(tempfile.gettempdir()) / "lerobot_ahead_xarm7_twin",
        )
        self.robot = XArm7(config, clock=lambda: self.twin.time)  # the watchdog runs on simulated time
        self.action_keys = list(self.robot.action_features)
        self.latency_queue = ActionLatencyQueue(latency_ms / 1000.0)
        self.control_dt = self.twin.period_s
        self.action_space = self._action_space(control_mode)
        pixels = gym.spaces.Box(0, 255, (image_size, image_size, 3), dtype=np.uint8)
        self.observation_space = gym.spaces.Dict(
            {
                "pixels": gym.spaces.Dict({CAMERA_KEY: pixels}),
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, (len(STATE_KEYS),), dtype=np.float32),
            }
        )
        cam = self.twin.model.camera(CAMERA_NAME).id
        self._nominal_cam = (self.twin.model.cam_pos[cam].copy(), self.twin.model.cam_quat[cam].copy())
        self._frame: np.ndarray | None = None
        self._sent: np.ndarray = _HOLD
        self._fault: str | None = None

    def _action_space(self, control_mode: str) -> gym.spaces.Box:
        if control_mode == "joint":
            low = [*self.twin.limits.q_min, 0.0]
            high = [*self.twin.limits.q_max, 1.0]
        else:
            box = self.robot.config
            low = [*box.workspace_min_m, -math.pi, -math.pi, -math.pi, 0.0]
            high = [*box.workspace_max_m, math.pi, math.pi, math.pi, 1.0]
        return gym.spaces.Box(np.array(low, np.float32), np.array(high, np.float32), dtype=np.float32)

    # ----------------------------------------------------------------------------------- episode
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        self.twin.reset(self.np_random)
        if self.randomize_cell:
            self._randomize_cell(self.np_random)
        if not self.robot.is_connected:
            self.robot.connect()
        elif self.robot.fault is not None:
            self.robot.clear_fault()
        self.robot.configure()
        self.latency_queue.reset(_HOLD)
        self._sent, self._fault = self.latency_queue.command_at(self.twin.time), None  # the hold: nothing to send
        return self._observation(), {"is_success": False, "fault": False}

    def _randomize_cell(self, rng: np.random.Generator) -> None:
        """Key light direction and a small camera pose jitter, as the simulated benchmark does."""
        model = self.twin.model
        azimuth, elevation = rng.uniform(-math.pi, math.pi), rng.uniform(math.radians(45), math.radians(80))
        model.light_dir[model.light(KEY_LIGHT_NAME).id] = [
            math.cos(elevation) * math.cos(azimuth),
            math.cos(elevation) * math.sin(azimuth),
            -math.sin(elevation),
        ]
        cam = model.camera(CAMERA_NAME).id
        position, quat = self._nominal_cam
        model.cam_pos[cam] = position + rng.uniform(-1, 1, 3) * CAMERA_JITTER_POS_M
        jitter, out = np.zeros(4), np.zeros(4)
        mujoco.mju_axisAngle2Quat(jitter, rng.normal(size=3) + 1e-9, rng.uniform(-1, 1) * CAMERA_JITTER_ROT_RAD)
        mujoco.mju_mulQuat(out, quat, jitter)
        model.cam_quat[cam] = out

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != self.action_space.shape or not np.all(np.isfinite(action)):
            raise ValueError(
                f"{self.spec_task.env_type}: the action must be {self.action_space.shape[0]} finite numbers "
                f"({', '.join(self.action_keys)}), got {action.tolist()}"
            )
        action = np.clip(action, self.action_space.low, self.action_space.high)
        start = self.twin.time
        self.latency_queue.push(start, action)
        cuts = [start, *self.latency_queue.switch_times_within(start, start + self.control_dt), start + self.control_dt]
        for seg_start, seg_end in itertools.pairwise(cuts):
            command = self.latency_queue.command_at(seg_start)
            if command is not self._sent and self._fault is None:
                self._send(command)
            self.twin.advance(seg_end - self.twin.time)
        if self.twin.error_code and self._fault is None:
            self._fault = f"controller error C{self.twin.error_code}"
        success = self.task_layer.outcome.value == "success"
        terminated = self.task_layer.done or self._fault is not None
        info = {"is_success": bool(success), "fault": self._fault is not None}
        return self._observation(), float(success), bool(terminated), False, info

    def _send(self, command: np.ndarray) -> None:
        self._sent = command
        try:
            self.robot.send_action(dict(zip(self.action_keys, map(float, command), strict=True)))
        except XArm7Error as e:  # the controller stopped the arm: the trial fails, as on hardware
            self._fault = str(e)

    # ------------------------------------------------------------------------------- observation
    def _observation(self) -> dict[str, Any]:
        if self._fault is None and self.robot.fault is None:
            try:
                reading = self.robot.get_observation()
                state = np.array([reading[k] for k in STATE_KEYS], dtype=np.float32)
                self._frame = reading[CAMERA_KEY]
                return {"pixels": {CAMERA_KEY: self._frame}, "agent_pos": state}
            except XArm7Error as e:
                self._fault = str(e)
        return self._direct_observation()

    def _direct_observation(self) -> dict[str, Any]:
        """After a fault the driver refuses to read; the twin's own state, in the same order and units."""
        opening = self.twin.gripper_opening_m() / self.twin.limits.gripper_stroke_m
        state = np.concatenate([self.twin.joints(), self.twin.tcp_pose(), [opening]]).astype(np.float32)
        size = self.observation_space["pixels"][CAMERA_KEY].shape[0]
        self._frame = self.twin.render(size, size)
        return {"pixels": {CAMERA_KEY: self._frame}, "agent_pos": state}

    def render(self) -> np.ndarray:
        """The frame of the latest observation (no second render)."""
        if self._frame is None:
            raise RuntimeError("render() called before reset()")
        return self._frame

    def close(self) -> None:
        if self.robot.is_connected or self.robot.link is not None:
            self.robot.disconnect()
        release_twin(self.address)

    # -------------------------------------------------------------------------------- privileged
    def privileged_state(self) -> dict[str, Any]:
        """Ground truth for tests and experts (never part of an observation)."""
        body = self.task_layer.target_body()
        velocity = np.zeros(6)
        mujoco.mj_objectVelocity(self.twin.model, self.twin.data, mujoco.mjtObj.mjOBJ_BODY, body, velocity, 0)
        return {
            "time_s": self.twin.trial_time,
            "object_position": self.twin.data.xpos[body].copy(),
            "object_velocity": velocity[3:].copy(),
            "trial": self.task_layer.trial,
            "outcome": self.task_layer.outcome.value,
            "reason": self.task_layer.reason or self._fault or "",
            "guard_events": list(self.robot.last_guard_events),
        }


def make_xarm_task_env(task: str, **kwargs: Any) -> XArmTwinEnv:
    """``gym.make`` entry point; ``task`` is an env type such as ``"xarm_rolling_ball"``."""
    return XArmTwinEnv(task, **kwargs)
