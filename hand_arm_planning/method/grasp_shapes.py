# SPDX-License-Identifier: BSD-3-Clause
"""An object's geometry for grasping (method/grasps.py): centre, support function, surface
normals, widths, the hand's orientation classes and the object's symmetries. No ROS here."""
from __future__ import annotations

import math

import numpy as np

from hand_arm_planning.robot.transforms import axis_angle_matrix

CYLINDER_TILTS = (0.0, 0.25, -0.25)  # rad: the wrap axis tilted from a cylinder's (a box's) axis about the grip
SPHERE_AXES = 24  # a sphere's or a mesh's wrap axes (a Fibonacci sphere)


class ObjectShape:
    """The target's geometry: centre, support function, surface normals, widths."""

    def __init__(self, obstacle):
        self.o = obstacle
        self.kind = obstacle.type
        self.pose = np.asarray(obstacle.pose, float)
        self.rot = self.pose[:3, :3]
        self.centre = self.pose[:3, 3].copy()
        size = tuple(float(s) for s in obstacle.size)
        self.size = size
        if self.kind == "mesh":
            import trimesh
            mesh = trimesh.load(obstacle.mesh_file, force="mesh")
            verts = np.asarray(mesh.vertices, float) * np.asarray(obstacle.mesh_scale, float)
            hull = trimesh.Trimesh(verts, np.asarray(mesh.faces)).convex_hull
            self.verts = np.asarray(hull.vertices, float) @ self.rot.T + self.pose[:3, 3]
            self.face_normals = np.asarray(hull.face_normals, float) @ self.rot.T
            self.face_offsets = np.einsum("fi,fi->f", self.face_normals,
                                          self.verts[np.asarray(hull.faces)[:, 0]])
            self.centre = self.verts.mean(axis=0) if not hull.is_volume else (
                np.asarray(hull.center_mass, float) @ self.rot.T + self.pose[:3, 3])

    @property
    def signature(self) -> tuple:
        """What the hand-object results depend on: the kind, the size, a mesh's file (its path,
        size and modification time) and scale."""
        mesh = None
        if self.kind == "mesh":
            import os
            st = os.stat(self.o.mesh_file)
            mesh = (str(self.o.mesh_file), st.st_size, st.st_mtime_ns, tuple(np.asarray(self.o.mesh_scale, float)))
        return (self.kind, self.size, mesh)

    def support(self, w) -> np.ndarray:
        """(N,) max over the object's points x of (x - centre) . w for unit directions w (N, 3)."""
        w = np.atleast_2d(w)
        if self.kind == "sphere":
            return np.full(len(w), self.size[0])
        if self.kind == "box":
            return np.abs(w @ self.rot) @ (0.5 * np.asarray(self.size))
        if self.kind == "cylinder":
            a = np.clip(w @ self.rot[:, 2], -1.0, 1.0)
            return self.size[0] * np.sqrt(1.0 - a * a) + 0.5 * self.size[1] * np.abs(a)
        return ((self.verts - self.centre) @ w.T).max(axis=0)

    @property
    def radius(self) -> float:
        """The object's largest radius about its centre."""
        if self.kind == "sphere":
            return self.size[0]
        if self.kind == "box":
            return 0.5 * float(np.linalg.norm(self.size))
        if self.kind == "cylinder":
            return float(math.hypot(self.size[0], 0.5 * self.size[1]))
        return float(np.linalg.norm(self.verts - self.centre, axis=1).max())

    def too_wide(self, span: float) -> bool:
        """True when no grasping direction is narrower than the span (or it is a table or floor:
        larger than the span in two dimensions)."""
        if self.kind == "sphere":
            return 2 * self.size[0] > span
        if self.kind == "cylinder":
            return 2 * self.size[0] > span
        if self.kind == "box":
            return sorted(self.size)[1] > span
        widths = self.support(self.face_normals) + self.support(-self.face_normals)
        return float(widths.min()) > span

    def normal(self, point) -> np.ndarray:
        """The outward surface normal (3,) at a point on (or near) the surface."""
        p = np.asarray(point, float)
        if self.kind == "mesh":
            return self.face_normals[int(np.argmax(self.face_normals @ p - self.face_offsets))].copy()
        local = self.rot.T @ (p - self.centre)
        if self.kind == "sphere":
            n = local
        elif self.kind == "box":
            h = 0.5 * np.asarray(self.size)
            i = int(np.argmin(np.abs(h - np.abs(local))))
            n = np.zeros(3)
            n[i] = 1.0 if local[i] >= 0 else -1.0
        else:
            r, half = self.size[0], 0.5 * self.size[1]
            radial = math.hypot(local[0], local[1])
            if abs(r - radial) <= abs(half - abs(local[2])) and radial > 1e-12:
                n = np.array([local[0], local[1], 0.0])
            else:
                n = np.array([0.0, 0.0, 1.0 if local[2] >= 0 else -1.0])
        n = self.rot @ n
        return n / np.linalg.norm(n)

    def classes(self, spins: int = 12):
        """(wrap, grip): world unit vectors (K, 3) each: the hand's orientations relative to the
        object, one per class that `symmetries` does not map onto another. A cylinder: its axis
        along the wrap axis (both signs, tilted by CYLINDER_TILTS), the grip across it; a box:
        each of its axes along the wrap axis, the grip onto each face pair around it (tilted);
        a sphere: one; a mesh: wrap axes over the sphere (SPHERE_AXES), spins // 4 grips each."""
        rot = self.rot
        if self.kind == "cylinder":
            w, g, _ = _axis_frames(rot[:, 2], rot[:, 0], rot[:, 1], (0.0,), CYLINDER_TILTS)
            # Across: the grip across a diameter, the palm over either end (a grasp from above).
            across_w = np.array([rot[:, 0], rot[:, 0]])
            across_g = np.array([rot[:, 1], -rot[:, 1]])
            return np.concatenate([w, across_w]), np.concatenate([g, across_g])
        if self.kind == "box":
            out = [_axis_frames(rot[:, j], rot[:, (j + 1) % 3], rot[:, (j + 2) % 3], (0.0, np.pi / 2),
                                CYLINDER_TILTS, signs=(1.0,))[:2] for j in range(3)]
            return tuple(np.concatenate(x) for x in zip(*out))
        if self.kind == "sphere":
            return np.array([rot[:, 0]]), np.array([rot[:, 1]])
        n_spin = max(1, int(spins) // 4)
        out = []
        for a in _fibonacci_axes(SPHERE_AXES):
            e1, e2 = _orthonormal(a)
            w, g, _ = _axis_frames(a, e1, e2, np.arange(n_spin) * (2 * np.pi / n_spin), (0.0,), signs=(1.0,))
            out.append((w, g))
        return tuple(np.concatenate(x) for x in zip(*out))

    def symmetries(self, spins: int = 12) -> np.ndarray:
        """(M, 3, 3) world rotations about the centre that map the object onto itself (the first
        the identity), applied to every class: a cylinder's `spins` turns about its axis (and
        its half turn about a diameter: the classes hold both axis signs); a box's half turns
        about its axes; a sphere's orientations (SPHERE_AXES axes, spins // 2 turns each); a
        mesh: the identity only."""
        rot = self.rot
        if self.kind == "cylinder":
            return np.array([axis_angle_matrix(rot[:, 2], 2 * np.pi * k / int(spins)) for k in range(int(spins))])
        if self.kind == "box":
            return np.array([np.eye(3)] + [rot @ np.diag(d) @ rot.T
                                           for d in ((1, -1, -1), (-1, 1, -1), (-1, -1, 1))], float)
        if self.kind == "sphere":
            n_spin = max(1, int(spins) // 2)
            out = []
            for a in _fibonacci_axes(SPHERE_AXES):
                e1, e2 = _orthonormal(a)
                for k in range(n_spin):
                    phi = 2 * np.pi * k / n_spin
                    g = math.cos(phi) * e1 + math.sin(phi) * e2
                    out.append(np.stack([a, g, np.cross(a, g)], axis=1) @ rot.T)
            return np.array(out)
        return np.eye(3)[None]


def _axis_frames(axis, e1, e2, spins, tilts, signs=(1.0, -1.0)):
    """(wrap, grip, spin) world unit vectors (K, 3), (K, 3), (K,): the wrap axis along +-axis
    (tilted by each of `tilts` about the grip direction), the grip direction orthogonal to
    the axis, spun about it by each of `spins` from e1 (towards e2)."""
    wraps, grips, out_spin = [], [], []
    for s in signs:
        for phi in spins:
            g = math.cos(phi) * e1 + math.sin(phi) * e2
            side = np.cross(axis, g)
            for tau in tilts:
                wraps.append(s * (math.cos(tau) * axis + math.sin(tau) * side))
                grips.append(g)
                out_spin.append(phi)
    return np.array(wraps), np.array(grips), np.array(out_spin)


def _fibonacci_axes(n: int) -> np.ndarray:
    i = np.arange(int(n)) + 0.5
    z = 1.0 - 2.0 * i / int(n)
    t = np.pi * (1.0 + 5.0 ** 0.5) * i
    rr = np.sqrt(1.0 - z * z)
    return np.stack([rr * np.cos(t), rr * np.sin(t), z], axis=1)


def _orthonormal(a) -> tuple:
    helper = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(helper, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(a, e1)
