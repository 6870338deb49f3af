# SPDX-License-Identifier: BSD-3-Clause
"""Time parameterization of a planned path (no ROS in here).

    traj = time_parameterize(result.path, model.velocity_limits, default_acceleration_limits(model),
                             velocity_scaling=0.5, acceleration_scaling=0.5,
                             joint_names=model.joint_names, stops=result.waypoint_index[1:-1])

A joint trajectory controller runs the points by interpolating each segment with a cubic
(positions, velocities) or a quintic (with accelerations); `time_parameterize` makes both keep
the limits between the points, not only at them (issue 19): the path is cut at `stops` (the
motion rests there: zero velocity and acceleration), each piece is timed as below (one toppra run) with
the point accelerations centred between the adjacent grid intervals' path accelerations, the
limits are divided locally where a segment's cubic or quintic breaks them and toppra's grid
profile is re-solved under them by a backward and a forward pass (`GridProfile.slowed`,
robot/kernels/path_profile.py; LOCAL_SLOWDOWN_ROUNDS), what is left (and `max_jerk`) is
removed by a uniform stretch of the piece, and the times are put on whole nanoseconds and
checked again (execution/controller_splines.py gives the splines' exact extremes, compiled).
`pointwise_time_parameterize` is one piece timed as below, limits at the points only (what was
published before issue 19).

The trajectory points ARE the planner's densified configurations (`result.path`, minus
exact consecutive duplicates): on constrained edges the true motion is curved and the
chord between two dense configurations deviates slightly from the palm constraint, so no
new positions are invented. Only the timing comes from a parameterization:

1. a C2 cubic spline q(s) through the dense configurations, s = cumulative joint-space
   arc length (toppra's SplineInterpolator, "not-a-knot" ends);
2. toppra's time-optimal parameterization (TOPP-RA, seidel solver) subject to
   |qdot_j| <= v_j * velocity_scaling and |qddot_j| <= a_j * acceleration_scaling, starting
   and ending at rest, on a grid containing every dense configuration's s;
3. at each dense configuration: time_from_start from the grid's path velocities (constant
   path acceleration between grid points), qdot = q'(s) sdot and
   qddot = q'(s) sddot + q''(s) sdot^2, with sddot the path acceleration of the grid
   interval that starts there (of the last interval for the last point). Velocities are
   exactly zero at the first and last point; accelerations there are whatever the
   parameterization gives (generally non-zero: the motion starts/stops at the limit).

A final check evaluates velocity/acceleration limits at every point; residual solver
round-off is removed by uniformly stretching time by k = max(1, max|v|/vlim, sqrt(max|a|/alim))
(velocities scale with 1/k, accelerations with 1/k^2).

If toppra fails (it can on nearly degenerate paths) or is not importable, a conservative
fallback on the same spline is used (method "fallback_conservative"): at each point
sdot <= min_j v_j/|q'_j| and sdot^2 <= min_j a_j/(2|q''_j|), on each interval
|sddot| <= min_j a_j/(2|q'_j|), made consistent by a forward and a backward pass, so both
terms of qddot stay within half the limit (slower than toppra, but safe at every point).
If even that is not well defined, every segment is run rest-to-rest (method
"rest_to_rest", zero velocity and acceleration at every point, segment time long enough
for a cubic or quintic interpolation between the points to respect both limits). Paths of
two distinct configurations always use "rest_to_rest"; a single configuration gives one
point at t = 0 (method "single_point"). `TimedTrajectory.note` says why a fallback ran.
"""
from __future__ import annotations

import importlib
import math
import sys
import types
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from hand_arm_planning.execution.controller_splines import (derivative, evaluate, limit_ratios, real_roots_in_unit,
                                                            stretch_needed)

# Grid for toppra: every dense configuration is a grid point; short paths get evenly
# subdivided intervals so the grid has at least this many intervals.
MIN_GRID_INTERVALS = 100
# Rounds of local slow-down (time_parameterize) before a uniform stretch removes what is left.
LOCAL_SLOWDOWN_ROUNDS = 8
# Minimum duration of one rest-to-rest segment [s] (keeps times strictly increasing).
MIN_SEGMENT_TIME = 1e-6
# Rest-to-rest segment of length d and duration T: a quintic between rest states peaks at
# 1.875 d/T in velocity and 5.774 d/T^2 in acceleration, a cubic at 1.5 d/T and 6 d/T^2.
_R2R_VEL = 1.875
_R2R_ACC = 6.0


