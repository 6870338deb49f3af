# SPDX-License-Identifier: BSD-3-Clause
"""OMPL baselines on our hand-arm problem: same system, same collision checker, same time limit.

`run_ompl(system, start, goal, planner, max_time, seed)` runs one of

* ``"RRTConnect"`` / ``"PRM"``: OMPL's planners in the 19-D joint space (a
  ``RealVectorStateSpace`` bounded by the URDF limits, widened by the checker's 1e-9
  tolerance because the scene's start sits 2e-10 below a limit), no constraint.
* ``"ProjectedRRTConnect"``: RRTConnect on a ``ProjectedStateSpace`` over the same ambient
  space with the pointing constraint (`PointingConstraint`, co-dimension 2) of the paper.

Common setup
------------
* State validity: ``system.checker.is_valid(q)`` (joint limits + the project's collision
  checker: its compiled distance kernels on the convex primitives, python-fcl only for meshes,
  self-collisions included). OMPL's PRM grows its roadmap in a second thread; the checker is
  safe for that by itself (its python-fcl objects are behind its own lock), so no lock here.
* Motion validation: OMPL's discrete motion validator with
  ``setStateValidityCheckingResolution(resolution / maximum_extent)``, i.e. states along an
  edge are checked every ``resolution`` rad of joint-space Euclidean distance (default
  0.01 rad, so no joint moves more than 0.01 rad between checks; the extent of the 19-D box is
  17.4 rad). For the constrained space the edges are discrete geodesics whose step is the
  space's delta, set to the same ``resolution`` (OMPL's default is 0.05).
* Seed: ``ompl.util.RNG.setSeed(seed)``. OMPL only honours it before its first random number
  in the process (it warns and ignores it afterwards), so runs are reproducible only as the
  first OMPL run of a fresh process; later runs in the same process are merely seeded
  differently. The result's ``seed_effective`` says which case applies.
* Time: the planner's ``solve`` gets ``max_time`` minus the setup time; the solution is then
  simplified with SimpleSetup's ``simplifySolution(remaining time)`` (OMPL's PathSimplifier:
  vertex reduction, shortcutting, B-spline smoothing; it runs until no improvement or the
  time is up; OMPL runs a first pass even when the time is up, hence the guard below).
  ``time`` is the wall time of the whole call up to the final path (setup + solve +
  simplification + interpolation), not counting the post-hoc metrics.
* Deadline guard: OMPL tests its termination condition only between iterations and one
  iteration (a long geodesic, a PRM connection round, a simplification pass) can take
  seconds with Python callbacks, so past ``max_time`` the validity checker reports every
  state invalid and the constraint makes every projection fail: OMPL then returns within
  ~0.1 s, and nothing checked after the deadline is accepted. One exception needs care: the
  simplifier's final ``checkAndRepair`` overwrites states it cannot validate with random
  nearby samples, so if the guard fired during simplification every segment of the
  simplified path is re-checked with ``checkMotion`` (guard off; this time counts, so
  ``time`` can exceed ``max_time`` by ~0.1-1 s) and the planner's unsimplified path is
  returned if a segment fails (``simplified`` says which).

ProjectedRRTConnect
-------------------
Constraint: with o, (x_s, y_s, z_s) the sight frame's origin and axes (x_s = the paper's
x_p) and r = (P_W - o) / |P_W - o|, f(q) = [y_s . r, z_s . r] (the project's
``PalmConstraint.residual``). f = 0 iff x_s is parallel to r; the antipode (x_s . r = -1)
also zeroes f, so the validity checker additionally requires x_s . r > 0 (and
|P_W - o| >= 5 cm, the planner's min_target_distance). Near the manifold
|f| = sin(pointing error). Jacobian: analytic (``PalmConstraint.residual_jacobian`` over the
frame Jacobian ``system.kinematics.sight_jacobian``, the project's FK; tested against
central differences).
Projection: OMPL's own Newton projection (``Constraint.project``, SVD least squares,
tolerance 1e-4 on |f|, at most 50 iterations). Other ProjectedStateSpace parameters are
OMPL's defaults (lambda = 2); RRTConnect's range is its default (0.2 * extent = 3.5 rad).
P_W is the planner's (``method.problem.target_point``: the scene's target_point if it has
one, else the goal's sight origin + 0.14 m * x_p).

The start configuration is not on the manifold (the paper's unconstrained first edge). We
project the start onto the manifold with ``Constraint.project`` (Newton from the start),
check the straight joint-space edge start -> projected start with the checker at steps of
at most ``resolution`` rad (max-norm), and fail if it collides; the constrained planner then
plans from the projected start to the goal. The returned path is [start] + the constrained
path (interpolated along its geodesics by ``PathGeometric.interpolate``), and
``max_pointing_error`` excludes the first edge (its own error is ``start_pointing_error``).

Success
-------
``success`` is True only if OMPL reports an exact solution AND the returned path, densified
linearly in joint space so consecutive states are <= 0.01 rad apart (max-norm), passes
``system.checker.valid`` AND (ProjectedRRTConnect) its pointing error after the first edge
is <= ``OMPL_POINTING_TOLERANCE``. Otherwise ``success`` is False with a ``message``.
"""
from __future__ import annotations

