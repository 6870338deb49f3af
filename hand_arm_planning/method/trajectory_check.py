# SPDX-License-Identifier: BSD-3-Clause
"""Check anyone's timed trajectory the way a robot would run it (`hand-arm-plan check-trajectory`).

    data = read_json("demo_out/trajectory.json", "trajectory")
    report = check_trajectory(system, data)        # ValueError for a malformed file
    report.ok, report.reason, report.lines()

The trajectory is a JSON object with `joint_names` (the robot's joints, any order) and `points`
(each `positions`, `velocities`, optional `accelerations`, `time_from_start` strictly
increasing), e.g. what `plan` and `demo` write. A planner result's fields, when present, are
used too: `config` (padding, target_padding, target_object, contact_tolerance, lift_distance,
lift_direction, place_pose, approach_distance), `target_point`, `path`, `waypoint_index`,
`edge_constrained`, `path_point_index` (which points hold the path's rows), `phases` (each
`name` and `start_point` / `end_point`, the trajectory points it spans; older files: `start` /
`end` with path_point_index), `goal_info` (approach: distance, pregrasp_hand; place:
retreat_distance), `stats.target_object`, and a pick's `attached_object`, `attachment` and
`contacts`. Checks on the whole trajectory:

- limits: the controller's cubic (positions + velocities) and, when the points carry
  accelerations, quintic interpolation between every two consecutive points keeps every
  joint's velocity and acceleration (and jerk, when a limit is given) within its limits,
  analytically per segment (execution/controller_splines.py); at rest at both ends;
- the pointing constraint at every point of the constrained edges (needs target_point);
- start and goal: the first point is the given start, the grasp point (the end of the
  approach, else of the reach) the given goal.

Then each phase by its own rules, the ones the planner planned it with (the margins from the
file's config and the scene, as method/problem.py, method/stages.py's verifiers build
them): collision and margins at `substeps` instants per
segment of both interpolations, in the phase's world, and whether the points' straight
segments are certified and the interpolation stays in the certified tube (info:
trajectory.interpolation_deviation and MotionValidator.interpolation_check); and at its points:

- reach: the request's margins (robot/edges.py margins_for: `padding`; the target object
  `target_padding` for the hand, relaxed at the grasp; the target is config.target_object,
  else the scene's, else the obstacle the hand grasps at the grasp point);
- approach: the same margins; the palm on the grasp's line of sight, its orientation held,
  from `goal_info.approach.distance` back to the grasp;
- close: the hand 0 from the target (no penetration), the rest `padding`; the arm held; at
  its end every reported contact within `contact_tolerance` of the object (never touching),
  the thumb's and another finger's among them; the attachment the grasp-time transform;
- lift, carry, place: the object attached to the palm (robot/attached.py): it keeps
  `padding` from everything but what it stands on at the lift's start and the place's end
  (`support_obstacles`), the fingers held at the closed hand; the lift's palm straight along
  `lift_direction` by `lift_distance`, the place's straight down onto the palm that puts the
  object at `place_pose` (and at the file's attachment.place_pose), orientation held;
- release: the object standing where it was put, the hand 0 from it; the arm held, the hand
  ending at the pre-grasp hand;
- retreat: the hand `target_padding` from the placed object; the palm straight back along the
  line of sight by the retreat distance, the fingers held.

A file without phases (or whose phases give no trajectory points, or a pick without its
attached_object, attachment and contacts) is checked as one motion with the request's margins
and its last point as the goal; an info line says which checks were skipped. A failure names
the phase, the point (or the two points of a segment) and what is wrong.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.execution.controller_splines import INTERPOLATIONS, limit_ratios, sample, segment_extremes
from hand_arm_planning.execution.trajectory import TimedTrajectory, default_acceleration_limits, interpolation_deviation
from hand_arm_planning.method.constraint import PalmConstraint
from hand_arm_planning.method.parameters import PARAMETERS
from hand_arm_planning.method.pick import AFTER_GRASP, PICK_PHASES, close_margins, fingers, lift_margins
from hand_arm_planning.method.place import (PLACE_PHASES, carry_margins, place_matrix, placed_world, release_margins,
                                            retreat_margins)
from hand_arm_planning.method.verify import margins_of_config
from hand_arm_planning.robot.attached import attach_object, support_obstacles
from hand_arm_planning.yamlio import excerpt, listing, number, numbers

ENDPOINT_TOLERANCE = 1e-6  # rad: a point at a given configuration, joints held
POINTING_TOLERANCE = 1e-4  # rad, at the points of the constrained edges; a palm orientation held
POSITION_TOLERANCE = 1e-6  # m: the palm on its straight line (the closed-form IK's round-off is ~1e-12 m)
LIMIT_RATIO_TOLERANCE = 1e-6  # relative
MAX_POINTS = 200_000
PLAN_PHASES = ("reach", "approach") + AFTER_GRASP


@dataclass
class TrajectoryReport:
    """What check_trajectory found; `failures` are one-line reasons (empty: ok)."""

    failures: list = field(default_factory=list)
    info: list = field(default_factory=list)
    ratios: dict = field(default_factory=dict)  # {interp: {velocity, acceleration[, jerk]: max ratio}}

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def reason(self) -> str:
        return self.failures[0] if self.failures else ""

    def lines(self) -> list:
        out = list(self.info)
        out += [f"FAIL: {f}" for f in self.failures]
        return out


@dataclass
class TrajectoryData:
    """A parsed trajectory, columns in the robot's joint order."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray | None
    source: dict