@dataclass
class TimedTrajectory:
    joint_names: list
    time_from_start: np.ndarray  # (M,) strictly increasing, starts at 0
    positions: np.ndarray  # (M, dof)
    velocities: np.ndarray  # (M, dof)
    accelerations: np.ndarray  # (M, dof)
    method: str  # "toppra", "fallback_conservative", "rest_to_rest" or "single_point" ('+'-joined per piece)
    note: str = ""  # why a fallback was used, or other remarks
    # For each row of the input path, the index of the point that holds it (exact consecutive
    # duplicates share one); None when the trajectory was not made from a path.
    path_point_index: np.ndarray | None = None
    stop_points: list | None = None  # indices of the points where the motion is at rest

    @property
    def duration(self) -> float:
        return float(self.time_from_start[-1]) if len(self.time_from_start) else 0.0

    def __len__(self) -> int:
        return len(self.time_from_start)

    def to_json_dict(self) -> dict:
        points = [{"positions": self.positions[i].tolist(),
                   "velocities": self.velocities[i].tolist(),
                   "accelerations": self.accelerations[i].tolist(),
                   "time_from_start": float(self.time_from_start[i])}
                  for i in range(len(self.time_from_start))]
        return {"joint_names": list(self.joint_names), "points": points,
                "duration": self.duration, "method": self.method, "note": self.note,
                "path_point_index": None if self.path_point_index is None else [int(i) for i in self.path_point_index],
                "stop_points": None if self.stop_points is None else [int(i) for i in self.stop_points]}


def default_acceleration_limits(model) -> np.ndarray:
    """Per-joint acceleration limits [rad/s^2] for `model.joint_names`: the robot file's
    (`controller.arm_acceleration` for the arm's joints, `hand_acceleration` for the hand's;
    robot.system.load_robot puts them on the model). ValueError for a model read from a URDF
    alone."""
    if model.acceleration_limits is None:
        raise ValueError(f"robot {model.name}: no acceleration limits (the robot file gives them: load the model "
                         "with robot.system.load_robot)")
    return np.array(model.acceleration_limits, float)


# ---------------------------------------------------------------------------- interpolation
def interpolation_deviation(traj: "TimedTrajectory", interpolation: str = "cubic") -> np.ndarray:
    """(M-1, dof) per segment and joint: how far the controller's interpolation between
    consecutive points can stray from the straight joint-space segment between them (the
    certified motion: robot.edges), as a set: a configuration that runs ahead or behind
    along the segment is still on it. Linear interpolation: 0.

    interpolation 'cubic' (Hermite: positions and velocities, as a joint trajectory controller
    does without accelerations) or 'quintic' (positions, velocities and accelerations).
    On a segment of duration T with D = q1 - q0, write each end velocity as
    v_i = alpha_i D / T + p_i and each end acceleration as a_i = beta_i D / T^2 + r_i, with
    p_i, r_i orthogonal to D. The polynomial is q0 + sigma(s) D + T (H_v0 p0 + H_v1 p1)
    + T^2 (H_a0 r0 + H_a1 r1) with the Hermite basis functions H of the interpolation, and
    sigma(s) = H_q1 + alpha0 H_v0 + alpha1 H_v1 + beta0 H_a0 + beta1 H_a1 (from 0 to 1).
    So joint j stays within T max(|p0_j|, |p1_j|) max(|H_v0| + |H_v1|)
    + T^2 max(|r0_j|, |r1_j|) max(|H_a0| + |H_a1|) of a point of the line through the segment
    (cubic: 1/4 and no acceleration term; quintic: the constants QUINTIC_VELOCITY_BASIS and
    QUINTIC_ACCELERATION_BASIS), and that point lies on the segment except where sigma leaves
    [0, 1], which adds the overshoot times |D_j| (sigma's extremes from the roots of its
    derivative, controller_splines)."""
    if interpolation not in ("cubic", "quintic"):
        raise ValueError(f"interpolation must be 'cubic' or 'quintic', got {interpolation!r}")
    t, q, v = traj.time_from_start, traj.positions, traj.velocities
    if len(t) < 2:
        return np.zeros((0, q.shape[1]))
    dt = np.diff(t)[:, None]
    d = np.diff(q, axis=0)
    dd = np.maximum((d * d).sum(axis=1, keepdims=True), 1e-300)
    a0 = dt * (v[:-1] * d).sum(axis=1, keepdims=True) / dd
    a1 = dt * (v[1:] * d).sum(axis=1, keepdims=True) / dd
    p0, p1 = v[:-1] - a0 * d / dt, v[1:] - a1 * d / dt
    if interpolation == "cubic":
        dev = 0.25 * dt * np.maximum(np.abs(p0), np.abs(p1))
        # sigma = h01 + alpha0 h10 + alpha1 h11 = alpha0 s + (3 - 2 alpha0 - alpha1) s^2 + (alpha0 + alpha1 - 2) s^3
        sig = np.concatenate([np.zeros_like(a0), a0, 3 - 2 * a0 - a1, a0 + a1 - 2, np.zeros((len(a0), 2))], axis=1)
    else:
        acc = traj.accelerations
        b0 = dt ** 2 * (acc[:-1] * d).sum(axis=1, keepdims=True) / dd
        b1 = dt ** 2 * (acc[1:] * d).sum(axis=1, keepdims=True) / dd
        r0, r1 = acc[:-1] - b0 * d / dt ** 2, acc[1:] - b1 * d / dt ** 2
        dev = (dt * np.maximum(np.abs(p0), np.abs(p1)) * QUINTIC_VELOCITY_BASIS
               + dt ** 2 * np.maximum(np.abs(r0), np.abs(r1)) * QUINTIC_ACCELERATION_BASIS)
        basis = _QUINTIC_BASIS
        sig = (basis["q1"] + a0 * basis["v0"] + a1 * basis["v1"] + b0 * basis["a0"] + b1 * basis["a1"])
    cand = np.concatenate([np.broadcast_to([0.0, 1.0], (len(sig), 2)), real_roots_in_unit(derivative(sig))], axis=1)
    values = evaluate(sig, cand)
    over = np.maximum(np.maximum(values.max(axis=1) - 1.0, -values.min(axis=1)), 0.0)
    return dev + over[:, None] * np.abs(d)


