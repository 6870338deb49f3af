# SPDX-License-Identifier: BSD-3-Clause
"""Compiled extremes of the controller's segment splines (execution/controller_splines.py has
the polynomials): per segment and joint, the largest |velocity|, |acceleration| and |jerk| of
the cubic (a=None there) or quintic Hermite interpolation between two trajectory points.

The polynomial p(sigma) of a segment has degree <= 5, so its derivatives p', p'', p''' have
degree <= 4, 3, 2. The extremes of |p^(k)| on [0, 1] lie at 0, 1 or a root of p^(k+1):
p'''' is linear and p''' quadratic (closed forms); the roots of the cubic p'' are bracketed
between 0, 1 and the roots of p''' (on each piece p'' is monotone) and found by Newton's
method kept inside the bracket (bisection where a step would leave it), to 1e-12 in sigma
(an extreme is flat: the value is then exact to ~1e-24 of the scale). Nine
evenly spaced samples are candidates too (a safety net, as in the numpy version).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from hand_arm_planning.robot.kernels.jit import JIT_OPTIONS

__all__ = ["segment_extremes_batch"]

_SAFETY_SAMPLES = 9


@njit(**JIT_OPTIONS)
def _horner(c, n, x):
    """c[0] + c[1] x + ... + c[n - 1] x^(n-1)."""
    out = 0.0
    for k in range(n - 1, -1, -1):
        out = out * x + c[k]
    return out


@njit(**JIT_OPTIONS)
def _max_abs(c, n, roots, n_roots):
    """max over [0, 1] candidates (0, 1, the safety samples and roots[:n_roots]) of |p|."""
    best = 0.0
    for i in range(_SAFETY_SAMPLES):
        val = abs(_horner(c, n, i / (_SAFETY_SAMPLES - 1.0)))
        if val > best:
            best = val
    for i in range(n_roots):
        val = abs(_horner(c, n, roots[i]))
        if val > best:
            best = val
    return best


@njit(**JIT_OPTIONS)
def _quadratic_roots_in_unit(c0, c1, c2, out):
    """Real roots in (0, 1) of c0 + c1 x + c2 x^2 (degenerate leading terms: lower degree),
    ascending, written to out; returns how many."""
    scale = max(abs(c0), abs(c1), abs(c2))
    if scale == 0.0:
        return 0
    n = 0
    if abs(c2) <= 1e-14 * scale:
        if abs(c1) <= 1e-14 * scale:
            return 0
        r = -c0 / c1
        if 0.0 < r < 1.0:
            out[0] = r
            n = 1
        return n
    disc = c1 * c1 - 4.0 * c0 * c2
    if disc < 0.0:
        return 0
    sq = math.sqrt(disc)
    qq = -0.5 * (c1 + sq if c1 >= 0.0 else c1 - sq)  # the stable form: no cancellation
    r1 = qq / c2
    r2 = c0 / qq if qq != 0.0 else r1
    if r1 > r2:
        r1, r2 = r2, r1
    if 0.0 < r1 < 1.0:
        out[n] = r1
        n += 1
    if 0.0 < r2 < 1.0 and (n == 0 or r2 != out[n - 1]):
        out[n] = r2
        n += 1
    return n


@njit(**JIT_OPTIONS)
def _bracketed_root(c, n, dc, lo, hi, flo):
    """A root of p (coefficients c[:n], derivative dc[:n-1]) in [lo, hi], where p is
    monotone and changes sign (flo = p(lo)): Newton's method kept inside the bracket."""
    x = 0.5 * (lo + hi)
    for _ in range(60):
        fx = _horner(c, n, x)
        if fx == 0.0:
            return x
        if (fx < 0.0) == (flo < 0.0):
            lo = x
        else:
            hi = x
        d = _horner(dc, n - 1, x)
        step_ok = False
        if d != 0.0:
            nx = x - fx / d
            if lo < nx < hi:
                step_ok = True
                if abs(nx - x) <= 1e-12:
                    return nx
                x = nx
        if not step_ok:
            x = 0.5 * (lo + hi)
            if hi - lo <= 1e-12:
                return x
    return x