def parse_trajectory(model, data, where: str = "trajectory") -> TrajectoryData:
    """The arrays of a trajectory JSON object; ValueError naming the field otherwise."""
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a JSON object with 'joint_names' and 'points', got {excerpt(data)}")
    names = data.get("joint_names")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"{where}: 'joint_names' must be a list of joint names, got {excerpt(names)}")
    robot = list(model.joint_names)
    unknown = [n for n in names if n not in robot]
    missing = [n for n in robot if n not in names]
    if unknown or missing or len(set(names)) != len(names):
        raise ValueError(f"{where}: joint_names must be the robot's {len(robot)} joints once each"
                         + (f"; unknown {listing(unknown)}" if unknown else "")
                         + (f"; missing {listing(missing)}" if missing else ""))
    order = [names.index(n) for n in robot]
    points = data.get("points")
    if not isinstance(points, list) or not points:
        raise ValueError(f"{where}: 'points' must be a non-empty list (a failed plan has none)")
    if len(points) > MAX_POINTS:
        raise ValueError(f"{where}: more than {MAX_POINTS:,} points")
    dof = len(robot)
    t, q, v, a = [], [], [], []
    for i, p in enumerate(points):
        here = f"{where}: points[{i}]"
        if not isinstance(p, dict):
            raise ValueError(f"{here} must be an object with positions, velocities, time_from_start")
        for key in ("positions", "velocities", "time_from_start"):
            if key not in p:
                raise ValueError(f"{here} has no '{key}' (the controller's cubic needs positions and velocities)")
        q.append(numbers(p["positions"], f"{here}.positions", dof))
        v.append(numbers(p["velocities"], f"{here}.velocities", dof))
        if p.get("accelerations") not in (None, []):
            a.append(numbers(p["accelerations"], f"{here}.accelerations", dof))
        t.append(numbers([p["time_from_start"]], f"{here}.time_from_start", 1)[0])
    if a and len(a) != len(points):
        raise ValueError(f"{where}: {len(a)} of {len(points)} points have accelerations (all or none)")
    t = np.asarray(t, float)
    if t[0] != 0.0 or np.any(np.diff(t) <= 0):
        bad = 0 if t[0] != 0.0 else int(np.argmax(np.diff(t) <= 0)) + 1
        raise ValueError(f"{where}: time_from_start must start at 0 and increase strictly; points[{bad}] "
                         f"has {t[bad]!r}")
    q, v = np.asarray(q)[:, order], np.asarray(v)[:, order]
    acc = np.asarray(a)[:, order] if a else None
    return TrajectoryData(t, q, v, acc, data)


