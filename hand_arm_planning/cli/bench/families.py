# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan bench families`: the tight scenes as families of random variants.

    family_variants(name, count, seed) -> [FamilyVariant]

A family is one of the tight scenes of config/scenes/ (FAMILIES) perturbed at random, every
variant physically plausible:

- every object's position moves by up to SHIFT (2 cm, uniform, independently per object, in
  x and y): a can standing on another can moves with it (a stack moves as a unit), a stick
  lying across stacks rests on their tops, a shelf moves as a unit; the table moves too (what
  stands on it stays on it, inside its top); the floor the robot stands on stays;
- every can's height changes by up to HEIGHT (1.5 cm); each can rests on its support (the
  table or the can below) with the scene's own gap to it, whatever the heights below;
- which can stands on which, where the scene has stacks: the goal can under its can or on top
  of it, and (can_under_can) which of the two stacks holds the goal can;
- stacks_and_stick: the stick's angle about the vertical (+- STICK_YAW, 10 deg), tilted to
  rest on both stack tops when their heights differ;
- low_shelf: the distance of each board (the board over the can, the back and side panels,
  +- SHIFT each) besides the shelf's position;
- can_row: the spacing between consecutive cans (the scene's 2.5 cm +- GAP), each row can off
  the row's line by up to SHIFT.

The goal moves with the goal can: its palm pose is moved rigidly with the can's pose (the
palm-to-can transform stays the scene's) and the arm solved by the closed-form IK (the
solution nearest to the scene's goal arm on the same IK branch); the hand and the start stay.
A draw is rejected and drawn again (counted per reason in `FamilyVariant.redraws`) when two
obstacles intersect (but an object and its support), an object would not stand on the table,
the moved goal is out of reach or in collision (checker.describe), or the start or the goal
is inside the planner's safety margins (the planner would refuse the request as invalid).
Variant k is drawn from numpy's generator seeded with (seed, k): deterministic given the
seed, and the first variants of a longer family are those of a shorter one.
"""
from __future__ import annotations

import copy
import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.cli.bench.common import percentile, print_report, report_header, scene_files, show_progress
from hand_arm_planning.robot.transforms import matrix_rpy, rpy_matrix

FAMILIES = ("can_under_can", "stacks_and_stick", "low_shelf", "can_row")
SHIFT = 0.02  # m: every object's position, x and y, uniform in +- SHIFT
HEIGHT = 0.015  # m: every can's height, uniform in +- HEIGHT
STICK_YAW = np.radians(10.0)  # the stick's angle about the vertical, +- this
GAP = 0.015  # m: can_row, each spacing between consecutive cans, the scene's +- GAP
MAX_DRAWS = 500  # draws per variant before giving up (ValueError)
GOAL_CAN = "goal_can"
FIXED = ("floor",)  # the robot stands on it: it does not move
TABLE = "table"


@dataclass
class FamilyVariant:
    """One variant of a family: its system (the scene's robot, the perturbed obstacles, the
    start and the moved goal as configurations 'start' and 'goal'), what was drawn, the
    pairs of obstacles allowed to touch (an object and its support) and the draws rejected
    before this one, by reason."""

    family: str
    index: int
    system: object  # robot.system.HandArmSystem
    obstacles: list  # the obstacles as scene-file mappings
    perturbation: dict
    supports: set  # frozenset({a, b}): b stands on a or a on b; they may touch
    goal_palm_to_can: np.ndarray  # the scene's palm-to-goal-can transform, kept by the variant
    redraws: dict = field(default_factory=dict)

    @property
    def start(self) -> np.ndarray:
        """The start configuration (the scene's)."""
        return self.system.scene.configuration("start")

    @property
    def goal(self) -> np.ndarray:
        """The goal configuration (the scene's goal moved with the goal can)."""
        return self.system.scene.configuration("goal")

    def scene_dict(self) -> dict:
        """The variant as a scene file's mapping (yaml.safe_dump it to get a scene file)."""
        names = self.system.model.joint_names
        scene = self.system.scene
        return {"name": scene.name, "robot_base": _base_dict(scene.robot_base), "obstacles": self.obstacles,
                "configurations": {c: {n: float(v) for n, v in zip(names, scene.configuration(c))}
                                   for c in ("start", "goal")}}


# ----------------------------------------------------------------------------- geometry helpers
def _half_height(o) -> float:
    return o["length"] / 2 if o["type"] == "cylinder" else o["size"][2] / 2 if o["type"] == "box" else o["radius"]


def _top(o) -> float:
    return o["xyz"][2] + _half_height(o)


def _bottom(o) -> float:
    return o["xyz"][2] - _half_height(o)


def _base_dict(pose) -> dict:
    return {"xyz": [float(v) for v in pose[:3, 3]], "rpy": [float(v) for v in matrix_rpy(pose[:3, :3])]}


def _shift(rng) -> np.ndarray:
    return rng.uniform(-SHIFT, SHIFT, 2)


def _stack(rng, table_top, xy, cans, gaps, heights) -> list:
    """Cans standing on each other (cans[0] on the table), their axis at xy: each rests on the
    one below with its gap (gaps[k]: the scene's gap of level k), lengths from heights."""
    out, z = [], table_top
    for o, gap in zip(cans, gaps):
        o = copy.deepcopy(o)
        o["length"] = round(heights[o["name"]], 6)
        o["xyz"] = [float(xy[0]), float(xy[1]), z + gap + o["length"] / 2]
        z = _top(o)
        out.append(o)
    return out


def _gaps(obs, table_top, names) -> list:
    """The scene's gap of each level of a stack (bottom to top): bottom minus the top below."""
    out, below = [], table_top
    for n in names:
        out.append(_bottom(obs[n]) - below)
        below = _top(obs[n])
    return out


def _heights(rng, obs) -> dict:
    return {n: o["length"] + float(rng.uniform(-HEIGHT, HEIGHT)) for n, o in obs.items() if o["type"] == "cylinder"}


def _table(rng, obs):
    t = copy.deepcopy(obs[TABLE])
    d = _shift(rng)
    t["xyz"] = [t["xyz"][0] + float(d[0]), t["xyz"][1] + float(d[1]), t["xyz"][2]]
    return t, d


def _on_table(table, o) -> bool:
    """Whether o's footprint (a can's disc's square, an upright box's rectangle) lies inside the table top."""
    r = np.full(2, o["radius"]) if o["type"] == "cylinder" else np.divide(o["size"][:2], 2)
    lo = np.subtract(table["xyz"][:2], np.divide(table["size"][:2], 2))
    hi = np.add(table["xyz"][:2], np.divide(table["size"][:2], 2))
    return bool(np.all(np.asarray(o["xyz"][:2]) - r >= lo) and np.all(np.asarray(o["xyz"][:2]) + r <= hi))


# ----------------------------------------------------------------------------- the families
def _draw_stacks(rng, obs, stacks, goal_stack, swap_stacks):
    """The stacked scenes' common part: the table, then each stack (names bottom to top) moved
    as a unit by its own shift, the goal can under or on its can (the goal stack's order
    drawn), with `swap_stacks` the goal stack and the next one exchanging places."""
    table, dt = _table(rng, obs)
    top = _top(obs[TABLE])
    heights = _heights(rng, obs)
    order = ["goal_under", "goal_on_top"][int(rng.integers(2))]
    swapped = bool(swap_stacks and rng.integers(2))
    places = [np.array(obs[s[0]]["xyz"][:2], float) for s in stacks]
    if swapped:
        places[goal_stack], places[goal_stack + 1] = places[goal_stack + 1], places[goal_stack]
    out, supports, moved = [obs["floor"], table], {frozenset(("floor", TABLE))}, {}
    for k, names in enumerate(stacks):
        gaps = _gaps(obs, top, names)
        names = list(names)
        if k == goal_stack and order == "goal_on_top":
            names = names[::-1]
        xy = places[k] + _shift(rng)
        cans = _stack(rng, top, xy, [obs[n] for n in names], gaps, heights)
        supports |= {frozenset((TABLE, names[0]))} | {frozenset(p) for p in zip(names, names[1:])}
        out += cans
        moved[k] = cans
    info = {"table_shift": dt.round(4).tolist(), "goal_stack": order, "stacks_swapped": swapped,
            "heights": {n: round(v, 4) for n, v in heights.items()},
            "stack_xy": {"+".join(s): [round(float(v), 4) for v in moved[k][0]["xyz"][:2]]
                         for k, s in enumerate(stacks)}}
    return out, supports, info, moved


def draw_can_under_can(rng, obs):
    """can_under_can: the goal stack (the goal can and the can above it) and the other stack
    (can_low, can_high) each moved as a unit; the goal can under its can or on top of it; the
    two stacks exchanging places or not; every can's height; the table."""
    return _draw_stacks(rng, obs, [("goal_can", "can_above"), ("can_low", "can_high")], 0, True)[:3]


def draw_stacks_and_stick(rng, obs):
    """stacks_and_stick: the three stacks as in can_under_can (the goal can under or on its
    can; the stacks stay where they are: the stick lies on the two others), then the stick on
    the two other stacks' tops: through the midpoint of their top centres, turned by up to
    STICK_YAW about the vertical from the line between them, tilted to rest on both."""
    stacks = [("goal_can", "can_above"), ("can_low", "can_high"), ("stack_low", "stack_high")]
    out, supports, info, moved = _draw_stacks(rng, obs, stacks, 0, False)
    p1, p2 = (np.array([*moved[k][-1]["xyz"][:2], _top(moved[k][-1])]) for k in (1, 2))
    yaw_offset = float(rng.uniform(-STICK_YAW, STICK_YAW))
    d = p1 - p2
    yaw = float(np.arctan2(d[1], d[0])) + yaw_offset
    pitch = -float(np.arctan2(d[2], np.hypot(d[0], d[1])))  # Ry(pitch) lifts +x towards +z for pitch < 0
    stick = copy.deepcopy(obs["stick"])
    R = rpy_matrix((0.0, pitch, yaw))
    up = R[:, 2]
    stick["xyz"] = [float(v) for v in (p1 + p2) / 2 + up * stick["size"][2] / 2]
    stick["rpy"] = [0.0, round(pitch, 6), round(yaw, 6)]
    out.append(stick)
    supports |= {frozenset(("stick", moved[k][-1]["name"])) for k in (1, 2)}
    info.update(stick_yaw_deg=round(float(np.degrees(yaw_offset)), 2), stick_pitch_deg=round(np.degrees(pitch), 2))
    return out, supports, info


SHELF_PARTS = ("shelf_board", "shelf_back", "shelf_left", "shelf_right")


def draw_low_shelf(rng, obs):
    """low_shelf: the goal can (position, height), the shelf as a unit (position) and each of
    its boards' distance (the board over the can up or down, the back panel and the side
    panels in or out, +- SHIFT each), rebuilt as tools/make_scenes.py builds it."""
    table, dt = _table(rng, obs)
    top = _top(obs[TABLE])
    heights = _heights(rng, obs)
    t = obs["shelf_left"]["size"][0]
    board, back, left, right = (obs[n] for n in SHELF_PARTS)
    depth = board["size"][1] - t
    v = {"top": _bottom(board), "back": back["xyz"][1] - back["size"][1] / 2,
         "left": left["xyz"][0] + t / 2, "right": right["xyz"][0] - t / 2}
    shelf_shift = _shift(rng)
    own = {k: float(rng.uniform(-SHIFT, SHIFT)) for k in v}
    v = {"top": v["top"] + own["top"], "back": v["back"] + shelf_shift[1] + own["back"],
         "left": v["left"] + shelf_shift[0] + own["left"], "right": v["right"] + shelf_shift[0] + own["right"]}
    z0 = top

    def box(name, lo, hi):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        return {"name": name, "type": "box", "size": [float(s) for s in hi - lo],
                "xyz": [float(c) for c in (lo + hi) / 2], "rpy": [0, 0, 0]}
    parts = [box("shelf_board", [v["left"] - t, v["back"] - depth, v["top"]], [v["right"] + t, v["back"] + t,
                                                                               v["top"] + t]),
             box("shelf_back", [v["left"] - t, v["back"], z0], [v["right"] + t, v["back"] + t, v["top"]]),
             box("shelf_left", [v["left"] - t, v["back"] - depth, z0], [v["left"], v["back"], v["top"]]),
             box("shelf_right", [v["right"], v["back"] - depth, z0], [v["right"] + t, v["back"], v["top"]])]
    can = _stack(rng, top, np.array(obs[GOAL_CAN]["xyz"][:2]) + _shift(rng), [obs[GOAL_CAN]],
                 _gaps(obs, top, [GOAL_CAN]), heights)
    out = [obs["floor"], table] + can + parts
    supports = {frozenset(("floor", TABLE)), frozenset((TABLE, GOAL_CAN))}
    supports |= {frozenset((TABLE, p)) for p in SHELF_PARTS}
    supports |= {frozenset((a, b)) for a in SHELF_PARTS for b in SHELF_PARTS if a < b}  # one rigid unit
    info = {"table_shift": dt.round(4).tolist(), "shelf_shift": shelf_shift.round(4).tolist(),
            "boards": {k: round(x, 4) for k, x in own.items()}, "heights": {n: round(x, 4) for n, x in heights.items()}}
    return out, supports, info


def draw_can_row(rng, obs):
    """can_row: the goal can (position, height), then the row along the scene's direction:
    each spacing the scene's +- GAP, each row can off the line by up to SHIFT, its height."""
    table, dt = _table(rng, obs)
    top = _top(obs[TABLE])
    heights = _heights(rng, obs)
    row = sorted(n for n in obs if n.startswith("row_can_"))
    c0 = np.array(obs[GOAL_CAN]["xyz"][:2], float)
    c1 = np.array(obs[row[0]]["xyz"][:2], float)
    u = (c1 - c0) / np.linalg.norm(c1 - c0)
    n = np.array([-u[1], u[0]])
    pitch = [np.linalg.norm(np.subtract(obs[b]["xyz"][:2], obs[a]["xyz"][:2])) for a, b in zip([GOAL_CAN] + row, row)]
    goal_xy = c0 + _shift(rng)
    out = [obs["floor"], table] + _stack(rng, top, goal_xy, [obs[GOAL_CAN]], _gaps(obs, top, [GOAL_CAN]), heights)
    along, gaps, offsets = 0.0, [], []
    for name, p in zip(row, pitch):
        gap = float(rng.uniform(-GAP, GAP))
        off = float(rng.uniform(-SHIFT, SHIFT))
        along += p + gap
        gaps.append(round(gap, 4))
        offsets.append(round(off, 4))
        out += _stack(rng, top, goal_xy + along * u + off * n, [obs[name]], _gaps(obs, top, [name]), heights)
    supports = {frozenset(("floor", TABLE))} | {frozenset((TABLE, x)) for x in [GOAL_CAN] + row}
    info = {"table_shift": dt.round(4).tolist(), "goal_shift": (goal_xy - c0).round(4).tolist(),
            "spacing_change": gaps, "off_line": offsets, "heights": {k: round(x, 4) for k, x in heights.items()}}
    return out, supports, info


DRAWS = {"can_under_can": draw_can_under_can, "stacks_and_stick": draw_stacks_and_stick,
         "low_shelf": draw_low_shelf, "can_row": draw_can_row}


# ----------------------------------------------------------------------------- the variants
def _scene_obstacles(name) -> dict:
    import yaml

    data = yaml.safe_load(scene_files([name])[0].read_text())
    return {o["name"]: o for o in data["obstacles"]}


def family_variants(name, count, seed=0, system=None, config=None, margins=True) -> list:
    """count variants of tight scene `name` (one of FAMILIES), deterministic given seed (see the
    module docstring). system: the scene's system (default: loaded from its file); config: the
    planner config whose safety margins start and goal must keep (default: the installed one;
    margins=False: only contact-free)."""
    from hand_arm_planning.method.parameters import PlannerConfig
    from hand_arm_planning.method.problem import goal_margin_problem
    from hand_arm_planning.robot.scene import parse_obstacles
    from hand_arm_planning.robot.system import HandArmSystem, load_system

    if name not in DRAWS:
        raise ValueError(f"no family {name!r} (there are {list(FAMILIES)})")
    if count < 1:
        raise ValueError(f"the number of variants must be at least 1, got {count}")
    system = system or load_system(scene=scene_files([name])[0])
    config = config or PlannerConfig.from_yaml()
    obs = _scene_obstacles(name)
    kin = system.kinematics
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    can0 = next(o.pose for o in system.scene.obstacles if o.name == GOAL_CAN)
    palm0 = system.palm_pose(goal)
    palm_to_can = np.linalg.inv(palm0) @ can0
    branch = kin.branch_of(goal)
    out = []
    for k in range(count):
        rng = np.random.default_rng([int(seed), k])
        redraws = {}
        for _ in range(MAX_DRAWS):
            dicts, supports, info = DRAWS[name](rng, obs)
            why, variant = _check_draw(system, dicts, supports, start, goal, palm_to_can, branch, config, margins,
                                       parse_obstacles, HandArmSystem, goal_margin_problem,
                                       f"{name}_{k:03d}")
            if why is None:
                out.append(FamilyVariant(name, k, variant, dicts, info, supports, palm_to_can, redraws))
                break
            redraws[why] = redraws.get(why, 0) + 1
        else:
            raise ValueError(f"{name} variant {k}: no valid draw in {MAX_DRAWS} ({redraws})")
    return out


def _check_draw(system, dicts, supports, start, goal, palm_to_can, branch, config, margins,
                parse_obstacles, HandArmSystem, goal_margin_problem, scene_name):
    """(None, the variant's system) for a valid draw, else (the reason, None)."""
    from hand_arm_planning.robot.collision import CollisionChecker

    table = next(d for d in dicts if d["name"] == TABLE)
    if any(d["name"] not in FIXED and frozenset((TABLE, d["name"])) in supports and not _on_table(table, d)
           for d in dicts):
        return "off_table", None
    obstacles = parse_obstacles(dicts, "variant")
    for i, a in enumerate(obstacles):
        for b in obstacles[i + 1:]:
            if frozenset((a.name, b.name)) not in supports and CollisionChecker.obstacles_touch(a, b):
                return "obstacles_intersect", None
    can = next(o.pose for o in obstacles if o.name == GOAL_CAN)
    palm = can @ np.linalg.inv(palm_to_can)  # the scene's palm-to-can transform kept
    kin = system.kinematics
    arm, ok = kin.nearest_arm_solutions(palm[None], goal[kin.arm_index], branch=branch)
    if not ok[0]:
        return "goal_unreachable", None
    q = goal.copy()
    q[kin.arm_index] = arm[0]
    scene = dataclasses.replace(system.scene, name=scene_name, obstacles=obstacles, path=None,
                                configurations={"start": start.copy(), "goal": q})
    variant = HandArmSystem(system.model, scene, system.checker.with_obstacles(obstacles, scene), kin)
    if variant.checker.describe(q):
        return "goal_in_collision", None
    if variant.checker.describe(start):
        return "start_in_collision", None
    if margins:
        problem = goal_margin_problem(variant, config)
        if problem(q):
            return "goal_in_margin", None
        if problem(start):
            return "start_in_margin", None
    return None, variant


# ----------------------------------------------------------------------------- the benchmark
def family_figures(variants=50, families=None, max_time=10.0, seed=0, verify=True, progress=True) -> dict:
    """Plan every variant of every family once (seed = the variant's index), verify every
    success (verify_plan): per family success, median, p95 and max time (a failure counts with
    its time), verified, the failures (reason, variant, what was drawn) and the redraws."""
    from hand_arm_planning.method.planner import HandArmPlanner
    from hand_arm_planning.method.verify import verify_plan
    from hand_arm_planning.robot.system import load_system

    if variants < 1:
        raise ValueError(f"--variants must be at least 1, got {variants}")
    if not max_time > 0:
        raise ValueError(f"--max-time must be positive, got {max_time}")
    families = list(families or FAMILIES)
    bad = [f for f in families if f not in DRAWS]
    if bad:
        raise ValueError(f"--families: no family {bad} (there are {list(FAMILIES)})")
    t_start = time.perf_counter()
    report = {**report_header(variants=variants, max_time=max_time, seed=seed), "families": {}}
    config = None
    for name in families:
        system = load_system(scene=scene_files([name])[0])
        if config is None:
            planner = HandArmPlanner(system)
            config = planner.config
            planner.plan(system.scene.configuration("start"), system.scene.configuration("goal"), seed=0,
                         max_time=min(max_time, 2.0))  # warm-up: imports, caches
        t_gen = time.perf_counter()
        family = family_variants(name, variants, seed, system=system, config=config)
        gen_time = time.perf_counter() - t_gen
        rows = []
        for v in family:
            if progress:
                show_progress(v.index, variants, f"{name} variant {v.index}")
            planner = HandArmPlanner(v.system, config)
            r = planner.plan(v.start, v.goal, seed=v.index, max_time=max_time)
            problems = verify_plan(v.system, r, v.start, v.goal) if (verify and r.success) else []
            rows.append({"variant": v.index, "success": bool(r.success), "failure_reason": r.failure_reason,
                         "message": None if r.success else (getattr(r, "message", "") or "")[:300],
                         "total_time": float(r.stats.get("total_time", 0.0)),
                         "verified": (not problems) if r.success and verify else None,
                         "verify_problems": problems[:3], "perturbation": v.perturbation,
                         "redraws": v.redraws})
        if progress:
            show_progress(variants, variants, f"{name} done")
            print(file=sys.stderr)
        report["families"][name] = _family_summary(rows, gen_time)
    report["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    report["wall_time"] = round(time.perf_counter() - t_start, 1)
    return report


def _family_summary(rows, gen_time) -> dict:
    times = [r["total_time"] for r in rows]
    ok = [r for r in rows if r["success"]]
    verified = [r["verified"] for r in ok if r["verified"] is not None]
    redraws = {}
    for r in rows:
        for k, n in r["redraws"].items():
            redraws[k] = redraws.get(k, 0) + n
    reasons = {}
    for r in rows:
        if not r["success"]:
            reasons[r["failure_reason"]] = reasons.get(r["failure_reason"], 0) + 1
    return {"variants": len(rows), "success": len(ok) / len(rows), "median_time": percentile(times, 50),
            "p95_time": percentile(times, 95), "max_time": max(times),
            "verified": f"{sum(verified)}/{len(verified)}" if verified else "-",
            "failures": reasons, "redrawn": sum(redraws.values()), "redraws": redraws,
            "generation_time": round(gen_time, 2),
            "failed_variants": [{k: r[k] for k in ("variant", "failure_reason", "message", "total_time",
                                                   "perturbation")} for r in rows if not r["success"]],
            "verify_problems": [p for r in ok for p in (r["verify_problems"] or [])][:3],
            "per_variant": [{k: r[k] for k in ("variant", "success", "total_time", "verified")} for r in rows]}


def families_markdown(report) -> str:
    """The report as a markdown table, then each family's failures."""
    def fmt(v): return "-" if v is None else f"{v:.2f}"
    lines = [f"{report['variants']} variants per family (generator seed {report['seed']}, planner seed = variant), "
             f"max_time {report['max_time']} s; {report['machine']}; commit {report['commit']}; load average "
             f"{report['load_average_start']} at the start, {report['load_average_end']} at the end. Times over all "
             "runs (a failure counts with its time); verified: verify_plan on every success; redrawn: draws "
             "rejected by the generator (reasons below).", "",
             "| family | success | median [s] | p95 [s] | max [s] | verified | failures | redrawn |",
             "|---|---|---|---|---|---|---|---|"]
    for name, s in report["families"].items():
        fails = ", ".join(f"{k} x{n}" for k, n in s["failures"].items()) or "-"
        lines.append(f"| {name} | {s['success'] * 100:.0f} % | {fmt(s['median_time'])} | {fmt(s['p95_time'])} | "
                     f"{fmt(s['max_time'])} | {s['verified']} | {fails} | {s['redrawn']} |")
    for name, s in report["families"].items():
        redraws = ", ".join(f"{k} {n}" for k, n in sorted(s["redraws"].items())) or "none"
        lines += ["", f"{name}: redrawn {redraws}"]
        for f in s["failed_variants"]:
            lines.append(f"- variant {f['variant']}: {f['failure_reason']} after {f['total_time']:.2f} s "
                         f"({f['message'] or ''}); drawn {json.dumps(f['perturbation'])}")
    return "\n".join(lines)


def add_families_command(bsub) -> None:
    """The `bench families` subcommand."""
    p = bsub.add_parser("families", help="the tight scenes as families of random variants, one plan per variant",
                        description=cmd_bench_families.__doc__)
    p.add_argument("--variants", type=int, default=50, help="variants per family (default 50)")
    p.add_argument("--families", nargs="+", choices=FAMILIES, metavar="NAME",
                   help=f"families (default: all of {', '.join(FAMILIES)})")
    p.add_argument("--max-time", type=float, default=10.0, help="time limit per plan in s (default 10)")
    p.add_argument("--seed", type=int, default=0, help="the generator's seed (default 0)")
    p.add_argument("--no-verify", action="store_true", help="skip verify_plan on the successes")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the markdown table")
    p.add_argument("--per-variant", action="store_true", help="with --json: keep every variant's row")
    p.set_defaults(func=cmd_bench_families)


def cmd_bench_families(args) -> int:
    """The tight scenes (can_under_can, stacks_and_stick, low_shelf, can_row) as families of
    random variants (positions, can heights, which can stands on which, the stick's angle, the
    shelf's boards, the row's spacing; the goal moved with the goal can): every variant
    planned once (seed = its index), every success verified; per family success, median, p95
    and max time, the failures and the generator's redraws."""
    report = family_figures(variants=args.variants, families=args.families, max_time=args.max_time, seed=args.seed,
                            verify=not args.no_verify)
    print_report(report, "families", "per_variant", args.json, args.per_variant, families_markdown)
    return 0