@njit(**JIT_OPTIONS)
def _cubic_roots_in_unit(c, out, dc, brk, crit):
    """Real roots in [0, 1] of the cubic c[0] + ... + c[3] x^3 (any degree <= 3), by
    bracketing between the roots of its derivative; returns how many (written to out).
    dc (3,), brk (4,), crit (2,): scratch."""
    dc[0] = c[1]
    dc[1] = 2.0 * c[2]
    dc[2] = 3.0 * c[3]
    nc = _quadratic_roots_in_unit(dc[0], dc[1], dc[2], crit)
    brk[0] = 0.0
    for i in range(nc):
        brk[1 + i] = crit[i]
    brk[1 + nc] = 1.0
    n = 0
    for i in range(nc + 1):
        lo, hi = brk[i], brk[i + 1]
        flo, fhi = _horner(c, 4, lo), _horner(c, 4, hi)
        if flo == 0.0:
            out[n] = lo
            n += 1
        elif fhi == 0.0:
            out[n] = hi
            n += 1
        elif (flo < 0.0) != (fhi < 0.0):
            out[n] = _bracketed_root(c, 4, dc, lo, hi, flo)
            n += 1
    return n


@njit(**JIT_OPTIONS)
def segment_extremes_batch(t, q, v, a, segments, quintic, jerk, out_velocity, out_acceleration, out_jerk):
    """Per listed segment segments[i] = s (from point s to s + 1 of t (M,), q, v, a (M, dof))
    and joint j: out_velocity[i, j], out_acceleration[i, j] and (jerk) out_jerk[i, j] <- the
    largest |velocity|, |acceleration|, |jerk| of the controller's interpolation on the segment
    (quintic: with the accelerations a, else the cubic Hermite; controller_splines.
    spline_coefficients has the coefficients)."""
    dof = q.shape[1]
    b = np.zeros(6)
    p1 = np.zeros(5)
    p2 = np.zeros(4)
    p3 = np.zeros(3)
    roots = np.empty(4)
    dc = np.empty(3)
    brk = np.empty(4)
    crit = np.empty(2)
    for i in range(segments.shape[0]):
        s = segments[i]
        T = t[s + 1] - t[s]
        for j in range(dof):
            d = q[s + 1, j] - q[s, j]
            V0 = v[s, j] * T
            V1 = v[s + 1, j] * T
            b[0] = q[s, j]
            b[1] = V0
            if quintic:
                A0 = a[s, j] * T * T
                A1 = a[s + 1, j] * T * T
                b[2] = 0.5 * A0
                b[3] = 10.0 * d - 6.0 * V0 - 4.0 * V1 - 1.5 * A0 + 0.5 * A1
                b[4] = -15.0 * d + 8.0 * V0 + 7.0 * V1 + 1.5 * A0 - A1
                b[5] = 6.0 * d - 3.0 * V0 - 3.0 * V1 - 0.5 * A0 + 0.5 * A1
            else:
                b[2] = 3.0 * d - 2.0 * V0 - V1
                b[3] = -2.0 * d + V0 + V1
                b[4] = 0.0
                b[5] = 0.0
            for k in range(5):
                p1[k] = (k + 1) * b[k + 1]
            for k in range(4):
                p2[k] = (k + 1) * p1[k + 1]
            for k in range(3):
                p3[k] = (k + 1) * p2[k + 1]
            # |p'|: at the roots of the cubic p''
            n = _cubic_roots_in_unit(p2, roots, dc, brk, crit)
            out_velocity[i, j] = _max_abs(p1, 5, roots, n) / T
            # |p''|: at the roots of the quadratic p'''
            n = _quadratic_roots_in_unit(p3[0], p3[1], p3[2], roots)
            out_acceleration[i, j] = _max_abs(p2, 4, roots, n) / (T * T)
            if jerk:
                # |p'''|: at the root of the linear p''''
                n = _quadratic_roots_in_unit(p3[1], 2.0 * p3[2], 0.0, roots)
                out_jerk[i, j] = _max_abs(p3, 3, roots, n) / (T * T * T)
