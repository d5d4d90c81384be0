"""UFACTORY xArm 7 with the xArm Gripper, built in code from UFACTORY's published parameters.

Paper: Section 5 "Physical platform" and Appendix B "Physical Robot Setup" (an xArm 7 with a
parallel-jaw gripper; a ping-pong paddle between the fingers for paddle hitting, a small soft net on
the gripper for projectile catching). No mesh is copied from anywhere:

- kinematic chain: the modified (Craig) Denavit-Hartenberg table of UFACTORY's "Kinematic and
  Dynamic Parameters of xArm 7" (d1 = 267, d3 = 293, a3 = 52.5, a4 = 77.5, d5 = 342.5, a6 = 76,
  d7 = 97 mm). Each link body sits at ``pos = (a, -sin(alpha) d, cos(alpha) d)`` with orientation
  ``Rx(alpha)`` and its hinge on the local z axis, as in :mod:`lerobot_ahead.sim.panda`. At q = 0 the
  flange is at (206, 0, 120.5) mm pointing down (roll = 180 deg), UFACTORY's zero pose;
- joint ranges: the xArm 7 user manual (J1, J3, J5, J7 +-360 deg, J2 -118..120, J4 -11..225,
  J6 -97..180 deg), the same as the SDK's own table; 180 deg/s per joint;
- link masses: UFACTORY's "Model 1" mass table; link geometry: capsules enclosing the real links;
- gripper: the xArm Gripper's 0-85 mm stroke on two sliding fingers, its TCP 172 mm from the
  flange (the offset UFACTORY Studio sets for the gripper).

Where UFACTORY publishes no number (joint torque caps, servo gains, gripper force and opening
speed), the value is an assumption named in :class:`XArm7Limits`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_ahead.sim.scene_builder import TABLE_TOP_Z, CameraPose, RobotMjcf

# (a [m], d [m], alpha [rad]) of joints 1..7, UFACTORY's modified DH table (row i: a_{i-1}, d_i, alpha_{i-1}).
XARM7_MDH: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.267, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.293, math.pi / 2),
    (0.0525, 0.0, math.pi / 2),
    (0.0775, 0.3425, math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.076, 0.097, -math.pi / 2),
)
XARM7_JOINT_RANGES_DEG: tuple[tuple[float, float], ...] = (
    (-360.0, 360.0),
    (-118.0, 120.0),
    (-360.0, 360.0),
    (-11.0, 225.0),
    (-360.0, 360.0),
    (-97.0, 180.0),
    (-360.0, 360.0),
)
_LINK_MASS_KG = (2.177, 1.716, 1.485, 1.574, 1.209, 1.214, 0.17)  # UFACTORY mass table, "Model 1"
_LINK_RADIUS_M = (0.06, 0.06, 0.05, 0.05, 0.045, 0.045, 0.04)
_SERVO_KP = (6000.0, 6000.0, 4000.0, 4000.0, 2500.0, 2500.0, 1500.0)

JOINT_NAMES: tuple[str, ...] = tuple(f"xarm_joint{i}" for i in range(1, 8))
FINGER_JOINT_NAMES: tuple[str, str] = ("xarm_finger_joint1", "xarm_finger_joint2")
FINGER_BODIES: tuple[str, str] = ("xarm_left_finger", "xarm_right_finger")
BASE_BODY = "xarm_link_base"
HAND_BODY = "xarm_gripper"
TCP_SITE = "xarm_tcp"
PADDLE_BODY = "xarm_paddle"
NET_BODY = "xarm_net"
ARM_RGBA = "0.88 0.88 0.9 1"
JOINT_RGBA = "0.2 0.2 0.22 1"
ROBOT_GEOM = 'contype="2" conaffinity="1"'  # collides with the world and objects, not with itself

# Appendix B "Camera": a RealSense D435 on a tripod about 1.2 m from the robot base, looking at the
# workspace in front of the robot: here 1.2 m from the base horizontally, slightly to its left, 0.75 m up.
LAB_CAMERA = CameraPose(position=(1.15, 0.35, 0.75), target=(0.35, 0.0, 0.2), fovy_deg=58.0)

# A ready pose in front of the base with the gripper pointing down: TCP at (0.40, 0.00, 0.30) m,
# roll = 180 deg, pitch = yaw = 0 (solved once with the twin's IK; a test checks it).
XARM7_HOME_Q: tuple[float, ...] = (0.0, -0.2685, 0.0, 1.0956, 0.0, 1.3641, 0.0)


@dataclass(frozen=True)
class XArm7Limits:
    """Published limits of the xArm 7 and xArm Gripper, plus the twin's stated assumptions.

    Published: joint ranges and 180 deg/s joint speed (user manual), 0-85 mm gripper stroke,
    172 mm gripper TCP offset. Assumed (no published figure): joint torque caps (the order of the
    xArm 7's three joint sizes; gravity is compensated on the links, so the caps only limit how hard
    the servos accelerate the arm and push on contacts), the gripper's force (30 N) and its opening
    speed at the SDK's top speed of 5000 r/min (0.1 m/s, scaled linearly with the set speed).
    """

    q_min: tuple[float, ...] = tuple(math.radians(lo) for lo, _ in XARM7_JOINT_RANGES_DEG)
    q_max: tuple[float, ...] = tuple(math.radians(hi) for _, hi in XARM7_JOINT_RANGES_DEG)
    qd_max: tuple[float, ...] = (math.pi,) * 7
    tau_max: tuple[float, ...] = (50.0, 50.0, 32.0, 32.0, 32.0, 20.0, 20.0)
    gripper_stroke_m: float = 0.085
    gripper_force_n: float = 30.0
    gripper_speed_max_m_s: float = 0.1
    tcp_offset_m: float = 0.172


def _fmt(values: np.ndarray | tuple[float, ...]) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _link_pos(a: float, d: float, alpha: float) -> np.ndarray:
    return np.array([a, -math.sin(alpha) * d, math.cos(alpha) * d])


def _quat_rx(alpha: float) -> str:
    return f"{math.cos(alpha / 2):.9f} {math.sin(alpha / 2):.9f} 0 0"


def _gripper_xml(limits: XArm7Limits, attachments: str) -> str:
    """xArm Gripper on the flange: a palm, two sliding fingers (opening = sum of the slides), the TCP."""
    half_stroke = limits.gripper_stroke_m / 2
    tcp = limits.tcp_offset_m
    finger = (
        '<body name="{name}" pos="0 0 0"><joint name="{joint}" type="slide" axis="0 {sign} 0" '
        f'range="0 {half_stroke}" damping="5" armature="0.02"/>'
        '<geom type="box" size="0.012 0.007 0.028" pos="0 {y} {z}" mass="0.04" rgba="{rgba}" '
        f'{ROBOT_GEOM} friction="1.5 0.02 0.002" solref="0.004 1" solimp="0.95 0.99 0.001"/></body>'
    )
    fingers = "".join(
        finger.format(name=name, joint=joint, sign=sign, y=sign * 0.007, z=_fmt((tcp - 0.005,)), rgba=JOINT_RGBA)
        for name, joint, sign in zip(FINGER_BODIES, FINGER_JOINT_NAMES, (1, -1), strict=True)
    )
    return (
        f'<body name="{HAND_BODY}" pos="0 0 0" gravcomp="1">'
        f'<geom type="cylinder" size="0.04 0.02" pos="0 0 0.02" mass="0.2" rgba="{JOINT_RGBA}" {ROBOT_GEOM}/>'
        f'<geom type="box" size="0.03 0.065 0.045" pos="0 0 0.085" mass="0.6" rgba="{ARM_RGBA}" {ROBOT_GEOM}/>'
        f'<site name="{TCP_SITE}" pos="0 0 {tcp}" size="0.004" rgba="1 0 0 0" group="5"/>'
        f"{fingers}{attachments}</body>"
    )


def xarm7_body_xml(limits: XArm7Limits, base_pos: tuple[float, float, float], attachments: str = "") -> str:
    """The arm's body tree rooted at ``xarm_link_base`` at ``base_pos``; ``attachments`` go in the gripper."""
    inner, closing = "", ""
    for i, (a, d, alpha) in enumerate(XARM7_MDH):
        child = _link_pos(*XARM7_MDH[i + 1]) if i + 1 < len(XARM7_MDH) else np.zeros(3)
        radius = _LINK_RADIUS_M[i]
        inner += (
            f'<body name="xarm_link{i + 1}" pos="{_fmt(_link_pos(a, d, alpha))}" quat="{_quat_rx(alpha)}" gravcomp="1">'
            f'<joint name="{JOINT_NAMES[i]}" axis="0 0 1" range="{limits.q_min[i]:.6f} {limits.q_max[i]:.6f}" '
            f'actuatorfrcrange="{-limits.tau_max[i]} {limits.tau_max[i]}" damping="1" armature="0.05"/>'
            f'<geom type="cylinder" size="{radius} {radius * 0.9:.4f}" rgba="{JOINT_RGBA}" mass="0.01" {ROBOT_GEOM}/>'
        )
        shape = f'type="capsule" fromto="0 0 0 {_fmt(child)}"' if np.linalg.norm(child) > 1e-6 else 'type="sphere"'
        inner += f'<geom {shape} size="{radius * 0.9:.4f}" rgba="{ARM_RGBA}" mass="{_LINK_MASS_KG[i]}" {ROBOT_GEOM}/>'
        closing += "</body>"
    return (
        f'<body name="{BASE_BODY}" pos="{_fmt(base_pos)}">'
        f'<geom type="cylinder" size="0.075 0.06" pos="0 0 0.06" rgba="{ARM_RGBA}" mass="2.0" {ROBOT_GEOM}/>'
        f"{inner}{_gripper_xml(limits, attachments)}{closing}</body>"
    )


