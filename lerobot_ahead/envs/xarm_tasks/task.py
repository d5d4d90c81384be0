"""What a physical xArm 7 task is in the twin: props, per-trial randomization, drive law, outcome.

Paper: Section 5 "Physical platform", Appendix B "Physical Robot Setup" and "Success Criteria /
Physical tasks". An :class:`XArmTask` is the task layer of the xArm 7 twin
(:class:`~lerobot_ahead.robots.xarm7.twin.XArm7Twin` owns the MuJoCo model and steps it; the
task adds its props to the scene, draws a trial, drives the conveyor or the launcher every physics
substep and judges the trial with the paper's criterion). The same task objects serve the driver's
twin backend (`--robot.sdk_backend=mujoco`) and the `lerobot-eval` env types.

Time ``t`` passed to a task is the time since the trial started, in simulated seconds.
"""

from __future__ import annotations

import abc
import enum
from dataclasses import dataclass
from typing import Any, ClassVar

import mujoco
import numpy as np

from lerobot_ahead.envs.scene import bodies_touching
from lerobot_ahead.sim.scene_builder import SceneBuilder
from lerobot_ahead.sim.xarm7 import (
    FINGER_BODIES,
    HAND_BODY,
    NET_BODY,
    PADDLE_BODY,
    net_attachment_xml,
    paddle_attachment_xml,
)


class Attachment(enum.StrEnum):
    """Appendix B "Gripper attachments": the bare gripper, a paddle between the fingers, a net."""

    GRIPPER = "gripper"
    PADDLE = "paddle"
    NET = "net"


@dataclass(frozen=True)
class XArmTaskSpec:
    """Static facts of a physical task.

    ``speed_settings_cm_s`` are the discrete settings of the speed-driven object (the lab conveyor:
    0 to 25 cm/s in 5 cm/s steps), ``trial_speeds_cm_s`` the ones a trial draws from when no speed is
    fixed; ``speed_range_cm_s`` a continuous range instead (the rolling ball). All are empty for the
    launcher tasks, whose randomization is the launch angle and speed.
    """

    env_type: str
    gym_task: str
    task_description: str  # the instruction recorded with the lab data (`--dataset.single_task`)
    attachment: Attachment
    episode_length: int  # control steps at 30 Hz
    speed_settings_cm_s: tuple[float, ...] = ()
    trial_speeds_cm_s: tuple[float, ...] = ()
    speed_range_cm_s: tuple[float, float] | None = None

    @property
    def has_speed(self) -> bool:
        return bool(self.speed_settings_cm_s) or self.speed_range_cm_s is not None

    def check_speed(self, speed_cm_s: float | None) -> None:
        """Raise unless ``speed_cm_s`` is None or a speed this task's hardware can run."""
        if speed_cm_s is None:
            return
        if self.speed_settings_cm_s and speed_cm_s not in self.speed_settings_cm_s:
            raise ValueError(
                f"--env.speed_cm_s={speed_cm_s}: the lab conveyor of {self.env_type} runs at "
                f"{list(self.speed_settings_cm_s)} cm/s only (Appendix B)"
            )
        if self.speed_range_cm_s is not None and not 0.0 <= speed_cm_s <= 2 * self.speed_range_cm_s[1]:
            raise ValueError(f"--env.speed_cm_s={speed_cm_s} is outside [0, {2 * self.speed_range_cm_s[1]}] cm/s")
        if not self.has_speed:
            raise ValueError(f"{self.env_type} has no speed setting (the launcher's angle and speed are drawn)")


class Outcome(enum.StrEnum):
    PENDING = "pending"
    SUCCESS = "success"
    FAILURE = "failure"