import math
import time

import numpy as np

from hand_arm_planning.method.constraint import PalmConstraint
from hand_arm_planning.method.problem import pointing_constraint, target_point

from hand_arm_planning.robot.model import LIMIT_TOLERANCE  # the checker's joint-limit tolerance

PLANNERS = ("RRTConnect", "PRM", "ProjectedRRTConnect")
DENSIFY_STEP = 0.01  # rad, max-norm, for the reported metrics and the path check
OMPL_POINTING_TOLERANCE = 1e-3  # rad, success criterion of the constrained planner
MIN_TARGET_DISTANCE = 0.05  # m, as the planner's default min_target_distance
_RNG_STARTED = False  # OMPL's global seed can only be set before its first random number


class OMPLNotAvailable(ImportError):
    pass


def ompl_available() -> bool:
    try:
        _ompl()
    except OMPLNotAvailable:
        return False
    return True


def _ompl():
    try:
        import ompl.base as ob
        import ompl.geometric as og
        import ompl.util as ou
    except ImportError as exc:
        raise OMPLNotAvailable(f"ompl not installed ({exc}); install it with `pip install ompl` "
                               "(or the package's [ompl] extra)") from None
    return ob, og, ou


# ---------------------------------------------------------------- helpers
def densify(path, step: float = DENSIFY_STEP) -> np.ndarray:
    """Linear joint-space densification so consecutive states are <= step apart (max-norm)."""
    path = np.asarray(path, float)
    if len(path) < 2:
        return path.copy()
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(math.ceil(np.abs(b - a).max() / step)))
        t = np.arange(1, n + 1)[:, None] / n
        out.append(a + t * (b - a))
    return np.concatenate(out)


def path_length(path) -> float:
    path = np.asarray(path, float)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def pointing_target(system, goal) -> np.ndarray:
    """P_W as the planner takes it (method.problem.target_point)."""
    return target_point(system, np.asarray(goal, float))


def pointing_error(system, target, Q) -> np.ndarray:
    """Angle [rad] between x_p and the direction to target for configurations Q (N, 19)."""
    # The pointing error does not depend on the constraint's alpha reference (identity here).
    return PalmConstraint(target, system.kinematics.palm_to_sight, np.eye(4)).pointing_error(
        system.kinematics.sight_pose(np.atleast_2d(Q)))


class SightResidual:
    """f, x_s . r, |P_W - o| and the Jacobian of f at one configuration, from the project's
    kinematics and constraint, reusing the last evaluation (Newton evaluates f and J at the
    same x)."""

    def __init__(self, system, goal, target):
        self.kinematics = system.kinematics
        self.constraint = pointing_constraint(system, goal, target)
        self._last = None

    def _at(self, q):
        q = np.asarray(q, float)
        key = q.tobytes()
        if self._last is None or self._last[0] != key:
            sight, jac = self.kinematics.sight_jacobian(q)
            self._last = (key, sight, jac)
        return self._last[1], self._last[2]

    def pointing(self, q):
        """(f, x_s . r, |P_W - o|) for one configuration."""
        f, cos, dist = self.constraint.residual(self._at(q)[0])
        return f, float(cos), float(dist)

    def jacobian(self, q) -> np.ndarray:
        sight, jac = self._at(q)
        return self.constraint.residual_jacobian(sight, jac)


def _make_constraint(ob, chain: SightResidual, dof, guard):

    class PointingConstraint(ob.Constraint):
        """f(q) = [y_s . r, z_s . r] (see the module docstring), analytic Jacobian."""

        def __init__(self):
            super().__init__(dof, 2)

        def function(self, x, out):
            if guard.stop():  # past the deadline: make projections fail so OMPL returns
                out[:] = 1.0
                return
            out[:] = chain.pointing(np.asarray(x, float))[0]

        def jacobian(self, x, out):
            out[:, :] = chain.jacobian(np.asarray(x, float))

    return PointingConstraint()


