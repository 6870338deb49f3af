# SPDX-License-Identifier: BSD-3-Clause
"""The controller's interpolation computed independently of the code under test (a test helper).

joint_trajectory_controller interpolates each segment with a cubic polynomial matching the
positions and velocities at both ends, or a quintic matching positions, velocities and
accelerations. Here each segment's polynomial is found by solving its boundary conditions as a
linear system (numpy.linalg.solve), then sampled.
"""
import numpy as np


def _boundary_matrix(T, degree):
    """Rows: value, first and (quintic) second derivative at 0 and at T of sum c_k tau^k."""
    k = np.arange(degree + 1)
    rows = []
    orders = (0, 1) if degree == 3 else (0, 1, 2)
    for tau in (0.0, T):
        for d in orders:
            coef = np.array([np.prod(np.arange(kk - d + 1, kk + 1)) if kk >= d else 0.0 for kk in k], float)
            power = np.array([tau ** (kk - d) if kk >= d else 0.0 for kk in k])
            rows.append(coef * power)
    # order the rows as (q0, v0[, a0], q1, v1[, a1])
    return np.array(rows)


def sampled_derivatives(t, q, v, a=None, samples=50):
    """(velocity, acceleration, jerk), each (segments * samples, dof), of the cubic (a=None) or
    quintic interpolation, sampled at `samples` instants per segment (both ends included)."""
    degree = 3 if a is None else 5
    out = [[], [], []]
    for i in range(len(t) - 1):
        T = t[i + 1] - t[i]
        M = _boundary_matrix(T, degree)
        ends = [q[i], v[i]] + ([a[i]] if a is not None else []) + [q[i + 1], v[i + 1]] + \
            ([a[i + 1]] if a is not None else [])
        c = np.linalg.solve(M, np.array(ends))  # (degree + 1, dof)
        tau = np.linspace(0.0, T, samples)
        for d in (1, 2, 3):
            k = np.arange(degree + 1)
            fac = np.array([np.prod(np.arange(kk - d + 1, kk + 1)) if kk >= d else 0.0 for kk in k])
            basis = fac * tau[:, None] ** np.maximum(k - d, 0)  # fac is 0 where k < d
            out[d - 1].append(basis @ c)
    return tuple(np.concatenate(o) for o in out)


def worst_ratios(t, q, v, a, vlim, alim, jlim=None, samples=50) -> dict:
    """{'cubic': (v ratio, a ratio, j ratio or None), 'quintic': ...}: the largest |x| / limit."""
    out = {}
    for name, acc in (("cubic", None), ("quintic", a)):
        vel, accel, jerk = sampled_derivatives(t, q, v, acc, samples)
        out[name] = (float((np.abs(vel) / vlim).max()), float((np.abs(accel) / alim).max()),
                     None if jlim is None else float((np.abs(jerk) / jlim).max()))
    return out
