"""Franka Emika Panda arm and Franka Hand, built from Franka's published parameters.

Paper: Section 5 "Simulation" and Appendix B "Simulation Environments" (a Franka Emika Panda with a
parallel-jaw gripper). No mesh assets are copied from anywhere: the kinematic chain comes from the
modified Denavit-Hartenberg (Craig) table in Franka's documentation, the joint position, velocity,
acceleration and torque limits from its datasheet, and the link geometry is approximated by capsules
that enclose the real links closely enough for contact with the scene.

Modified DH: the frame of link i relative to link i-1 is ``Rx(alpha) Tx(a) Tz(d) Rz(q_i)``. In
MJCF terms each link body sits at ``pos = (a, -sin(alpha) d, cos(alpha) d)`` with orientation
``Rx(alpha)``, and its hinge is the local z axis.

The MJCF returned here is a fragment (body tree, actuators, contact exclusions) that
:mod:`lerobot_ahead.sim.scene_builder` places into a scene, so attachments (a paddle between the
fingers, a net) can be added to the hand body by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# (a [m], d [m], alpha [rad]) of links 1..7 and the flange, from Franka's modified DH table.
PANDA_DH: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
)
FLANGE_OFFSET_M = 0.107
HAND_TCP_OFFSET_M = 0.1034  # flange -> point between the fingertip pads (Franka Hand datasheet)

JOINT_NAMES: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINT_NAMES: tuple[str, str] = ("panda_finger_joint1", "panda_finger_joint2")
TCP_SITE = "panda_tcp"
HAND_BODY = "panda_hand"
FINGER_BODIES: tuple[str, str] = ("panda_leftfinger", "panda_rightfinger")


@dataclass(frozen=True)
class PandaLimits:
    """Franka Emika Panda limits from the robot's datasheet ("Robot and interface specifications").

    Joint limits are in rad, rad/s, rad/s^2 and N m. The Cartesian limits are the datasheet's
    (1.7 m/s, 13 m/s^2) capped lower by default: the paper's setup does not state its speed, and a
    1.0 m/s cap with 5 m/s^2 is what a Panda runs safely in a tabletop cell; both are configurable.
    Gripper: Franka Hand, 80 mm stroke, 70 N continuous force, width speed 0.1 m/s.
    """

    q_min: tuple[float, ...] = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
    q_max: tuple[float, ...] = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
    qd_max: tuple[float, ...] = (2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100)
    qdd_max: tuple[float, ...] = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
    tau_max: tuple[float, ...] = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
    ee_speed_max_m_s: float = 1.0
    ee_accel_max_m_s2: float = 5.0
    ee_yaw_rate_max_rad_s: float = 1.5
    gripper_width_max_m: float = 0.08
    gripper_speed_m_s: float = 0.1
    gripper_force_n: float = 70.0


# Joint configuration with the hand pointing straight down in front of the base ("ready" pose).
PANDA_HOME_Q: tuple[float, ...] = (0.0, -0.6, 0.0, -2.4, 0.0, 1.8, math.pi / 4)

# Link masses [kg] (Franka's identified inertial parameters, rounded) and capsule radii [m].
_LINK_MASS = (4.97, 0.65, 3.23, 3.59, 1.23, 1.67, 0.74)
_LINK_RADIUS = (0.065, 0.065, 0.06, 0.06, 0.055, 0.05, 0.045)
_POSITION_GAINS = (12000.0, 12000.0, 10000.0, 10000.0, 5000.0, 5000.0, 5000.0)

ARM_RGBA = "0.92 0.92 0.94 1"
JOINT_RGBA = "0.15 0.15 0.17 1"


def _quat_rx(alpha: float) -> str:
    return f"{math.cos(alpha / 2):.9f} {math.sin(alpha / 2):.9f} 0 0"


def _link_pos(a: float, d: float, alpha: float) -> np.ndarray:
    return np.array([a, -math.sin(alpha) * d, math.cos(alpha) * d])


def _fmt(v: np.ndarray | tuple[float, ...]) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def _hand_xml(limits: PandaLimits, hand_attachments: str) -> str:
    """Franka Hand on the flange: palm, two sliding fingers with friction pads, and the TCP site."""
    half_stroke = limits.gripper_width_max_m / 2
    finger_body = (
        '<body name="panda_{side}finger" pos="0 0 0.0584">'
        '<joint name="panda_finger_joint{idx}" type="slide" axis="0 {sign} 0" range="0 {stroke}" '
        'damping="8" armature="0.05"/>'
        '<geom name="panda_{side}finger_link" type="box" size="0.0105 0.008 0.024" pos="0 {y_link} 0.024" '
        'mass="0.015" rgba="{rgba}" contype="2" conaffinity="1" friction="1.2 0.01 0.001"/>'
        '<geom name="panda_{side}finger_pad" type="box" size="0.0105 0.003 0.012" pos="0 {y_pad} 0.033" '
        'mass="0.002" rgba="0.1 0.1 0.1 1" contype="2" conaffinity="1" friction="1.6 0.02 0.002" '
        'solref="0.004 1" solimp="0.95 0.99 0.001"/>'
        "</body>"
    )
    fingers = "".join(
        finger_body.format(
            side=side,
            idx=idx,
            sign=sign,
            stroke=half_stroke,
            y_link=_fmt((sign * 0.008,)),
            y_pad=_fmt((sign * 0.0025,)),
            rgba=ARM_RGBA,
        )
        for side, idx, sign in (("left", 1, 1), ("right", 2, -1))
    )
    return (
        f'<body name="{HAND_BODY}" pos="0 0 {FLANGE_OFFSET_M}" quat="{math.cos(-math.pi / 8):.9f} 0 0 '
        f'{math.sin(-math.pi / 8):.9f}" gravcomp="1">'
        '<geom name="panda_hand_palm" type="box" size="0.023 0.1 0.03" pos="0 0 0.03" mass="0.73" '
        f'rgba="{ARM_RGBA}" contype="2" conaffinity="1"/>'
        f'<site name="{TCP_SITE}" pos="0 0 {HAND_TCP_OFFSET_M}" size="0.004" rgba="1 0 0 0" group="5"/>'
        f"{fingers}{hand_attachments}</body>"
    )


def panda_body_xml(limits: PandaLimits, base_pos: tuple[float, float, float], hand_attachments: str = "") -> str:
    """The arm's body tree in MJCF, rooted at ``panda_link0`` placed at ``base_pos`` (world frame).

    ``hand_attachments`` is MJCF inserted inside the hand body (the paddle or net of later scenes).
    """
    closing = ""
    inner = ""
    for i, (a, d, alpha) in enumerate(PANDA_DH):
        child = PANDA_DH[i + 1] if i + 1 < len(PANDA_DH) else None
        child_pos = _link_pos(*child) if child else np.array([0.0, 0.0, FLANGE_OFFSET_M])
        inner += (
            f'<body name="panda_link{i + 1}" pos="{_fmt(_link_pos(a, d, alpha))}" quat="{_quat_rx(alpha)}" '
            'gravcomp="1">'
            f'<joint name="{JOINT_NAMES[i]}" axis="0 0 1" range="{limits.q_min[i]} {limits.q_max[i]}" '
            f'actuatorfrcrange="{-limits.tau_max[i]} {limits.tau_max[i]}" damping="2" armature="0.1"/>'
            f'<geom type="cylinder" size="{_LINK_RADIUS[i]} {_LINK_RADIUS[i]}" rgba="{JOINT_RGBA}" '
            'contype="2" conaffinity="1" mass="0.01"/>'
        )
        if np.linalg.norm(child_pos) > 1e-6:
            inner += (
                f'<geom type="capsule" fromto="0 0 0 {_fmt(child_pos)}" size="{_LINK_RADIUS[i]}" '
                f'rgba="{ARM_RGBA}" mass="{_LINK_MASS[i]}" contype="2" conaffinity="1"/>'
            )
        else:
            inner += (
                f'<geom type="sphere" size="{_LINK_RADIUS[i]}" rgba="{ARM_RGBA}" mass="{_LINK_MASS[i]}" '
                'contype="2" conaffinity="1"/>'
            )
        closing += "</body>"
    return (
        f'<body name="panda_link0" pos="{_fmt(base_pos)}">'
        '<geom type="cylinder" size="0.09 0.08" pos="0 0 0.08" rgba="0.92 0.92 0.94 1" mass="0.63" '
        'contype="2" conaffinity="1"/>'
        f"{inner}{_hand_xml(limits, hand_attachments)}{closing}</body>"
    )


def panda_actuator_xml(limits: PandaLimits) -> str:
    """Joint impedance servos and the two finger servos.

    Each arm joint gets ``tau = kp (q_ref - q) + kd (qd_ref - qd)`` from a position actuator and a
    velocity actuator (reference velocity fed forward, so a ramp is tracked without the lag that a
    position actuator's plain damping term causes), summed and capped at the datasheet torque by the
    joint's ``actuatorfrcrange``. Gravity is compensated on the links (``gravcomp``).
    """
    servos = "".join(
        f'<position name="act_{name}" joint="{name}" kp="{kp}" kv="0" ctrlrange="{lo} {hi}"/>'
        for name, kp, lo, hi in zip(JOINT_NAMES, _POSITION_GAINS, limits.q_min, limits.q_max, strict=True)
    )
    servos += "".join(
        f'<velocity name="act_vel_{name}" joint="{name}" kv="{kp / 10}" ctrlrange="{-qd} {qd}"/>'
        for name, kp, qd in zip(JOINT_NAMES, _POSITION_GAINS, limits.qd_max, strict=True)
    )
    half_force = limits.gripper_force_n / 2
    fingers = "".join(
        f'<position name="act_{name}" joint="{name}" kp="1500" kv="30" forcerange="{-half_force} {half_force}" '
        f'ctrlrange="0 {limits.gripper_width_max_m / 2}"/>'
        for name in FINGER_JOINT_NAMES
    )
    return servos + fingers


def panda_contact_exclusions() -> str:
    """The palm and the fingers touch by construction; their contacts are not physics."""
    return (
        f'<exclude body1="{HAND_BODY}" body2="panda_leftfinger"/>'
        f'<exclude body1="{HAND_BODY}" body2="panda_rightfinger"/>'
        '<exclude body1="panda_leftfinger" body2="panda_rightfinger"/>'
    )
