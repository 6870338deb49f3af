# SPDX-License-Identifier: BSD-3-Clause
"""Compiled local slow-down of a time-optimal path profile (execution/trajectory.py's
`GridProfile`): toppra's x = sdot^2 on a grid, re-solved with the limits divided locally,
without a new toppra run.

At grid point k the joint accelerations are q'_k u + q''_k x (path acceleration u, x = sdot^2)
and must stay within +-a / f_k^2 (f_k >= 1 the local slow-down), x within cap_k. On a grid
interval of length ds, u_k = (x_{k+1} - x_k) / (2 ds) must hold at both ends (toppra's
"interpolation" discretization: at k with x_k, at k+1 with x_{k+1}). With one end's state
fixed each constraint is linear in the other, so both passes are closed forms per joint:

- backward: the largest x_k from which x_{k+1} = bound_{k+1} is reached within the limits
  (bound_N = cap_N; and x_k <= cap_k);
- forward: from x_k, the largest x_{k+1} <= bound_{k+1} within the limits.

This is TOPP-RA's backward/forward structure on the known profile; the caller checks the
result (the controller's splines), so a state the passes cannot make feasible only costs a
later uniform stretch.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from hand_arm_planning.robot.kernels.jit import JIT_OPTIONS

__all__ = ["slowed_profile"]


@njit(**JIT_OPTIONS)
def _upper(c, e, limit):
    """The largest y with -limit <= c y + e <= limit (inf when c = 0 or no side bounds y above)."""
    if c > 0.0:
        return (limit - e) / c
    if c < 0.0:
        return (-limit - e) / c
    return np.inf


@njit(**JIT_OPTIONS)
def slowed_profile(grid, dq, ddq, amax, factor, cap, out):
    """out (N,) <- the profile x (see the module docstring): grid (N,) path parameter,
    dq, ddq (N, dof) q' and q'' at the grid points, amax (dof,), factor (N,) >= 1, cap (N,)
    upper bounds of x (0 at both ends: at rest)."""
    n = grid.shape[0]
    dof = dq.shape[1]
    bound = np.empty(n)
    bound[n - 1] = cap[n - 1]
    for k in range(n - 2, -1, -1):
        h2 = 2.0 * (grid[k + 1] - grid[k])
        nxt = bound[k + 1]
        best = cap[k]
        f0 = factor[k] * factor[k]
        f1 = factor[k + 1] * factor[k + 1]
        for j in range(dof):
            # at k: dq u + ddq x_k with u = (nxt - x_k) / h2
            y = _upper(ddq[k, j] - dq[k, j] / h2, dq[k, j] * nxt / h2, amax[j] / f0)
            if y < best:
                best = y
            # at k + 1: dq' u + ddq' nxt
            y = _upper(-dq[k + 1, j] / h2, (dq[k + 1, j] / h2 + ddq[k + 1, j]) * nxt, amax[j] / f1)
            if y < best:
                best = y
        bound[k] = max(best, 0.0)
    out[0] = bound[0]
    for k in range(n - 1):
        h2 = 2.0 * (grid[k + 1] - grid[k])
        x = out[k]
        f0 = factor[k] * factor[k]
        f1 = factor[k + 1] * factor[k + 1]
        u = (bound[k + 1] - x) / h2
        for j in range(dof):
            # at k: dq u + ddq x in the limits
            cand = _upper(dq[k, j], ddq[k, j] * x, amax[j] / f0)
            if cand < u:
                u = cand
            # at k + 1: dq' u + ddq' (x + h2 u)
            cand = _upper(dq[k + 1, j] + h2 * ddq[k + 1, j], ddq[k + 1, j] * x, amax[j] / f1)
            if cand < u:
                u = cand
        out[k + 1] = min(max(x + h2 * u, 0.0), bound[k + 1])