# The quintic Hermite basis on [0, 1] (ascending powers), named by the end value it carries.
_QUINTIC_BASIS = {"q1": np.array([0, 0, 0, 10, -15, 6], float),
                  "v0": np.array([0, 1, 0, -6, 8, -3], float), "v1": np.array([0, 0, 0, -4, 7, -3], float),
                  "a0": np.array([0, 0, 0.5, -1.5, 1.5, -0.5]), "a1": np.array([0, 0, 0, 0.5, -1, 0.5])}


def _basis_bound(first, second) -> float:
    """An upper bound of max over [0, 1] of |first| + |second| (fine grid; both derivatives
    are below 10 there, so 1e-4 covers the grid's step of 1e-5)."""
    s = np.linspace(0.0, 1.0, 100_001)
    powers = s[:, None] ** np.arange(6)
    return float((np.abs(powers @ first) + np.abs(powers @ second)).max() + 1e-4)


QUINTIC_VELOCITY_BASIS = _basis_bound(_QUINTIC_BASIS["v0"], _QUINTIC_BASIS["v1"])
QUINTIC_ACCELERATION_BASIS = _basis_bound(_QUINTIC_BASIS["a0"], _QUINTIC_BASIS["a1"])


# ---------------------------------------------------------------------------- validation
def _scaling(value, name) -> float:
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a number in (0, 1], got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in (0, 1], got {value!r}") from None
    if not (math.isfinite(v) and 0.0 < v <= 1.0):
        raise ValueError(f"{name} must be in (0, 1], got {value!r}")
    return v


def _limits(value, name, dof=None) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a vector of positive finite numbers, got {value!r}") from None
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name} must be a 1-D vector, got shape {a.shape}")
    if dof is not None and a.size != dof:
        raise ValueError(f"{name} must have {dof} entries (one per joint), got {a.size}")
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"{name} must be positive and finite, got {a.tolist()}")
    return a


