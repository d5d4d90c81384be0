"""Compose a MuJoCo scene: table, Panda, fixed third-person camera, lights, and task props.

Paper: Appendix B "Simulation Environments" (a Panda with a parallel-jaw gripper and a fixed
third-person RGB camera at 224x224; procedurally generated scenes). Every scene of the benchmark is
the same cell (table, robot, camera, lights) plus a few :class:`Prop` objects, so later scenes add a
box, an occluder, a deflector or a peg array as one more ``Prop``, and a paddle or a net with
:meth:`SceneBuilder.attach_to_hand`.

Rendering follows DESIGN.md's CPU measurements: the offscreen buffer is sized to the image, and
multisampling, shadows and textures are off with coarse tessellation (measured here: ~2 ms per
224x224 frame of this scene under EGL, against ~6 ms with textures and default tessellation).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from lerobot_ahead.sim.panda import (
    PandaLimits,
    panda_actuator_xml,
    panda_body_xml,
    panda_contact_exclusions,
)

CAMERA_NAME = "front"
KEY_LIGHT_NAME = "key_light"
TABLE_TOP_Z = 0.0  # the robot base and the table top share z = 0 (robot base frame = world frame)

# Geoms of the robot collide with the world, never with each other (contype 2 / conaffinity 1);
# world and object geoms use contype 1 / conaffinity 3 so they collide with both.
OBJECT_COLLISION = 'contype="1" conaffinity="3"'
VISUAL_ONLY = 'contype="0" conaffinity="0"'


@dataclass(frozen=True)
class Prop:
    """A piece of MJCF that a task adds to the scene: bodies, assets, actuators, contact rules."""

    name: str
    body_xml: str
    asset_xml: str = ""
    actuator_xml: str = ""
    contact_xml: str = ""


@dataclass(frozen=True)
class CameraPose:
    """A look-at camera in the world (robot base) frame."""

    position: tuple[float, float, float] = (1.2, 0.45, 0.9)
    target: tuple[float, float, float] = (0.38, 0.0, 0.22)
    fovy_deg: float = 60.0


def look_at_quaternion(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """MuJoCo camera quaternion (w, x, y, z) looking from ``position`` at ``target`` with z up.

    A MuJoCo camera looks along its local -z axis with +y up in the image.
    """
    forward = np.asarray(target, float) - np.asarray(position, float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rotation_camera_to_world = np.stack([right, up, -forward], axis=1)  # columns: cam x, y, z
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation_camera_to_world.flatten())
    return quat


@dataclass(frozen=True)
class RobotMjcf:
    """The robot's part of a scene: body tree (rooted at ``base_body``), actuators, contact rules.

    ``body_xml`` may contain the placeholder ``{hand_attachments}`` where attachments go.
    """

    body_xml: str
    actuator_xml: str
    contact_xml: str
    base_body: str


def panda_mjcf(limits: PandaLimits) -> RobotMjcf:
    """The Franka Panda of the simulated benchmark (paper Appendix B)."""
    return RobotMjcf(
        body_xml=panda_body_xml(limits, (0.0, 0.0, TABLE_TOP_Z), "{hand_attachments}"),
        actuator_xml=panda_actuator_xml(limits),
        contact_xml=panda_contact_exclusions(),
        base_body="panda_link0",
    )


@dataclass
class SceneBuilder:
    """Builds the MJCF of one scene and compiles it.

    The physics step is 1/480 s (16 substeps per 30 Hz control step), which keeps grasp contacts
    stable with MuJoCo's default soft constraints.
    """

    image_size: int = 224
    timestep_s: float = 1.0 / 480.0
    limits: PandaLimits = field(default_factory=PandaLimits)
    camera: CameraPose = field(default_factory=CameraPose)
    props: list[Prop] = field(default_factory=list)
    hand_attachments: list[str] = field(default_factory=list)
    robot: RobotMjcf | None = None  # default: the Panda with ``limits``

    def add(self, prop: Prop) -> SceneBuilder:
        if any(p.name == prop.name for p in self.props):
            raise ValueError(f"A prop named {prop.name!r} is already in the scene; prop names must be unique.")
        self.props.append(prop)
        return self

    def attach_to_hand(self, body_xml: str) -> SceneBuilder:
        """Add MJCF inside the Panda hand body (e.g. a paddle between the fingers, a net)."""
        self.hand_attachments.append(body_xml)
        return self

    def to_xml(self) -> str:
        robot = self.robot or panda_mjcf(self.limits)
        robot_body = robot.body_xml.replace("{hand_attachments}", "".join(self.hand_attachments))
        cam_quat = look_at_quaternion(np.array(self.camera.position), np.array(self.camera.target))
        props = self.props
        return f"""
<mujoco model="ahead_dynamic_scene">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{self.timestep_s}" integrator="implicitfast" cone="elliptic" impratio="5"/>
  <visual>
    <global offwidth="{self.image_size}" offheight="{self.image_size}"/>
    <quality offsamples="0" shadowsize="0" numslices="10" numstacks="3" numquads="1"/>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
  </visual>
  <asset>
    {"".join(p.asset_xml for p in props)}
  </asset>
  <worldbody>
    <light name="{KEY_LIGHT_NAME}" directional="true" pos="0 0 3" dir="-0.3 -0.2 -1"
      diffuse="0.7 0.7 0.7" specular="0.1 0.1 0.1"/>
    <camera name="{CAMERA_NAME}" mode="fixed" pos="{" ".join(map(str, self.camera.position))}"
      quat="{" ".join(f"{x:.8f}" for x in cam_quat)}" fovy="{self.camera.fovy_deg}"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.75" rgba="0.30 0.31 0.34 1" {OBJECT_COLLISION}/>
    <geom name="table" type="box" size="0.75 0.9 0.02" pos="0.45 0 -0.02" rgba="0.62 0.52 0.40 1"
      friction="0.6 0.005 0.0001" {OBJECT_COLLISION}/>
    {robot_body}
    {"".join(p.body_xml for p in props)}
  </worldbody>
  <actuator>
    {robot.actuator_xml}
    {"".join(p.actuator_xml for p in props)}
  </actuator>
  <contact>
    {robot.contact_xml}
    <exclude body1="world" body2="{robot.base_body}"/>
    {"".join(p.contact_xml for p in props)}
  </contact>
</mujoco>
"""

    def build(self) -> mujoco.MjModel:
        xml = self.to_xml()
        try:
            return mujoco.MjModel.from_xml_string(xml)
        except ValueError as err:
            raise ValueError(
                f"The scene's MJCF did not compile ({err}). Props: {[p.name for p in self.props]}"
            ) from err
