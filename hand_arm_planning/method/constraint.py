# SPDX-License-Identifier: BSD-3-Clause
"""The palm's virtual constraint (paper Sec. IV): the line of sight x_p points at P_W.

The constrained palm poses form a 4-D submanifold of SE(3), parameterised by the palm
origin O_p = (x, y, z) and the roll alpha about x_p. With r the unit vector from O_p to
P_W, the sight frame's orientation is

    R_sight = Rot(alpha, r) Rot(beta, n) R_ref          (Eqs. 2-5)

where R_ref is a reference sight orientation whose x axis x_ref defines alpha = 0,
n = x_ref x r / |x_ref x r| and beta the angle from x_ref to r: Rot(beta, n) turns x_ref onto
r (the paper's R_1), Rot(alpha, r) rolls about it (R_2). The palm pose follows from the
fixed palm -> sight transform of the URDF. The map is smooth except where r = -x_ref
(beta = pi), which samplers avoid.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from hand_arm_planning.robot.kernels.rotation import rotation_about
from hand_arm_planning.robot.transforms import axis_angle_matrix, invert
from hand_arm_planning.yamlio import excerpt

SIGHT_DISTANCE = 0.14  # P is 14 cm along x_p from the palm origin (paper Sec. II)
# Palm origins whose direction to P_W is within this of -x_ref (1 + cos) are off the chart's
# use: (x, y, z, alpha) is singular at the antipode of the reference line of sight.
ANTIPODE_MARGIN = 0.05


@njit(cache=True, nogil=True, inline="always")
def _align_onto(x_ref, perp, rx, ry, rz, out):
    """out <- Rot(beta, n), the rotation taking x_ref onto the unit vector r: n = x_ref x r /
    |x_ref x r|, cos(beta) = x_ref . r, sin(beta) = |x_ref x r| (perp where r is parallel to x_ref)."""
    cx = x_ref[1] * rz - x_ref[2] * ry
    cy = x_ref[2] * rx - x_ref[0] * rz
    cz = x_ref[0] * ry - x_ref[1] * rx
    s = math.sqrt(cx * cx + cy * cy + cz * cz)
    beta = math.atan2(s, rx * x_ref[0] + ry * x_ref[1] + rz * x_ref[2])
    if s > 1e-12:
        rotation_about(cx / s, cy / s, cz / s, math.cos(beta), math.sin(beta), out)
    else:
        rotation_about(perp[0], perp[1], perp[2], math.cos(beta), math.sin(beta), out)


@njit(cache=True, nogil=True)
def palm_poses_kernel(xyz, alpha, target, x_ref, perp, reference, sight_to_palm, out):
    """Compiled Eq. 4 for N palm origins: out (N, 4, 4) = [Rot(alpha, r) Rot(beta, n) R_ref | O_p]
    @ sight_to_palm (see PalmConstraint.sight_rotation; perp: the fixed axis used where r is
    parallel to x_ref). numpy's cost per call dominated the planner's many small batches.
    Returns -1, or the index of the first origin at the target (closer than 1e-9 m: the
    direction to P_W is undefined; out is then not filled from there on)."""
    align = np.empty((3, 3))
    roll = np.empty((3, 3))
    tmp = np.empty((3, 3))
    sight = np.empty((3, 3))
    for i in range(xyz.shape[0]):
        dx, dy, dz = target[0] - xyz[i, 0], target[1] - xyz[i, 1], target[2] - xyz[i, 2]
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        if dist < 1e-9:
            return i
        rx, ry, rz = dx / dist, dy / dist, dz / dist
        _align_onto(x_ref, perp, rx, ry, rz, align)
        rotation_about(rx, ry, rz, math.cos(alpha[i]), math.sin(alpha[i]), roll)
        for a in range(3):
            for b in range(3):
                tmp[a, b] = roll[a, 0] * align[0, b] + roll[a, 1] * align[1, b] + roll[a, 2] * align[2, b]
        for a in range(3):
            for b in range(3):
                sight[a, b] = tmp[a, 0] * reference[0, b] + tmp[a, 1] * reference[1, b] + tmp[a, 2] * reference[2, b]
        for a in range(3):
            for b in range(4):
                out[i, a, b] = (sight[a, 0] * sight_to_palm[0, b] + sight[a, 1] * sight_to_palm[1, b]
                                + sight[a, 2] * sight_to_palm[2, b])
            out[i, a, 3] += xyz[i, a]
        out[i, 3, 0] = 0.0
        out[i, 3, 1] = 0.0
        out[i, 3, 2] = 0.0
        out[i, 3, 3] = 1.0
    return -1


@njit(cache=True, nogil=True)
def palm_coordinates_kernel(palms, palm_to_sight, target, x_ref, perp, reference, out):
    """Compiled inverse of the map (PalmConstraint.coordinates): out (N, 4) = (x, y, z, alpha)
    of palm poses (N, 4, 4). The roll is measured on the reference y axis turned onto r (normal
    to r), against the sight frame's y axis projected normal to r (a pose off the constraint:
    the nearest constrained pose's roll)."""
    align = np.empty((3, 3))
    sight = np.empty((3, 4))
    for i in range(palms.shape[0]):
        for a in range(3):  # sight = palm @ palm_to_sight (rows 0..2)
            for b in range(4):
                sight[a, b] = (palms[i, a, 0] * palm_to_sight[0, b] + palms[i, a, 1] * palm_to_sight[1, b]
                               + palms[i, a, 2] * palm_to_sight[2, b] + palms[i, a, 3] * palm_to_sight[3, b])
        dx, dy, dz = target[0] - sight[0, 3], target[1] - sight[1, 3], target[2] - sight[2, 3]
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        rx, ry, rz = dx / dist, dy / dist, dz / dist
        _align_onto(x_ref, perp, rx, ry, rz, align)
        # y0: column 1 of Rot(beta, n) @ R_ref; y1: the sight's y axis, projected normal to r.
        y0x = align[0, 0] * reference[0, 1] + align[0, 1] * reference[1, 1] + align[0, 2] * reference[2, 1]
        y0y = align[1, 0] * reference[0, 1] + align[1, 1] * reference[1, 1] + align[1, 2] * reference[2, 1]
        y0z = align[2, 0] * reference[0, 1] + align[2, 1] * reference[1, 1] + align[2, 2] * reference[2, 1]
        along = sight[0, 1] * rx + sight[1, 1] * ry + sight[2, 1] * rz
        y1x, y1y, y1z = sight[0, 1] - along * rx, sight[1, 1] - along * ry, sight[2, 1] - along * rz
        crx = y0y * y1z - y0z * y1y
        cry = y0z * y1x - y0x * y1z
        crz = y0x * y1y - y0y * y1x
        out[i, 0] = sight[0, 3]
        out[i, 1] = sight[1, 3]
        out[i, 2] = sight[2, 3]
        out[i, 3] = math.atan2(crx * rx + cry * ry + crz * rz, y0x * y1x + y0y * y1y + y0z * y1z)