def check_trajectory(system, data, start=None, goal=None, velocity_scaling=1.0, acceleration_scaling=1.0,
                     max_jerk=None, substeps: int = 10, padding=None, where: str = "trajectory") -> TrajectoryReport:
    """Run every check on a trajectory JSON object (see the module docstring).

    start: the configuration (dof,) the first point must be (None: not checked); goal: the one
    the grasp point must be (the end of the approach, else of the reach; the last point of a
    file without phases; None: not checked). padding: the margin to every obstacle (None: the
    file's config, else the planner's default)."""
    model = system.model
    traj = parse_trajectory(model, data, where)
    if not isinstance(substeps, int) or not 1 <= substeps <= 1000:
        raise ValueError(f"--substeps must be an integer in [1, 1000], got {substeps!r}")
    report = TrajectoryReport()
    fail, info = report.failures.append, report.info.append
    names = model.joint_names
    vmax = model.velocity_limits * velocity_scaling
    amax = default_acceleration_limits(model) * acceleration_scaling
    jmax = None if not max_jerk else np.full(model.dof, float(max_jerk))
    t, q, v, a = traj.t, traj.q, traj.v, traj.a
    kinds = "positions, velocities and accelerations: cubic and quintic" if a is not None else \
        "positions and velocities: cubic only"
    info(f"{len(t)} points, {t[-1]:.3f} s, {kinds}")

    # -- limits
    interps = INTERPOLATIONS if a is not None else ("cubic",)
    if len(t) >= 2:
        ratios = limit_ratios(t, q, v, a if a is not None else np.zeros_like(v), vmax, amax, jmax)
        for interp in interps:
            r = {k: float(x.max(initial=0.0)) for k, x in ratios[interp].items()}
            report.ratios[interp] = r
            info(f"{interp}: max velocity/limit {r['velocity']:.3f}, acceleration/limit {r['acceleration']:.3f}"
                 + (f", jerk/limit {r['jerk']:.3f}" if "jerk" in r else ""))
            for kind, value in r.items():
                if value > 1.0 + LIMIT_RATIO_TOLERANCE:
                    seg = int(np.argmax(ratios[interp][kind]))
                    ext = segment_extremes(t[seg:seg + 2], q[seg:seg + 2], v[seg:seg + 2],
                                           None if interp == "cubic" else a[seg:seg + 2])[kind][0]
                    lim = {"velocity": vmax, "acceleration": amax, "jerk": jmax}[kind]
                    j = int(np.argmax(ext / lim))
                    fail(f"{kind} limit broken under {interp} interpolation: {names[j]} reaches "
                         f"{ext[j]:.4g} (limit {lim[j]:.4g}, {value:.2f} x) between points {seg} and {seg + 1} "
                         f"(t = {t[seg]:.4f}-{t[seg + 1]:.4f} s)")
    for i in (0, len(t) - 1):
        if np.abs(v[i]).max() > 1e-9:
            fail(f"not at rest at point {i}: velocity {np.abs(v[i]).max():.3g} rad/s")
    inside = model.within_limits(q)
    if not np.all(inside):
        i = int(np.argmin(inside))
        fail(f"point {i} outside the joint limits: " + "; ".join(model.limit_violations(q[i])))

    # -- the plan's phases, each with its world and margins
    cfg = traj.source.get("config") if isinstance(traj.source.get("config"), dict) else {}
    pad = padding if padding is not None else cfg.get("padding", PARAMETERS["padding"].default)
    target_point = traj.source.get("target_point")
    if target_point is not None:
        target_point = numbers(target_point, f"{where}: target_point", 3)
    plan = _plan(system, traj, cfg, pad, target_point, where, report)

    # -- start and goal
    grasp = traj.source.get("grasp") if isinstance(traj.source.get("grasp"), dict) else None
    if goal is None and grasp is not None and grasp.get("palm_pose") is not None:
        # An object's pick: the grasp point holds the generated grasp's palm pose and preshape.
        rows = grasp["palm_pose"] if isinstance(grasp["palm_pose"], list) else []
        pose = np.array([numbers(r, f"{where}: grasp.palm_pose[{k}]", 4) for k, r in enumerate(rows)], float)
        if pose.shape != (4, 4):
            raise ValueError(f"{where}: grasp.palm_pose must be 4 rows of 4 numbers")
        at = system.kinematics.palm_pose(q[plan.grasp][None])[0]
        off = float(np.linalg.norm(at[:3, 3] - pose[:3, 3]))
        turn = float(np.arccos(np.clip((np.trace(at[:3, :3].T @ pose[:3, :3]) - 1) / 2, -1.0, 1.0)))
        if off > 1e-6 or turn > 1e-6:
            fail(f"point {plan.grasp} (the grasp) is not the grasp's palm pose: {off * 1000:.3f} mm and "
                 f"{np.degrees(turn):.4f} deg away")
        pre = grasp.get("preshape")
        if pre is not None:
            hand = np.asarray(numbers(pre, f"{where}: grasp.preshape", len(system.hand_index)))
            err = np.abs(q[plan.grasp][system.hand_index] - hand)
            if err.max() > ENDPOINT_TOLERANCE:
                j = int(np.argmax(err))
                fail(f"point {plan.grasp} (the grasp) is not the grasp's preshape: "
                     f"{system.kinematics.hand_joint_names[j]} is off by {err[j]:.3g} rad")
        info(f"goal: the grasp of {grasp.get('object')!r} (rank {grasp.get('rank')}): its palm pose and preshape")
    for label, ref, i in (("start", start, 0), ("goal", goal, plan.grasp)):
        if ref is None:
            continue
        err = np.abs(q[i] - ref)
        if err.max() > ENDPOINT_TOLERANCE:
            j = int(np.argmax(err))
            what = "first point" if i == 0 else "last point" if i == len(q) - 1 else \
                f"point {i} (the grasp: the end of the {plan.grasp_phase})"
            fail(f"{what} is not the {label}: {names[j]} is {q[i, j]:.6f}, the {label} {ref[j]:.6f} rad")

    # -- each phase's own rules at its points
    for span in plan.spans:
        _check_rules(system, plan, span, q, report)

    # -- collision and margins at sub-steps, phase by phase
    _check_motion(plan.spans, t, q, v, a, interps, substeps, report)

    # -- the pointing constraint
    _check_pointing(system, traj, target_point, report)
    if report.ok:
        info("OK: every check passed")
    return report


# ------------------------------------------------------------------------------- the plan's phases
@dataclass
class Span:
    """Points start..end of the trajectory, checked by one phase's rules: the checker of its
    world (the object attached, or placed), its margins, the obstacles its held object may
    touch (`exempt`: what it stands on) and what its rules need (`rules`)."""

    name: str | None  # the phase; None: a file without phases, checked as one motion
    start: int
    end: int
    checker: object
    margins: object
    exempt: list = field(default_factory=list)
    rules: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        return f"{self.name}: " if self.name else ""


