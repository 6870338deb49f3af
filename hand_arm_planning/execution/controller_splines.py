# SPDX-License-Identifier: BSD-3-Clause
"""What a joint trajectory controller executes between two trajectory points, and its extremes.

ros2_control's joint_trajectory_controller interpolates each segment between consecutive
points with a **cubic** Hermite polynomial when the points carry positions and velocities,
and a **quintic** one when they carry accelerations too. With sigma = (t - t0) / T in [0, 1],
D = q1 - q0, V_i = T v_i and A_i = T^2 a_i the polynomial p(sigma) = sum_k b_k sigma^k has

    cubic:   b = (q0, V0, 3D - 2V0 - V1, -2D + V0 + V1, 0, 0)
    quintic: b = (q0, V0, A0/2, 10D - 6V0 - 4V1 - 1.5A0 + 0.5A1,
                  -15D + 8V0 + 7V1 + 1.5A0 - A1, 6D - 3V0 - 3V1 - 0.5A0 + 0.5A1)

and its k-th time derivative is p^(k)(sigma) / T^k. `segment_extremes` gives, per segment and
joint, the largest |velocity|, |acceleration| and |jerk| on the whole segment, analytically:
the extremes of a polynomial on [0, 1] lie at 0, 1 or a real root of its derivative, plus a
few evenly spaced samples as a safety net (compiled, over all segments at once:
robot/kernels/splines.py). `real_roots_in_unit` is the batched numpy root finder (companion
matrices; every root's real part, clipped to [0, 1], is a candidate, so a spurious one costs
nothing) that `trajectory.interpolation_deviation` uses.
"""
from __future__ import annotations

import numpy as np

INTERPOLATIONS = ("cubic", "quintic")


def spline_coefficients(t, q, v, a=None):
    """(T (S,), b (S, dof, 6)): each segment's polynomial in sigma (ascending powers); a=None: cubic."""
    t, q, v = np.asarray(t, float), np.asarray(q, float), np.asarray(v, float)
    T = np.diff(t)
    d = np.diff(q, axis=0)
    V0, V1 = v[:-1] * T[:, None], v[1:] * T[:, None]
    b = np.zeros(d.shape + (6,))
    b[..., 0], b[..., 1] = q[:-1], V0
    if a is None:
        b[..., 2] = 3 * d - 2 * V0 - V1
        b[..., 3] = -2 * d + V0 + V1
        return T, b
    a = np.asarray(a, float)
    A0, A1 = a[:-1] * (T * T)[:, None], a[1:] * (T * T)[:, None]
    b[..., 2] = 0.5 * A0
    b[..., 3] = 10 * d - 6 * V0 - 4 * V1 - 1.5 * A0 + 0.5 * A1
    b[..., 4] = -15 * d + 8 * V0 + 7 * V1 + 1.5 * A0 - A1
    b[..., 5] = 6 * d - 3 * V0 - 3 * V1 - 0.5 * A0 + 0.5 * A1
    return T, b


def derivative(b):
    """Coefficients (same length) of d/dsigma of polynomials b (..., n) in ascending powers."""
    out = np.zeros_like(b)
    n = b.shape[-1]
    out[..., :n - 1] = b[..., 1:] * np.arange(1, n)
    return out


def evaluate(b, sigma):
    """Polynomials b (N, n) at sigma (N, K) or (K,) by Horner's rule -> (N, K)."""
    sigma = np.broadcast_to(sigma, (b.shape[0],) + np.shape(sigma)[-1:])
    out = np.zeros(sigma.shape)
    for k in range(b.shape[-1] - 1, -1, -1):
        out = out * sigma + b[:, k:k + 1]
    return out


def real_roots_in_unit(b):
    """(N, n-1) candidate abscissae in [0, 1]: real parts of the roots of polynomials b (N, n), clipped.

    Leading coefficients that vanish are handled by dropping them (the degree falls); a
    polynomial that is identically zero gives 0s."""
    n = b.shape[-1]
    out = np.zeros((b.shape[0], max(n - 1, 1)))
    scale = np.abs(b).max(axis=1, keepdims=True)
    live = np.abs(b) > 1e-13 * np.maximum(scale, 1e-300)
    degree = np.where(live.any(axis=1), n - 1 - np.argmax(live[:, ::-1], axis=1), 0)
    for deg in range(1, n):
        rows = np.nonzero(degree == deg)[0]
        if len(rows) == 0:
            continue
        if deg <= 2:  # closed forms (the real part of a complex pair: -b / 2a)
            c0, c1 = b[rows, 0], b[rows, 1]
            if deg == 1:
                out[rows, 0] = np.clip(-c0 / c1, 0.0, 1.0)
                continue
            c2 = b[rows, 2]
            disc = np.sqrt(np.maximum(c1 * c1 - 4 * c0 * c2, 0.0))
            out[rows, 0] = np.clip((-c1 + disc) / (2 * c2), 0.0, 1.0)
            out[rows, 1] = np.clip((-c1 - disc) / (2 * c2), 0.0, 1.0)
            continue
        if deg == 3:
            out[rows, :3] = np.clip(_cubic_roots(b[rows, :4] / b[rows, 3:4]), 0.0, 1.0)
            continue
        c = b[rows, :deg + 1] / b[rows, deg:deg + 1]  # monic
        comp = np.zeros((len(rows), deg, deg))
        comp[:, 0, :] = -c[:, deg - 1::-1]
        if deg > 1:
            comp[:, np.arange(1, deg), np.arange(deg - 1)] = 1.0
        roots = np.linalg.eigvals(comp)
        out[rows, :deg] = np.clip(np.real(roots), 0.0, 1.0)
    return out


