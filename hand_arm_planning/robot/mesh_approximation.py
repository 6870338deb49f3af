# SPDX-License-Identifier: BSD-3-Clause
"""A robot link's collision mesh as a capsule that holds it, with the bound of the error.

The compiled collision kernels check primitives exactly (box, cylinder, sphere, capsule) and
leave meshes to python-fcl one configuration at a time, which a robot made of meshes would pay
on every check. So a URDF collision mesh of the robot (not an obstacle's) is replaced, when the
model is read, by an enclosing capsule for the kernels and its convex hull for python-fcl (the
point queries: a contact's nearest point); the capsule: its axis the principal axis of the mesh's convex hull,
its radius the largest distance of a hull vertex from that axis, its two ends as close as every
vertex allows. The capsule contains the mesh (it contains every vertex, and a capsule is
convex), so a configuration found free is free; the price is the volume it adds, bounded by
`error`: the largest distance from a point of the capsule's surface to the mesh's convex hull
(sampled on 2,000 points of the surface and measured exactly by python-fcl), stated for each
mesh (`LinkGeometry.approximation`, `hand-arm-plan robot check`).
"""
from __future__ import annotations

import fcl
import numpy as np

from hand_arm_planning.yamlio import one_line

__all__ = ["enclosing_capsule", "fcl_mesh", "load_mesh", "SURFACE_SAMPLES"]

SURFACE_SAMPLES = 2000


def load_mesh(mesh_file, scale):
    """(vertices (V, 3) scaled, triangles (T, 3)) of a mesh file; ValueError naming it."""
    import trimesh  # comes with yourdfpy; only needed for mesh obstacles

    try:
        mesh = trimesh.load(mesh_file, force="mesh")
    except Exception as exc:
        raise ValueError(f"mesh file {mesh_file}: cannot be read: {one_line(exc, 200)}") from None
    try:
        verts = np.asarray(mesh.vertices, float) * np.asarray(scale, float)
        tris = np.asarray(mesh.faces, np.int64)
    except (AttributeError, TypeError, ValueError) as exc:
        raise ValueError(f"mesh file {mesh_file}: not a triangle mesh: {one_line(exc, 200)}") from None
    if len(verts) == 0 or len(tris) == 0 or tris.ndim != 2 or tris.shape[1] != 3:
        raise ValueError(f"mesh file {mesh_file}: no triangles")
    if not np.all(np.isfinite(verts)):
        raise ValueError(f"mesh file {mesh_file}: vertices not finite")
    return verts, tris


def fcl_mesh(points, triangles):
    """A python-fcl model of a triangle mesh (an obstacle's, or a robot mesh's convex hull)."""
    m = fcl.BVHModel()
    m.beginModel(len(points), len(triangles))
    m.addSubModel(np.asarray(points, float), np.asarray(triangles, np.int64))
    m.endModel()
    return m


def enclosing_capsule(vertices: np.ndarray):
    """(frame 4x4 in the mesh's frame: the capsule's centre, its axis the frame's z; radius;
    length of the axis segment; error [m]: see the module docstring; the convex hull (points
    (H, 3) in the capsule's frame, triangles (T, 3)), None for a flat mesh) of mesh vertices
    (V, 3)."""
    from scipy.spatial import ConvexHull, QhullError

    v = np.asarray(vertices, float)
    try:
        hull = ConvexHull(v)
        pts = v[hull.vertices]
    except (QhullError, ValueError):  # flat or degenerate: every vertex counts
        hull, pts = None, v
    centre = pts.mean(axis=0)
    d = pts - centre
    _, _, vt = np.linalg.svd(d, full_matrices=False)
    axis = vt[0] / np.linalg.norm(vt[0])
    s = d @ axis
    rho = np.linalg.norm(d - s[:, None] * axis, axis=1)
    radius = float(max(rho.max(), 1e-9))
    reach = np.sqrt(np.maximum(radius ** 2 - rho ** 2, 0.0))
    hi, lo = float(np.max(s - reach)), float(np.min(s + reach))  # the ends every vertex allows
    if lo > hi:
        lo = hi = 0.5 * (lo + hi)
    frame = np.eye(4)
    z = axis
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    frame[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    frame[:3, 3] = centre + axis * 0.5 * (lo + hi)
    length = hi - lo
    radius += 1e-6  # a micrometre more, the ends kept: mesh files store float32 vertices
    error = _error(frame, radius, length, v if hull is None else v[hull.vertices], hull)
    mesh = None
    if hull is not None:
        inv = np.linalg.inv(frame)
        mesh = (np.asarray(hull.points, float) @ inv[:3, :3].T + inv[:3, 3], np.asarray(hull.simplices, np.int64))
    return frame, radius, float(length), error, mesh


def _error(frame, radius, length, pts, hull) -> float:
    """The largest distance from sampled points of the capsule's surface to the convex hull."""
    rng = np.random.default_rng(0)
    # Points of the surface, by area: the cylinder's side and the two half-sphere caps.
    n_side = int(round(SURFACE_SAMPLES * length / (length + 2.0 * radius)))
    theta = rng.uniform(0.0, 2.0 * np.pi, n_side)
    side = np.column_stack([radius * np.cos(theta), radius * np.sin(theta),
                            rng.uniform(-0.5, 0.5, n_side) * length])
    u = rng.normal(size=(SURFACE_SAMPLES - n_side, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    caps = u * radius
    caps[:, 2] += np.where(u[:, 2] >= 0.0, 0.5, -0.5) * length
    local = np.vstack([side, caps])
    world = local @ frame[:3, :3].T + frame[:3, 3]
    if hull is None:
        return float(np.min(np.linalg.norm(world[:, None] - pts[None], axis=2), axis=1).max())
    body = fcl.CollisionObject(fcl_mesh(hull.points, hull.simplices))
    point = fcl.CollisionObject(fcl.Sphere(1e-9))
    request, worst = fcl.DistanceRequest(), 0.0
    inside = hull.equations[:, :3] @ world.T + hull.equations[:, 3:4]  # (F, S) <= 0 inside
    for k in np.flatnonzero((inside > 1e-12).any(axis=0)):
        point.setTranslation(world[k])
        result = fcl.DistanceResult()
        worst = max(worst, fcl.distance(point, body, request, result))
    return float(worst)