@dataclass
class Plan:
    """What the file says of its motion: the spans, the grasp point (the goal's) and the phase it ends."""

    spans: list
    grasp: int
    grasp_phase: str = ""
    attached: object = None  # robot/attached.AttachedObject of a pick


def _sequences() -> list:
    """The phase sequences a plan can have: a reach, an optional approach, an optional pick
    (close, optional lift) and with a lift an optional place."""
    out = []
    for reach in (["reach"], ["reach", "approach"]):
        out += [reach, reach + ["close"], reach + list(PICK_PHASES), reach + list(PICK_PHASES) + list(PLACE_PHASES)]
    return out


def read_phases(source, n: int, where: str = "trajectory"):
    """([(name, start_point, end_point)], '') of a file's phases, or (None, why not) when it has
    none or they say no trajectory points (older files: neither start_point / end_point nor
    path_point_index). ValueError for phases that are not a plan's or do not cover the points."""
    phases = source.get("phases")
    if not phases:
        return None, "the file has no phases"
    if not isinstance(phases, list):
        raise ValueError(f"{where}: phases: expected a list of {{\"name\", \"start_point\", \"end_point\"}}, got "
                         f"{excerpt(phases)}")
    index = source.get("path_point_index")
    out = []
    for i, p in enumerate(phases):
        at = f"{where}: phases[{i}]"
        if not isinstance(p, dict) or p.get("name") not in PLAN_PHASES:
            raise ValueError(f"{at}: expected an object with a name of {listing(PLAN_PHASES)}, got {excerpt(p)}")
        if "start_point" in p or "end_point" in p:
            ends = [int(number(p.get(k), f"{at}.{k}", integer=True, low=0, high=n - 1))
                    for k in ("start_point", "end_point")]
        elif isinstance(index, list) and "start" in p and "end" in p:
            rows = [int(number(p[k], f"{at}.{k}", integer=True, low=0, high=len(index) - 1)) for k in ("start", "end")]
            ends = [int(number(index[r], f"{where}: path_point_index[{r}]", integer=True, low=0, high=n - 1))
                    for r in rows]
        else:
            return None, "its phases give no trajectory points (no start_point / end_point, no path_point_index)"
        out.append((p["name"], *ends))
    names = [p[0] for p in out]
    if names not in _sequences():
        raise ValueError(f"{where}: phases {names} are not a plan's: reach, [approach], then [close, [lift, "
                         "[carry, place, release, retreat]]]")
    gaps = [f"{a[0]} ends at point {a[2]}, {b[0]} starts at {b[1]}" for a, b in zip(out, out[1:]) if a[2] != b[1]]
    back = [f"{p[0]} from point {p[1]} to {p[2]}" for p in out if p[2] < p[1]]
    if out[0][1] != 0 or out[-1][2] != n - 1 or gaps or back:
        raise ValueError(f"{where}: phases must cover points 0 to {n - 1}, each starting where the one before "
                         f"ends: {'; '.join(gaps + back) or f'they cover {out[0][1]} to {out[-1][2]}'}")
    return out, ""


def _plan(system, traj, cfg, pad, target_point, where, report) -> Plan:
    """The spans to check (see Span): the file's phases with the margins the planner used for
    each, or one span of the whole trajectory (the old checks) when the file says too little."""
    q, src, n = traj.q, traj.source, len(traj.q)
    info = report.info.append
    phases, why = read_phases(src, n, where)
    pick = phases is not None and any(p[0] == "close" for p in phases)
    if pick:
        missing = [k for k, kind in (("attached_object", str), ("attachment", dict), ("contacts", list))
                   if not isinstance(src.get(k), kind)]
        if missing:
            phases, why = None, f"its pick has no {listing(missing)}"
    if phases is None:
        info(f"phases: not checked phase by phase ({why}): the whole trajectory is checked as one motion with the "
             "request's margins and its last point as the goal; skipped: the approach's line of sight, the close's "
             "contacts, the held object's clearance and the phases' ends")
        margins = _margins(system, cfg, pad, target_point, q[-1], where)
        return Plan([Span(None, 0, n - 1, system.checker, margins)], n - 1)
    by = {name: (a, b) for name, a, b in phases}
    grasp_phase = "approach" if "approach" in by else "reach"
    g = by[grasp_phase][1]
    reach = _margins(system, cfg, pad, target_point, q[g], where)
    spans = [Span(name, by[name][0], by[name][1], system.checker, reach) for name in ("reach", "approach")
             if name in by]
    goal_info = src.get("goal_info") if isinstance(src.get("goal_info"), dict) else {}
    approach = goal_info.get("approach") if isinstance(goal_info.get("approach"), dict) else {}
    if "approach" in by:
        d = approach.get("distance", cfg.get("approach_distance", PARAMETERS["approach_distance"].default))
        spans[-1].rules["distance"] = number(d, f"{where}: goal_info.approach.distance", low=0.0)
    plan = Plan(spans, g, grasp_phase)
    summary = ", ".join(f"{name} {a}-{b}" for name, a, b in phases)
    whence = src.get("stats", {}).get("target_object") if isinstance(src.get("stats"), dict) else None
    if whence and whence != reach.target:
        report.failures.append(f"{grasp_phase}: the target object from the config and the scene is {reach.target!r}, "
                               f"the plan's was {whence!r} (stats.target_object): another scene?")
    if not pick:
        info(f"phases: {summary} (points); {reach.describe()}; the grasp at point {g}")
        return plan
    plan.attached = _pick_spans(system, src, cfg, pad, by, q, plan, reach, approach, where, report)
    info(f"phases: {summary} (points); reach and approach: {reach.describe()}; the grasp at point {g}; "
         f"{plan.attached.name!r} held from point {by['close'][1]}")
    return plan