def _cubic_roots(c):
    """(N, 3) real roots (or the real parts of a complex pair) of monic cubics
    c0 + c1 x + c2 x^2 + x^3, by Cardano's and the trigonometric formula."""
    a, b_, c0 = c[:, 2], c[:, 1], c[:, 0]
    p = b_ - a * a / 3.0
    q = 2.0 * a ** 3 / 27.0 - a * b_ / 3.0 + c0
    disc = (q / 2.0) ** 2 + (p / 3.0) ** 3
    shift = -a / 3.0
    out = np.empty((len(c), 3))
    one = disc > 0
    if np.any(one):  # one real root; the complex pair's real part is -t/2
        r = np.sqrt(disc[one])
        t = np.cbrt(-q[one] / 2.0 + r) + np.cbrt(-q[one] / 2.0 - r)
        out[one] = np.stack([t, -t / 2.0, -t / 2.0], axis=1) + shift[one, None]
    three = ~one
    if np.any(three):  # three real roots (p <= 0)
        pp, qq = np.minimum(p[three], 0.0), q[three]
        m = 2.0 * np.sqrt(-pp / 3.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            arg = np.where(m > 0, 3.0 * qq / (pp * np.where(m > 0, m, 1.0)), 0.0)
        theta = np.arccos(np.clip(arg, -1.0, 1.0)) / 3.0
        k = np.arange(3) * (2.0 * np.pi / 3.0)
        out[three] = m[:, None] * np.cos(theta[:, None] - k) + shift[three, None]
    return out


def segment_extremes(t, q, v, a=None, jerk=True, segments=None) -> dict:
    """Per segment (S, dof): the largest |velocity|, |acceleration| and (jerk=True) |jerk| of
    the controller's interpolation over the segment (a=None: cubic Hermite; else quintic), all
    segments at once in the compiled kernel (robot/kernels/splines.py). segments: None (all)
    or the indices of the segments wanted (rows in that order)."""
    from hand_arm_planning.robot.kernels.splines import segment_extremes_batch

    t = np.ascontiguousarray(t, dtype=float)
    q = np.ascontiguousarray(q, dtype=float)
    v = np.ascontiguousarray(v, dtype=float)
    if segments is None:
        segments = np.arange(max(len(t) - 1, 0), dtype=np.int64)
    else:
        segments = np.ascontiguousarray(segments, dtype=np.int64)
        if len(segments) and not (segments.min() >= 0 and segments.max() < len(t) - 1):
            raise ValueError(f"segments must be in [0, {len(t) - 2}]")
    shape = (len(segments), q.shape[1])
    out = {"velocity": np.zeros(shape), "acceleration": np.zeros(shape)}
    jerks = np.zeros(shape if jerk else (0, 0))
    acc = v if a is None else np.ascontiguousarray(a, dtype=float)
    segment_extremes_batch(t, q, v, acc, segments, a is not None, jerk, out["velocity"], out["acceleration"], jerks)
    if jerk:
        out["jerk"] = jerks
    return out


def limit_ratios(t, q, v, a, velocity_limits, acceleration_limits, jerk_limits=None, segments=None) -> dict:
    """Largest ratio to the limits of each interpolation, per segment (segments: None for all,
    or the indices of the segments wanted).

    Returns {'cubic': {'velocity': (S,), 'acceleration': (S,), 'jerk': (S,) or absent}, 'quintic': ...}:
    max over the joints of the extreme on the segment divided by the joint's limit."""
    out = {}
    for name, acc in (("cubic", None), ("quintic", a)):
        ext = segment_extremes(t, q, v, acc, jerk=jerk_limits is not None, segments=segments)
        r = {"velocity": (ext["velocity"] / velocity_limits).max(axis=1, initial=0.0),
             "acceleration": (ext["acceleration"] / acceleration_limits).max(axis=1, initial=0.0)}
        if jerk_limits is not None:
            r["jerk"] = (ext["jerk"] / jerk_limits).max(axis=1, initial=0.0)
        out[name] = r
    return out


def stretch_needed(ratios: dict) -> np.ndarray:
    """(S,) the factor k >= 1 by which a segment's time must be stretched for both
    interpolations to meet the limits: velocities scale with 1/k, accelerations 1/k^2, jerks 1/k^3."""
    k = None
    for r in ratios.values():
        each = np.maximum(r["velocity"], np.sqrt(r["acceleration"]))
        if "jerk" in r:
            each = np.maximum(each, np.cbrt(r["jerk"]))
        k = each if k is None else np.maximum(k, each)
    return np.maximum(k, 1.0)


def sample(t, q, v, a=None, per_segment: int = 20) -> tuple:
    """(times, positions, velocities, accelerations) of the interpolation sampled at
    `per_segment` + 1 evenly spaced instants per segment, both ends included (so each
    inner point appears twice: the end of one segment and the start of the next)."""
    T, b = spline_coefficients(t, q, v, a)
    S, dof, n = b.shape
    sig = np.linspace(0.0, 1.0, per_segment + 1)
    d = b.reshape(-1, n)
    out = []
    for k in range(3):
        vals = evaluate(d, sig).reshape(S, dof, -1) / (T[:, None, None] ** k)
        out.append(vals.transpose(0, 2, 1).reshape(-1, dof))
        d = derivative(d)
    times = (np.asarray(t, float)[:-1, None] + T[:, None] * sig).ravel()
    return (times, *out)