def _validate(path, velocity_limits, acceleration_limits, velocity_scaling, acceleration_scaling,
              joint_names):
    vlim = _limits(velocity_limits, "velocity_limits")
    dof = vlim.size
    alim = _limits(acceleration_limits, "acceleration_limits", dof)
    vs = _scaling(velocity_scaling, "velocity_scaling")
    acs = _scaling(acceleration_scaling, "acceleration_scaling")
    if path is None:
        raise ValueError("path must be a (P, dof) array of configurations, got None")
    try:
        q = np.array(path, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("path must be a (P, dof) array of finite numbers") from None
    if q.ndim != 2 or q.shape[0] < 1 or q.shape[1] != dof:
        raise ValueError(f"path must have shape (P >= 1, {dof}) to match velocity_limits, got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("path must contain only finite numbers")
    if joint_names is None:
        names = [f"joint_{i}" for i in range(dof)]
    else:
        names = list(joint_names)
        if len(names) != dof or not all(isinstance(n, str) for n in names):
            raise ValueError(f"joint_names must be {dof} strings (one per path column), got {joint_names!r}")
    return q, vlim * vs, alim * acs, names


# ---------------------------------------------------------------------------- main entry
def time_parameterize(path, velocity_limits, acceleration_limits, velocity_scaling=1.0,
                      acceleration_scaling=1.0, joint_names=None, stops=(), max_jerk=None) -> TimedTrajectory:
    """Timed trajectory through the rows of `path` (P, dof), at rest at both ends and at `stops`,
    that a joint trajectory controller can follow within the limits.

    Limits are per joint; the effective limits are velocity_limits * velocity_scaling and
    acceleration_limits * acceleration_scaling (scalings in (0, 1], as in MoveIt).
    stops: indices into `path` where the motion comes to rest (zero velocity and acceleration),
    e.g. the waypoint corners of a piecewise-linear path. max_jerk: None or 0 (no jerk limit),
    a positive number (every joint) or one per joint [rad/s^3]. The path is cut at the stops,
    each piece is timed on its own (toppra, as `pointwise_time_parameterize`), slowed down
    locally where the controller's interpolation breaks a limit (`_controller_piece`), then
    uniformly (time * k) until the controller's cubic and quintic interpolation between every
    two consecutive points keep every joint within the limits (controller_splines).
    Raises ValueError (naming the field) for bad inputs; otherwise never raises.
    """
    q, vmax, amax, names = _validate(path, velocity_limits, acceleration_limits, velocity_scaling,
                                     acceleration_scaling, joint_names)
    jmax = _jerk_limits(max_jerk, q.shape[1])
    stop_rows = _stops(stops, len(q))
    keep = _distinct(q)
    path_point = np.cumsum(keep) - 1  # the timed point that holds each path row
    q = q[keep]
    if len(q) <= 2:
        traj = pointwise_time_parameterize(q, vmax, amax, names=names)
        traj.path_point_index = path_point
        traj.stop_points = [0, len(q) - 1] if len(q) == 2 else [0]
        return traj
    cuts = sorted({0, len(q) - 1, *(int(path_point[i]) for i in stop_rows)})
    pieces, stretched = [], []
    for a, b in zip(cuts, cuts[1:]):
        piece, k = _controller_piece(q[a:b + 1], vmax, amax, jmax, names)
        pieces.append(piece)
        if k > 1.001:
            stretched.append(k)
    t, vel, acc = [np.zeros(1)], [np.zeros((1, q.shape[1]))], [np.zeros((1, q.shape[1]))]
    for piece in pieces:
        t.append(t[-1][-1] + piece.time_from_start[1:])
        vel.append(piece.velocities[1:])
        acc.append(piece.accelerations[1:])
    t, vel, acc = np.concatenate(t), np.concatenate(vel), np.concatenate(acc)
    t, vel, acc = _on_nanoseconds(t, q, vel, acc, cuts, vmax, amax, jmax)
    methods = list(dict.fromkeys(p.method for p in pieces))
    notes = [p.note for p in pieces if p.note]
    if stretched:
        notes.append(f"{len(stretched)} of {len(pieces)} pieces slowed down uniformly (by up to "
                     f"{max(stretched):.3f}) for the controller's interpolation")
    traj = TimedTrajectory(names, t, q, vel, acc, "+".join(methods), "; ".join(dict.fromkeys(notes)))
    traj.path_point_index = path_point
    traj.stop_points = cuts
    return traj


def _controller_piece(q, vmax, amax, jmax, names):
    """One piece from rest to rest (zero velocity and acceleration at both ends) whose cubic
    and quintic interpolation keep the limits: toppra once (accelerations at the points centred
    between the two intervals' path accelerations), then up to LOCAL_SLOWDOWN_ROUNDS rounds
    that slow the segments that break a limit down locally (`GridProfile.slowed`, closed form,
    no new toppra run; only the segments a round changed are checked again); what is left,
    and the jerk limit, is removed by a uniform stretch of the piece (exact: velocities scale
    with 1/k, accelerations 1/k^2, jerks 1/k^3, and the ends stay at rest). Returns (piece, k)."""
    piece, profile = _time_piece(q, vmax, amax, names, centred=True, keep_profile=True)
    for arr in (piece.velocities, piece.accelerations):
        arr[0] = arr[-1] = 0.0
    # what the local rounds remove (velocity, acceleration) and all that must hold (with jerk)
    local = stretch_needed(limit_ratios(piece.time_from_start, q, piece.velocities, piece.accelerations, vmax, amax))
    need = local if jmax is None else stretch_needed(limit_ratios(piece.time_from_start, q, piece.velocities,
                                                                  piece.accelerations, vmax, amax, jmax))
    if profile is not None:
        slow = None
        for _ in range(LOCAL_SLOWDOWN_ROUNDS):
            if local.max() <= 1.0:
                break
            # the neighbours too (by the square root): the violation sits where the profile switches
            spread = local.copy()
            spread[1:] = np.maximum(spread[1:], np.sqrt(local[:-1]))
            spread[:-1] = np.maximum(spread[:-1], np.sqrt(local[1:]))
            slow = spread if slow is None else slow * spread
            slowed = profile.slowed(slow, q, names)
            if slowed is None:
                break
            local = _need_where_changed(piece, slowed, local, vmax, amax, None)
            need = local if jmax is None else _need_where_changed(piece, slowed, need, vmax, amax, jmax)
            piece = slowed
    k = float(need.max()) * (1.0 + 1e-6)  # room for round-off (and for nanosecond message times)
    if k <= 1.0 + 1e-6:
        return piece, 1.0
    piece.time_from_start = piece.time_from_start * k
    piece.velocities = piece.velocities / k
    piece.accelerations = piece.accelerations / (k * k)
    return piece, k


def _need_where_changed(old, new, need, vmax, amax, jmax):
    """stretch_needed of trajectory `new` from `need` of `old` (same points): only the segments
    whose duration or an end's velocity or acceleration changed are evaluated again."""
    moved = np.any((new.velocities != old.velocities) | (new.accelerations != old.accelerations), axis=1)
    changed = (np.diff(new.time_from_start) != np.diff(old.time_from_start)) | moved[:-1] | moved[1:]
    segments = np.nonzero(changed)[0]
    out = need.copy()
    if len(segments):
        out[segments] = stretch_needed(limit_ratios(new.time_from_start, new.positions, new.velocities,
                                                    new.accelerations, vmax, amax, jmax, segments=segments))
    return out


def _on_nanoseconds(t, q, vel, acc, cuts, vmax, amax, jmax, rounds: int = 16):
    """Times rounded to whole nanoseconds (what a JointTrajectory message carries), the limits
    checked again on them: on a segment of 1 ms the controller's cubic acceleration
    6 D/T^2 - (4 v0 + 2 v1)/T is a small difference of large terms, and half a nanosecond moves
    it by ~0.05 % of the limit. A piece that breaks a limit after rounding is stretched by what
    it needs (its ends are at rest) with a margin, and the times rounded and checked again. The
    margin grows fourfold a round (1e-6, 4e-6, ...): once it is larger than what the rounding
    moves (~1e-4 on the fastest millisecond segments) the rounded times keep the limits; the
    times returned are always the rounded ones that were checked last."""
    seg = np.diff(t)
    for r in range(rounds):
        t = np.round(np.concatenate(([0.0], np.cumsum(seg))) * 1e9) / 1e9
        if np.any(np.diff(t) <= 0):  # segments below a nanosecond: keep them one long
            t = np.concatenate(([0.0], np.cumsum(np.maximum(np.diff(t), 1e-9))))
        need = stretch_needed(limit_ratios(t, q, vel, acc, vmax, amax, jmax))
        if need.max() <= 1.0 or r == rounds - 1:
            break
        seg = np.diff(t)
        for a, b in zip(cuts, cuts[1:]):
            k = float(need[a:b].max())
            if k > 1.0:
                k = (1.0 + 2.0 * (k - 1.0)) * (1.0 + 1e-6 * 4.0 ** r)  # over-correct: the rounding moves again
                seg[a:b] *= k
                vel[a + 1:b] /= k
                acc[a + 1:b] /= k * k
    return t, vel, acc


def _distinct(q) -> np.ndarray:
    keep = np.ones(len(q), bool)
    keep[1:] = np.any(q[1:] != q[:-1], axis=1)  # drop exact consecutive duplicates
    return keep


def _stops(stops, n) -> list:
    if stops is None:
        return []
    try:
        items = list(stops)
    except TypeError:
        raise ValueError(f"stops must be a list of path indices, got {stops!r}") from None
    out = []
    for i in items:
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)) or not 0 <= int(i) < n:
            raise ValueError(f"stops must hold path indices in [0, {n - 1}], got {i!r}")
        out.append(int(i))
    return out


