# SPDX-License-Identifier: BSD-3-Clause
"""Time parameterization of a planned path (no ROS in here).

    traj = time_parameterize(result.path, model.velocity_limits, default_acceleration_limits(model),
                             velocity_scaling=0.5, acceleration_scaling=0.5,
                             joint_names=model.joint_names)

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

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from hand_arm_planning.robot.system import ARM_JOINTS

# Default joint acceleration limits [rad/s^2] (the URDF has none). Conservative values in
# the spirit of MoveIt's joint_limits.yaml: the TX90 arm joints reach their 7-13 rad/s URDF
# velocity limits in 1.4-2.7 s, the SAH finger joints (2 rad/s) theirs in 0.2 s.
DEFAULT_ARM_ACCELERATION = 5.0
DEFAULT_HAND_ACCELERATION = 10.0

# Grid for toppra: every dense configuration is a grid point; short paths get evenly
# subdivided intervals so the grid has at least this many intervals.
MIN_GRID_INTERVALS = 100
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
    method: str  # "toppra", "fallback_conservative", "rest_to_rest" or "single_point"
    note: str = ""  # why a fallback was used, or other remarks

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
                "duration": self.duration, "method": self.method, "note": self.note}


def default_acceleration_limits(model) -> np.ndarray:
    """Per-joint acceleration limits [rad/s^2] for `model.joint_names`: the arm joints
    (system.ARM_JOINTS) DEFAULT_ARM_ACCELERATION, every other joint DEFAULT_HAND_ACCELERATION."""
    arm = set(ARM_JOINTS)
    return np.array([DEFAULT_ARM_ACCELERATION if n in arm else DEFAULT_HAND_ACCELERATION
                     for n in model.joint_names], float)


# ---------------------------------------------------------------------------- interpolation
def interpolation_deviation(traj: "TimedTrajectory") -> np.ndarray:
    """(M-1, dof) per segment and joint: how far a cubic (Hermite) interpolation between
    consecutive points (positions and velocities at their times, as a joint trajectory
    controller does) can stray from the straight joint-space segment between them (the
    certified motion: robot.edges), as a set: a configuration that runs ahead or behind
    along the segment is still on it. Linear interpolation: 0.

    On a segment of duration T with D = q1 - q0, write each end velocity as
    v_i = alpha_i D / T + p_i with p_i orthogonal to D. The cubic is
    q(s) = q0 + sigma(s) D + T (h10(s) p0 + h11(s) p1), h10 = s (1 - s)^2 >= 0,
    h11 = -s^2 (1 - s) <= 0, |h10| + |h11| = s (1 - s) <= 1/4, and
    sigma(s) = h01 + alpha0 h10 + alpha1 h11 (from 0 to 1). So joint j stays within
    T/4 max(|p0_j|, |p1_j|) of a point of the line through the segment, and that point lies on
    the segment except where sigma leaves [0, 1] (never for 0 <= alpha_i <= 3), which adds
    the overshoot times |D_j|."""
    t, q, v = traj.time_from_start, traj.positions, traj.velocities
    if len(t) < 2:
        return np.zeros((0, q.shape[1]))
    dt = np.diff(t)[:, None]
    d = np.diff(q, axis=0)
    dd = np.maximum((d * d).sum(axis=1, keepdims=True), 1e-300)
    a0 = dt * (v[:-1] * d).sum(axis=1, keepdims=True) / dd
    a1 = dt * (v[1:] * d).sum(axis=1, keepdims=True) / dd
    p0, p1 = v[:-1] - a0 * d / dt, v[1:] - a1 * d / dt
    dev = 0.25 * dt * np.maximum(np.abs(p0), np.abs(p1))
    # sigma(s) = A s^3 + B s^2 + alpha0 s; its extremes in (0, 1) where sigma' = 0.
    a0, a1 = a0[:, 0], a1[:, 0]
    A, B = a0 + a1 - 2.0, 3.0 - 2.0 * a0 - a1
    over = np.zeros(len(a0))
    odd = (a0 < 0) | (a1 < 0) | (a0 > 3) | (a1 > 3)
    for i in np.nonzero(odd)[0]:
        roots = np.roots([3 * A[i], 2 * B[i], a0[i]]) if abs(A[i]) > 1e-12 or abs(B[i]) > 1e-12 else []
        for r in np.atleast_1d(roots):
            if abs(np.imag(r)) < 1e-12 and 0 < np.real(r) < 1:
                x = np.real(r)
                sig = A[i] * x ** 3 + B[i] * x ** 2 + a0[i] * x
                over[i] = max(over[i], sig - 1.0, -sig)
    return dev + over[:, None] * np.abs(d)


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
                      acceleration_scaling=1.0, joint_names=None) -> TimedTrajectory:
    """Timed trajectory through the rows of `path` (P, dof), at rest at both ends.

    Limits are per joint; the effective limits are velocity_limits * velocity_scaling and
    acceleration_limits * acceleration_scaling (scalings in (0, 1], as in MoveIt). Raises
    ValueError (naming the field) for bad inputs; otherwise never raises.
    """
    q, vmax, amax, names = _validate(path, velocity_limits, acceleration_limits, velocity_scaling,
                                     acceleration_scaling, joint_names)
    keep = np.ones(len(q), bool)
    keep[1:] = np.any(q[1:] != q[:-1], axis=1)  # drop exact consecutive duplicates
    q = q[keep]
    dof = q.shape[1]
    if len(q) == 1:
        z = np.zeros((1, dof))
        return TimedTrajectory(names, np.zeros(1), q, z, z.copy(), "single_point")
    if len(q) == 2:
        return _rest_to_rest(q, vmax, amax, names, "two configurations: one rest-to-rest segment")

    ds = np.linalg.norm(np.diff(q, axis=0), axis=1)
    s = np.concatenate(([0.0], np.cumsum(ds)))
    if not np.all(np.diff(s) > 0):
        return _rest_to_rest(q, vmax, amax, names, "arc-length parameter not strictly increasing")
    try:
        spline = CubicSpline(s, q, bc_type="not-a-knot")
        qs, qss = spline(s, 1), spline(s, 2)
        if not (np.all(np.isfinite(qs)) and np.all(np.isfinite(qss))):
            raise FloatingPointError("non-finite spline derivatives")
    except Exception as e:  # noqa: BLE001 - any failure here selects the last resort
        return _rest_to_rest(q, vmax, amax, names, f"spline through the path failed: {e}")

    note = ""
    traj = None
    try:
        x, u, t = _toppra_profile(s, q, vmax, amax)
        traj = _assemble(q, s, qs, qss, x, u, t, vmax, amax, names, "toppra")
        if traj is None:
            note = "toppra result not usable (non-finite or non-increasing times); "
    except Exception as e:  # noqa: BLE001 - any toppra failure selects the fallback
        note = f"toppra failed ({type(e).__name__}: {e}); "
    if traj is None:
        x, u = _conservative_profile(s, qs, qss, vmax, amax)
        traj = _assemble(q, s, qs, qss, x, u, None, vmax, amax, names, "fallback_conservative")
    if traj is None:
        return _rest_to_rest(q, vmax, amax, names, note + "conservative fallback not well defined")
    traj.note = (note + traj.note).strip("; ")
    return traj


# ---------------------------------------------------------------------------- profiles
def _toppra_profile(s, q, vmax, amax):
    """x = sdot^2 at each knot and u = sddot of the interval starting there (last: last interval)."""
    import toppra  # when a path is timed, not at import (it is slow to import)
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    n = len(s) - 1
    sub = max(1, math.ceil(MIN_GRID_INTERVALS / n))
    grid = np.append((s[:-1, None] + np.diff(s)[:, None] * (np.arange(sub) / sub)).ravel(), s[-1])
    knot = np.arange(n + 1) * sub
    path = toppra.SplineInterpolator(s, q, bc_type="not-a-knot")
    cons = [constraint.JointVelocityConstraint(vmax),
            constraint.JointAccelerationConstraint(
                amax, discretization_scheme=constraint.DiscretizationType.Interpolation)]
    instance = algo.TOPPRA(cons, path, gridpoints=grid, solver_wrapper="seidel")
    out = instance.compute_parameterization(0.0, 0.0)
    sd = None if out is None else out[1]
    if sd is None or len(sd) != len(grid) or not np.all(np.isfinite(sd)):
        raise RuntimeError(f"no parameterization ({instance.problem_data.return_code})")
    xg = np.clip(np.asarray(sd, float), 0.0, None) ** 2
    xg[0] = xg[-1] = 0.0
    # path acceleration on each grid interval, consistent with x: x_{i+1} = x_i + 2 u_i ds_i
    ug = np.diff(xg) / (2.0 * np.diff(grid))
    # time over each grid interval, summed per knot interval
    den = np.sqrt(xg[:-1]) + np.sqrt(xg[1:])
    if np.any(den <= 0):
        raise RuntimeError("path velocity zero on two consecutive grid points")
    dtg = 2.0 * np.diff(grid) / den
    tg = np.concatenate(([0.0], np.cumsum(dtg)))
    u = np.append(ug[knot[:-1]], ug[-1])
    return (xg[knot], u, tg[knot])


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