def warm_up() -> None:
    """Load (or compile) the map's kernels once per process, outside any plan's time."""
    palm_poses_kernel(np.zeros((1, 3)), np.zeros(1), np.ones(3), np.array([1.0, 0.0, 0.0]),
                      np.array([0.0, 1.0, 0.0]), np.eye(3), np.eye(4), np.empty((1, 4, 4)))
    palm_coordinates_kernel(np.tile(np.eye(4), (1, 1, 1)), np.eye(4), np.ones(3), np.array([1.0, 0.0, 0.0]),
                            np.array([0.0, 1.0, 0.0]), np.eye(3), np.empty((1, 4)))


class PalmConstraint:
    """Pointing constraint towards `target` (P_W, world frame).

    palm_to_sight: the fixed 4x4 palm -> sight frame transform (rotation only here).
    reference_sight: a world rotation of the sight frame that fixes alpha = 0 (the
    planner uses the goal's, so the goal has alpha = 0). min_distance: palm origins closer
    than this to P_W are not allowed (the direction to P_W degenerates there).
    """

    def __init__(self, target, palm_to_sight: np.ndarray, reference_sight: np.ndarray,
                 min_distance: float = 0.05):
        target = np.asarray(target, float)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise ValueError(f"target_point must be 3 finite numbers, got {excerpt(target)}")
        self.target = target
        self.palm_to_sight = np.asarray(palm_to_sight, float)
        self.sight_to_palm = invert(self.palm_to_sight)
        self.reference = np.asarray(reference_sight, float)[:3, :3]
        self.x_ref = np.ascontiguousarray(self.reference[:, 0])
        self.min_distance = float(min_distance)
        # beta = 0 or pi: any axis perpendicular to x_ref works (a fixed one, for determinism).
        perp = np.cross(self.x_ref, [0.0, 0.0, 1.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(self.x_ref, [0.0, 1.0, 0.0])
        self._perp = perp / np.linalg.norm(perp)
        self._reference = np.ascontiguousarray(self.reference)
        self._sight_to_palm = np.ascontiguousarray(self.sight_to_palm)
        self._palm_to_sight = np.ascontiguousarray(self.palm_to_sight, dtype=float)

    # -------------------------------------------------------------- the map
    def _align(self, r):
        """Rot(beta, n): rotations (N, 3, 3) taking x_ref onto the unit vectors r (N, 3)."""
        cross = np.cross(self.x_ref, r)
        s = np.linalg.norm(cross, axis=1)
        c = r @ self.x_ref
        beta = np.arctan2(s, c)
        n = np.empty_like(r)
        ok = s > 1e-12
        n[ok] = cross[ok] / s[ok, None]
        n[~ok] = self._perp
        return axis_angle_matrix(n, beta)

    def sight_rotation(self, xyz, alpha) -> np.ndarray:
        """(N, 3, 3) sight orientations for palm origins xyz (N, 3) and rolls alpha (N,)."""
        xyz = np.atleast_2d(np.asarray(xyz, float))
        alpha = np.atleast_1d(np.asarray(alpha, float))
        d = self.target - xyz
        dist = np.linalg.norm(d, axis=1)
        if np.any(dist < 1e-9):
            raise ValueError("palm origin at the target point: the direction to P_W is undefined")
        r = d / dist[:, None]
        return axis_angle_matrix(r, alpha) @ self._align(r) @ self.reference

    def palm_pose_on_constraint(self, xyz, alpha) -> np.ndarray:
        """World palm poses (N, 4, 4) whose x_p points at P_W (paper Eq. 4): the sight frame
        (origin: the palm origin, orientation: `sight_rotation`) times the sight -> palm
        transform; one compiled pass (palm_poses_kernel)."""
        xyz = np.ascontiguousarray(np.atleast_2d(np.asarray(xyz, float)))
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise ValueError(f"palm origins must have shape (N, 3), got {xyz.shape}")
        # A fresh array: numba compiles a separate version for read-only arrays (a broadcast
        # view) or other strides, and warm_up loads only this one.
        alphas = np.empty(len(xyz))
        alphas[:] = np.asarray(alpha, float)
        alpha = alphas
        out = np.empty((len(xyz), 4, 4))
        # the kernel tests the distance to P_W too (a numpy norm here cost twice the kernel)
        if palm_poses_kernel(xyz, alpha, self.target, self.x_ref, self._perp, self._reference, self._sight_to_palm,
                             out) >= 0:
            raise ValueError("palm origin at the target point: the direction to P_W is undefined")
        return out

    def coordinates(self, palm_pose) -> np.ndarray:
        """(x, y, z, alpha) of palm pose(s) (N, 4, 4) -> (N, 4); the inverse of the map.

        For a pose off the constraint, alpha is the roll of the nearest constrained pose
        with the same origin (the start configuration uses this)."""
        palm_pose = np.asarray(palm_pose, float)
        single = palm_pose.ndim == 2
        palms = np.ascontiguousarray(palm_pose[None] if single else palm_pose, dtype=float)
        if palms.ndim != 3 or palms.shape[1:] != (4, 4):
            raise ValueError(f"palm poses must have shape (N, 4, 4) or (4, 4), got {palm_pose.shape}")
        # Rot(alpha, r) = R_sight R_ref^T Rot(beta, n)^T restricted to the plane normal to r;
        # measured on the reference y axis, which is normal to r after alignment (compiled:
        # a reused roadmap's query reads its kept nodes' coordinates, a few poses a call).
        out = np.empty((len(palms), 4))
        palm_coordinates_kernel(palms, self._palm_to_sight, self.target, self.x_ref, self._perp, self._reference, out)
        return out[0] if single else out

    def pointing_error(self, sight_pose) -> np.ndarray:
        """Angle [rad] between x_p and the direction to P_W, for sight pose(s) (..., 4, 4)."""
        sight_pose = np.asarray(sight_pose, float)
        d = self.target - sight_pose[..., :3, 3]
        x = sight_pose[..., :3, 0]
        cross = np.linalg.norm(np.cross(x, d), axis=-1)
        return np.arctan2(cross, np.sum(x * d, axis=-1))

    def residual(self, sight_pose):
        """The constraint as equations, for projection-based planners: f = [y_s . r, z_s . r]
        (zero iff x_p is parallel to r, the unit vector to P_W; |f| = sin(pointing error) near
        the manifold), x_p . r (> 0 on the right side, not the antipode) and |P_W - o|, for
        sight pose(s) (..., 4, 4)."""
        sight_pose = np.asarray(sight_pose, float)
        d = self.target - sight_pose[..., :3, 3]
        dist = np.linalg.norm(d, axis=-1)
        r = d / np.maximum(dist, 1e-12)[..., None]
        f = np.stack([np.sum(sight_pose[..., :3, 1] * r, axis=-1), np.sum(sight_pose[..., :3, 2] * r, axis=-1)], -1)
        return f, np.sum(sight_pose[..., :3, 0] * r, axis=-1), dist

    def residual_jacobian(self, sight_pose, jacobian) -> np.ndarray:
        """(2, dof) Jacobian of `residual`'s f for one sight pose and its (6, dof) frame
        Jacobian (angular rows first, as HandArmKinematics.sight_jacobian): with w, v the
        frame's angular and linear velocity, dy = w x y, dz = w x z, dr = -(I - r r^T) v / |d|."""
        sight_pose = np.asarray(sight_pose, float)
        o, y, z = sight_pose[:3, 3], sight_pose[:3, 1], sight_pose[:3, 2]
        d = self.target - o
        dist = max(float(np.linalg.norm(d)), 1e-12)
        r = d / dist
        w, v = jacobian[:3], jacobian[3:]
        dr = -(v - np.outer(r, r @ v)) / dist  # (3, dof)
        return np.stack([r @ np.cross(w.T, y).T + y @ dr, r @ np.cross(w.T, z).T + z @ dr])

    def distance_to_target(self, xyz) -> np.ndarray:
        d = self.target - np.atleast_2d(xyz)
        return np.sqrt((d * d).sum(axis=1))  # np.linalg.norm's own sum, without its call overhead

    def off_antipode(self, xyz, margin: float = ANTIPODE_MARGIN) -> np.ndarray:
        """(N,) True for the palm origins xyz (N, 3) whose direction to P_W keeps `margin`
        (1 + cos) from -x_ref, the chart's singular antipode."""
        d = self.target - np.atleast_2d(xyz)
        r = d / np.maximum(np.sqrt((d * d).sum(axis=1)), 1e-12)[:, None]
        return r @ self.x_ref > -1 + margin