def _pick_spans(system, src, cfg, pad, by, q, plan, reach, approach, where, report):
    """The spans of a pick's close, lift and of a place (method/pick.py, method/place.py:
    the stages' verifiers' margins (method/stages.py), rebuilt from the scene and the file's config)."""
    name = src["attached_object"]
    if name not in system.checker.obstacle_names:
        raise ValueError(f"{where}: attached_object {excerpt(name)} is not an obstacle of the scene "
                         f"({listing(system.checker.obstacle_names)})")
    if reach.target != name:
        report.failures.append(f"close: the attached object {name!r} is not the target {reach.target!r} the reach "
                               "and approach were planned for")
    direction = numbers(cfg.get("lift_direction", PARAMETERS["lift_direction"].default), f"{where}: "
                        "config.lift_direction", 3)
    if not np.linalg.norm(direction) > 0:
        raise ValueError(f"{where}: config.lift_direction must not be zero")
    direction = direction / np.linalg.norm(direction)
    a, ce = by["close"]
    attached = attach_object(system, name, q[ce])
    tol = number(cfg.get("contact_tolerance", PARAMETERS["contact_tolerance"].default),
                 f"{where}: config.contact_tolerance", low=0.0)
    plan.spans.append(Span("close", a, ce, system.checker, close_margins(system, pad, name, q[a]),
                           rules={"contacts": src["contacts"], "contact_tolerance": tol,
                                  "attachment": src["attachment"], "path_point_index": src.get("path_point_index")}))
    lift = number(cfg.get("lift_distance", PARAMETERS["lift_distance"].default), f"{where}: config.lift_distance",
                  low=0.0)
    checker = attached.system.checker
    if "lift" in by:
        supports = support_obstacles(attached, q[ce], pad, direction)
        plan.spans.append(Span("lift", *by["lift"], checker, lift_margins(attached, pad, supports), supports,
                               rules={"direction": direction, "distance": lift}))
    if "carry" not in by:
        return attached
    place_pose = cfg.get("place_pose")
    if place_pose is None:
        raise ValueError(f"{where}: a place's phases need config.place_pose")
    target = place_matrix(numbers(place_pose, f"{where}: config.place_pose", 7))
    pe = by["place"][1]
    supports = support_obstacles(attached, q[pe], pad, direction)
    plan.spans.append(Span("carry", *by["carry"], checker, carry_margins(attached, pad)))
    plan.spans.append(Span("place", *by["place"], checker, lift_margins(attached, pad, supports), supports,
                           rules={"direction": direction, "distance": lift, "place_pose": target,
                                  "attachment": src["attachment"]}))
    world = placed_world(system, name, attached.poses(q[pe])[0])
    pregrasp = approach.get("pregrasp_hand") if "approach" in by else None
    pregrasp = q[a][system.hand_index] if pregrasp is None else numbers(
        pregrasp, f"{where}: goal_info.approach.pregrasp_hand", len(system.hand_index))
    ra, re = by["release"]
    plan.spans.append(Span("release", ra, re, world.checker, release_margins(world, pad, name, q[ra]),
                           rules={"pregrasp": pregrasp}))
    place_info = src["goal_info"].get("place") if isinstance(src.get("goal_info"), dict) else None
    back = (place_info or {}).get("retreat_distance")
    if back is None:
        back = plan.spans[1].rules["distance"] if "approach" in by else lift
    back = number(back, f"{where}: goal_info.place.retreat_distance", low=0.0)
    target_padding = cfg.get("target_padding", PARAMETERS["target_padding"].default)
    plan.spans.append(Span("retreat", *by["retreat"], world.checker,
                           retreat_margins(world, pad, target_padding, name, q[by["retreat"][0]]),
                           rules={"distance": back}))
    return attached


def _margins(system, cfg, pad, target_point, goal, where):
    """The reach's and approach's margins, as the planner built them (verify.margins_of_config),
    the target's relaxed at `goal`, the grasp."""
    try:
        return margins_of_config(system, cfg, target_point, goal, padding=pad)
    except ValueError as exc:
        raise ValueError(f"{where}: the safety margins cannot be built: {exc}") from None


