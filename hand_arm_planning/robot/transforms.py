# SPDX-License-Identifier: BSD-3-Clause
"""Small rigid-transform helpers shared by the scene, collision and constraint code."""
from __future__ import annotations

import math

import numpy as np


def rpy_matrix(rpy) -> np.ndarray:
    """3x3 rotation of URDF roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def matrix_rpy(R) -> list:
    """URDF roll-pitch-yaw of a rotation (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    R = np.asarray(R, float)
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    if abs(R[2, 0]) < 1.0 - 1e-12:
        roll, yaw = math.atan2(R[2, 1], R[2, 2]), math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: yaw absorbs the roll
        roll, yaw = 0.0, math.atan2(-R[0, 1], R[1, 1])
    return [roll, pitch, yaw]


def pose_matrix(xyz=(0, 0, 0), rpy=(0, 0, 0)) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rpy_matrix(rpy)
    t[:3, 3] = np.asarray(xyz, float)
    return t


def unit_quaternion_matrix(xyzw) -> np.ndarray:
    """Rotation(s) of unit quaternion(s) (x, y, z, w): (..., 4) -> (..., 3, 3)."""
    q = np.asarray(xyzw, float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


def quaternion_rotation(xyzw, where: str = "quaternion") -> np.ndarray:
    """3x3 rotation of a quaternion (x, y, z, w) of any finite, non-zero size: the one check of
    a quaternion from a user (API, CLI and node). It is scaled by its largest absolute
    component before it is normalised, so that components near 1e308 neither overflow the norm
    (which made (1e200, 1e200, 0, 0) the identity) nor underflow it; ValueError naming `where`
    for a non-finite or zero quaternion."""
    try:
        q = np.array(xyzw, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: a quaternion is 4 numbers (x, y, z, w), got {xyzw!r:.80}") from None
    if q.shape != (4,):
        raise ValueError(f"{where}: a quaternion is 4 numbers (x, y, z, w), got {q.size}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{where}: the quaternion has non-finite components {q.tolist()}")
    biggest = float(np.abs(q).max())
    if biggest == 0.0:
        raise ValueError(f"{where}: the quaternion is zero (x=y=z=w=0); a unit quaternion is needed, "
                         "e.g. (0, 0, 0, 1) for no rotation")
    q = q / biggest  # now the largest |component| is 1: the norm is in [1, 2]
    return unit_quaternion_matrix(q / np.linalg.norm(q))


def invert(t: np.ndarray) -> np.ndarray:
    """Inverse of rigid transform(s), (..., 4, 4)."""
    out = np.zeros_like(t)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -(rt @ t[..., :3, 3, None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def axis_angle_matrix(axis, angle) -> np.ndarray:
    """Rotation(s) by angle(s) about unit axis/axes (Rodrigues); (..., 3) and (...) -> (..., 3, 3)."""
    axis = np.asarray(axis, float)
    angle = np.asarray(angle, float)
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    c, s = np.cos(angle), np.sin(angle)
    cc = 1 - c
    return np.stack([
        np.stack([c + x * x * cc, x * y * cc - z * s, x * z * cc + y * s], -1),
        np.stack([y * x * cc + z * s, c + y * y * cc, y * z * cc - x * s], -1),
        np.stack([z * x * cc - y * s, z * y * cc + x * s, c + z * z * cc], -1)], -2)
