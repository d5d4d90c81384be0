"""What a dynamic scene is: its props, its per-episode randomization, its motion law, its success.

Paper: Appendix B "Simulation Environments" and "Success Criteria". A :class:`DynamicScene` is the
task layer of the three-layer env (MuJoCo cell in :mod:`lerobot_ahead.sim.scene_builder`, the
robot/env loop in :mod:`lerobot_ahead.envs.dynamic_scene_env`, small task classes in
:mod:`lerobot_ahead.envs.scenes`). The env never looks at which policy drives it; the privileged
methods here (true object state, the future from the motion law) serve tests, experts and oracles.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any, ClassVar

import mujoco
import numpy as np

from lerobot_ahead.sim.motion_profile import Regime
from lerobot_ahead.sim.panda import FINGER_BODIES, HAND_BODY
from lerobot_ahead.sim.scene_builder import SceneBuilder


@dataclass(frozen=True)
class SceneSpec:
    """Static facts of a scene: names, speed ranges [cm/s], regimes, episode length [steps]."""

    env_type: str
    gym_task: str
    task_description: str
    nominal_speed_cm_s: tuple[float, float]
    max_speed_cm_s: float
    regimes: tuple[Regime, ...]
    episode_length: int


class DynamicScene(abc.ABC):
    """Task layer of a scene. Subclasses set ``spec`` and implement the abstract methods."""

    spec: ClassVar[SceneSpec]

    @abc.abstractmethod
    def build(self, builder: SceneBuilder) -> None:
        """Add this scene's props to the builder."""

    @abc.abstractmethod
    def bind(self, model: mujoco.MjModel) -> None:
        """Cache ids of the compiled model."""

    @abc.abstractmethod
    def sample_episode(self, rng: np.random.Generator, speed_m_s: float, regime: Regime) -> Any:
        """Draw this episode's parameters (spawn, motion parameters, prop poses)."""

    @abc.abstractmethod
    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, params: Any) -> None:
        """Place the props and objects for an episode (before ``mj_forward``)."""

    def drive(self, data: mujoco.MjData, time_s: float) -> None:  # noqa: B027 - optional hook
        """Per physics substep: drive the belts, carriages or pushers (default: nothing)."""

    @abc.abstractmethod
    def target_body(self) -> int:
        """Body id of the object the instruction is about."""

    @abc.abstractmethod
    def predict_object_position(self, time_s: float) -> np.ndarray:
        """Privileged: where the motion law puts the object at absolute time ``time_s`` (3,)."""

    @abc.abstractmethod
    def motion_direction(self) -> np.ndarray:
        """Privileged: unit direction of the object's motion in the world xy plane (3,)."""

    @abc.abstractmethod
    def out_of_workspace(self, data: mujoco.MjData) -> bool:
        """True once the object has left the workspace (the episode ends as a failure)."""

    @abc.abstractmethod
    def new_success_tracker(self, model: mujoco.MjModel) -> PickAndHoldSuccess | StopBallSuccess:
        """The paper's success criterion for this scene and episode (Appendix B)."""