def xarm7_actuator_xml(limits: XArm7Limits) -> str:
    """Joint servos (position reference plus fed-forward reference velocity) and the finger servos.

    ``tau = kp (q_ref - q) + (kp / 20) (qd_ref - qd)``, capped by each joint's ``actuatorfrcrange``;
    gravity is compensated on the links (``gravcomp``), as the xArm's controller does.
    """
    servos = "".join(
        f'<position name="act_{n}" joint="{n}" kp="{kp}" kv="0" ctrlrange="{lo:.6f} {hi:.6f}"/>'
        for n, kp, lo, hi in zip(JOINT_NAMES, _SERVO_KP, limits.q_min, limits.q_max, strict=True)
    )
    servos += "".join(
        f'<velocity name="act_vel_{n}" joint="{n}" kv="{kp / 20}" ctrlrange="{-qd:.6f} {qd:.6f}"/>'
        for n, kp, qd in zip(JOINT_NAMES, _SERVO_KP, limits.qd_max, strict=True)
    )
    half_force = limits.gripper_force_n / 2
    servos += "".join(
        f'<position name="act_{n}" joint="{n}" kp="800" kv="20" forcerange="{-half_force} {half_force}" '
        f'ctrlrange="0 {limits.gripper_stroke_m / 2}"/>'
        for n in FINGER_JOINT_NAMES
    )
    return servos


