# SPDX-License-Identifier: BSD-3-Clause
"""Numeric inverse kinematics for any serial arm of revolute joints (6 or 7): batched
Levenberg-Marquardt (damped least squares with an adaptive damping) in one compiled kernel,
within the joint limits, from seeds.

The chain is read from the robot model: the moving joints from the URDF root to the palm
(the tool), fixed joints folded into the next joint's origin. One solve, for a target tool
pose T* (in the root frame) and a seed q0, repeats

    e = [p* - p(q), log(R* R(q)^T)]      (position m, rotation rad, the root frame)
    dq = J^T (J J^T + lambda^2 I)^-1 e   (J: the geometric Jacobian of the tool)
    q <- clip(q + dq, lower, upper)      (the step accepted only if |e| falls; else lambda x 10)

until |e_p| <= tol_position and |e_w| <= tol_rotation (1e-10 m and rad: far below the
planner's 1e-6 rad pointing tolerance), `iterations` times at most. Joints may be held
("locked") at their seed value: a 7-joint arm's redundancy is swept that way
(`NumericArmIK.solutions` holds the redundant joint at several values of its range).

No ROS here; numpy and numba.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from hand_arm_planning.robot.kernels.jit import JIT_OPTIONS
from hand_arm_planning.robot.kernels.rotation import rotation_about

__all__ = ["ArmChain", "NumericArmIK", "solve_batch"]

TOL_POSITION = 1e-10
TOL_ROTATION = 1e-10
MAX_STEP = 0.5  # rad: the largest joint change of one iteration (keeps far seeds stable)
STALL_ITERATIONS, STALL_RATIO = 4, 0.5  # given up when 4 iterations do not halve the squared error


class ArmChain:
    """The arm's kinematic chain from the model's root to `tool_link`: the origins (rotation
    and translation) before each of the moving joints `joint_names` and after the last, and
    their axes. ValueError when the chain's moving joints are not exactly `joint_names` in
    order, or one of them is not revolute."""

    def __init__(self, model, joint_names, tool_link: str):
        joints, link = [], tool_link
        while link in model.parent_joint:
            j = model.parent_joint[link]
            joints.append(j)
            link = j.parent
        joints.reverse()
        moving = [j.name for j in joints if j.type != "fixed"]
        if moving != list(joint_names):
            raise ValueError(f"the chain {model.root} -> {tool_link} moves {moving}, not the arm's {list(joint_names)}")
        n = len(joint_names)
        rot = np.tile(np.eye(3), (n + 1, 1, 1))
        pos = np.zeros((n + 1, 3))
        axes = np.zeros((n, 3))
        acc, k = np.eye(4), 0
        for j in joints:
            acc = acc @ j.origin
            if j.type == "fixed":
                continue
            if j.type not in ("revolute", "continuous"):
                raise ValueError(f"arm joint {j.name} is {j.type}: the numeric IK takes revolute joints")
            rot[k], pos[k], axes[k] = acc[:3, :3], acc[:3, 3], j.axis
            acc, k = np.eye(4), k + 1
        rot[n], pos[n] = acc[:3, :3], acc[:3, 3]
        self.rot, self.pos, self.axes = (np.ascontiguousarray(a, float) for a in (rot, pos, axes))
        self.n = n
        # The farthest the tool can be from the first joint's origin (a cheap unreachability test).
        self.reach = float(np.linalg.norm(pos[1:], axis=1).sum())


@njit(**JIT_OPTIONS)
def _forward(q, rot, pos, axes, R, p, origins, zs):
    """The tool's rotation R and position p at q; each joint's origin and world axis."""
    n = axes.shape[0]
    Rj = np.empty((3, 3))
    tmp = np.empty((3, 3))
    for a in range(3):
        p[a] = 0.0
        for b in range(3):
            R[a, b] = 1.0 if a == b else 0.0
    for i in range(n + 1):
        for a in range(3):
            p[a] += R[a, 0] * pos[i, 0] + R[a, 1] * pos[i, 1] + R[a, 2] * pos[i, 2]
        for a in range(3):
            for b in range(3):
                tmp[a, b] = R[a, 0] * rot[i, 0, b] + R[a, 1] * rot[i, 1, b] + R[a, 2] * rot[i, 2, b]
        if i == n:
            R[:, :] = tmp
            break
        for a in range(3):
            origins[i, a] = p[a]
            zs[i, a] = tmp[a, 0] * axes[i, 0] + tmp[a, 1] * axes[i, 1] + tmp[a, 2] * axes[i, 2]
        rotation_about(axes[i, 0], axes[i, 1], axes[i, 2], math.cos(q[i]), math.sin(q[i]), Rj)
        for a in range(3):
            for b in range(3):
                R[a, b] = tmp[a, 0] * Rj[0, b] + tmp[a, 1] * Rj[1, b] + tmp[a, 2] * Rj[2, b]


@njit(inline="always", **JIT_OPTIONS)
def _error(Rt, pt, R, p, e):
    """e = [pt - p, log(Rt R^T)]; returns (|e_p|, |e_w|)."""
    for a in range(3):
        e[a] = pt[a] - p[a]
    # M = Rt R^T
    m = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            m[a, b] = Rt[a, 0] * R[b, 0] + Rt[a, 1] * R[b, 1] + Rt[a, 2] * R[b, 2]
    wx, wy, wz = m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]
    s = 0.5 * math.sqrt(wx * wx + wy * wy + wz * wz)
    c = 0.5 * (m[0, 0] + m[1, 1] + m[2, 2] - 1.0)
    angle = math.atan2(s, c)
    if s > 1e-9:
        f = angle / (2.0 * s)
        e[3], e[4], e[5] = f * wx, f * wy, f * wz
    elif c > 0:  # near identity: log ~ the skew part
        e[3], e[4], e[5] = 0.5 * wx, 0.5 * wy, 0.5 * wz
    else:  # near a half turn: the axis from the symmetric part
        best = 0
        for a in range(3):
            if m[a, a] > m[best, best]:
                best = a
        axis = np.empty(3)
        for a in range(3):
            axis[a] = 0.5 * (m[a, best] + m[best, a])
        axis[best] = math.sqrt(max((m[best, best] + 1.0) / 2.0, 0.0))
        norm = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
        for a in range(3):
            e[3 + a] = math.pi * axis[a] / norm
    ep = math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
    ew = math.sqrt(e[3] ** 2 + e[4] ** 2 + e[5] ** 2)
    return ep, ew


@njit(**JIT_OPTIONS)
def _solve_one(Rt, pt, q, lo, hi, locked, rot, pos, axes, iterations, reach, stall_ratio):
    """Levenberg-Marquardt from q (changed in place) towards the tool pose (Rt, pt), given up
    when STALL_ITERATIONS iterations do not bring the squared error below stall_ratio of what
    it was. Returns (converged, iterations used)."""
    n = axes.shape[0]
    R, p = np.empty((3, 3)), np.empty(3)
    origins, zs = np.empty((n, 3)), np.empty((n, 3))
    J = np.empty((6, n))
    A = np.empty((6, 6))
    e, y = np.empty(6), np.empty(6)
    dq, trial = np.empty(n), np.empty(n)
    # Unreachable by the chain's length: no iteration.
    d0 = math.sqrt((pt[0] - pos[0, 0]) ** 2 + (pt[1] - pos[0, 1]) ** 2 + (pt[2] - pos[0, 2]) ** 2)
    if d0 > reach + 1e-9:
        return False, 0
    _forward(q, rot, pos, axes, R, p, origins, zs)
    ep, ew = _error(Rt, pt, R, p, e)
    cost = ep * ep + ew * ew
    lam = 1e-3
    checkpoint = cost
    for it in range(iterations):
        if ep <= TOL_POSITION and ew <= TOL_ROTATION:
            return True, it
        # Stalled (a local minimum, often against a joint limit): a converging solve divides
        # its error by far more than 1 / STALL_RATIO every STALL_ITERATIONS.
        if it > 0 and it % STALL_ITERATIONS == 0:
            if cost > stall_ratio * checkpoint:
                return False, it
            checkpoint = cost
        for i in range(n):
            if locked[i]:
                for a in range(6):
                    J[a, i] = 0.0
                continue
            z, o = zs[i], origins[i]
            J[0, i] = z[1] * (p[2] - o[2]) - z[2] * (p[1] - o[1])
            J[1, i] = z[2] * (p[0] - o[0]) - z[0] * (p[2] - o[2])
            J[2, i] = z[0] * (p[1] - o[1]) - z[1] * (p[0] - o[0])
            J[3, i], J[4, i], J[5, i] = z[0], z[1], z[2]
        improved = False
        for _ in range(8):  # raise the damping until a step lowers the error
            for a in range(6):
                for b in range(a + 1):
                    s = 0.0
                    for i in range(n):
                        s += J[a, i] * J[b, i]
                    A[a, b] = s
                A[a, a] += lam * lam
            # Cholesky A = L L^T in place (lower triangle), then L L^T y = e.
            ok = True
            for a in range(6):
                for b in range(a + 1):
                    s = A[a, b]
                    for k in range(b):
                        s -= A[a, k] * A[b, k]
                    if a == b:
                        if s <= 0.0:
                            ok = False
                            break
                        A[a, a] = math.sqrt(s)
                    else:
                        A[a, b] = s / A[b, b]
                if not ok:
                    break
            if not ok:
                lam *= 10.0
                continue
            for a in range(6):
                s = e[a]
                for k in range(a):
                    s -= A[a, k] * y[k]
                y[a] = s / A[a, a]
            for a in range(5, -1, -1):
                s = y[a]
                for k in range(a + 1, 6):
                    s -= A[k, a] * y[k]
                y[a] = s / A[a, a]
            biggest = 0.0
            for i in range(n):
                s = 0.0
                for a in range(6):
                    s += J[a, i] * y[a]
                dq[i] = s
                biggest = max(biggest, abs(s))
            scale = 1.0 if biggest <= MAX_STEP else MAX_STEP / biggest
            for i in range(n):
                trial[i] = min(max(q[i] + scale * dq[i], lo[i]), hi[i])
            _forward(trial, rot, pos, axes, R, p, origins, zs)
            tp, tw = _error(Rt, pt, R, p, y)
            tcost = tp * tp + tw * tw
            if tcost < cost:
                for i in range(n):
                    q[i] = trial[i]
                for a in range(6):
                    e[a] = y[a]
                ep, ew, cost = tp, tw, tcost
                lam = max(lam * 0.3, 1e-9)
                improved = True
                break
            lam *= 10.0
        if not improved:
            _forward(q, rot, pos, axes, R, p, origins, zs)  # the frames of the kept q
            return ep <= TOL_POSITION and ew <= TOL_ROTATION, it
    return ep <= TOL_POSITION and ew <= TOL_ROTATION, iterations


@njit(**JIT_OPTIONS)
def _solve_batch(targets, seeds, lo, hi, locked, rot, pos, axes, iterations, reach, stall_ratio, out, ok, used):
    for k in range(targets.shape[0]):
        for i in range(seeds.shape[1]):
            out[k, i] = min(max(seeds[k, i], lo[i]), hi[i])
        conv, it = _solve_one(targets[k, :3, :3], targets[k, :3, 3], out[k], lo, hi, locked[k], rot, pos, axes,
                              iterations, reach, stall_ratio)
        ok[k] = conv
        used[k] = it


@njit(**JIT_OPTIONS)
def _continue_batch(targets, arm_from, arm_to, lo, hi, pull, rot, pos, axes, iterations, reach, out):
    """The arm along N tool poses from arm_from by continuation: point i solved from point
    i-1's solution moved by the joint-space interpolation's step and `pull` of the way to the
    interpolation itself (so that a redundant arm's self-motion does not drift from it; the
    last point from arm_to itself). Returns how many points were solved (N: all)."""
    n, m = targets.shape[0], arm_from.shape[0]
    locked = np.zeros(m, np.bool_)
    for j in range(m):
        out[0, j] = arm_from[j]
    for i in range(1, n):
        t0, t1 = (i - 1) / (n - 1), i / (n - 1)
        w = 1.0 if i == n - 1 else pull
        for j in range(m):
            lin = arm_from[j] + t1 * (arm_to[j] - arm_from[j])
            moved = out[i - 1, j] + (t1 - t0) * (arm_to[j] - arm_from[j])
            out[i, j] = min(max(moved + w * (lin - moved), lo[j]), hi[j])
        conv, it = _solve_one(targets[i, :3, :3], targets[i, :3, 3], out[i], lo, hi, locked, rot, pos, axes,
                              iterations, reach, STALL_RATIO)
        if not conv:
            return i
    return n


def continue_along(chain: ArmChain, targets, arm_from, arm_to, lower, upper, iterations: int = 60,
                   pull: float = 0.1):
    """(arm (N, n), solved): the arm along tool poses `targets` (N, 4, 4, root frame) by
    continuation from arm_from (see `_continue_batch`); solved < N where point `solved` was
    not reached."""
    targets = np.array(targets, dtype=float, order="C")
    out = np.empty((len(targets), chain.n))
    solved = _continue_batch(targets, np.array(arm_from, dtype=float), np.array(arm_to, dtype=float),
                             np.array(lower, dtype=float), np.array(upper, dtype=float), float(pull),
                             chain.rot, chain.pos, chain.axes, int(iterations), chain.reach, out)
    return out, int(solved)


def solve_batch(chain: ArmChain, targets, seeds, lower, upper, iterations: int = 60, locked=None,
                stall_ratio: float = STALL_RATIO):
    """One solve per row: tool poses `targets` (N, 4, 4) in the root frame from `seeds`
    (N, n). Returns (q (N, n), ok (N,), iterations used (N,)). locked (N, n) bool: joints held
    at their seed. stall_ratio: see `_solve_one` (1: give up only when the error stops falling)."""
    # Fresh writable C arrays: numba compiles read-only or strided arrays apart (a version each,
    # 5-10 s at a plan's first call).
    targets = np.array(targets, dtype=float, order="C")
    n = chain.n
    seeds = np.array(np.broadcast_to(np.asarray(seeds, float), (len(targets), n)), dtype=float, order="C")
    locked = (np.zeros((len(targets), n), np.bool_) if locked is None
              else np.array(np.broadcast_to(locked, (len(targets), n)), dtype=np.bool_, order="C"))
    out = np.empty((len(targets), n))
    ok = np.zeros(len(targets), np.bool_)
    used = np.zeros(len(targets), np.int64)
    _solve_batch(targets, seeds, np.array(lower, dtype=float), np.array(upper, dtype=float), locked,
                 chain.rot, chain.pos, chain.axes, int(iterations), chain.reach, float(stall_ratio), out, ok, used)
    return out, ok, used


class NumericArmIK:
    """The numeric IK of one arm (see the module docstring): distinct solutions of a palm
    pose, the solution nearest a reference, and the arm along a palm path.

    seeds: how many fixed seeds (spread over the joint ranges, the same every run) are tried
    after the reference; redundant_joint: index (in the arm) of the joint a 7-joint arm's
    solutions are swept over (None: the arm's third joint for 7 joints)."""

    n_branches = 1  # no closed-form branches: every solution is "branch 0"

    def __init__(self, chain: ArmChain, limits, seeds: int = 8, iterations: int = 60,
                 redundant_joint: int | None = None):
        self.chain = chain
        self.limits = np.asarray(limits, float)
        self.lower = np.ascontiguousarray(self.limits[:, 0])
        self.upper = np.ascontiguousarray(self.limits[:, 1])
        self.iterations = int(iterations)
        n = chain.n
        if redundant_joint is None and n == 7:
            redundant_joint = 2
        self.redundant_joint = redundant_joint if n > 6 else None
        # Fixed seeds: a scrambled grid of the ranges (finite part of each: +-pi for unlimited).
        lo = np.maximum(self.lower, -math.pi)
        hi = np.minimum(self.upper, math.pi)
        rng = np.random.default_rng(20261225)
        u = (np.arange(seeds)[:, None] + rng.uniform(0.2, 0.8, (seeds, n))) / max(seeds, 1)
        for j in range(n):
            u[:, j] = u[rng.permutation(seeds), j]
        self.seeds = lo + u * (hi - lo)
        mid = 0.5 * (lo + hi)
        self.seeds = np.vstack([mid, self.seeds])[:seeds] if seeds > 0 else np.zeros((0, n))
        self._last = None  # the last solution `nearest` found: its second seed
        _warm_up()

    # ------------------------------------------------------------------ solves
    def solve(self, targets, seeds, locked=None, stall_ratio: float = STALL_RATIO):
        return solve_batch(self.chain, targets, seeds, self.lower, self.upper, self.iterations, locked, stall_ratio)

    def follow(self, targets, arm_from, arm_to):
        """The arm along targets (N, 4, 4, root frame) from arm_from to arm_to, continuously:
        (arm (N, n), solved)."""
        return continue_along(self.chain, targets, arm_from, arm_to, self.lower, self.upper, self.iterations)

    def nearest(self, targets, ref, thorough: bool = False):
        """Per target (N, 4, 4, root frame) the solution reached from ref (N, n) or (n,), or
        where that fails from the last solution this solver found (samplers draw poses near
        each other; on the iiwa's two-can plans this finds 60 % more than ref alone for a
        third of the fixed seeds' cost) and, `thorough`, from the fixed seeds in turn (poses
        far from ref: generated grasps): (arm (N, n), ok (N,))."""
        targets = np.asarray(targets, float)
        arm, ok, _ = self.solve(targets, np.broadcast_to(np.asarray(ref, float), (len(targets), self.chain.n)))
        for seed in ([] if self._last is None else [self._last]) + (list(self.seeds) if thorough else []):
            todo = np.flatnonzero(~ok)
            if not len(todo):
                break
            again, found, _ = self.solve(targets[todo], seed, stall_ratio=1.0 if thorough else STALL_RATIO)
            arm[todo[found]] = again[found]
            ok[todo[found]] = True
        if ok.any():
            self._last = arm[np.flatnonzero(ok)[-1]].copy()
        return arm, ok

    def solutions(self, target, ref=None):
        """Distinct solutions (M, n) of one target (4x4, root frame), nearest to ref first:
        from ref, from every fixed seed and, for a redundant arm, with the redundant joint held
        at 7 values across its range (from ref and from each seed)."""
        n = self.chain.n
        seeds = [np.asarray(ref, float)] if ref is not None else []
        seeds += list(self.seeds)
        seeds = np.array(seeds).reshape(-1, n)
        locked = np.zeros((len(seeds), n), bool)
        if self.redundant_joint is not None:
            r = self.redundant_joint
            lo, hi = max(self.lower[r], -math.pi), min(self.upper[r], math.pi)
            values = lo + (hi - lo) * (np.arange(7) + 0.5) / 7
            swept = np.repeat(seeds, len(values), axis=0)
            swept[:, r] = np.tile(values, len(seeds))
            lock = np.zeros_like(swept, bool)
            lock[:, r] = True
            seeds, locked = np.vstack([seeds, swept]), np.vstack([locked, lock])
        # Far seeds converge slowly at first: given up only when the error stops falling.
        arm, ok, _ = self.solve(np.broadcast_to(target, (len(seeds), 4, 4)), seeds, locked, stall_ratio=1.0)
        sols = arm[ok]
        if not len(sols):
            return np.zeros((0, n))
        keep = []
        for s in sols:
            if all(np.abs(s - k).max() > 1e-4 for k in keep):
                keep.append(s)
        keep = np.array(keep)
        if ref is not None:
            keep = keep[np.argsort(np.abs(keep - ref).max(axis=1), kind="stable")]
        return keep


_WARM = []


def _warm_up():
    if _WARM:
        return
    rot = np.tile(np.eye(3), (7, 1, 1))
    pos = np.zeros((7, 3))
    pos[1:, 2] = 0.3
    axes = np.tile([0.0, 0.0, 1.0], (6, 1))
    t = np.tile(np.eye(4), (1, 1, 1))
    _solve_batch(t, np.zeros((1, 6)), np.full(6, -1.0), np.full(6, 1.0), np.zeros((1, 6), np.bool_), rot, pos, axes,
                 2, 10.0, STALL_RATIO, np.empty((1, 6)), np.zeros(1, np.bool_), np.zeros(1, np.int64))
    _continue_batch(np.tile(np.eye(4), (2, 1, 1)), np.zeros(6), np.zeros(6), np.full(6, -1.0), np.full(6, 1.0), 0.1,
                    rot, pos, axes, 2, 10.0, np.empty((2, 6)))
    _WARM.append(True)