# ------------------------------------------------------------------------------- each phase's rules
def _check_rules(system, plan, span, q, report):
    """The rules of span's phase at its points (the module docstring)."""
    kin = system.kinematics
    arm, hand = kin.arm_index, kin.hand_index
    a, b = span.start, span.end
    if span.name == "approach":
        sight = system.sight_pose(q[a:b + 1])
        d = span.rules["distance"]
        _on_line(report, span, sight, sight[-1], -sight[-1][:3, 0], d, d, 0.0, "the palm",
                 "the grasp's line of sight")
    elif span.name == "close":
        _held(report, span, q, arm, "arm")
        _check_contacts(system, plan, span, q, report)
    elif span.name in ("lift", "carry", "place"):
        ce = next(s.end for s in plan.spans if s.name == "close")
        _held(report, span, q, hand, "finger", q[ce][hand], f"the closed hand (point {ce})")
        if span.name == "lift":
            palm = system.palm_pose(q[a:b + 1])
            _on_line(report, span, palm, palm[0], span.rules["direction"], span.rules["distance"], 0.0,
                     span.rules["distance"], "the palm", "the lift's line (lift_direction)")
        elif span.name == "place":
            _check_place(system, plan, span, q, report)
    elif span.name == "release":
        _held(report, span, q, arm, "arm")
        err = np.abs(q[b][hand] - span.rules["pregrasp"])
        if err.max() > ENDPOINT_TOLERANCE:
            j = hand[int(np.argmax(err))]
            report.failures.append(f"release: point {b}: the hand does not open to the pre-grasp hand: "
                                   f"{system.model.joint_names[j]} is {q[b, j]:.6f}, the pre-grasp's "
                                   f"{span.rules['pregrasp'][int(np.argmax(err))]:.6f} rad")
    elif span.name == "retreat":
        _held(report, span, q, hand, "finger")
        sight = system.sight_pose(q[a:b + 1])
        d = span.rules["distance"]
        _on_line(report, span, sight, sight[0], -sight[0][:3, 0], d, 0.0, d, "the palm",
                 "the line of sight at the release")


def _held(report, span, q, cols, what, ref=None, ref_text=None):
    """The joints `cols` stay at ref (default: span's first point) at every point of the span."""
    ref = q[span.start][cols] if ref is None else ref
    err = np.abs(q[span.start:span.end + 1][:, cols] - ref).max(axis=1, initial=0.0)
    bad = np.nonzero(err > ENDPOINT_TOLERANCE)[0]
    if len(bad):
        i = span.start + int(bad[0])
        report.failures.append(f"{span.label}point {i}: the {what} joints are {err[bad[0]]:.3g} rad from "
                               f"{ref_text or f'point {span.start}'} ({len(bad)} of {len(err)} points): the "
                               f"{span.name} holds them")


def _on_line(report, span, poses, origin, direction, length, first, last, what, line):
    """poses (k, 4, 4) at the span's points: the origin moved s along `direction` (unit), s in
    [0, length], the orientation of `origin`; s = first at the first point and last at the last."""
    rel = poses[:, :3, 3] - origin[:3, 3]
    s = rel @ direction
    off = np.linalg.norm(rel - s[:, None] * direction, axis=1)
    cos = (np.einsum("kij,ij->k", poses[:, :3, :3], origin[:3, :3]) - 1.0) / 2.0
    turn = np.arccos(np.clip(cos, -1.0, 1.0))
    problems = []
    for k in range(len(poses)):
        i = span.start + k
        if off[k] > POSITION_TOLERANCE:
            problems.append((i, f"{what} is {off[k] * 1000:.3f} mm off {line}"))
        elif turn[k] > POINTING_TOLERANCE:
            problems.append((i, f"{what} turns {turn[k]:.3g} rad from its orientation on {line}"))
        elif not -POSITION_TOLERANCE <= s[k] <= length + POSITION_TOLERANCE:
            problems.append((i, f"{what} is {s[k]:.4f} m along {line}, outside [0, {length:g}] m"))
    for k, want, end in ((0, first, "starts"), (len(poses) - 1, last, "ends")):
        if not problems and abs(s[k] - want) > POSITION_TOLERANCE:
            problems.append((span.start + k, f"{what} {end} {s[k]:.4f} m along {line}, not {want:g} m"))
    if problems:
        i, text = problems[0]
        more = f" ({len(problems)} points)" if len(problems) > 1 else ""
        report.failures.append(f"{span.label}point {i}: {text}{more}")


