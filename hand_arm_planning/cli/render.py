# SPDX-License-Identifier: BSD-3-Clause
"""Matplotlib drawings of the robot's collision boxes and the scene (no screen needed)."""
from __future__ import annotations

import itertools

import numpy as np

from hand_arm_planning.execution.controller_splines import sample

_CUBE = np.array(list(itertools.product((-1, 1), repeat=3)), float)
_FACES = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]


def _use_agg():
    import matplotlib  # only when drawing: the CLI starts without it
    matplotlib.use("Agg")


def box_faces(pose, half):
    corners = (_CUBE * half) @ pose[:3, :3].T + pose[:3, 3]
    return [corners[f] for f in _FACES]


def cylinder_faces(pose, radius, length, n=16):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(n)], 1)
    bottom = ring - [0, 0, length / 2]
    top = ring + [0, 0, length / 2]
    def to_world(p): return p @ pose[:3, :3].T + pose[:3, 3]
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
    is_hand, half = checker.geometry_is_hand, checker.geometry_half_extents
    for g in range(gp.shape[0]):
        if hand_only and not is_hand[g]:
            continue
        f = box_faces(gp[g], half[g])
        faces += f
        colours += [hand_color if is_hand[g] else color] * len(f)
    # autolim=False: every caller sets the view itself (set_view); mplot3d's autoscaling from a
    # collection once overflowed into infinite limits in a GIF's first frame (under xdist)
    ax.add_collection3d(Poly3DCollection(faces, facecolors=colours, edgecolors="k",
                                         linewidths=0.2, alpha=alpha), autolim=False)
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
                                             linewidths=0.2, alpha=alpha), autolim=False)  # (as draw_robot)


def set_view(ax, centre, half_size, elev=20, azim=-60):
    c = np.asarray(centre, float)
    ax.set_xlim(c[0] - half_size, c[0] + half_size)
    ax.set_ylim(c[1] - half_size, c[1] + half_size)
    ax.set_zlim(c[2] - half_size, c[2] + half_size)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)


def snapshot_indices(n_points: int, count: int = 6) -> list[int]:
    """`count` indices spread evenly over a path of n_points, first and last included."""
    if n_points <= 0:
        raise ValueError("the path has no configurations")
    return sorted({int(round(i)) for i in np.linspace(0, n_points - 1, min(count, n_points))})


def scene_along(system, path, attachment=None):
    """scene(i): the scene at path point i; with a pick's `attachment` (PlanResult.attachment or
    its JSON) the held object is where the palm carries it (method/pick.py object_poses)."""
    if not attachment:
        return lambda i: system.scene
    import dataclasses
    from types import SimpleNamespace

    from hand_arm_planning.method.pick import object_poses

    name = attachment.get("object")
    if name not in [o.name for o in system.scene.obstacles]:
        raise ValueError(f"attachment.object {name!r} is not an obstacle of the scene")
    frm = attachment.get("from_index")
    if isinstance(frm, bool) or not isinstance(frm, int) or not 0 <= frm < len(path):
        raise ValueError(f"attachment.from_index must be a path index in [0, {len(path) - 1}], got {frm!r}")
    t = np.asarray(attachment.get("palm_to_object"), float)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError("attachment.palm_to_object must be a finite 4x4 matrix")
    poses = object_poses(system, SimpleNamespace(attachment=attachment, path=path))

    def scene(i):
        return dataclasses.replace(system.scene, obstacles=[
            dataclasses.replace(o, pose=poses[i]) if o.name == name else o for o in system.scene.obstacles])
    return scene


def phase_at(phases, i) -> str:
    """The name of the phase that path point i belongs to (its end: the next phase's start)."""
    name = ""
    for ph in phases or []:
        if ph["start"] <= i:
            name = str(ph.get("name", ""))
    return name


