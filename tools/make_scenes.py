#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Write the harder benchmark scenes config/scenes/{open_box,shelf,window,clutter}.yaml and the
tight-pocket scenes config/scenes/{can_under_can,can_row,low_shelf,stacks_and_stick}.yaml (issue 17).

    python tools/make_scenes.py            # writes the files, prints each check
    python tools/make_scenes.py --check    # only checks that the committed files are what it writes

Every scene keeps the two-can scene's robot base and start configuration (a valid,
unconstrained start next to the robot). The goals:
- shelf, window, clutter: the two-can goal (a side grasp of the can on the table, the
  paper's preshape), with new obstacles placed around it;
- open_box: a can lying in an open box, grasped from above. The goal is the two-can goal's
  hand and can rigidly rotated together (so the preshape keeps the same clearance to its can)
  until the line of sight points down into the box, then the arm from the closed-form IK.
Each start and goal is checked here: within limits, collision-free, and at least
MIN_CLEARANCE from every obstacle but the target and the floor the robot
stands on (fcl distance), so a safety padding of up to
that much still leaves them valid. The planner was not tuned to these scenes.

The tight-pocket scenes keep the two-can start and put obstacles a few millimetres around the
goal hand: TIGHT_CLEARANCE (7 mm: the default 5 mm padding and 2 mm to spare) from every
obstacle but the goal can, checked the same way:
- can_under_can: a can standing on the goal can; the goal's thumb opened just enough to clear
  it (`open_thumb`: the nearest thumb posture of a grid that keeps TIGHT_CLEARANCE + 2 mm);
- can_row: the goal can at the end of a row of cans 2.5 cm apart (the row's direction the
  first of a scan whose goal keeps the clearance);
- low_shelf: the goal can at the back of a low shelf: a board over the can, as low as the goal
  hand allows (TIGHT_CLEARANCE + 1 mm above its highest point), a back panel behind the can and
  side panels, all as close as the same clearance allows;
- stacks_and_stick: can_under_can with a third stack of two cans and a stick lying across the
  tops of the two other stacks (the paper authors' cluttered table in small), the thumb opened
  against all of them.
"""
from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hand_arm_planning.robot.scene import scene_from_dict  # noqa: E402
from hand_arm_planning.robot.system import HandArmSystem, load_system  # noqa: E402
from hand_arm_planning.robot.transforms import pose_matrix  # noqa: E402

MIN_CLEARANCE = 0.012  # m, from every non-target obstacle at the start and the goal
TIGHT_CLEARANCE = 0.007  # m, the same for the tight-pocket scenes' goals
BASE = {"xyz": [-0.2005, 0.2301, 0.0], "rpy": [0.0, 0.0, 3.141592653589793]}
FLOOR = {"name": "floor", "type": "box", "size": [1.5, 2.5, 0.01], "xyz": [-0.75, 1.25, -0.011], "rpy": [0, 0, 0]}
TABLE = {"name": "table", "type": "box", "size": [0.5, 0.5, 0.5], "xyz": [-0.5, 1.15, 0.25], "rpy": [0, 0, 0]}
CAN_R, CAN_L = 0.0317, 0.1206
GOAL_CAN = {"name": "goal_can", "type": "cylinder", "radius": CAN_R, "length": CAN_L,
            "xyz": [-0.47, 1.10, 0.56], "rpy": [0, 0, 0]}
CAN_LOW = {"name": "can_low", "type": "cylinder", "radius": CAN_R, "length": CAN_L,
           "xyz": [-0.35, 1.18, 0.56], "rpy": [0, 0, 0]}
CAN_HIGH = {"name": "can_high", "type": "cylinder", "radius": CAN_R, "length": CAN_L,
            "xyz": [-0.35, 1.18, 0.68], "rpy": [0, 0, 0]}
THIRD_STACK = (-0.59, 1.18)  # stacks_and_stick: the third stack's axis (x, y), level with can_low's


def box(name, lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return {"name": name, "type": "box", "size": [round(float(v), 4) for v in hi - lo],
            "xyz": [round(float(v), 4) for v in (lo + hi) / 2], "rpy": [0, 0, 0]}


@functools.lru_cache(maxsize=1)
def two_cans():
    return load_system()  # the installed two-can scene (read-only: systems are not changed in place)


def clearances(system, q, skip=()):
    """{obstacle: minimum distance to any robot primitive} for one configuration (the
    checker's exact clearance, one obstacle at a time)."""
    c = system.checker
    names = list(c.obstacle_names)
    out = {}
    for name in names:
        if name in skip:
            continue
        others = [n for n in names if n != name]
        out[name] = float(c.clearance(q, exclude_obstacles=others).distance[0])
    return out


def check(system, q, what, target=None, minimum=MIN_CLEARANCE):
    problem = system.checker.describe(q)
    if problem:
        raise SystemExit(f"{system.scene.name}: {what} invalid: {problem}")
    # The floor is left out: the robot's base stands on it (6 mm in the two-can scene too).
    cl = clearances(system, q, skip=("floor",) if target is None else (target, "floor"))
    worst = min(cl, key=cl.get)
    if cl[worst] < minimum:
        raise SystemExit(f"{system.scene.name}: {what} only {cl[worst] * 1000:.1f} mm from {worst}")
    return worst, cl[worst]


def config_dict(system, q):
    return {n: round(float(v), 9) for n, v in zip(system.model.joint_names, q)}


# ------------------------------------------------------------------------- scenes
def shelf_obstacles():
    """A shelf unit standing on the floor around the table: the table top is its lower board,
    an upper board 0.34 m above it, two side panels (the right one 0.09 m from the table's
    edge: the forearm passes there at the goal) and a back panel, 2 cm boards."""
    t = 0.02
    x0, x1, y0, y1, z1 = -0.77, -0.14, 0.90, 1.42, 0.86
    return [FLOOR, TABLE, GOAL_CAN, CAN_LOW, CAN_HIGH,
            box("shelf_top", [x0, y0, z1 - t], [x1, y1, z1]),
            box("shelf_left", [x0, y0, 0.0], [x0 + t, y1, z1 - t]),
            box("shelf_right", [x1 - t, y0, 0.0], [x1, y1, z1 - t]),
            box("shelf_back", [x0 + t, y1 - t, 0.0], [x1 - t, y1, z1 - t])]


def window_obstacles():
    """A 2 cm wall across the room at y = 0.87..0.89 (between the robot and the table) with a
    0.30 m x 0.30 m window centred on where the forearm passes at the goal."""
    t, y = 0.02, 0.87
    wx0, wx1, wz0, wz1 = -0.50, -0.20, 0.50, 0.80  # the window
    X0, X1, Z1 = -1.20, 0.40, 1.40  # the wall
    return [FLOOR, TABLE, GOAL_CAN, CAN_LOW, CAN_HIGH,
            box("wall_left", [X0, y, 0.0], [wx0, y + t, Z1]),
            box("wall_right", [wx1, y, 0.0], [X1, y + t, Z1]),
            box("wall_below", [wx0, y, 0.0], [wx1, y + t, wz0]),
            box("wall_above", [wx0, y, wz1], [wx1, y + t, Z1])]


def clutter_obstacles(system, goal, start, count=22, seed=7):
    """count small objects (cans, boxes, balls) dropped at random on the table around the goal
    can: rejected where they overlap another object, would touch the start or goal closer than
    MIN_CLEARANCE + 5 mm, or hang over the table's edge."""
    rng = np.random.default_rng(seed)
    base = [FLOOR, TABLE, GOAL_CAN, CAN_LOW, CAN_HIGH]
    placed = []  # (x, y, r)
    for o in (GOAL_CAN, CAN_LOW):
        placed.append((o["xyz"][0], o["xyz"][1], CAN_R))
    out = list(base)
    tries = 0
    while len(out) - len(base) < count:
        tries += 1
        if tries > 20000:
            raise SystemExit("clutter: could not place the objects")
        kind = ["cylinder", "box", "sphere"][rng.integers(3)]
        r = float(rng.uniform(0.015, 0.03))
        x, y = float(rng.uniform(-0.74 + r, -0.26 - r)), float(rng.uniform(0.91 + r, 1.39 - r))
        if any(np.hypot(x - px, y - py) < r + pr + 0.01 for px, py, pr in placed):
            continue
        name = f"clutter_{len(out) - len(base):02d}"
        if kind == "cylinder":
            h = float(rng.uniform(0.04, 0.14))
            o = {"name": name, "type": "cylinder", "radius": round(r, 4), "length": round(h, 4),
                 "xyz": [round(x, 4), round(y, 4), round(0.5 + h / 2, 4)], "rpy": [0, 0, 0]}
        elif kind == "box":
            s = [round(1.4 * r, 4), round(1.4 * r, 4), round(float(rng.uniform(0.03, 0.10)), 4)]
            yaw = round(float(rng.uniform(0, np.pi)), 4)
            o = {"name": name, "type": "box", "size": s, "xyz": [round(x, 4), round(y, 4), round(0.5 + s[2] / 2, 4)],
                 "rpy": [0, 0, yaw]}
        else:
            o = {"name": name, "type": "sphere", "radius": round(r, 4),
                 "xyz": [round(x, 4), round(y, 4), round(0.5 + r, 4)],
                 "rpy": [0, 0, 0]}
        trial = system_with(out + [o], goal, start)
        cl_g = clearances(trial, goal, skip=[n["name"] for n in out])
        cl_s = clearances(trial, start, skip=[n["name"] for n in out])
        if min(cl_g[name], cl_s[name]) < MIN_CLEARANCE + 0.005:
            continue
        out.append(o)
        placed.append((x, y, r))
    return out


# ------------------------------------------------------------------------- tight-pocket scenes
def can(name, xyz):
    return {"name": name, "type": "cylinder", "radius": CAN_R, "length": CAN_L,
            "xyz": [round(float(v), 4) for v in xyz], "rpy": [0, 0, 0]}


def goal_clearance(obstacles, goal, start):
    s = system_with(obstacles, goal, start)
    if s.checker.describe(goal) or s.checker.describe(start):
        return -1.0
    return min(clearances(s, goal, skip=("goal_can", "floor")).values())


def open_thumb(goal, start, obstacles, steps=9):
    """The goal with its thumb joints moved to the grid posture (steps per joint over the
    limits) nearest the goal's (L1) whose hand keeps TIGHT_CLEARANCE + 2 mm from every
    obstacle but the goal can and the floor, and 0.5 mm from the goal can."""
    import itertools

    s = system_with(obstacles, goal, start)
    m, c = s.model, s.checker
    joints = [m.joint_names.index(n) for n in ("sah_thumb_roll", "sah_thumb_base", "sah_thumb_proximal",
                                               "sah_thumb_medium")]
    grid = np.array(list(itertools.product(*[np.linspace(m.lower[j], m.upper[j], steps) for j in joints])))
    q = np.tile(goal, (len(grid), 1))
    q[:, joints] = grid
    names = c.obstacle_names
    others = c.padding_matrix(0.0, ["goal_can", "floor"])
    target = c.padding_matrix(0.0, [n for n in names if n != "goal_can"])
    ok = c.valid(q, categories=("hand", "hand_arm")) & \
        (c.geometry_clearance(q, padding=others)[0].min(axis=1) >= TIGHT_CLEARANCE + 0.002) & \
        (c.geometry_clearance(q, padding=target)[0].min(axis=1) >= 0.0005)
    if not ok.any():
        raise SystemExit("can_under_can: no thumb posture clears the can above")
    cand = np.flatnonzero(ok)
    best = cand[np.argmin(np.abs(grid[cand] - goal[joints]).sum(axis=1))]
    return q[best]


def can_under_can(goal, start):
    obs = [FLOOR, TABLE, GOAL_CAN, CAN_LOW, CAN_HIGH, can("can_above", np.add(GOAL_CAN["xyz"], [0, 0, CAN_L + 0.001]))]
    return obs, open_thumb(goal, start, obs)


def stacks_and_stick(goal, start):
    """The paper authors' cluttered table in small (issue 17's testers' problem): can_under_can's
    two stacks (the goal can with a can on it; can_low and can_high), a third stack of two cans
    behind the goal can, and a stick (2 cm square) lying across the tops of the two other
    stacks, over the can above; the goal's thumb opened against all of them (`open_thumb`)."""
    top = CAN_HIGH["xyz"][2] + CAN_L / 2  # the stacks' tops
    x0, x1 = CAN_HIGH["xyz"][0], THIRD_STACK[0]
    stick = box("stick", [x1 - 0.05, THIRD_STACK[1] - 0.01, top], [x0 + 0.05, THIRD_STACK[1] + 0.01, top + 0.02])
    obs = [FLOOR, TABLE, GOAL_CAN, CAN_LOW, CAN_HIGH, can("can_above", np.add(GOAL_CAN["xyz"], [0, 0, CAN_L + 0.001])),
           can("stack_low", [THIRD_STACK[0], THIRD_STACK[1], CAN_LOW["xyz"][2]]),
           can("stack_high", [THIRD_STACK[0], THIRD_STACK[1], CAN_HIGH["xyz"][2]]), stick]
    return obs, open_thumb(goal, start, obs)


def can_row(goal, start, gap=0.025):
    """The goal can and three more in a row, gap m apart, along the first direction (degrees
    from the world x axis, scanned in steps of 5) whose goal keeps TIGHT_CLEARANCE."""
    c0 = np.array(GOAL_CAN["xyz"])
    for deg in range(0, 360, 5):
        u = np.array([np.cos(np.radians(deg)), np.sin(np.radians(deg)), 0.0])
        row = [can(f"row_can_{k}", c0 + k * (2 * CAN_R + gap) * u) for k in (1, 2, 3)]
        inside = all(-0.75 + CAN_R < o["xyz"][0] < -0.25 - CAN_R and 0.90 + CAN_R < o["xyz"][1] < 1.40 - CAN_R
                     for o in row)
        obs = [FLOOR, TABLE, GOAL_CAN] + row
        if inside and goal_clearance(obs, goal, start) >= TIGHT_CLEARANCE:
            return obs, deg
    raise SystemExit("can_row: no direction keeps the clearance")


def low_shelf(goal, start):
    """A shelf on the table around the goal can: a board over it, a back panel behind it and
    side panels, each moved in (1 mm steps) until the next step would leave less than
    TIGHT_CLEARANCE + 1 mm between it and the goal hand."""
    cx, cy = GOAL_CAN["xyz"][:2]
    t = 0.015
    # Start wide open: board 0.25 m over the table, panels 0.2 m from the can's axis.
    lim = {"top": 0.75, "back": cy + 0.20, "left": cx - 0.20, "right": cx + 0.20}

    def panels(v):
        z1 = v["top"]
        return [box("shelf_board", [v["left"] - t, v["back"] - 0.30, z1], [v["right"] + t, v["back"] + t, z1 + t]),
                box("shelf_back", [v["left"] - t, v["back"], 0.50], [v["right"] + t, v["back"] + t, z1]),
                box("shelf_left", [v["left"] - t, v["back"] - 0.30, 0.50], [v["left"], v["back"], z1]),
                box("shelf_right", [v["right"], v["back"] - 0.30, 0.50], [v["right"] + t, v["back"], z1])]

    step = {"top": -0.001, "back": -0.001, "left": 0.001, "right": -0.001}
    floor = {"top": 0.5 + CAN_L + 0.005, "back": cy + CAN_R + 0.005, "left": cx - 0.2, "right": cx + 0.2}
    for key in ("top", "back", "left", "right"):
        while True:
            trial = dict(lim, **{key: lim[key] + step[key]})
            past = trial[key] < floor[key] if step[key] < 0 else trial[key] > cx - CAN_R - 0.005
            if past or goal_clearance([FLOOR, TABLE, GOAL_CAN] + panels(trial), goal, start) < TIGHT_CLEARANCE + 0.001:
                break
            lim = trial
    return [FLOOR, TABLE, GOAL_CAN] + panels(lim), lim


def system_with(obstacles, goal, start, target=None):
    data = {"name": "trial", "robot_base": BASE, "obstacles": obstacles,
            "configurations": {"start": {}, "goal": {}}}
    sys0 = two_cans()
    data["configurations"] = {"start": config_dict(sys0, start), "goal": config_dict(sys0, goal)}
    if target is not None:
        data["target_point"] = list(target)
    scene = scene_from_dict(data, sys0.model)
    # the two-can robot and collision set with these obstacles (the robot is not reloaded:
    # this runs hundreds of times in the searches above)
    return HandArmSystem(sys0.model, scene, sys0.checker.with_obstacles(scene.obstacles, scene), sys0.kinematics)


def rotation_about(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def open_box_goal(sys0):
    """The two-can goal's hand and can rotated rigidly about the can's centre so that the line
    of sight points down (tilt), turned about the vertical (yaw), and moved (shift) so that the
    lying can rests on the box floor; the arm from the IK solution nearest the two-can goal's.
    Searched over tilt, yaw and shift for the first combination whose goal is valid with the
    box around it."""
    g = sys0.scene.configuration("goal")
    palm = sys0.palm_pose(g)
    sight = sys0.sight_pose(g)
    can = pose_matrix(GOAL_CAN["xyz"])
    d = sight[:3, 0]
    horiz = np.array([d[0], d[1], 0.0]) / np.linalg.norm(d[:2])
    axis = np.cross([0, 0, 1.0], horiz)  # tilting about it turns the sight direction downwards
    floor_z = 0.52  # the box floor's top
    for yaw in np.radians([0, 15, -15, 30, -30, 45, -45, 60, -60, 90, -90]):
        for tilt in np.radians([60, 55, 65, 50, 70, 45, 75, 80]):
            R = np.eye(4)
            R[:3, :3] = rotation_about([0, 0, 1], yaw) @ rotation_about(axis, tilt)
            # Rotate about the can centre, then drop so the lying can's lowest point is on the floor.
            T = can @ R @ np.linalg.inv(can)
            new_can = T @ can
            ax = new_can[:3, 2]
            low = new_can[2, 3] - abs(ax[2]) * CAN_L / 2 - np.sqrt(max(0.0, 1 - ax[2] ** 2)) * CAN_R
            for shift in ([0, 0, 0], [0.0, 0.05, 0], [0.05, 0, 0], [-0.05, 0, 0], [0, -0.05, 0]):
                S = pose_matrix(np.array(shift) + [0, 0, floor_z + 0.002 - low])
                M = S @ T
                new_palm = M @ palm
                q = g.copy()
                sols = sys0.arm_solutions(new_palm, g)
                if len(sols) == 0:
                    continue
                q[sys0.arm_index] = sols[0]
                can_pose = M @ can
                yield q, can_pose, np.degrees([yaw, tilt]), shift


def open_box_obstacles(can_pose, inner=0.30, height=0.20, t=0.015):
    """An open box (floor and four walls, 1.5 cm thick) on the table, centred under the can."""
    cx, cy = can_pose[0, 3], can_pose[1, 3]
    h = inner / 2
    z0, z1 = 0.50, 0.50 + height
    rpy = [round(float(v), 6) for v in _rpy(can_pose[:3, :3])]
    lying = {"name": "goal_can", "type": "cylinder", "radius": CAN_R, "length": CAN_L,
             "xyz": [round(float(v), 4) for v in can_pose[:3, 3]], "rpy": rpy}
    return [FLOOR, TABLE, lying,
            box("box_floor", [cx - h - t, cy - h - t, z0], [cx + h + t, cy + h + t, z0 + 0.02]),
            box("box_wall_near", [cx - h - t, cy - h - t, z0], [cx + h + t, cy - h, z1]),
            box("box_wall_far", [cx - h - t, cy + h, z0], [cx + h + t, cy + h + t, z1]),
            box("box_wall_left", [cx - h - t, cy - h, z0], [cx - h, cy + h, z1]),
            box("box_wall_right", [cx + h, cy - h, z0], [cx + h + t, cy + h, z1])]


def _rpy(R):
    """Roll, pitch, yaw (URDF convention R = Rz(yaw) Ry(pitch) Rx(roll))."""
    pitch = np.arcsin(-np.clip(R[2, 0], -1, 1))
    roll = np.arctan2(R[2, 1], R[2, 2])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return roll, pitch, yaw


HEADERS = {
    "shelf": """# A shelf above the table (made by tools/make_scenes.py): the two-can table and cans, with a
# shelf unit standing on the floor around the table: the table top is its lower board, an
# upper board 0.34 m above it (z 0.84-0.86), side panels (x -0.77 and -0.14) and a back
# panel, 2 cm boards.
# The hand must reach under the upper board between the side panels. Start and goal: the
# two-can scene's (checked here: valid, >= 12 mm from every obstacle but the goal can).""",
    "window": """# A wall with a window (made by tools/make_scenes.py; the scene of issue 10): the two-can table
# with a 2 cm wall across the room at y = 0.87-0.89, between the robot and the cans, and a
# 0.30 m x 0.30 m window (x -0.50..-0.20, z 0.50..0.80, its sill at the table top) the arm
# must reach through. Start and
# goal: the two-can scene's (checked: valid, >= 12 mm from every obstacle but the goal can).""",
    "clutter": """# Clutter (made by tools/make_scenes.py, seed 7): the two-can table with 22 more objects (cans,
# boxes, balls of 1.5-3 cm radius) dropped at random on the table around the goal can,
# rejected where they overlap or come closer than 17 mm to the start or goal configuration.
# Start and goal: the two-can scene's (checked: valid, >= 12 mm from every obstacle but the
# goal can).""",
    "can_under_can": """# A can under a can (made by tools/make_scenes.py; issue 17): the two-can table and stack with a
# second can standing on the goal can. The goal is the two-can goal with the thumb opened just
# enough to clear the can above (the nearest posture of a 9^4 grid of the thumb's joints that
# keeps 9 mm from it; off the PMD subspace); the fingers wrap the goal can 0.5-2 mm from it.
# Start: the two-can scene's (>= 12 mm from everything); goal >= 7 mm from every obstacle
# but the goal can.""",
    "stacks_and_stick": """# Stacks and a stick (made by tools/make_scenes.py; issue 17): the paper authors' cluttered
# table in small: three stacks of two cans (the goal can with a can standing on it, the
# two-can scene's stack, a third one behind the goal can) and a stick (2 cm square) lying across
# the tops of the other two stacks. The goal is the two-can goal with the thumb opened just
# enough to clear the can above (as in can_under_can, off the PMD subspace). Start: the two-can
# scene's (>= 12 mm from everything); goal >= 7 mm from every obstacle but the goal can.""",
    "can_row": """# A can in a row (made by tools/make_scenes.py; issue 17): the goal can at the end of a row of
# four cans 2.5 cm apart on the table, the row running ROW_DEG deg from the world x axis (the
# first direction of a 5-deg scan whose goal keeps 7 mm). Start and goal: the two-can scene's
# (the start >= 12 mm from everything, the goal >= 7 mm from every obstacle but the goal can).""",
    "low_shelf": """# A can at the back of a low shelf (made by tools/make_scenes.py; issue 17): a shelf on the table
# around the goal can (1.5 cm boards), each part moved in mm by mm while the goal hand keeps
# 8 mm: the board over the can at z SHELF_TOP (5 cm above the can), the back panel at
# y SHELF_BACK, the left panel at x SHELF_LEFT, the right one at x SHELF_RIGHT (where the arm
# comes in: it could not move in). Start and goal: the two-can scene's (the start >= 12 mm
# from everything, the goal >= 7 mm from every obstacle but the goal can).""",
    "open_box": """# An open box (made by tools/make_scenes.py): a can lying in an open box on the table (inner
# 0.30 m x 0.30 m, walls 0.20 m high, 1.5 cm thick), grasped from above. The goal is the
# two-can goal's hand and can rotated rigidly together about the can's centre (line of sight
# tilted down by TILT deg, turned YAW deg about the vertical, the most clearance among tilts
# 60-80 deg and yaws -90..90 deg) and moved (horizontally by SHIFT m) so the can rests on the
# box floor; the arm joints from the closed-form IK (the solution nearest the two-can
# goal's arm), the fingers are the two-can goal's preshape unchanged. The hand reaches below
# the box's rim. Start: the two-can scene's. Both checked: valid, >= 12 mm from every
# obstacle but the goal can.""",
}


def to_yaml(name, header, obstacles, start, goal, system):
    lines = [header, f"name: {name}", f"robot_base: {{xyz: {BASE['xyz']}, rpy: {BASE['rpy']}}}", "obstacles:"]
    for o in obstacles:
        fields = ", ".join(f"{k}: {v}" for k, v in o.items())
        lines.append(f"  - {{{fields}}}")
    lines.append("configurations:")
    for cname, q in (("start", start), ("goal", goal)):
        lines.append(f"  {cname}:")
        for n, v in zip(system.model.joint_names, q):
            lines.append(f"    {n}: {v:.9f}")
    return "\n".join(lines) + "\n"


# The open box's goal as chosen by `--search` when the scene was made (the most clearance
# then, 19.1 mm, tied with others at the box floor); fixed here so that the file is reproducible
# whatever the tie-breaking of later checker versions.
OPEN_BOX_CHOICE = (60, 15, (0, 0, 0))


def build(search=False):
    sys0 = two_cans()
    start, goal = sys0.scene.configuration("start"), sys0.scene.configuration("goal")
    files = {}
    for name, obs in (("shelf", shelf_obstacles()), ("window", window_obstacles()),
                      ("clutter", clutter_obstacles(sys0, goal, start))):
        s = system_with(obs, goal, start)
        for what, q in (("start", start), ("goal", goal)):
            worst, d = check(s, q, what, target="goal_can")
            print(f"{name}: {what} valid, nearest non-target obstacle {worst} at {d * 1000:.1f} mm")
        files[name] = to_yaml(name, HEADERS[name], obs, start, goal, s)
    obs, q_thumb = can_under_can(goal, start)
    obs_row, row_deg = can_row(goal, start)
    obs_shelf, lim = low_shelf(goal, start)
    obs_stick, q_stick = stacks_and_stick(goal, start)
    for name, obs_t, q_t in (("can_under_can", obs, q_thumb), ("can_row", obs_row, goal),
                             ("low_shelf", obs_shelf, goal), ("stacks_and_stick", obs_stick, q_stick)):
        s = system_with(obs_t, q_t, start)
        for what, q in (("start", start), ("goal", q_t)):
            minimum = MIN_CLEARANCE if what == "start" else TIGHT_CLEARANCE
            worst, d = check(s, q, what, target="goal_can", minimum=minimum)
            print(f"{name}: {what} valid, nearest non-target obstacle {worst} at {d * 1000:.1f} mm")
        header = HEADERS[name].replace("ROW_DEG", f"{row_deg}")
        for key, v in lim.items():
            header = header.replace(f"SHELF_{key.upper()}", f"{v:.3f}")
        files[name] = to_yaml(name, header, obs_t, start, q_t, s)
    best = None  # the candidate with the most clearance, among those tilted >= 60 deg
    for q, can_pose, (yaw, tilt), shift in open_box_goal(sys0):
        if tilt < 60 - 1e-6:
            continue
        obs = open_box_obstacles(can_pose)
        s = system_with(obs, q, start)
        if s.checker.describe(q) or s.checker.describe(start):
            continue
        # Rounded to 0.1 mm: among equal clearances the first candidate in search order wins.
        cl = round(min(clearances(s, q, skip=("goal_can", "floor")).values()), 4)
        # The hand must be inside the box: its lowest primitive well below the rim.
        gp = s.checker.geometry_poses(q[None])[0]
        hand = [i for i, n in enumerate(s.checker._geom_names) if n.startswith("sah_")]
        low = gp[hand, 2, 3].min()
        if cl >= MIN_CLEARANCE and low < 0.70 - 0.05:
            if search:
                print(f"  candidate: tilt {tilt:.0f} yaw {yaw:.0f} shift {shift}: clearance {cl * 1000:.1f} mm")
            chosen = (round(tilt), round(yaw), tuple(shift)) == OPEN_BOX_CHOICE
            if (search and (best is None or cl > best[0])) or (not search and chosen):
                best = (cl, q, obs, s, yaw, tilt, shift, low)
    if best is None:
        raise SystemExit("open_box: no valid goal found")
    cl, q, obs, s, yaw, tilt, shift, low = best
    for what, qq in (("start", start), ("goal", q)):
        worst, d = check(s, qq, what, target="goal_can")
        print(f"open_box: {what} valid, nearest non-target obstacle {worst} at {d * 1000:.1f} mm")
    print(f"open_box: tilt {tilt:.0f} deg, yaw {yaw:.0f} deg, shift {shift}; lowest hand primitive at "
          f"z {low:.3f} m (rim 0.70)")
    header = (HEADERS["open_box"].replace("TILT", f"{tilt:.0f}").replace("YAW", f"{yaw:.0f}")
              .replace("SHIFT", f"{shift}"))
    files["open_box"] = to_yaml("open_box", header, obs, start, q, s)
    return files


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the committed files instead of writing")
    ap.add_argument("--search", action="store_true", help="open_box: list the candidate goals and take the one "
                    "with the most clearance instead of OPEN_BOX_CHOICE")
    args = ap.parse_args()
    files = build(args.search)
    bad = 0
    for name, text in files.items():
        path = ROOT / "config" / "scenes" / f"{name}.yaml"
        if args.check:
            if not path.is_file() or path.read_text() != text:
                print(f"{path} differs from what tools/make_scenes.py writes")
                bad += 1
        else:
            path.write_text(text)
            print(f"wrote {path}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