def _jerk_limits(max_jerk, dof):
    if max_jerk is None or (np.ndim(max_jerk) == 0 and not isinstance(max_jerk, (bool, np.bool_))
                            and isinstance(max_jerk, (int, float, np.number)) and float(max_jerk) == 0.0):
        return None
    if np.ndim(max_jerk) == 0:
        if isinstance(max_jerk, (bool, np.bool_)) or not isinstance(max_jerk, (int, float, np.number)):
            raise ValueError(f"max_jerk must be a positive number or one per joint, got {max_jerk!r}")
        max_jerk = np.full(dof, float(max_jerk))
    return _limits(max_jerk, "max_jerk", dof)


def pointwise_time_parameterize(path, velocity_limits, acceleration_limits, velocity_scaling=1.0,
                                acceleration_scaling=1.0, names=None) -> TimedTrajectory:
    """One piece, limits held AT the points (not between them): toppra, then the fallbacks
    (module docstring). What `time_parameterize` did before issue 19, without stops or the
    controller's interpolation; time_parameterize uses it per piece and `bench trajectories`
    compares against it."""
    q, vmax, amax, names = _validate(path, velocity_limits, acceleration_limits, velocity_scaling,
                                     acceleration_scaling, names)
    return _time_piece(q[_distinct(q)], vmax, amax, names)