def render_snapshots(system, path, out, target_point=None, count: int = 6, titles=None, dpi: int = 80,
                     phases=None, attachment=None):
    """A row of 3-D snapshots along `path` (like the paper's Fig. 6): robot, obstacles, and
    the line of sight from the palm to P_W. Writes a PNG to `out`; returns the indices drawn.

    phases ({"name", "start", "end"} path indices): every phase boundary is drawn too, each
    snapshot titled with its phase; attachment (a pick's): the held object drawn where it is
    carried (`scene_along`)."""
    _use_agg()
    import matplotlib.pyplot as plt

    path = np.asarray(path, float)
    system.model.check_configuration(path, "path", batch=True)
    idx = snapshot_indices(len(path), count)
    if phases:
        idx = sorted(set(idx) | {int(p["start"]) for p in phases if 0 <= int(p["start"]) < len(path)})
        titles = titles or [f"{phase_at(phases, i)}: point {i} of {len(path) - 1}" for i in idx]
    scene_at = scene_along(system, path, attachment)
    palms = system.palm_pose(path[idx])
    sights = system.sight_pose(path[idx])
    centre = palms[:, :3, 3].mean(axis=0)
    if target_point is not None:
        centre = 0.5 * (centre + np.asarray(target_point, float))
    half = max(0.25, 0.6 * np.ptp(palms[:, :3, 3], axis=0).max() + 0.12)
    cols = len(idx)
    fig = plt.figure(figsize=(3.2 * cols, 3.6))
    for k, (i, sight) in enumerate(zip(idx, sights)):
        ax = fig.add_subplot(1, cols, k + 1, projection="3d")
        draw_obstacles(ax, scene_at(i))
        draw_robot(ax, system.checker, path[i], alpha=0.85)
        if target_point is not None:
            o, p = sight[:3, 3], np.asarray(target_point, float)
            ax.plot(*zip(o, p), color="#2060d0", linewidth=1.2, linestyle="--")
            ax.scatter(*p, color="#2060d0", s=12)
        set_view(ax, centre, half, elev=30, azim=-30)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_zticks([])
        ax.set_title(titles[k] if titles else f"{k + 1}: path point {i} of {len(path) - 1}", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return idx


def render_animation(system, path, out, target_point=None, frames: int = 40, fps: int = 10, attachment=None):
    """An animated GIF of the robot moving along `path` (matplotlib + Pillow); a pick's
    attachment: the held object carried (`scene_along`)."""
    _use_agg()
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    path = np.asarray(path, float)
    scene_at = scene_along(system, path, attachment)
    idx = snapshot_indices(len(path), frames)
    palms = system.palm_pose(path[idx])
    centre = palms[:, :3, 3].mean(axis=0)
    if target_point is not None:
        centre = 0.5 * (centre + np.asarray(target_point, float))
    half = max(0.25, 0.6 * np.ptp(palms[:, :3, 3], axis=0).max() + 0.12)
    fig = plt.figure(figsize=(4, 4))
    ax = fig.add_subplot(projection="3d")

    def frame(k):
        ax.cla()
        draw_obstacles(ax, scene_at(idx[k]))
        draw_robot(ax, system.checker, path[idx[k]])
        if target_point is not None:
            o = system.sight_pose(path[idx[k]])[:3, 3]
            ax.plot(*zip(o, target_point), color="#2060d0", linestyle="--")
        set_view(ax, centre, half, elev=30, azim=-30)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_zticks([])
        return []

    FuncAnimation(fig, frame, frames=len(idx)).save(out, writer=PillowWriter(fps=fps))
    plt.close(fig)


def phase_spans(traj, phases) -> list:
    """[(name, t_start, t_end)] of a result's phases ({"name", "start", "end"}: indices into the
    path) on the trajectory's time axis (through traj.path_point_index); [] without phases."""
    out = []
    index = traj.path_point_index
    t = traj.time_from_start
    for k, ph in enumerate(phases or []):
        try:
            a, b = int(index[int(ph["start"])]), int(index[int(ph["end"])])
        except (KeyError, IndexError, TypeError, ValueError):
            continue
        out.append((str(ph.get("name", f"phase {k}")), float(t[a]), float(t[b])))
    return out


def render_profile(traj, velocity_limits, acceleration_limits, out, arm_joints=(), phases=None,
                   per_segment: int = 20, dpi: int = 80):
    """Joint positions, velocities / limit and accelerations / limit against time, as the
    controller's quintic interpolation runs them (sampled per_segment a segment), with the
    limits (+-1), the rest points (dashed) and the phases (shaded, named) marked."""
    _use_agg()
    import matplotlib.pyplot as plt

    t, q, v, a = sample(traj.time_from_start, traj.positions, traj.velocities, traj.accelerations, per_segment)
    vr, ar = v / velocity_limits, a / acceleration_limits
    names = list(traj.joint_names)
    arm = [i for i, n in enumerate(names) if n in set(arm_joints)]
    hand = [i for i in range(len(names)) if i not in arm]
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, data, label in zip(axes, (q, vr, ar), ("position [rad]", "velocity / limit", "acceleration / limit")):
        for i in hand:
            ax.plot(t, data[:, i], color="0.7", lw=0.6)
        for i in arm:
            ax.plot(t, data[:, i], lw=1.2, label=names[i])
        ax.set_ylabel(label)
        if ax is not axes[0]:
            for y in (-1, 1):
                ax.axhline(y, color="red", lw=1.0, ls="-")
            ax.set_ylim(-1.15, 1.15)
        for p in traj.stop_points or []:
            ax.axvline(traj.time_from_start[p], color="k", lw=0.6, ls="--")
        for k, (name, t0, t1) in enumerate(phase_spans(traj, phases)):
            ax.axvspan(t0, t1, color=f"C{k % 10}", alpha=0.08)
            if ax is axes[0]:
                ax.text(0.5 * (t0 + t1), 1.0, name, transform=ax.get_xaxis_transform(), ha="center", va="bottom",
                        fontsize=8)
    axes[0].legend(fontsize=6, ncol=6, loc="lower left")
    axes[-1].set_xlabel("time [s] (grey: hand joints; dashed: at rest; red: limits)")
    fig.suptitle(f"trajectory profile under quintic interpolation, {traj.duration:.2f} s", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