class XArmTask(abc.ABC):
    """Task layer; subclasses set ``spec`` and implement the abstract methods.

    Lifecycle: ``build`` (scene MJCF) -> ``bind`` (ids of the compiled model) -> per trial
    ``sample_trial`` + ``reset`` -> per physics substep ``drive`` and ``on_substep`` ->
    per control step ``update``. ``outcome`` and ``reason`` tell how the trial ended.
    """

    spec: ClassVar[XArmTaskSpec]

    def __init__(self) -> None:
        self.outcome = Outcome.PENDING
        self.reason = ""
        self.trial: Any = None

    # ------------------------------------------------------------------------------ scene
    def build(self, builder: SceneBuilder) -> None:
        """Add the props (and the gripper attachment) to the scene."""
        if self.spec.attachment is Attachment.PADDLE:
            builder.attach_to_hand(paddle_attachment_xml())
        elif self.spec.attachment is Attachment.NET:
            builder.attach_to_hand(net_attachment_xml())
        self.build_props(builder)

    @abc.abstractmethod
    def build_props(self, builder: SceneBuilder) -> None: ...

    def bind(self, model: mujoco.MjModel) -> None:
        """Cache ids; subclasses extend it. Gripper bodies count for "touched by the gripper"."""
        self.model = model
        names = [HAND_BODY, *FINGER_BODIES]
        names += [PADDLE_BODY] if self.spec.attachment is Attachment.PADDLE else []
        names += [NET_BODY] if self.spec.attachment is Attachment.NET else []
        self.gripper_mask = np.zeros(model.nbody, dtype=bool)
        self.gripper_mask[[model.body(n).id for n in names]] = True
        self.finger_ids = [model.body(n).id for n in FINGER_BODIES]

    # ------------------------------------------------------------------------------ trial
    @abc.abstractmethod
    def sample_trial(self, rng: np.random.Generator, speed_cm_s: float | None) -> Any:
        """Draw one trial's parameters (speed from ``trial_speeds_cm_s`` unless ``speed_cm_s`` is set)."""

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, trial: Any) -> None:
        """Place the props for ``trial`` (before ``mj_forward``) and clear the outcome."""
        self.trial = trial
        self.outcome, self.reason = Outcome.PENDING, ""
        self.place(model, data, trial)

    @abc.abstractmethod
    def place(self, model: mujoco.MjModel, data: mujoco.MjData, trial: Any) -> None: ...

    def drive(self, data: mujoco.MjData, t: float) -> None:  # noqa: B027 - optional hook
        """Per physics substep: drive the conveyor or the launcher (default: nothing)."""

    def on_substep(self, data: mujoco.MjData, t: float) -> None:  # noqa: B027 - optional hook
        """Every physics substep: catch short events (a first contact) at physics resolution."""

    @abc.abstractmethod
    def update(self, data: mujoco.MjData, t: float, dt: float) -> None:
        """After physics, per control step (``dt`` s since the last call): judge the trial."""

    @abc.abstractmethod
    def target_body(self) -> int:
        """Body id of the object the instruction is about (privileged: tests, experts)."""

    # ------------------------------------------------------------------------------ helpers
    @property
    def done(self) -> bool:
        return self.outcome is not Outcome.PENDING

    def succeed(self, reason: str) -> None:
        if not self.done:
            self.outcome, self.reason = Outcome.SUCCESS, reason

    def fail(self, reason: str) -> None:
        if not self.done:
            self.outcome, self.reason = Outcome.FAILURE, reason

    def touched_by_gripper(self, data: mujoco.MjData, body: int) -> bool:
        return bool(self.gripper_mask[bodies_touching(self.model, data, body)].any())

    def grasped(self, data: mujoco.MjData, body: int) -> bool:
        """Both fingers touch ``body``."""
        touching = bodies_touching(self.model, data, body)
        return all(finger in touching for finger in self.finger_ids)

    def draw_speed(self, rng: np.random.Generator, speed_cm_s: float | None) -> float:
        """The trial's speed in m/s: the fixed setting, else drawn from the spec's settings or range."""
        if speed_cm_s is None and self.spec.trial_speeds_cm_s:
            speed_cm_s = float(rng.choice(self.spec.trial_speeds_cm_s))
        elif speed_cm_s is None and self.spec.speed_range_cm_s is not None:
            speed_cm_s = float(rng.uniform(*self.spec.speed_range_cm_s))
        return float(speed_cm_s or 0.0) / 100.0


def free_joint_addresses(model: mujoco.MjModel, joint: str) -> tuple[int, int]:
    """(qpos address, dof address) of a free joint."""
    j = model.joint(joint)
    return int(j.qposadr[0]), int(j.dofadr[0])


def set_free_pose(data: mujoco.MjData, qpos_adr: int, dof_adr: int, position: np.ndarray, yaw: float = 0.0) -> None:
    """Place a free body at rest at ``position`` with heading ``yaw``."""
    data.qpos[qpos_adr : qpos_adr + 3] = position
    data.qpos[qpos_adr + 3 : qpos_adr + 7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    data.qvel[dof_adr : dof_adr + 6] = 0.0
