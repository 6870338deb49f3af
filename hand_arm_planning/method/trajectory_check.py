# SPDX-License-Identifier: BSD-3-Clause
"""Check anyone's timed trajectory the way a robot would run it (`hand-arm-plan check-trajectory`).

    data = read_json("demo_out/trajectory.json", "trajectory")
    report = check_trajectory(system, data)        # ValueError for a malformed file
    report.ok, report.reason, report.lines()

The trajectory is a JSON object with `joint_names` (the robot's joints, any order) and `points`
(each `positions`, `velocities`, optional `accelerations`, `time_from_start` strictly
increasing), e.g. what `plan` and `demo` write. A planner result's fields, when present, are
used too: `config` (padding, target_padding, target_object), `target_point`, `path`,
`waypoint_index`, `edge_constrained`, `path_point_index` (which points hold the constrained
edges). Checks:

- limits: the controller's cubic (positions + velocities) and, when the points carry
  accelerations, quintic interpolation between every two consecutive points keeps every
  joint's velocity and acceleration (and jerk, when a limit is given) within its limits,
  analytically per segment (execution/controller_splines.py); at rest at both ends;
- collision: both interpolations sampled at `substeps` instants per segment, every sample
  collision-free and keeping the safety margins (robot/edges.py margins_for); also whether
  the points' straight segments are certified and the interpolation stays in the certified
  tube (trajectory.interpolation_deviation and MotionValidator.interpolation_check);
- the pointing constraint at every point of the constrained edges (needs target_point);
- start and goal: the first and last positions equal the given configurations.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.execution.controller_splines import INTERPOLATIONS, limit_ratios, sample, segment_extremes
from hand_arm_planning.execution.trajectory import TimedTrajectory, default_acceleration_limits, interpolation_deviation
from hand_arm_planning.method.constraint import PalmConstraint
from hand_arm_planning.method.parameters import PARAMETERS
from hand_arm_planning.robot.edges import margins_for
from hand_arm_planning.yamlio import excerpt, listing, numbers

ENDPOINT_TOLERANCE = 1e-6  # rad
POINTING_TOLERANCE = 1e-4  # rad, at the points of the constrained edges
LIMIT_TOLERANCE = 1e-6  # relative
MAX_POINTS = 200_000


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

    start/goal: configurations (dof,) the trajectory must begin/end at (None: not checked).
    padding: the margin to every obstacle (None: the file's config, else the planner's default)."""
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
                if value > 1.0 + LIMIT_TOLERANCE:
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

    # -- start and goal
    for label, ref, i in (("start", start, 0), ("goal", goal, len(q) - 1)):
        if ref is None:
            continue
        err = np.abs(q[i] - ref)
        if err.max() > ENDPOINT_TOLERANCE:
            j = int(np.argmax(err))
            fail(f"{'first' if i == 0 else 'last'} point is not the {label}: {names[j]} is {q[i, j]:.6f}, "
                 f"the {label} {ref[j]:.6f} rad")

    # -- collision and margins at sub-steps
    cfg = traj.source.get("config") if isinstance(traj.source.get("config"), dict) else {}
    pad = padding if padding is not None else cfg.get("padding", PARAMETERS["padding"].default)
    target_point = traj.source.get("target_point")
    if target_point is not None:
        target_point = numbers(target_point, f"{where}: target_point", 3)
    margins = _margins(system, cfg, pad, target_point, q[-1], where)
    _check_motion(system, margins, t, q, v, a, interps, substeps, report)

    # -- the pointing constraint
    _check_pointing(system, traj, target_point, report)
    if report.ok:
        info("OK: every check passed")
    return report


def _margins(system, cfg, pad, target_point, goal, where):
    target_object = cfg.get("target_object") or system.scene.target_object
    try:
        return margins_for(system.checker, pad, cfg.get("target_padding", 0.0), target_object or None,
                           target_point=target_point, goal=goal)
    except ValueError as exc:
        raise ValueError(f"{where}: the safety margins cannot be built: {exc}") from None


def _check_motion(system, margins, t, q, v, a, interps, substeps, report):
    cert = system.checker.motion_validator(margins)
    fail, info = report.failures.append, report.info.append
    if len(t) < 2:
        return
    for interp in interps:
        _, qs, _, _ = sample(t, q, v, a if interp == "quintic" else None, per_segment=substeps)
        colliding = system.checker.in_collision(qs)
        if np.any(colliding):
            k = int(np.argmax(colliding))
            fail(f"collision under {interp} interpolation between points {k // (substeps + 1)} and "
                 f"{k // (substeps + 1) + 1}: " + ", ".join(str(p) for p in system.checker.colliding_pairs(qs[k])))
            continue
        ok = cert.points_ok(qs)
        c = cert.path_clearance(qs)
        info(f"{interp}: {len(qs)} sub-steps collision-free, min clearance {c['min_clearance'] * 1000:.2f} mm "
             f"({c['min_clearance_link']} - {c['min_clearance_obstacle']})"
             + (f", target {c['target_object']!r} at {c['target_clearance'] * 1000:.2f} mm"
                if c["target_clearance"] is not None else ""))
        if not np.all(ok):
            k = int(np.argmin(ok))
            fail(f"safety margin broken under {interp} interpolation between points {k // (substeps + 1)} and "
                 f"{k // (substeps + 1) + 1} ({margins.describe()}): " + cert.describe_point(qs[k]))
    pc = cert.certify_path(q)
    traj = TimedTrajectory([], t, q, v, np.zeros_like(v) if a is None else a, "checked")
    tubes = []
    for interp in interps:
        tube = cert.interpolation_check(q, interpolation_deviation(traj, interp))
        tubes.append(f"{interp} eps {tube['eps_max'] * 1000:.3f} mm, "
                     f"{len(tube['segments_outside'])} segments outside the tube")
    info(f"certificate: {int(np.sum(pc.certified))} of {pc.segments} straight segments certified "
         f"({margins.describe()}); " + "; ".join(tubes))


def _check_pointing(system, traj, target_point, report):
    src = traj.source
    if target_point is None or not src.get("constrained", False):
        report.info.append("pointing constraint: not checked (no target_point, or not a constrained plan)")
        return
    idx, flags, mapping = src.get("waypoint_index"), src.get("edge_constrained"), src.get("path_point_index")
    if not (isinstance(idx, list) and isinstance(flags, list) and len(flags) == len(idx) - 1):
        report.info.append("pointing constraint: not checked (no waypoint_index/edge_constrained)")
        return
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