def xarm7_contact_exclusions() -> str:
    """Gripper parts touch by construction; their contacts are not physics."""
    pairs = [(HAND_BODY, FINGER_BODIES[0]), (HAND_BODY, FINGER_BODIES[1]), FINGER_BODIES, ("xarm_link7", HAND_BODY)]
    return "".join(f'<exclude body1="{a}" body2="{b}"/>' for a, b in pairs)


def robot_body_ids(model: mujoco.MjModel) -> list[int]:
    """Ids of the xArm's bodies (its base and everything below it) in a compiled scene."""
    base = model.body(BASE_BODY).id
    return [b for b in range(model.nbody) if model.body_rootid[b] == base]


def xarm7_mjcf(limits: XArm7Limits | None = None) -> RobotMjcf:
    """The xArm 7 for :class:`~lerobot_ahead.sim.scene_builder.SceneBuilder` (``robot=``)."""
    limits = limits or XArm7Limits()
    return RobotMjcf(
        body_xml=xarm7_body_xml(limits, (0.0, 0.0, TABLE_TOP_Z), "{hand_attachments}"),
        actuator_xml=xarm7_actuator_xml(limits),
        contact_xml=xarm7_contact_exclusions(),
        base_body=BASE_BODY,
    )


# ------------------------------------------------------------------------------------ attachments
# Both face the gripper's +x axis, which is the world +x axis (towards the launcher) in the ready pose.
PADDLE_BLADE_RADIUS_M = 0.075  # a regulation ping-pong blade is about 15 x 16 cm
PADDLE_BLADE_CENTER_Z_M = 0.30  # in the gripper frame: handle clamped between the fingertips, blade beyond
NET_RIM_RADIUS_M = 0.07
NET_DEPTH_M = 0.09
NET_CENTER_M = (0.03, 0.0, 0.23)  # rim centre in the gripper frame
NET_AXIS = (1.0, 0.0, -0.5)  # mouth direction in the gripper frame: forward and (pointing down) up
NET_SOFT_CONTACT = 'solref="0.03 1.5" solimp="0.6 0.9 0.01" friction="1.5 0.05 0.01"'


