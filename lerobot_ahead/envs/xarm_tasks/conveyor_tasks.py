"""The two conveyor pick-and-place tasks of the physical evaluation.

Paper: Section 5 "Physical platform" tasks (i) and (ii), Table "physical" (static object / moving
box, static box / moving object, and the conveyor speed sweep 0-25 cm/s), Appendix B "Conveyor"
and "Success Criteria / Physical tasks":

- ``xarm_conveyor_to_box`` (moving ducky, static box): "picking the ducky off the moving conveyor
  and placing it in the static box". Success: the ducky rests inside the box, released (no gripper
  contact), for ``SETTLE_S``. Failure: the ducky rides out of the workspace or falls to the floor.
- ``xarm_box_on_conveyor`` (static ducky, moving box): "picking the static ducky and placing it in
  the box as the box moves along the conveyor, with the ducky remaining inside as the box leaves the
  workspace". Judged once, when the box leaves the workspace: success iff the ducky is inside it and
  not held. At 0 cm/s (the sweep's first point) the box never leaves, so the trial succeeds when the
  ducky has rested inside the still box for ``SETTLE_S``.

The belt runs along +y at one of the lab conveyor's settings, 5-25 cm/s per trial unless fixed.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_ahead.envs.xarm_tasks.props import (
    BELT_START_OFFSET_M,
    BELT_TOP_Z_M,
    CONVEYOR_X_M,
    DUCKY_HALF_HEIGHT_M,
    BoxFrame,
    conveyor_prop,
    ducky_prop,
    static_box_prop,
)
from lerobot_ahead.envs.xarm_tasks.task import Attachment, XArmTask, XArmTaskSpec, free_joint_addresses, set_free_pose
from lerobot_ahead.sim.scene_builder import SceneBuilder

CONVEYOR_SETTINGS_CM_S = (0.0, 5.0, 10.0, 15.0, 20.0, 25.0)  # Appendix B: 0-25 cm/s in 5 cm/s steps
MOVING_SETTINGS_CM_S = CONVEYOR_SETTINGS_CM_S[1:]
WORKSPACE_EXIT_Y_M = 0.55  # the belt leaves the robot's workspace (the safety box spans |y| <= 0.6)
SETTLE_S = 0.5  # a placed ducky must rest in the box this long (it has stopped bouncing)
FLOOR_Z_M = -0.1


@dataclass(frozen=True)
class ConveyorTrial:
    speed_m_s: float
    ducky_position: np.ndarray  # (3,) world, at rest
    ducky_yaw: float
    box_position: np.ndarray  # (3,) world, centre of the box floor


class _ConveyorTask(XArmTask):
    """Shared layer: the belt, the ducky and one open box."""

    box_body = ""

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        self._ducky = model.body("ducky").id
        self._ducky_qpos, self._ducky_dof = free_joint_addresses(model, "ducky_free")
        belt = model.joint("belt_slide")
        self._belt_qpos, self._belt_dof = int(belt.qposadr[0]), int(belt.dofadr[0])
        self._box = model.body(self.box_body).id
        self._settled_s = 0.0

    def target_body(self) -> int:
        return self._ducky

    def drive(self, data: mujoco.MjData, t: float) -> None:
        speed = self.trial.speed_m_s
        data.qpos[self._belt_qpos] = BELT_START_OFFSET_M + speed * max(t, 0.0)
        data.qvel[self._belt_dof] = speed

    def place(self, model: mujoco.MjModel, data: mujoco.MjData, trial: ConveyorTrial) -> None:
        self._settled_s = 0.0
        data.qpos[self._belt_qpos] = BELT_START_OFFSET_M
        set_free_pose(data, self._ducky_qpos, self._ducky_dof, trial.ducky_position, trial.ducky_yaw)

    def box_frame(self, data: mujoco.MjData) -> BoxFrame:
        return BoxFrame(data.xpos[self._box].copy())

    def ducky_in_box(self, data: mujoco.MjData) -> bool:
        """Inside the box's walls and released (the gripper does not touch it)."""
        inside = self.box_frame(data).contains(data.xpos[self._ducky])
        return inside and not self.touched_by_gripper(data, self._ducky)

    def settled_in_box(self, data: mujoco.MjData, dt: float) -> bool:
        self._settled_s = self._settled_s + dt if self.ducky_in_box(data) else 0.0
        return self._settled_s >= SETTLE_S - 1e-9

    def ducky_fell(self, data: mujoco.MjData) -> bool:
        return bool(data.xpos[self._ducky][2] < FLOOR_Z_M)


