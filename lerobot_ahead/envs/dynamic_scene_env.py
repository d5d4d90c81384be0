"""The gymnasium env shared by every dynamic scene: physics loop, latency, observation, rendering.

Paper: Section 5 "Simulation" and Appendix B. One ``step`` is one 30 Hz control step:

* **Action** (5,), float, robot base frame: absolute TCP target ``x, y, z`` [m], ``yaw`` [rad] (the
  hand always points down; yaw is the heading of the TCP x axis, the fingers close across it), and a
  gripper command in [0, 1] (0 open, 1 closed). Values outside the action box are clipped; NaN or
  inf raises. The :class:`~lerobot_ahead.sim.controller.EndEffectorController` executes it within
  the Panda's speed and acceleration limits.
* **Latency**: the action computed from this step's observation takes effect ``latency_ms`` of
  simulated time later (:mod:`lerobot_ahead.sim.latency`); the control step is split there.
* **Observation**: ``pixels`` = ``{"front": (224, 224, 3) uint8}`` from the fixed third-person
  camera and ``agent_pos`` (12,) float32 = TCP ``x, y, z, yaw``, gripper opening [m], seven joint
  positions [rad]. LeRobot maps them to ``observation.images.front`` and ``observation.state``.
* ``info["is_success"]`` follows the paper's criteria; the episode terminates on success or when
  the object leaves the workspace, and is truncated by the TimeLimit of the gym registration.

Privileged ground truth (object state, its future from the motion law, the true optical flow) is
reachable only through :meth:`DynamicSceneEnv.privileged_state` and
:meth:`DynamicSceneEnv.ground_truth_patch_flow`, never through the observation.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np

from lerobot_ahead.envs.scene import DynamicScene
from lerobot_ahead.sim.controller import EndEffectorController, GripperReference, yaw_of_rotation
from lerobot_ahead.sim.latency import ActionLatencyQueue, control_segments
from lerobot_ahead.sim.motion_profile import Regime
from lerobot_ahead.sim.panda import FINGER_JOINT_NAMES, JOINT_NAMES, PANDA_HOME_Q, TCP_SITE
from lerobot_ahead.sim.scene_builder import CAMERA_NAME, KEY_LIGHT_NAME, SceneBuilder

CONTROL_HZ = 30
SUBSTEPS = 16  # physics at 480 Hz
CONTACT_CHECK_EVERY = 4  # substeps between first-contact checks (8 ms; a soft contact lasts longer)
ACTION_LOW = np.array([0.15, -0.6, 0.0, -math.pi, 0.0], dtype=np.float32)
ACTION_HIGH = np.array([0.85, 0.6, 0.6, math.pi, 1.0], dtype=np.float32)
STATE_DIM = 12
CAMERA_JITTER_POS_M = 0.01
CAMERA_JITTER_ROT_RAD = math.radians(1.0)


@dataclass(frozen=True)
class PrivilegedState:
    """Ground truth for experts, oracles and tests (never part of an observation)."""

    time_s: float
    object_position: np.ndarray  # (3,) world frame
    object_velocity: np.ndarray  # (3,)
    motion_direction: np.ndarray  # (3,) unit, xy plane
    latency_s: float
    tcp_position: np.ndarray  # (3,)
    tcp_yaw: float
    gripper_width_m: float


class DynamicSceneEnv(gym.Env):
    """A Panda, a fixed camera and one moving object (see the module docstring)."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    def __init__(
        self,
        scene: DynamicScene,
        speed_cm_s: float | None = None,
        regime: str = "constant",
        latency_ms: float = 158.0,
        image_size: int = 224,
        render_mode: str = "rgb_array",
        ground_truth_flow: bool = False,
        initial_pose_jitter_rad: float = 0.0,
        episode_length: int | None = None,
    ) -> None:
        if episode_length is not None and episode_length <= 0:
            raise ValueError(f"episode_length={episode_length} must be a positive number of control steps (or None)")
        self.scene = scene
        # The TimeLimit's step count (the gym registration's wrapper truncates; this copy is for the experts'
        # trials in a physics copy, which play no further than the episode's end: steps_left).
        self.episode_length = episode_length or scene.spec.episode_length
        self.initial_pose_jitter_rad = initial_pose_jitter_rad
        self.spec_scene = scene.spec
        self.regime = Regime(regime)
        self.speed_cm_s = speed_cm_s
        self.latency_queue = ActionLatencyQueue(latency_ms / 1000.0)
        self.image_size = image_size
        self.render_mode = render_mode
        self.task = scene.spec.task_description
        self.task_description = scene.spec.task_description
        builder = SceneBuilder(image_size=image_size)
        scene.build(builder)
        self.model = builder.build()
        self.data = mujoco.MjData(self.model)
        scene.bind(self.model)
        self._nominal_cam_pos = self.model.cam_pos[self.model.camera(CAMERA_NAME).id].copy()
        self._nominal_cam_quat = self.model.cam_quat[self.model.camera(CAMERA_NAME).id].copy()
        self._arm_qpos = np.array([self.model.joint(n).qposadr[0] for n in JOINT_NAMES])
        self._arm_dof = np.array([self.model.joint(n).dofadr[0] for n in JOINT_NAMES])
        self._finger_qpos = np.array([self.model.joint(n).qposadr[0] for n in FINGER_JOINT_NAMES])
        self._arm_act = np.array([self.model.actuator(f"act_{n}").id for n in JOINT_NAMES])
        self._arm_vel_act = np.array([self.model.actuator(f"act_vel_{n}").id for n in JOINT_NAMES])
        self._finger_act = np.array([self.model.actuator(f"act_{n}").id for n in FINGER_JOINT_NAMES])
        self._tcp_site = self.model.site(TCP_SITE).id
        self.controller = EndEffectorController()
        self.gripper = GripperReference()
        self.control_dt = 1.0 / CONTROL_HZ
        self.model.opt.timestep = self.control_dt / SUBSTEPS
        self.action_space = gym.spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float32)
        self.observation_space = gym.spaces.Dict(
            {
                "pixels": gym.spaces.Dict(
                    {"front": gym.spaces.Box(0, 255, (image_size, image_size, 3), dtype=np.uint8)}
                ),
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, (STATE_DIM,), dtype=np.float32),
            }
        )
        self._renderer: mujoco.Renderer | None = None
        self._frame: np.ndarray | None = None
        self._want_flow = ground_truth_flow
        self._flow_capture: Any = None
        self._patch_flow: np.ndarray | None = None
        self._dense_flow: np.ndarray | None = None
        self.success_tracker: Any = None
        self.episode_params: Any = None
        # Privileged diagnostic, off (0) for every evaluated config: render the target object where its
        # motion law puts it this many seconds ahead (benchmarks/policy_success.py --oracle-object-lead-s);
        # with a full distance > 0 the lead shrinks with the hand's horizontal distance to the object
        # (--oracle-lead-full-distance-cm): the full lead at that distance or further, none at contact.
        self.oracle_object_lead_s = 0.0
        self.oracle_lead_full_distance_m = 0.0
        # With oracle_frame_aside the observation stays the real frame and the oracle's is kept in oracle_frame
        # (for AHEAD's privileged splice, --oracle-splice).
        self.oracle_frame_aside = False
        self.oracle_frame: np.ndarray | None = None
        self._headless = False  # a physics_copy: observes agent_pos only, renders nothing

    # ----------------------------------------------------------------------------------- episode
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if self._headless:
            raise RuntimeError("a physics_copy() shares its env's model and cannot be reset: reset the env itself")
        super().reset(seed=seed)
        rng = self.np_random
        mujoco.mj_resetData(self.model, self.data)
        self._randomize_cell(rng)
        lo, hi = self.spec_scene.nominal_speed_cm_s
        speed_cm_s = float(rng.uniform(lo, hi)) if self.speed_cm_s is None else float(self.speed_cm_s)
        self.episode_params = self.scene.sample_episode(rng, speed_cm_s / 100.0, self.regime)
        start_q = self._initial_arm_pose(rng)
        self.data.qpos[self._arm_qpos] = start_q
        self.data.qpos[self._finger_qpos] = self.gripper.limits.gripper_width_max_m / 2
        self.scene.reset(self.model, self.data, self.episode_params)
        self.data.ctrl[self._arm_act] = start_q
        self.data.ctrl[self._arm_vel_act] = 0.0
        self.data.ctrl[self._finger_act] = self.gripper.limits.gripper_width_max_m / 2
        mujoco.mj_forward(self.model, self.data)
        self.controller.reset(start_q)
        self.gripper.reset()
        tcp_position, tcp_rotation = self.controller.tcp_pose()
        hold = np.array([*tcp_position, yaw_of_rotation(tcp_rotation), 0.0])
        self.latency_queue.reset(hold)
        self.success_tracker = self.scene.new_success_tracker(self.model)
        self._flow_capture = None
        return self._observation(), {"is_success": False, "speed_cm_s": speed_cm_s}

    def _initial_arm_pose(self, rng: np.random.Generator) -> np.ndarray:
        """The arm's joint angles at reset: the ready pose, or with ``initial_pose_jitter_rad`` > 0 the
        ready pose plus a uniform per-joint offset (drawn after everything else, so an episode's scene
        is the same with and without it). Used for demonstrations whose first reach starts from
        anywhere around the ready pose, not from one fixed hand position (docs/minivla.md)."""
        home = np.array(PANDA_HOME_Q, dtype=np.float64)
        if self.initial_pose_jitter_rad <= 0:
            return home
        return home + rng.uniform(-1.0, 1.0, home.shape) * self.initial_pose_jitter_rad

    def _randomize_cell(self, rng: np.random.Generator) -> None:
        """Appendix B: lighting direction and a small camera-relative pose jitter per episode."""
        light = self.model.light(KEY_LIGHT_NAME).id
        azimuth, elevation = rng.uniform(-math.pi, math.pi), rng.uniform(math.radians(45), math.radians(80))
        self.model.light_dir[light] = [
            math.cos(elevation) * math.cos(azimuth),
            math.cos(elevation) * math.sin(azimuth),
            -math.sin(elevation),
        ]
        cam = self.model.camera(CAMERA_NAME).id
        self.model.cam_pos[cam] = self._nominal_cam_pos + rng.uniform(-1, 1, 3) * CAMERA_JITTER_POS_M
        jitter = np.zeros(4)
        mujoco.mju_axisAngle2Quat(jitter, rng.normal(size=3) + 1e-9, rng.uniform(-1, 1) * CAMERA_JITTER_ROT_RAD)
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, self._nominal_cam_quat, jitter)
        self.model.cam_quat[cam] = quat

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (5,) or not np.all(np.isfinite(action)):
            raise ValueError(
                f"{self.spec_scene.env_type}: the action must be 5 finite numbers (x, y, z, yaw, gripper), "
                f"got {action.tolist()}"
            )
        action = np.clip(action, ACTION_LOW, ACTION_HIGH)
        start = self.data.time
        self.latency_queue.push(start, action)
        substep = 0
        for command, n_sub in control_segments(self.latency_queue, start, self.control_dt, self.model.opt.timestep):
            q_from = self.controller.q_ref.copy()
            q_to = self.controller.step(command[:3], float(command[3]), n_sub * self.model.opt.timestep)
            self.data.ctrl[self._arm_vel_act] = self.controller.qd_ref
            for k in range(1, n_sub + 1):
                self.scene.drive(self.data, self.data.time)
                self.data.ctrl[self._arm_act] = q_from + (q_to - q_from) * (k / n_sub)
                finger = self.gripper.step(float(command[4]), self.model.opt.timestep)
                self.data.ctrl[self._finger_act] = finger
                mujoco.mj_step(self.model, self.data)
                if (substep + k) % CONTACT_CHECK_EVERY == 0:
                    self.success_tracker.on_substep(self.data, self.data.time)
            substep += n_sub
        success = self.success_tracker.update(self.data, self.data.time, self.control_dt)
        failed = self.success_tracker.failed or self.scene.out_of_workspace(self.data)
        observation = self._observation()
        info = {"is_success": bool(success)}
        return observation, float(success), bool(success or failed), False, info

    def steps_left(self) -> int:
        """Control steps before the episode's TimeLimit truncates it (``episode_length`` minus those taken)."""
        return self.episode_length - round(float(self.data.time) / self.control_dt)

    # ------------------------------------------------------------------------------- observation
    def physics_copy(self) -> DynamicSceneEnv:
        """A copy of this env at its current state, for trying a plan before committing to it (privileged
        experts only: benchmarks and data generation, never an evaluated policy).

        It has its own MjData, controller, gripper, latency queue and success tracker, and shares the model
        and the scene (so it must not be reset: a reset re-randomizes the shared model). It renders nothing:
        its observations hold ``agent_pos`` only. Stepping it leaves this env untouched and, MuJoCo being
        deterministic, takes the course this env takes under the same actions (``tests/test_experts.py``).
        """
        twin = copy.copy(self)
        twin.data = copy.copy(self.data)  # mj_copyData: the whole state, warm start included
        twin.controller = copy.deepcopy(self.controller)
        twin.gripper = copy.deepcopy(self.gripper)
        twin.latency_queue = copy.deepcopy(self.latency_queue)
        twin.success_tracker = copy.deepcopy(self.success_tracker, {id(self.model): self.model})
        twin._renderer, twin._frame, twin._headless, twin._want_flow = None, None, True, False
        return twin

    def _observation(self) -> dict[str, Any]:
        if self._headless:
            return {"agent_pos": self._agent_pos()}
        self._frame = self._render_frame()
        return {"pixels": {"front": self._frame}, "agent_pos": self._agent_pos()}

    def _agent_pos(self) -> np.ndarray:
        tcp = self.data.site_xpos[self._tcp_site]
        yaw = yaw_of_rotation(self.data.site_xmat[self._tcp_site].reshape(3, 3))
        width = float(np.sum(self.data.qpos[self._finger_qpos]))
        return np.concatenate([tcp, [yaw, width], self.data.qpos[self._arm_qpos]]).astype(np.float32)

    def _render_frame(self) -> np.ndarray:
        if self._renderer is None:  # created lazily: forked/async vector envs must not share a GL context
            self._renderer = mujoco.Renderer(self.model, self.image_size, self.image_size)
        if self._want_flow:
            self._update_ground_truth_flow()
        self._renderer.update_scene(self.data, camera=CAMERA_NAME)
        if self.oracle_object_lead_s <= 0.0:
            return self._renderer.render().copy()
        real = self._renderer.render().copy() if self.oracle_frame_aside else None
        self._shift_target_in_scene(self._oracle_lead_now())
        if real is None:
            return self._renderer.render().copy()
        self.oracle_frame = self._renderer.render().copy()  # the real frame observed, the oracle's kept aside
        return real

    def _oracle_lead_now(self) -> float:
        """The oracle's lead this frame: fixed, or scaled by the hand's horizontal distance to the object
        (``oracle_lead_full_distance_m``), so that the object is shown where it will be about when the hand
        gets there and where it is once the hand is on it (a horizon chosen per step)."""
        if self.oracle_lead_full_distance_m <= 0.0:
            return self.oracle_object_lead_s
        hand = self.data.site_xpos[self._tcp_site][:2]
        distance = float(np.linalg.norm(self.data.xpos[self.scene.target_body()][:2] - hand))
        return self.oracle_object_lead_s * min(1.0, distance / self.oracle_lead_full_distance_m)

    def _shift_target_in_scene(self, lead_s: float) -> None:
        """Move the target object's rendered geoms (not its physics) to where the motion law puts it
        ``lead_s`` ahead, while it still follows that law (within 1 cm: not yet grasped or pushed away).

        The ceiling of predict-then-act (paper Sec. 4) for a given VLA: a perfect prediction of the
        object, the robot as it is now. Privileged; never part of an evaluated observation.
        """
        now = float(self.data.time)
        body = self.scene.target_body()
        if np.linalg.norm(self.data.xpos[body] - self.scene.predict_object_position(now)) > 0.01:
            return
        offset = self.scene.predict_object_position(now + lead_s) - self.scene.predict_object_position(now)
        scene = self._renderer.scene
        for i in range(scene.ngeom):
            geom = scene.geoms[i]
            is_geom = geom.objtype == mujoco.mjtObj.mjOBJ_GEOM
            if is_geom and self._in_subtree(int(self.model.geom_bodyid[geom.objid]), body):
                geom.pos[:] = geom.pos + offset

    def _in_subtree(self, body: int, root: int) -> bool:
        while body > 0:
            if body == root:
                return True
            body = int(self.model.body_parentid[body])
        return False

    def _update_ground_truth_flow(self) -> None:
        from lerobot_ahead.sim import ground_truth_flow as gtf

        if self._flow_capture is None:
            flow = np.zeros((self.image_size, self.image_size, 2), np.float32)
        else:
            flow = gtf.ground_truth_flow(self._flow_capture, self.model, self.data, CAMERA_NAME)
        self._dense_flow = flow
        self._patch_flow = gtf.pool_flow_to_patches(flow, 16)
        self._flow_capture = gtf.capture_frame(self.model, self.data, self._renderer, CAMERA_NAME)

    def render(self) -> np.ndarray:
        """The frame of the latest observation (no second render)."""
        if self._frame is None:
            raise RuntimeError("render() called before reset()")
        return self._frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -------------------------------------------------------------------------------- privileged
    def privileged_state(self) -> PrivilegedState:
        body = self.scene.target_body()
        velocity = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, body, velocity, 0)
        agent = self._agent_pos()
        return PrivilegedState(
            time_s=float(self.data.time),
            object_position=self.data.xpos[body].copy(),
            object_velocity=velocity[3:].copy(),
            motion_direction=self.scene.motion_direction(),
            latency_s=self.latency_queue.latency_s,
            tcp_position=agent[:3].astype(float),
            tcp_yaw=float(agent[3]),
            gripper_width_m=float(agent[4]),
        )

    def predict_object_position(self, time_s: float) -> np.ndarray:
        """Privileged: the object's position at absolute simulated time ``time_s`` by the motion law."""
        return self.scene.predict_object_position(time_s)

    def ground_truth_patch_flow(self) -> np.ndarray:
        """Privileged: true optical flow (14, 14, 2) [px] from the previous frame to the current one,
        average-pooled over 16x16 patches; zeros at the first frame. Needs ``ground_truth_flow=True``.
        """
        if not self._want_flow or self._patch_flow is None:
            raise RuntimeError("Create the env with ground_truth_flow=True to read the ground-truth flow.")
        return self._patch_flow

    def ground_truth_dense_flow(self) -> np.ndarray:
        """Privileged: the per-pixel true optical flow (H, W, 2) [px] behind :meth:`ground_truth_patch_flow`."""
        if not self._want_flow or self._dense_flow is None:
            raise RuntimeError("Create the env with ground_truth_flow=True to read the ground-truth flow.")
        return self._dense_flow