def _check_contacts(system, plan, span, q, report):
    """The close's end: every reported contact within contact_tolerance of the object (never
    0), the thumb's and another finger's among them; the attachment the grasp-time transform."""
    fail = report.failures.append
    ce, name = span.end, plan.attached.name
    checker = system.checker
    only = checker.padding_only(name)
    d_end = checker.geometry_clearance(q[ce][None], only)[0][0]
    finger_of = {g: f.name for f in fingers(system) for g in f.geometries}
    tol = span.rules["contact_tolerance"]
    touching, shown = [], []
    for k, c in enumerate(span.rules["contacts"]):
        at = f"contacts[{k}]"
        if not isinstance(c, dict) or not isinstance(c.get("link"), str) or not isinstance(c.get("finger"), str):
            raise ValueError(f"trajectory: {at}: expected an object with 'finger' and 'link', got {excerpt(c)}")
        geoms = [g for g, link in enumerate(checker.geometry_links) if link == c["link"]]
        owner = {finger_of.get(g) for g in geoms}
        if not geoms or owner != {c["finger"]}:
            fail(f"close: {at}: {c['link']!r} is not a link of the {c['finger']} finger")
            continue
        d = float(d_end[geoms].min())
        shown.append(f"{c['finger']} {d * 1000:.2f} mm")
        if not 0.0 < d <= tol * (1 + 1e-9):
            how = "touches or penetrates" if d <= 0.0 else f"is {d * 1000:.3f} mm from"
            fail(f"close: point {ce}: the {c['finger']} finger's contact {c['link']} {how} {name!r} (a contact is "
                 f"within contact_tolerance {tol * 1000:g} mm of it, never touching)")
            continue
        touching.append(c["finger"])
    touching = list(dict.fromkeys(touching))
    if len(touching) < 2 or not any("thumb" in f for f in touching):
        fail(f"close: point {ce}: {len(touching)} finger(s) in contact with {name!r} "
             f"({', '.join(touching) or 'none'}): a grasp needs the thumb and an opposing finger")
    att = span.rules["attachment"]
    given = att.get("palm_to_object")
    given = np.asarray(given, float) if isinstance(given, list) else np.full((4, 4), np.nan)
    if given.shape != (4, 4) or not np.allclose(given, plan.attached.palm_to_object, atol=1e-9):
        fail(f"close: point {ce}: attachment.palm_to_object is not the grasp-time palm-to-{name} transform "
             "(the object's scene pose seen from the palm at the end of the close)")
    index = span.rules["path_point_index"]
    frm = att.get("from_index")
    if isinstance(index, list) and isinstance(frm, int) and not isinstance(frm, bool) and 0 <= frm < len(index) \
            and index[frm] != ce:
        fail(f"close: attachment.from_index is path point {frm} (trajectory point {index[frm]}), not the end of "
             f"the close (point {ce})")
    report.info.append(f"close: {len(span.rules['contacts'])} contacts at point {ce} ({', '.join(shown)} from "
                       f"{name!r}; contact_tolerance {tol * 1000:g} mm)")


def _check_place(system, plan, span, q, report):
    """The put-down: the palm straight down the lift's line onto the palm that holds the object
    at config.place_pose, the orientation held, the file's attachment.place_pose where it is put."""
    att = plan.attached
    target = span.rules["place_pose"]
    palm = system.palm_pose(q[span.start:span.end + 1])
    put_palm = target @ np.linalg.inv(att.palm_to_object)
    d = span.rules["distance"]
    _on_line(report, span, palm, put_palm, span.rules["direction"], d, d, 0.0, "the palm",
             "the line onto the place pose (config.place_pose, lift_direction)")
    put = att.poses(q[span.end])[0]
    given = span.rules["attachment"].get("place_pose")
    given = np.asarray(given, float) if isinstance(given, list) else np.full((4, 4), np.nan)
    if given.shape != (4, 4) or not np.allclose(given, put, atol=1e-9):
        report.failures.append(f"place: point {span.end}: attachment.place_pose is not where the palm puts "
                               f"{att.name!r}")