def _check_args(system, start, goal, planner, max_time, seed, resolution):
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; valid planners: {', '.join(PLANNERS)}")
    try:
        max_time = float(max_time)
    except (TypeError, ValueError):
        raise ValueError(f"max_time must be a number, got {max_time!r}") from None
    if not math.isfinite(max_time) or max_time <= 0:
        raise ValueError(f"max_time must be finite and > 0, got {max_time!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 1 <= seed < 2 ** 32:
        raise ValueError(f"seed must be an integer in [1, 2**32) (OMPL ignores seed 0), got {seed!r}")
    try:
        resolution = float(resolution)
    except (TypeError, ValueError):
        raise ValueError(f"resolution must be a number, got {resolution!r}") from None
    if not math.isfinite(resolution) or not 0 < resolution <= 0.5:
        raise ValueError(f"resolution must be in (0, 0.5] rad, got {resolution!r}")
    dof = system.model.dof
    qs, qg = (np.asarray(q, float) for q in (start, goal))
    for name, q in (("start", qs), ("goal", qg)):
        if q.shape != (dof,) or not np.all(np.isfinite(q)):
            raise ValueError(f"{name} must be {dof} finite joint values, got shape {q.shape}")
    return qs.copy(), qg.copy(), max_time, int(seed), resolution


# ---------------------------------------------------------------- entry point
def run_ompl(system, start, goal, planner: str, max_time: float, seed: int = 1,
             resolution: float = 0.01, verbose: bool = False) -> dict:
    """Run one OMPL baseline; returns a result dict (see the module docstring).

    resolution: joint-space step [rad, Euclidean] between validity checks along edges (and
    the constrained space's geodesic step). Raises ValueError for bad arguments and
    OMPLNotAvailable if ompl is not installed; planning failures are reported, not raised.
    """
    qs, qg, max_time, seed, resolution = _check_args(system, start, goal, planner, max_time, seed,
                                                     resolution)
    run = _OMPLRun(system, qs, qg, planner, max_time, seed, resolution)
    try:
        run.check_endpoints()
        run.seed_ompl(verbose)
        ss, si = run.setup()
        path = run.solve(ss)
        path = run.simplify(ss, si, path)
    except _Failure as exc:
        return run.failed(str(exc))
    P = run.path_array(path)
    run.result["time"] = time.perf_counter() - run.t0
    run.add_metrics(P)
    return run.result


class _Failure(Exception):
    """A planning failure inside run_ompl: reported in the result's message, not raised."""


class _DeadlineGuard:
    """The deadline guard (module docstring): past the deadline `stop()` is True, so states are
    invalid and projections fail; `fired` records that it was; `enabled = False` turns it off."""

    def __init__(self, deadline):
        self.deadline = deadline
        self.enabled = True
        self.fired = False

    def stop(self) -> bool:
        if self.enabled and time.perf_counter() > self.deadline:
            self.fired = True
            return True
        return False


class _OMPLRun:
    """The state of one run_ompl call (checked arguments, OMPL's modules, the clock, the deadline
    guard, the result dict) and its steps, in the order run_ompl calls them."""

    def __init__(self, system, qs, qg, planner, max_time, seed, resolution):
        self.ob, self.og, self.ou = _ompl()
        self.t0 = time.perf_counter()
        self.system, self.model, self.checker = system, system.model, system.checker
        self.dof = self.model.dof
        self.qs, self.qg, self.planner, self.max_time = qs, qg, planner, max_time
        self.seed, self.resolution = seed, resolution
        self.constrained = planner == "ProjectedRRTConnect"
        self.target = pointing_target(system, qg)
        self.result = {"planner": planner, "success": False, "time": 0.0, "solve_time": 0.0,
                       "simplify_time": 0.0, "path_length": None, "n_states": 0, "max_pointing_error": None,
                       "message": "", "seed": seed, "seed_effective": None, "resolution": resolution,
                       "max_time": max_time, "path": None}
        self.guard = _DeadlineGuard(self.t0 + max_time)
        self.chain = None  # SightResidual, made by setup()

    def failed(self, msg) -> dict:
        """The result of a failed run: its time so far and the message."""
        self.result["time"] = time.perf_counter() - self.t0
        self.result["message"] = msg
        return self.result

    def check_endpoints(self):
        """Start and goal must be valid configurations."""
        for name, q in (("start", self.qs), ("goal", self.qg)):
            if not self.checker.is_valid(q):
                raise _Failure(f"{name} configuration is invalid: {self.checker.describe(q)}")

    def seed_ompl(self, verbose):
        """OMPL's log level and its global seed, if no OMPL random number was drawn yet."""
        global _RNG_STARTED
        ou = self.ou
        ou.setLogLevel(ou.LogLevel.LOG_INFO if verbose else ou.LogLevel.LOG_ERROR)
        if not _RNG_STARTED:  # later calls would be ignored, with an error message each time
            ou.RNG.setSeed(self.seed)
        self.result["seed_effective"] = bool(not _RNG_STARTED and ou.RNG.getSeed() == self.seed)
        _RNG_STARTED = True

    def joint_space(self):
        """The joint space bounded by the URDF limits, widened by the checker's tolerance."""
        space = self.ob.RealVectorStateSpace(self.dof)
        bounds = self.ob.RealVectorBounds(self.dof)
        for i in range(self.dof):
            bounds.setLow(i, float(self.model.lower[i]) - LIMIT_TOLERANCE)
            bounds.setHigh(i, float(self.model.upper[i]) + LIMIT_TOLERANCE)
        space.setBounds(bounds)
        return space

    def setup(self):
        """SimpleSetup and SpaceInformation with validity checker, planner, start and goal."""
        og = self.og
        space = self.joint_space()
        self.chain = SightResidual(self.system, self.qg, self.target)
        if self.constrained:
            ss, si, plan_start = self.constrained_setup(space)
            valid = self.constrained_validity
        else:
            ss = og.SimpleSetup(space)
            si = ss.getSpaceInformation()
            plan_start = self.qs
            valid = self.joint_validity
        ss.setStateValidityChecker(valid)
        si.setStateValidityCheckingResolution(self.resolution / space.getMaximumExtent())
        ss.setPlanner(og.RRTConnect(si) if self.planner != "PRM" else og.PRM(si))
        s_state, g_state = ss.getStateSpace().allocState(), ss.getStateSpace().allocState()
        _set_state(s_state, plan_start, self.constrained)
        _set_state(g_state, self.qg, self.constrained)
        ss.setStartAndGoalStates(s_state, g_state)
        ss.setup()
        return ss, si

    def constrained_setup(self, space):
        """ProjectedStateSpace setup; plans from the start's projection onto the manifold."""
        self.check_goal_on_manifold()
        constraint = _make_constraint(self.ob, self.chain, self.dof, self.guard)
        cspace = self.ob.ProjectedStateSpace(space, constraint)
        cspace.setDelta(self.resolution)
        si = self.ob.ConstrainedSpaceInformation(cspace)
        ss = self.og.SimpleSetup(si)
        return ss, si, self.projected_start(constraint)

    def check_goal_on_manifold(self):
        """The goal must be on the manifold, pointing at (not away from) P_W."""
        f, cos, dist = self.chain.pointing(self.qg)
        if np.linalg.norm(f) > 1e-6 or cos <= 0 or dist < MIN_TARGET_DISTANCE:
            raise _Failure(f"target_point {self.target.tolist()} is not on the goal's line of sight (|f|="
                           f"{np.linalg.norm(f):.3g}, distance {dist:.3f} m)")

    def projected_start(self, constraint):
        """The start's Newton projection onto the manifold, checked (the first edge too)."""
        q1 = self.qs.copy()
        if not constraint.project(q1):
            raise _Failure("the start configuration could not be projected onto the constraint manifold")
        _, cos1, dist1 = self.chain.pointing(q1)
        if cos1 <= 0 or dist1 < MIN_TARGET_DISTANCE:
            raise _Failure("the start's projection onto the manifold points away from P_W or is too close to it")
        if not self.checker.is_valid(q1):
            raise _Failure(f"the start's projection onto the manifold is invalid: {self.checker.describe(q1)}")
        self.check_first_edge(q1)
        return q1

    def check_first_edge(self, q1):
        """The unconstrained first edge start -> q1, checked at steps of at most resolution."""
        qs, checker, result = self.qs, self.checker, self.result
        first_edge = densify(np.stack([qs, q1]), min(self.resolution, DENSIFY_STEP))
        bad = np.flatnonzero(~checker.valid(first_edge))
        result["first_edge_length"] = float(np.linalg.norm(q1 - qs))
        result["start_pointing_error"] = float(pointing_error(self.system, self.target, qs)[0])
        if len(bad):
            raise _Failure("the unconstrained first edge (start -> projected start, "
                           f"{result['first_edge_length']:.3f} rad) "
                           f"collides at state {bad[0]} of {len(first_edge)}: "
                           f"{checker.describe(first_edge[bad[0]])}")

    def constrained_validity(self, state):
        """Valid: before the deadline, pointing at P_W from at least 5 cm, and the checker's is_valid."""
        if self.guard.stop():
            return False
        q = np.array([state[i] for i in range(self.dof)])
        _, c, d = self.chain.pointing(q)
        if not (c > 0 and d >= MIN_TARGET_DISTANCE):
            return False
        return bool(self.checker.is_valid(q))

    def joint_validity(self, state):
        """Valid: before the deadline and the checker's is_valid."""
        if self.guard.stop():
            return False
        q = np.array(state[0:self.dof])
        return bool(self.checker.is_valid(q))

    def solve(self, ss):
        """The planner's exact solution within the time left (a copy: simplification edits it)."""
        remaining = self.guard.deadline - time.perf_counter()
        if remaining <= 0:
            raise _Failure(f"setup used the whole time limit ({self.max_time} s)")
        ts = time.perf_counter()
        status = ss.solve(remaining)
        self.result["solve_time"] = time.perf_counter() - ts
        self.result["ompl_status"] = status.asString()
        if not ss.haveExactSolutionPath():
            raise _Failure(f"no exact solution within {self.max_time} s (OMPL status: {status.asString()})")
        return self.og.PathGeometric(ss.getSolutionPath())  # validated by the planner

    def simplify(self, ss, si, raw):
        """SimpleSetup's simplification in the time left, then the guard off; the simplified path,
        or raw if the guard fired during simplification and a simplified segment fails."""
        result = self.result
        remaining = self.guard.deadline - time.perf_counter()
        result["simplified"] = remaining > 1e-3
        if result["simplified"]:  # simplifySolution(0) would mean "no time limit"
            ts = time.perf_counter()
            self.guard.fired = False
            ss.simplifySolution(remaining)
            result["simplify_time"] = time.perf_counter() - ts
        self.guard.enabled = False  # the re-check / interpolation below must not be cut off
        path = ss.getSolutionPath()
        if result["simplified"] and self.guard.fired:
            # The guard fired inside the simplifier. Its final checkAndRepair overwrites states it
            # cannot validate with random nearby samples, so re-check every segment (this time
            # counts) and fall back to the planner's own path if any segment fails.
            states = path.getStates()
            if not all(si.checkMotion(a, b) for a, b in zip(states[:-1], states[1:])):
                path = raw
                result["simplified"] = "interrupted: simplified path failed the re-check, raw path returned"
            else:
                result["simplified"] = "interrupted: simplified path re-checked"
        return path

    def path_array(self, path) -> np.ndarray:
        """The path's states (N, dof); constrained: interpolated along the geodesics, from the start."""
        if self.constrained:
            path.interpolate()  # states along the discrete geodesics (spacing ~delta)
        P = np.array([_get_state(st, self.dof, self.constrained) for st in path.getStates()])
        if self.constrained and np.abs(P[0] - self.qs).max() > 0:
            P = np.concatenate([self.qs[None], P])
        return P

    def add_metrics(self, P):
        """Honest post-hoc metrics on the densified path, and success with its message."""
        result, checker = self.result, self.checker
        result["path"] = P
        result["n_states"] = len(P)
        result["path_length"] = path_length(P)
        dense = densify(P)
        result["n_dense_states"] = len(dense)
        ok = checker.valid(dense)
        # Constrained: the first edge's states are excluded from the pointing error.
        k = len(densify(P[:2])) if self.constrained else 1
        result["max_pointing_error"] = float(pointing_error(self.system, self.target, dense[k - 1:]).max())
        msgs = []
        if np.abs(P[0] - self.qs).max() > 1e-6 or np.abs(P[-1] - self.qg).max() > 1e-6:
            msgs.append("path endpoints differ from start/goal")
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            msgs.append(f"the densified path collides at state {i} of {len(dense)}: {checker.describe(dense[i])}")
        if self.constrained and result["max_pointing_error"] > OMPL_POINTING_TOLERANCE:
            msgs.append(f"pointing error {result['max_pointing_error']:.3g} rad > {OMPL_POINTING_TOLERANCE} rad")
        result["success"] = not msgs
        result["message"] = "; ".join(msgs)


def _set_state(state, q, constrained):
    if constrained:
        state.copy([float(v) for v in q])
    else:
        state[0:len(q)] = [float(v) for v in q]


def _get_state(state, dof, constrained):
    if constrained:
        return [state[i] for i in range(dof)]
    return state[0:dof]
