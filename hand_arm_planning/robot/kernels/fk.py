# SPDX-License-Identifier: BSD-3-Clause
"""Compiled forward kinematics: the joint plan packed as arrays, all link poses of a batch of
configurations (`fk_batch`), and the posed collision primitives (`pose_geometries`).

Pose arrays are (..., 4, 4) homogeneous matrices. `RobotModel` packs its joint plan once
(`pack_fk_plan`) and calls `fk_batch`; the collision checker poses its primitives from it.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from hand_arm_planning.robot.kernels.jit import JIT_OPTIONS

__all__ = ["J_FIXED", "J_REV_X", "J_REV_Y", "J_REV_Z", "J_REV_GENERAL", "J_PRISMATIC", "pack_fk_plan",
           "fk_batch", "pose_geometries", "geometries_from_links", "sincos_array"]

# Joint codes of the FK plan.
J_FIXED, J_REV_X, J_REV_Y, J_REV_Z, J_REV_GENERAL, J_PRISMATIC = 0, 1, 2, 3, 4, 5


# sin and cos together: Cody-Waite reduction by pi/2 and fdlibm's minimax polynomials on
# [-pi/4, pi/4] (about 1 ulp), about 3x faster than two libm calls, which dominated FK.
_PIO2_HI = 1.57079632673412561417e+00
_PIO2_LO = 6.07710050650619224932e-11
_TWO_OVER_PI = 6.36619772367581382433e-01


@njit(inline="always", **JIT_OPTIONS)
def _sincos(x):
    if not abs(x) < 1e5:
        return math.sin(x), math.cos(x)
    # Round to the nearest integer by the 1.5 * 2^52 trick (no call, no int conversion).
    k = (x * _TWO_OVER_PI + 6755399441055744.0) - 6755399441055744.0
    r = (x - k * _PIO2_HI) - k * _PIO2_LO
    z = r * r
    sr = r + r * z * (-1.66666666666666324348e-01 + z * (8.33333333332248946124e-03 + z * (
        -1.98412698298579493134e-04 + z * (2.75573137070700676789e-06 + z * (
            -2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)))))
    cr = 1.0 - 0.5 * z + z * z * (4.16666666666666019037e-02 + z * (-1.38888888888741095749e-03 + z * (
        2.48015872894767294178e-05 + z * (-2.75573143513906633035e-07 + z * (
            2.08757232129817482790e-09 + z * -1.13596475577881948265e-11)))))
    # Quadrant k mod 4: (sin, cos) = (sr, cr), (cr, -sr), (-sr, -cr), (-cr, sr); selects and
    # sign flips instead of branches (random joint angles mispredict branches).
    quadrant = int(k) & 3
    swap = (quadrant & 1) != 0
    s_out = cr if swap else sr
    c_out = sr if swap else cr
    s_sign = -1.0 if (quadrant & 2) != 0 else 1.0
    c_sign = -1.0 if (quadrant == 1 or quadrant == 2) else 1.0
    return s_out * s_sign, c_out * c_sign


@njit(**JIT_OPTIONS)
def sincos_array(x, s, c):
    """s, c <- sin(x), cos(x) by `_sincos` (exposed for its test)."""
    for i in range(x.shape[0]):
        s[i], c[i] = _sincos(x[i])


def pack_fk_plan(plan, link_count):
    """The RobotModel's joint plan as two arrays for `fk_batch`.

    plan: tuples (parent, child, origin 4x4, axis, type, src, mult, off) in posing order.
    Returns fi (J, 5) int64 [parent, child, code, src, twin: an earlier joint with the same
    angle (a mimic with multiplier 1 and offset 0 of its source's angle), or -1] and ff (J, 18) float64
    [origin rotation (9, row-major), origin translation (3), axis (3), mult, off,
    origin-rotation-is-identity flag].
    """
    fi = np.zeros((len(plan), 5), np.int64)
    seen = {}
    ff = np.zeros((len(plan), 18))
    for j, (parent, child, origin, axis, jtype, src, mult, off) in enumerate(plan):
        axis = np.asarray(axis, float)
        sign = 1.0
        if jtype == "fixed":
            code = J_FIXED
        elif jtype == "prismatic":
            code = J_PRISMATIC
        else:
            nz = np.flatnonzero(np.abs(axis) > 0)
            if len(nz) == 1:
                code = (J_REV_X, J_REV_Y, J_REV_Z)[nz[0]]
                sign = float(np.sign(axis[nz[0]]))
            else:
                code = J_REV_GENERAL
        key = (max(src, 0), mult * sign, off * sign)
        twin = seen.get(key, -1) if code not in (J_FIXED, J_PRISMATIC) else -1
        if code not in (J_FIXED, J_PRISMATIC) and twin < 0:
            seen[key] = j
        fi[j] = (parent, child, code, max(src, 0), twin)
        ff[j, 0:9] = np.asarray(origin)[:3, :3].ravel()
        ff[j, 9:12] = np.asarray(origin)[:3, 3]
        ff[j, 12:15] = axis
        ff[j, 15] = mult * sign
        ff[j, 16] = off * sign
        ff[j, 17] = 1.0 if np.array_equal(np.asarray(origin)[:3, :3], np.eye(3)) else 0.0
    return fi, ff


@njit(inline="always", **JIT_OPTIONS)
def _fk_one(q, row, base, root, fi, ff, out, off, sc, full):
    """Poses of all links of configuration q[row] into out[off:off + L] (out (M, 4, 4)); rows
    0..2 written, and row 3 too when `full` (a constant at each call site, so the compiler drops
    the test); sc: (2, J) scratch holding each joint's sine and cosine (reused by its twins).

    Each child is computed in registers and stored once (parent @ origin @ joint motion), and
    indices are used instead of array views: a view per configuration costs a reference count."""
    for r in range(3):
        for c in range(4):
            out[off + root, r, c] = base[r, c]
    if full:
        _last_row(out, off + root)
    for j in range(fi.shape[0]):
        p = off + fi[j, 0]
        ch = off + fi[j, 1]
        code = fi[j, 2]
        s = 0.0
        c = 1.0
        if code != J_FIXED and code != J_PRISMATIC:
            twin = fi[j, 4]
            if twin >= 0:
                s = sc[0, twin]
                c = sc[1, twin]
            else:
                s, c = _sincos(q[row, fi[j, 3]] * ff[j, 15] + ff[j, 16])
                sc[0, j] = s
                sc[1, j] = c
        tx = ff[j, 9]
        ty = ff[j, 10]
        tz = ff[j, 11]
        identity = ff[j, 17] != 0.0
        for r in range(3):
            p0 = out[p, r, 0]
            p1 = out[p, r, 1]
            p2 = out[p, r, 2]
            t = p0 * tx + p1 * ty + p2 * tz + out[p, r, 3]
            if identity:  # row r of parent @ origin rotation
                a0 = p0
                a1 = p1
                a2 = p2
            else:
                a0 = p0 * ff[j, 0] + p1 * ff[j, 3] + p2 * ff[j, 6]
                a1 = p0 * ff[j, 1] + p1 * ff[j, 4] + p2 * ff[j, 7]
                a2 = p0 * ff[j, 2] + p1 * ff[j, 5] + p2 * ff[j, 8]
            if code == J_REV_Z:  # then @ the joint's rotation (or translation)
                b0 = c * a0 + s * a1
                b1 = c * a1 - s * a0
                b2 = a2
            elif code == J_REV_Y:
                b0 = c * a0 - s * a2
                b1 = a1
                b2 = s * a0 + c * a2
            elif code == J_REV_X:
                b0 = a0
                b1 = c * a1 + s * a2
                b2 = c * a2 - s * a1
            elif code == J_FIXED:
                b0 = a0
                b1 = a1
                b2 = a2
            elif code == J_PRISMATIC:
                d = q[row, fi[j, 3]] * ff[j, 15] + ff[j, 16]
                t += (a0 * ff[j, 12] + a1 * ff[j, 13] + a2 * ff[j, 14]) * d
                b0 = a0
                b1 = a1
                b2 = a2
            else:  # Rodrigues: R = c I + s K + (1 - c) a a^T about the unit axis a = (x, y, z)
                x = ff[j, 12]
                y = ff[j, 13]
                z = ff[j, 14]
                k = 1.0 - c
                b0 = a0 * (c + k * x * x) + a1 * (k * x * y + s * z) + a2 * (k * x * z - s * y)
                b1 = a0 * (k * x * y - s * z) + a1 * (c + k * y * y) + a2 * (k * y * z + s * x)
                b2 = a0 * (k * x * z + s * y) + a1 * (k * y * z - s * x) + a2 * (c + k * z * z)
            out[ch, r, 0] = b0
            out[ch, r, 1] = b1
            out[ch, r, 2] = b2
            out[ch, r, 3] = t
        if full:
            _last_row(out, ch)


@njit(inline="always", **JIT_OPTIONS)
def _last_row(out, i):
    out[i, 3, 0] = 0.0
    out[i, 3, 1] = 0.0
    out[i, 3, 2] = 0.0
    out[i, 3, 3] = 1.0


@njit(**JIT_OPTIONS)
def fk_batch(q, base, root, fi, ff, out):
    """out (N, L, 4, 4) <- the link poses of the N configurations q (N, dof)."""
    n_links = out.shape[1]
    sc = np.empty((2, fi.shape[0]))
    flat = out.reshape((-1, 4, 4))
    for n in range(q.shape[0]):
        _fk_one(q, n, base, root, fi, ff, flat, n * n_links, sc, True)


@njit(inline="always", **JIT_OPTIONS)
def _pose_geoms_one(links, glink, gorigin, gp):
    """gp (G, 4, 4) <- links[glink[g]] @ gorigin[g] (rows 0..2 and the last row)."""
    for g in range(glink.shape[0]):
        lk = glink[g]
        for r in range(3):
            p0 = links[lk, r, 0]
            p1 = links[lk, r, 1]
            p2 = links[lk, r, 2]
            for c in range(4):
                gp[g, r, c] = p0 * gorigin[g, 0, c] + p1 * gorigin[g, 1, c] + p2 * gorigin[g, 2, c]
            gp[g, r, 3] += links[lk, r, 3]
        gp[g, 3, 0] = 0.0
        gp[g, 3, 1] = 0.0
        gp[g, 3, 2] = 0.0
        gp[g, 3, 3] = 1.0


@njit(**JIT_OPTIONS)
def pose_geometries(q, base, root, fi, ff, n_links, glink, gorigin, out):
    """out (N, G, 4, 4) <- world poses of the G collision primitives of each configuration."""
    links = np.empty((n_links, 4, 4))
    sc = np.empty((2, fi.shape[0]))
    for n in range(q.shape[0]):
        _fk_one(q, n, base, root, fi, ff, links, 0, sc, False)
        _pose_geoms_one(links, glink, gorigin, out[n])


@njit(**JIT_OPTIONS)
def geometries_from_links(links, glink, gorigin, out):
    """out (N, G, 4, 4) <- links[n, glink[g]] @ gorigin[g] for link poses links (N, L, 4, 4)."""
    for n in range(links.shape[0]):
        _pose_geoms_one(links[n], glink, gorigin, out[n])
