"""Matplotlib drawings of the robot's collision boxes and the scene (no screen needed)."""
from __future__ import annotations

import itertools

import numpy as np

_CUBE = np.array(list(itertools.product((-1, 1), repeat=3)), float)
_FACES = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]


def _use_agg():
    import matplotlib
    matplotlib.use("Agg")


def box_faces(pose, half):
    corners = (_CUBE * half) @ pose[:3, :3].T + pose[:3, 3]
    return [corners[f] for f in _FACES]


def cylinder_faces(pose, radius, length, n=16):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(n)], 1)
    bottom = ring - [0, 0, length / 2]
    top = ring + [0, 0, length / 2]
    to_world = lambda p: p @ pose[:3, :3].T + pose[:3, 3]
    bottom, top = to_world(bottom), to_world(top)
    sides = [np.array([bottom[i], bottom[(i + 1) % n], top[(i + 1) % n], top[i]]) for i in range(n)]
    return sides + [bottom, top]


def draw_robot(ax, checker, q, color="#c8a020", hand_color="#8090a0", alpha=0.9, hand_only=False,
               frame=None):
    """Draw the collision boxes of configuration q on a 3-D axis; returns the box centres.

    hand_only: draw just the hand's links; frame: a 4x4 applied on the left of every pose
    (e.g. the inverse palm pose, to draw the hand in its own frame).
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    gp = checker.geometry_poses(np.asarray(q)[None])[0]
    if frame is not None:
        gp = frame @ gp
    faces, colours = [], []
    for g in range(gp.shape[0]):
        if hand_only and not checker._geom_is_hand[g]:
            continue
        f = box_faces(gp[g], checker._geom_half[g])
        faces += f
        colours += [hand_color if checker._geom_is_hand[g] else color] * len(f)
    ax.add_collection3d(Poly3DCollection(faces, facecolors=colours, edgecolors="k",
                                         linewidths=0.2, alpha=alpha))
    return gp[:, :3, 3]


def draw_obstacles(ax, scene, skip=("floor",), alpha=0.35):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    for o in scene.obstacles:
        if o.name in skip:
            continue
        if o.type == "cylinder":
            f = cylinder_faces(o.pose, *o.size)
        elif o.type == "sphere":
            f = box_faces(o.pose, np.full(3, o.size[0]))
        elif o.type == "box":
            f = box_faces(o.pose, np.asarray(o.size) / 2)
        else:
            continue
        ax.add_collection3d(Poly3DCollection(f, facecolors="#d05050", edgecolors="#802020",
                                             linewidths=0.2, alpha=alpha))


def set_view(ax, centre, half_size, elev=20, azim=-60):
    c = np.asarray(centre, float)
    ax.set_xlim(c[0] - half_size, c[0] + half_size)
    ax.set_ylim(c[1] - half_size, c[1] + half_size)
    ax.set_zlim(c[2] - half_size, c[2] + half_size)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