def _time_piece(q, vmax, amax, names, centred=False, keep_profile=False):
    """pointwise_time_parameterize on checked input without duplicates; centred: see
    _knot_profile. keep_profile: return (trajectory, the toppra GridProfile or None)."""
    dof = q.shape[1]
    profile = None
    if len(q) == 1:
        z = np.zeros((1, dof))
        traj = TimedTrajectory(names, np.zeros(1), q, z, z.copy(), "single_point")
        return (traj, profile) if keep_profile else traj
    if len(q) == 2:
        traj = _rest_to_rest(q, vmax, amax, names, "two configurations: one rest-to-rest segment")
        return (traj, profile) if keep_profile else traj

    ds = np.linalg.norm(np.diff(q, axis=0), axis=1)
    s = np.concatenate(([0.0], np.cumsum(ds)))
    if not np.all(np.diff(s) > 0):
        traj = _rest_to_rest(q, vmax, amax, names, "arc-length parameter not strictly increasing")
        return (traj, profile) if keep_profile else traj
    try:
        spline = CubicSpline(s, q, bc_type="not-a-knot")
        qs, qss = spline(s, 1), spline(s, 2)
        if not (np.all(np.isfinite(qs)) and np.all(np.isfinite(qss))):
            raise FloatingPointError("non-finite spline derivatives")
    except Exception as e:  # noqa: BLE001 - any failure here selects the last resort
        traj = _rest_to_rest(q, vmax, amax, names, f"spline through the path failed: {e}")
        return (traj, profile) if keep_profile else traj

    note = ""
    traj = None
    try:
        grid, sub, xg = _toppra_profile(s, q, vmax, amax)
        profile = GridProfile(s, q, qs, qss, grid, sub, xg, centred, vmax, amax)
        traj = profile.trajectory(q, names)
        if traj is None:
            profile = None
            note = "toppra result not usable (non-finite or non-increasing times); "
    except Exception as e:  # noqa: BLE001 - any toppra failure selects the fallback
        profile = None
        note = f"toppra failed ({type(e).__name__}: {e}); "
    if traj is None:
        x, u = _conservative_profile(s, qs, qss, vmax, amax)
        traj = _assemble(q, s, qs, qss, x, u, None, vmax, amax, names, "fallback_conservative")
    if traj is None:
        traj = _rest_to_rest(q, vmax, amax, names, note + "conservative fallback not well defined")
    else:
        traj.note = (note + traj.note).strip("; ")
    return (traj, profile) if keep_profile else traj


# ---------------------------------------------------------------------------- profiles
class _PyplotOnFirstUse(types.ModuleType):
    """Stands in for matplotlib.pyplot while toppra is imported (`import_toppra`); the first
    attribute read imports the real pyplot and reads it there."""

    def __getattr__(self, name):
        if sys.modules.get("matplotlib.pyplot") is self:
            del sys.modules["matplotlib.pyplot"]
        return getattr(importlib.import_module("matplotlib.pyplot"), name)


def import_toppra():
    """toppra with its algorithm and constraint modules, imported when a path is first timed.

    toppra imports matplotlib.pyplot at module level for plotting helpers this package never
    calls; pyplot's import is about 0.5 s of the first plan of every process (each node start).
    While toppra is imported a placeholder stands in for pyplot (`_PyplotOnFirstUse`); it is
    removed afterwards, so any later `import matplotlib.pyplot` gets the real module."""
    placeholder = None  # only for toppra's first import, and only where pyplot is not loaded yet
    if "toppra" not in sys.modules and "matplotlib.pyplot" not in sys.modules:
        placeholder = sys.modules["matplotlib.pyplot"] = _PyplotOnFirstUse("matplotlib.pyplot")
    try:
        import toppra
        import toppra.algorithm  # noqa: F401
        import toppra.constraint  # noqa: F401
    finally:
        if placeholder is not None and sys.modules.get("matplotlib.pyplot") is placeholder:
            del sys.modules["matplotlib.pyplot"]
    return toppra