# ------------------------------------------------------------------------------- the motion between the points
def _check_motion(spans, t, q, v, a, interps, substeps, report):
    """Every span's interpolations at sub-steps: collision-free (but for an exempt support) and
    within the span's margins; its straight segments' certificate and tube (info)."""
    fail, info = report.failures.append, report.info.append
    certified = segments = 0
    tubes = {interp: [0.0, 0] for interp in interps}
    for span in spans:
        lo, hi = span.start, span.end + 1
        if hi - lo < 2:
            continue
        ts, qs_, vs, acc = t[lo:hi], q[lo:hi], v[lo:hi], None if a is None else a[lo:hi]
        cert = span.checker.motion_validator(span.margins)
        touch = None
        if span.exempt:  # contact with what the held object stands on is no collision
            zero = span.margins.matrix.copy()
            zero[np.isfinite(zero)] = 0.0
            touch = span.checker.motion_validator(dataclasses.replace(span.margins, matrix=zero))
        clear = []
        for interp in interps:
            _, qs, _, _ = sample(ts, qs_, vs, acc if interp == "quintic" else None, per_segment=substeps)
            colliding = span.checker.in_collision(qs) if touch is None else ~touch.points_ok(qs)
            if np.any(colliding):
                k = int(np.argmax(colliding))
                what = _touching(touch, qs[k]) if touch is not None else \
                    ", ".join(str(p) for p in span.checker.colliding_pairs(qs[k]))
                fail(f"{span.label}collision under {interp} interpolation between points {lo + k // (substeps + 1)} "
                     f"and {lo + k // (substeps + 1) + 1}: {what}")
                continue
            ok = cert.points_ok(qs)
            c = cert.path_clearance(qs)
            clear.append(f"{interp} {len(qs)} sub-steps collision-free, min clearance "
                         f"{c['min_clearance'] * 1000:.2f} mm ({c['min_clearance_link']} - "
                         f"{c['min_clearance_obstacle']}"
                         + (", what the held object stands on" if c["min_clearance_obstacle"] in span.exempt else "")
                         + ")"
                         + (f", target {c['target_object']!r} at {c['target_clearance'] * 1000:.2f} mm"
                            if c["target_clearance"] is not None else ""))
            if not np.all(ok):
                k = int(np.argmin(ok))
                fail(f"{span.label}safety margin broken under {interp} interpolation between points "
                     f"{lo + k // (substeps + 1)} and {lo + k // (substeps + 1) + 1} ({span.margins.describe()}"
                     + (f"; {listing(span.exempt)} exempt for the held object" if span.exempt else "")
                     + f"): {cert.describe_point(qs[k])}")
        if clear:
            info(f"{span.label}" + "; ".join(clear))
        ok = cert.points_ok(qs_)
        if not np.all(ok):
            k = int(np.argmin(ok))
            fail(f"{span.label}point {lo + k} inside the safety margin ({span.margins.describe()}"
                 + (f"; {listing(span.exempt)} exempt for the held object" if span.exempt else "")
                 + f"): {cert.describe_point(qs_[k])}" + (f" ({int(np.sum(~ok))} points)" if np.sum(~ok) > 1 else ""))
        pc = cert.certify_path(qs_)
        certified, segments = certified + int(np.sum(pc.certified)), segments + pc.segments
        part = TimedTrajectory([], ts, qs_, vs, np.zeros_like(vs) if acc is None else acc, "checked")
        for interp in interps:
            tube = cert.interpolation_check(qs_, interpolation_deviation(part, interp))
            tubes[interp][0] = max(tubes[interp][0], tube["eps_max"])
            tubes[interp][1] += len(tube["segments_outside"])
    margins = spans[0].margins.describe() if len(spans) == 1 else "each phase's margins"
    info(f"certificate: {certified} of {segments} straight segments certified ({margins}); "
         + "; ".join(f"{interp} eps {eps * 1000:.3f} mm, {out} segments outside the tube"
                     for interp, (eps, out) in tubes.items()))


def _touching(validator, q) -> str:
    """The pairs in contact at configuration q, as colliding_pairs names them (the exempt ones left out)."""
    world, touching = validator.closest(q, cutoff=1e-9)
    return ", ".join([f"{link} <-> {obstacle}" for link, obstacle, d, m in world if d - m <= 0]
                     + [f"{a} <-> {b}" for a, b in touching])


def _check_pointing(system, traj, target_point, report):
    src = traj.source
    if target_point is None or not src.get("constrained", False):
        report.info.append("pointing constraint: not checked (no target_point, or not a constrained plan)")
        return
    idx, flags, mapping = src.get("waypoint_index"), src.get("edge_constrained"), src.get("path_point_index")
    if idx is None and flags is None:
        report.info.append("pointing constraint: not checked (no waypoint_index/edge_constrained)")
        return
    if not (isinstance(idx, list) and isinstance(flags, list) and len(idx) >= 1 and len(flags) == len(idx) - 1):
        raise ValueError("trajectory: waypoint_index and edge_constrained must be lists, edge_constrained one "
                         f"shorter (got {type(idx).__name__} of {len(idx) if isinstance(idx, list) else '-'} and "
                         f"{type(flags).__name__} of {len(flags) if isinstance(flags, list) else '-'})")
    if not all(isinstance(i, int) and not isinstance(i, bool) for i in idx):
        raise ValueError("trajectory: waypoint_index must hold point indices (integers)")
    n = len(traj.q)
    if mapping is None:
        mapping = list(range(n))
    try:
        mapping = np.asarray(mapping, int)
        rows = [(int(mapping[i]), int(mapping[j])) for (i, j), c in zip(zip(idx, idx[1:]), flags) if c]
    except (TypeError, ValueError, IndexError):
        raise ValueError("trajectory: waypoint_index / path_point_index do not index the path") from None
    if any(not 0 <= x < n for r in rows for x in r):
        raise ValueError(f"trajectory: waypoint_index / path_point_index point outside the {n} points")
    sight = system.sight_pose(traj.q)
    err = PalmConstraint(np.asarray(target_point, float), np.eye(4), np.eye(4)).pointing_error(sight)
    worst = max((float(err[a:b + 1].max()) for a, b in rows), default=0.0)
    report.info.append(f"pointing constraint: {len(rows)} constrained edges, max error {worst:.2e} rad at the points")
    if worst > POINTING_TOLERANCE:
        report.failures.append(f"pointing constraint broken on a constrained edge: error {worst:.3g} rad "
                               f"> {POINTING_TOLERANCE:g}")
