"""Rotation helpers in the xArm's roll/pitch/yaw convention.

UFACTORY's roll, pitch and yaw rotate about the fixed base X, Y and Z axes in that order, so
`R = Rz(yaw) @ Ry(pitch) @ Rx(roll)` (scipy's extrinsic "xyz"). Angles are radians. Used by the
Cartesian step guard (`safety.cap_rotation_step`) to limit how far one action may turn the hand.
"""

from __future__ import annotations

import numpy as np


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of `rpy = (roll, pitch, yaw)`."""
    roll, pitch, yaw = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(rotation: np.ndarray) -> np.ndarray:
    """`(roll, pitch, yaw)` of a rotation matrix; at pitch = +-pi/2 roll absorbs the yaw."""
    pitch = np.arcsin(np.clip(-rotation[2, 0], -1.0, 1.0))
    if abs(np.cos(pitch)) < 1e-9:  # gimbal lock: only roll - yaw (or roll + yaw) is defined
        roll = np.arctan2(-rotation[1, 2], rotation[1, 1])
        return np.array([roll, pitch, 0.0])
    roll = np.arctan2(rotation[2, 1], rotation[2, 2])
    yaw = np.arctan2(rotation[1, 0], rotation[0, 0])
    return np.array([roll, pitch, yaw])


def rotation_log(rotation: np.ndarray) -> np.ndarray:
    """Axis-angle vector (3,) of a rotation matrix: its direction is the axis, its norm the angle."""
    cos_angle = np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos_angle))
    if angle < 1e-9:
        return np.zeros(3)
    if np.pi - angle < 1e-6:  # half-turn: take the axis from the symmetric part
        axis = np.sqrt(np.clip((np.diag(rotation) + 1.0) / 2.0, 0.0, None))
        pivot = int(np.argmax(axis))
        for i in range(3):
            if i != pivot and rotation[pivot, i] + rotation[i, pivot] < 0:
                axis[i] = -axis[i]
        return axis / np.linalg.norm(axis) * angle
    skew = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0], rotation[1, 0] - rotation[0, 1]])
    return skew / (2.0 * np.sin(angle)) * angle


def rotation_exp(axis_angle: np.ndarray) -> np.ndarray:
    """Rotation matrix of an axis-angle vector (Rodrigues' formula)."""
    angle = float(np.linalg.norm(axis_angle))
    if angle < 1e-12:
        return np.eye(3)
    x, y, z = axis_angle / angle
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def rotation_between(rpy_from: np.ndarray, rpy_to: np.ndarray) -> np.ndarray:
    """Axis-angle vector, in the base frame, turning orientation `rpy_from` into `rpy_to`."""
    return rotation_log(rpy_to_matrix(rpy_to) @ rpy_to_matrix(rpy_from).T)