def _toppra_profile(s, q, vmax, amax):
    """toppra's time-optimal profile on a grid containing every knot s: (grid, sub, xg) with
    xg = sdot^2 at the grid points, `sub` grid intervals per knot interval."""
    toppra = import_toppra()
    algo = toppra.algorithm

    n = len(s) - 1
    sub = max(1, math.ceil(MIN_GRID_INTERVALS / n))
    grid = np.append((s[:-1, None] + np.diff(s)[:, None] * (np.arange(sub) / sub)).ravel(), s[-1])
    path = toppra.SplineInterpolator(s, q, bc_type="not-a-knot")
    instance = algo.TOPPRA(_toppra_constraints(vmax, amax), path, gridpoints=grid, solver_wrapper="seidel")
    out = instance.compute_parameterization(0.0, 0.0)
    sd = None if out is None else out[1]
    if sd is None or len(sd) != len(grid) or not np.all(np.isfinite(sd)):
        raise RuntimeError(f"no parameterization ({instance.problem_data.return_code})")
    xg = np.clip(np.asarray(sd, float), 0.0, None) ** 2
    xg[0] = xg[-1] = 0.0
    return grid, sub, xg


def _knot_profile(grid, sub, xg, centred=False):
    """x = sdot^2 at each knot, u = sddot of the interval starting there (last: last interval)
    and t, from a grid profile xg (constant path acceleration between grid points).

    centred: u at an inner knot is the mean of the path accelerations of the intervals before
    and after it (the joint accelerations stay within the limits: they are linear in u)."""
    knot = np.arange(0, len(grid), sub)
    # path acceleration on each grid interval, consistent with x: x_{i+1} = x_i + 2 u_i ds_i
    ug = np.diff(xg) / (2.0 * np.diff(grid))
    # time over each grid interval, summed per knot interval
    den = np.sqrt(xg[:-1]) + np.sqrt(xg[1:])
    if np.any(den <= 0):
        raise RuntimeError("path velocity zero on two consecutive grid points")
    dtg = 2.0 * np.diff(grid) / den
    tg = np.concatenate(([0.0], np.cumsum(dtg)))
    u = np.append(ug[knot[:-1]], ug[-1])
    if centred:  # the mean of the two intervals' path accelerations (a switch is seen half on each side)
        u[1:-1] = 0.5 * (ug[knot[1:-1] - 1] + ug[knot[1:-1]])
    return (xg[knot], u, tg[knot])


class GridProfile:
    """A piece's toppra profile on its grid, kept so that the piece can be slowed down locally
    without a new toppra run (`slowed`); `trajectory()` is the trajectory of the profile, its
    ends at rest."""

    def __init__(self, s, q, qs, qss, grid, sub, xg, centred, vmax, amax):
        self.s, self.qs, self.qss, self.grid, self.sub, self.xg, self.centred = s, qs, qss, grid, sub, xg, centred
        self.vmax, self.amax = vmax, amax
        spline = CubicSpline(s, q, bc_type="not-a-knot")  # toppra's path: q' and q'' at the grid points
        self.grid_qs = np.ascontiguousarray(spline(grid, 1))
        self.grid_qss = np.ascontiguousarray(spline(grid, 2))
        with np.errstate(divide="ignore"):
            self.velocity_cap = np.min((vmax / np.abs(self.grid_qs)) ** 2, axis=1)

    def trajectory(self, q, names, xg=None):
        x, u, t = _knot_profile(self.grid, self.sub, self.xg if xg is None else xg, self.centred)
        traj = _assemble(q, self.s, self.qs, self.qss, x, u, t, self.vmax, self.amax, names, "toppra")
        if traj is not None:
            for arr in (traj.velocities, traj.accelerations):
                arr[0] = arr[-1] = 0.0
        return traj

    def slowed(self, slow, q, names):
        """The trajectory of the time-optimal profile under the limits divided by slow (one
        factor >= 1 per knot interval; a grid point takes the larger of its two intervals'):
        velocity limits by the factor, acceleration limits by its square, as toppra would give
        with those limits, from this profile by a backward and a forward pass
        (robot/kernels/path_profile.py). None if the result is not usable."""
        from hand_arm_planning.robot.kernels.path_profile import slowed_profile

        per_interval = np.repeat(np.asarray(slow, float), self.sub)  # each grid interval's factor
        factor = np.maximum(np.append(per_interval, per_interval[-1]), np.insert(per_interval, 0, per_interval[0]))
        cap = np.minimum(self.xg, self.velocity_cap / factor ** 2)
        cap[0] = cap[-1] = 0.0
        xg = np.empty(len(cap))
        slowed_profile(self.grid, self.grid_qs, self.grid_qss, self.amax, factor, cap, xg)
        try:
            return self.trajectory(q, names, xg)
        except RuntimeError:  # the profile stops inside the piece
            return None


