# SPDX-License-Identifier: BSD-3-Clause
"""Grasp quality from point contacts: the Ferrari-Canny epsilon (friction cones linearised)
and how squarely the thumb opposes the other fingers. No ROS here."""
from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

try:
    from scipy.spatial import QhullError
except ImportError:  # older scipy
    from scipy.spatial.qhull import QhullError

# The thumb must work against another finger: their contact normals at least ~80 degrees apart
# (-n_t . n_f >= this). Antipodal pairs score 1; the paper authors' goal for a standing can (the
# thumb on its top, the fingers on its side: 90 degrees) passes, a thumb beside the fingers does not.
OPPOSITION_MIN = -0.17


def grasp_quality(points, normals, friction: float = 0.5, cone_edges: int = 8, torque_scale=None,
                  centre=None) -> float:
    """The Ferrari-Canny epsilon of point contacts with Coulomb friction.

    points (n, 3): the contacts; normals (n, 3): the object's outward surface normals there
    (the finger pushes along -normal). Each friction cone is linearised into `cone_edges`
    edge forces of unit normal component; their wrenches (f, (p - c) x f / torque_scale)
    about the object's centre c (`centre`; None: the contacts' centroid), torque_scale the
    object's largest radius (None: the largest |p - c|). Returns the radius of the largest
    ball about the origin inside the convex hull of the wrenches (6-D), 0 when the origin is
    not strictly inside or the hull is degenerate (e.g. two point contacts: the torsion about
    the line joining them is never resisted).
    """
    p = np.atleast_2d(np.asarray(points, float))
    n = np.atleast_2d(np.asarray(normals, float))
    if len(p) == 0 or p.shape != n.shape or p.shape[1] != 3:
        return 0.0
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    c = p.mean(axis=0) if centre is None else np.asarray(centre, float)
    r = p - c
    scale = float(np.linalg.norm(r, axis=1).max()) if torque_scale is None else float(torque_scale)
    if not scale > 0:
        scale = 1.0
    # Two tangents per contact.
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    ang = 2.0 * np.pi * np.arange(int(cone_edges)) / int(cone_edges)
    f = (-n[:, None] + float(friction) * (np.cos(ang)[None, :, None] * t1[:, None]
                                          + np.sin(ang)[None, :, None] * t2[:, None])).reshape(-1, 3)
    tau = np.cross(np.repeat(r, len(ang), axis=0), f) / scale
    w = np.hstack([f, tau])
    try:
        hull = ConvexHull(w)
    except (QhullError, ValueError):
        return 0.0
    eps = float(np.min(-hull.equations[:, -1]))
    return eps if eps > 1e-12 else 0.0


def opposition(contacts) -> float:
    """How squarely the thumb opposes another finger: the largest -n_t . n_f over a thumb
    contact t and another finger's contact f (outward normals; 1 antipodal, <= 0 none).
    contacts: [{"normal", "thumb": whether the contact is the thumb's, ...}]."""
    thumb = [c["normal"] for c in contacts if c["thumb"]]
    other = [c["normal"] for c in contacts if not c["thumb"]]
    if not thumb or not other:
        return 0.0
    return float(np.max(-np.asarray(thumb) @ np.asarray(other).T))