def bodies_touching(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> np.ndarray:
    """Ids of the bodies that have an active contact with ``body`` (one vectorized pass)."""
    if data.ncon == 0:
        return np.empty(0, dtype=int)
    pairs = model.geom_bodyid[data.contact.geom[: data.ncon]]  # (ncon, 2)
    return np.concatenate([pairs[pairs[:, 0] == body, 1], pairs[pairs[:, 1] == body, 0]])


class PickAndHoldSuccess:
    """Appendix B, pick scenes: both fingers in contact with the target, the target lifted at least
    10 cm above its support, held for 3 s without dropping. Closing on empty space never counts.
    """

    lift_m = 0.10
    hold_s = 3.0

    def __init__(
        self, model: mujoco.MjModel, target_body: int, support_height_m: float, object_half_height_m: float
    ) -> None:
        self.model = model
        self.target_body = target_body
        self.support_height_m = support_height_m
        self.object_half_height_m = object_half_height_m
        self.fingers = [model.body(name).id for name in FINGER_BODIES]
        self.held_for_s = 0.0
        self.succeeded = False

    def on_substep(self, data: mujoco.MjData, time_s: float) -> None:
        """Nothing to watch between control steps for pick scenes."""

    def grasped(self, data: mujoco.MjData) -> bool:
        touching = bodies_touching(self.model, data, self.target_body)
        return all(finger in touching for finger in self.fingers)

    def update(self, data: mujoco.MjData, time_s: float, dt: float) -> bool:
        """Per control step, after physics; returns whether the episode has succeeded."""
        del time_s
        object_bottom_z = data.xpos[self.target_body][2] - self.object_half_height_m
        lifted = object_bottom_z >= self.support_height_m + self.lift_m
        self.held_for_s = self.held_for_s + dt if (lifted and self.grasped(data)) else 0.0
        self.succeeded = self.succeeded or self.held_for_s >= self.hold_s - 1e-9
        return self.succeeded

    @property
    def failed(self) -> bool:
        return False


class StopBallSuccess:
    """Appendix B, rolling ball: the gripper physically stops the ball, i.e. the ball's speed drops
    after its first contact with the gripper. Measured as: within ``window_s`` after the first
    contact, the speed falls below ``drop_ratio`` times the speed just before it. A first contact
    that does not slow the ball enough fails the episode.

    The static variant (``--env.speed_cm_s=0``, used to train and check the frozen VLA; the paper is
    silent on it): a resting ball cannot slow down, so there the gripper must reach the ball and keep
    it in place: for ``static_hold_s`` after first contact the ball stays within
    ``static_max_displacement_m`` of where it was touched. Displacement, not speed: a ball pinned
    under the palm reads 2-8 cm/s in ``qvel`` (it spins and jitters in the pressed contact) while it
    travels 2-6 mm in 0.5 s (measured on seeds 500005..500011); a ball knocked away leaves the
    centimetre at once.
    """

    window_s = 1.0
    drop_ratio = 0.5
    static_speed = 0.02  # m/s: below this just before contact, the ball counts as resting
    static_max_displacement_m = 0.01
    static_hold_s = 0.5

    def __init__(self, model: mujoco.MjModel, ball_body: int, ball_dof_adr: int) -> None:
        self.model = model
        self.ball_body = ball_body
        self.ball_dof_adr = ball_dof_adr
        self.is_gripper_body = np.zeros(model.nbody, dtype=bool)
        self.is_gripper_body[[model.body(HAND_BODY).id] + [model.body(n).id for n in FINGER_BODIES]] = True
        self.contact_time_s: float | None = None
        self.speed_before_contact = 0.0
        self.position_at_contact = np.zeros(3)
        self._last_speed = 0.0
        self.succeeded = False
        self.failed = False

    def on_substep(self, data: mujoco.MjData, time_s: float) -> None:
        """Catch the first contact at physics resolution (a bounce can be shorter than a control step)."""
        if (
            self.contact_time_s is None
            and self.is_gripper_body[bodies_touching(self.model, data, self.ball_body)].any()
        ):
            self.contact_time_s = time_s
            self.speed_before_contact = self._last_speed
            self.position_at_contact = data.xpos[self.ball_body].copy()

    def update(self, data: mujoco.MjData, time_s: float, dt: float) -> bool:
        """Per control step, after physics; returns whether the episode has succeeded."""
        del dt
        ball_speed = float(np.linalg.norm(data.qvel[self.ball_dof_adr : self.ball_dof_adr + 3]))
        if self.contact_time_s is not None and not (self.succeeded or self.failed):
            since_contact = time_s - self.contact_time_s
            if self.speed_before_contact < self.static_speed:  # static variant
                moved = float(np.linalg.norm(data.xpos[self.ball_body] - self.position_at_contact))
                self.failed = moved > self.static_max_displacement_m
                self.succeeded = not self.failed and since_contact >= self.static_hold_s
            elif ball_speed < self.drop_ratio * self.speed_before_contact:
                self.succeeded = True
            elif since_contact > self.window_s:
                self.failed = True
        self._last_speed = ball_speed
        return self.succeeded