def paddle_attachment_xml(limits: XArm7Limits | None = None) -> str:
    """A ping-pong paddle clamped between the fingers (welded to the gripper; face normal = gripper x)."""
    limits = limits or XArm7Limits()
    handle_z = limits.tcp_offset_m + 0.03
    return (
        f'<body name="{PADDLE_BODY}" pos="0 0 0">'
        f'<geom name="paddle_handle" type="box" size="0.012 0.012 0.05" pos="0 0 {handle_z:.4f}" mass="0.04" '
        f'rgba="0.55 0.35 0.2 1" {ROBOT_GEOM}/>'
        f'<geom name="paddle_blade" type="cylinder" size="{PADDLE_BLADE_RADIUS_M} 0.006" '
        f'pos="0 0 {PADDLE_BLADE_CENTER_Z_M}" quat="0.70710678 0 0.70710678 0" mass="0.05" rgba="0.8 0.1 0.1 1" '
        f'solref="0.004 0.15" friction="0.8 0.01 0.001" {ROBOT_GEOM}/></body>'
    )


def net_frame() -> tuple[np.ndarray, np.ndarray]:
    """Rim centre (3,) and rotation (3, 3) of the net in the gripper frame; local +z is the mouth normal."""
    z_axis = np.asarray(NET_AXIS, float) / np.linalg.norm(NET_AXIS)
    x_axis = np.cross([0.0, 1.0, 0.0], z_axis)
    x_axis /= np.linalg.norm(x_axis)
    return np.asarray(NET_CENTER_M, float), np.stack([x_axis, np.cross(z_axis, x_axis), z_axis], axis=1)


def net_attachment_xml(segments: int = 12) -> str:
    """A small soft net: a rim and a bag of damped, soft walls (the ball is absorbed, not bounced).

    The walls are 1.5 cm thick so a ball at launcher speed (~6 m/s, 1.25 cm per physics step) cannot
    pass through them between two steps.
    """
    center, rotation = net_frame()
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.flatten())
    half_side = NET_RIM_RADIUS_M * math.tan(math.pi / segments) + 0.008
    walls = ""
    for k in range(segments):
        angle = 2 * math.pi * k / segments
        c, s = math.cos(angle), math.sin(angle)
        walls += (
            f'<geom type="box" size="0.0075 {half_side:.4f} {NET_DEPTH_M / 2}" '
            f'pos="{(NET_RIM_RADIUS_M + 0.0075) * c:.4f} {(NET_RIM_RADIUS_M + 0.0075) * s:.4f} {-NET_DEPTH_M / 2}" '
            f'quat="{math.cos(angle / 2):.6f} 0 0 {math.sin(angle / 2):.6f}" mass="0.004" '
            f'rgba="0.15 0.55 0.25 0.55" {NET_SOFT_CONTACT} {ROBOT_GEOM}/>'
        )
    bottom = (
        f'<geom type="cylinder" size="{NET_RIM_RADIUS_M + 0.015} 0.0075" pos="0 0 {-NET_DEPTH_M - 0.0075}" '
        f'mass="0.01" rgba="0.15 0.55 0.25 0.8" {NET_SOFT_CONTACT} {ROBOT_GEOM}/>'
    )
    mount = (  # a rod from the palm to the rim, in the gripper frame
        f'<geom type="capsule" fromto="0 0 0.12 {center[0]:.4f} 0 {center[2] - 0.02:.4f}" size="0.008" '
        f'mass="0.02" rgba="0.3 0.3 0.3 1" {ROBOT_GEOM}/>'
    )
    return (
        f'{mount}<body name="{NET_BODY}" pos="{_fmt(center)}" quat="{_fmt(quat)}">'
        f'<site name="xarm_net_mouth" size="0.005" rgba="0 1 0 0" group="5"/>{walls}{bottom}</body>'
    )