_CONSTRAINT_PROTOTYPES = {}  # (vmax, amax) bytes -> toppra constraint objects, built once


def _toppra_constraints(vmax, amax):
    """toppra's joint velocity and acceleration constraints.

    toppra's constructors format every joint's limits into a description string (about 15 ms
    for 19 joints): the constraints are built once per pair of limit vectors (they are
    stateless during a parameterization)."""
    key = (vmax.tobytes(), amax.tobytes())
    protos = _CONSTRAINT_PROTOTYPES.get(key)
    if protos is None:
        constraint = import_toppra().constraint

        interp = constraint.DiscretizationType.Interpolation
        protos = [constraint.JointVelocityConstraint(vmax),
                  constraint.JointAccelerationConstraint(amax, discretization_scheme=interp)]
        if len(_CONSTRAINT_PROTOTYPES) > 64:  # a user timing with many different limits: keep it bounded
            _CONSTRAINT_PROTOTYPES.clear()
        _CONSTRAINT_PROTOTYPES[key] = protos
    return list(protos)


def _conservative_profile(s, qs, qss, vmax, amax):
    """Conservative fallback profile at the knots (see module docstring); returns (x, u).

    Per knot i: x_i <= min_j min((v_j/|q'_ij|)^2, a_j/(2|q''_ij|)); per interval i:
    |u_i| <= min_j a_j/(2|q'_ij|) (also over knot i+1 for the last interval, whose u is used
    there too). x = min(forward pass, backward pass) of these bounds, at rest at both ends.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        cap = np.min(np.minimum((vmax / np.abs(qs)) ** 2, amax / (2.0 * np.abs(qss))), axis=1)
        sdd = np.min(amax / (2.0 * np.abs(qs)), axis=1)
    sdd_int = sdd[:-1].copy()
    sdd_int[-1] = min(sdd_int[-1], sdd[-1])
    if not (np.all(np.isfinite(sdd_int)) and np.all(sdd_int > 0) and np.all(cap[1:-1] > 0)):
        return None, None
    cap[0] = cap[-1] = 0.0
    reach = 2.0 * sdd_int * np.diff(s)
    n = len(s)
    fwd, bwd = cap.copy(), cap.copy()
    for i in range(n - 1):
        fwd[i + 1] = min(fwd[i + 1], fwd[i] + reach[i])
    for i in range(n - 2, -1, -1):
        bwd[i] = min(bwd[i], bwd[i + 1] + reach[i])
    x = np.minimum(fwd, bwd)
    if not np.all(np.isfinite(x)):
        return None, None
    ui = np.diff(x) / (2.0 * np.diff(s))
    return x, np.append(ui, ui[-1])


def _assemble(q, s, qs, qss, x, u, t, vmax, amax, names, method):
    """Trajectory from a profile at the knots (x = sdot^2, u = sddot, t optional); None if unusable."""
    if x is None:
        return None
    x = np.asarray(x, float)
    u = np.asarray(u, float)
    if t is None:
        den = np.sqrt(x[:-1]) + np.sqrt(x[1:])
        if np.any(den <= 0):
            return None
        t = np.concatenate(([0.0], np.cumsum(2.0 * np.diff(s) / den)))
    sd = np.sqrt(x)
    vel = qs * sd[:, None]
    acc = qs * u[:, None] + qss * x[:, None]
    vel[0] = 0.0
    vel[-1] = 0.0
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(acc))):
        return None
    k = max(1.0, float(np.max(np.abs(vel) / vmax)), math.sqrt(float(np.max(np.abs(acc) / amax))))
    note = ""
    if k > 1.0:
        t, vel, acc = t * k, vel / k, acc / (k * k)
        if k > 1.01:
            note = f"time stretched by {k:.4f} to meet the limits"
    if not np.all(np.diff(t) > 0) or not math.isfinite(t[-1]):
        return None
    return TimedTrajectory(names, t, q.copy(), vel, acc, method, note)


def _rest_to_rest(q, vmax, amax, names, note):
    """Stop at every configuration; each segment long enough for cubic/quintic interpolation."""
    d = np.abs(np.diff(q, axis=0))
    seg = np.maximum(np.max(_R2R_VEL * d / vmax, axis=1), np.max(np.sqrt(_R2R_ACC * d / amax), axis=1))
    seg = np.maximum(seg, MIN_SEGMENT_TIME)
    t = np.concatenate(([0.0], np.cumsum(seg)))
    z = np.zeros_like(q)
    return TimedTrajectory(names, t, q.copy(), z, z.copy(), "rest_to_rest", note)