class ConveyorToBoxTask(_ConveyorTask):
    spec = XArmTaskSpec(
        env_type="xarm_conveyor_to_box",
        gym_task="XArmConveyorToBox-v0",
        task_description="pick the ducky off the moving conveyor and place it in the box",
        attachment=Attachment.GRIPPER,
        episode_length=450,
        speed_settings_cm_s=CONVEYOR_SETTINGS_CM_S,
        trial_speeds_cm_s=MOVING_SETTINGS_CM_S,
    )
    box_body = "static_box"

    def build_props(self, builder: SceneBuilder) -> None:
        builder.add(conveyor_prop(carried_box=False))
        builder.add(static_box_prop())
        builder.add(ducky_prop())

    def sample_trial(self, rng: np.random.Generator, speed_cm_s: float | None) -> ConveyorTrial:
        speed = self.draw_speed(rng, speed_cm_s)
        y_start = -rng.uniform(0.3, 0.45) if speed > 0 else rng.uniform(-0.2, 0.2)
        ducky = np.array([CONVEYOR_X_M + rng.uniform(-0.02, 0.02), y_start, BELT_TOP_Z_M + DUCKY_HALF_HEIGHT_M])
        box = np.array([rng.uniform(0.25, 0.32), rng.uniform(-0.25, 0.25), 0.001])
        return ConveyorTrial(speed, ducky, float(rng.uniform(-np.pi, np.pi)), box)

    def place(self, model: mujoco.MjModel, data: mujoco.MjData, trial: ConveyorTrial) -> None:
        model.body_pos[self._box] = trial.box_position
        super().place(model, data, trial)

    def update(self, data: mujoco.MjData, t: float, dt: float) -> None:
        ducky = data.xpos[self._ducky]
        if self.settled_in_box(data, dt):
            self.succeed("the ducky rests in the static box")
        elif ducky[1] > WORKSPACE_EXIT_Y_M and ducky[2] < BELT_TOP_Z_M + 0.06:
            self.fail("the ducky rode out of the workspace on the conveyor")
        elif self.ducky_fell(data):
            self.fail("the ducky fell to the floor")


class BoxOnConveyorTask(_ConveyorTask):
    spec = XArmTaskSpec(
        env_type="xarm_box_on_conveyor",
        gym_task="XArmBoxOnConveyor-v0",
        task_description="pick the ducky and place it in the box moving on the conveyor",
        attachment=Attachment.GRIPPER,
        episode_length=600,
        speed_settings_cm_s=CONVEYOR_SETTINGS_CM_S,
        trial_speeds_cm_s=MOVING_SETTINGS_CM_S,
    )
    box_body = "belt_box"

    def build_props(self, builder: SceneBuilder) -> None:
        builder.add(conveyor_prop(carried_box=True))
        builder.add(ducky_prop())

    def sample_trial(self, rng: np.random.Generator, speed_cm_s: float | None) -> ConveyorTrial:
        speed = self.draw_speed(rng, speed_cm_s)
        y_box = -rng.uniform(0.25, 0.4) if speed > 0 else rng.uniform(-0.2, 0.2)
        ducky = np.array([rng.uniform(0.25, 0.32), rng.uniform(-0.2, 0.2), DUCKY_HALF_HEIGHT_M + 0.001])
        box = np.array([CONVEYOR_X_M, y_box, BELT_TOP_Z_M])
        return ConveyorTrial(speed, ducky, float(rng.uniform(-np.pi, np.pi)), box)

    def place(self, model: mujoco.MjModel, data: mujoco.MjData, trial: ConveyorTrial) -> None:
        model.body_pos[self._box] = [0.0, trial.box_position[1] - BELT_START_OFFSET_M, 0.0]  # on the belt
        super().place(model, data, trial)

    def update(self, data: mujoco.MjData, t: float, dt: float) -> None:
        if self.trial.speed_m_s == 0.0:
            if self.settled_in_box(data, dt):
                self.succeed("the ducky rests in the (still) box")
        elif data.xpos[self._box][1] > WORKSPACE_EXIT_Y_M:
            if self.ducky_in_box(data):
                self.succeed("the ducky is inside the box as it leaves the workspace")
            else:
                self.fail("the box left the workspace without the ducky inside")
        if self.ducky_fell(data):
            self.fail("the ducky fell to the floor")
