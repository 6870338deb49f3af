# SPDX-License-Identifier: BSD-3-Clause
"""Compiled (numba) kernels: forward kinematics, primitive collision tests and distances.

numpy's fixed cost per call dominated the planner (thousands of small FK and collision calls
per plan), so the inner loops are compiled here. Everything is plain arrays in, arrays out;
`RobotModel` and `CollisionChecker` pack their data once and call these. Compilation is
cached on disk (`cache=True`: next to this module, or in NUMBA_CACHE_DIR / the user's cache
when that is not writable), so a new process loads machine code instead of compiling it.

Shapes are described as a *core* and a *margin* (the radius added around the core):
box (core: the box, margin 0), cylinder (the cylinder, 0), sphere (its centre point, r),
capsule (its axis segment, r). The distance of two shapes is the distance of their cores
minus both margins, so sphere and capsule pairs have closed forms and every other pair goes
through GJK on the cores (support functions of boxes, cylinders, points and segments).

Conventions of the pose arrays: (..., 4, 4) homogeneous matrices; a shape's local frame has
its centre at the origin and, for cylinders and capsules, its axis along local z.

Distances: `pair_distance` is exact (to 1e-10 m for GJK pairs) when the shapes are apart and
<= 0 when they touch or overlap. A negative value is the depth of the overlap of the margins
(spheres, capsules); overlapping cores give minus the sum of the margins (0 for box and
cylinder pairs): a contact flag with a penetration measure, not a penetration depth.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["BOX", "CYLINDER", "SPHERE", "CAPSULE", "MESH", "TYPE_CODES", "pack_fk_plan",
           "fk_batch", "pose_geometries", "geometries_from_links", "in_collision_batch",
           "in_collision_posed", "colliding_pair_mask", "min_distance_batch", "env_clearance_batch",
           "self_distance_batch", "min_distance_over", "motion_bounds", "step_displacements",
           "pair_distance", "pair_collide", "sincos_array", "warm_up"]

BOX, CYLINDER, SPHERE, CAPSULE, MESH = 0, 1, 2, 3, 4
TYPE_CODES = {"box": BOX, "cylinder": CYLINDER, "sphere": SPHERE, "capsule": CAPSULE, "mesh": MESH}

# Joint codes of the FK plan.
J_FIXED, J_REV_X, J_REV_Y, J_REV_Z, J_REV_GENERAL, J_PRISMATIC = 0, 1, 2, 3, 4, 5

_JIT = dict(cache=True, nogil=True, error_model="numpy")

GJK_TOLERANCE = 1e-10  # m: GJK stops when its upper and lower distance bounds are this close
GJK_MAX_ITERATIONS = 128


# ====================================================================== forward kinematics
# sin and cos together: Cody-Waite reduction by pi/2 and fdlibm's minimax polynomials on
# [-pi/4, pi/4] (about 1 ulp), about 3x faster than two libm calls, which dominated FK.
_PIO2_HI = 1.57079632673412561417e+00
_PIO2_LO = 6.07710050650619224932e-11
_TWO_OVER_PI = 6.36619772367581382433e-01


@njit(inline="always", **_JIT)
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


@njit(**_JIT)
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


@njit(inline="always", **_JIT)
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


@njit(inline="always", **_JIT)
def _last_row(out, i):
    out[i, 3, 0] = 0.0
    out[i, 3, 1] = 0.0
    out[i, 3, 2] = 0.0
    out[i, 3, 3] = 1.0


@njit(**_JIT)
def fk_batch(q, base, root, fi, ff, out):
    """out (N, L, 4, 4) <- the link poses of the N configurations q (N, dof)."""
    n_links = out.shape[1]
    sc = np.empty((2, fi.shape[0]))
    flat = out.reshape((-1, 4, 4))
    for n in range(q.shape[0]):
        _fk_one(q, n, base, root, fi, ff, flat, n * n_links, sc, True)


@njit(inline="always", **_JIT)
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


@njit(**_JIT)
def pose_geometries(q, base, root, fi, ff, n_links, glink, gorigin, out):
    """out (N, G, 4, 4) <- world poses of the G collision primitives of each configuration."""
    links = np.empty((n_links, 4, 4))
    sc = np.empty((2, fi.shape[0]))
    for n in range(q.shape[0]):
        _fk_one(q, n, base, root, fi, ff, links, 0, sc, False)
        _pose_geoms_one(links, glink, gorigin, out[n])


@njit(**_JIT)
def geometries_from_links(links, glink, gorigin, out):
    """out (N, G, 4, 4) <- links[n, glink[g]] @ gorigin[g] for link poses links (N, L, 4, 4)."""
    for n in range(links.shape[0]):
        _pose_geoms_one(links[n], glink, gorigin, out[n])


# ====================================================================== small geometry
@njit(inline="always", **_JIT)
def _support(typ, p0, p1, p2, P, ip, dx, dy, dz):
    """World support point of a shape's core in world direction d (P: its 4x4 pose)."""
    lx = P[ip, 0, 0] * dx + P[ip, 1, 0] * dy + P[ip, 2, 0] * dz
    ly = P[ip, 0, 1] * dx + P[ip, 1, 1] * dy + P[ip, 2, 1] * dz
    lz = P[ip, 0, 2] * dx + P[ip, 1, 2] * dy + P[ip, 2, 2] * dz
    sx = 0.0
    sy = 0.0
    sz = 0.0
    if typ == BOX:
        sx = p0 if lx >= 0.0 else -p0
        sy = p1 if ly >= 0.0 else -p1
        sz = p2 if lz >= 0.0 else -p2
    elif typ == CYLINDER:
        nxy = math.sqrt(lx * lx + ly * ly)
        if nxy > 0.0:
            sx = p0 * lx / nxy
            sy = p0 * ly / nxy
        sz = p1 if lz >= 0.0 else -p1
    elif typ == CAPSULE:
        sz = p1 if lz >= 0.0 else -p1
    return (P[ip, 0, 0] * sx + P[ip, 0, 1] * sy + P[ip, 0, 2] * sz + P[ip, 0, 3],
            P[ip, 1, 0] * sx + P[ip, 1, 1] * sy + P[ip, 1, 2] * sz + P[ip, 1, 3],
            P[ip, 2, 0] * sx + P[ip, 2, 1] * sy + P[ip, 2, 2] * sz + P[ip, 2, 3])


@njit(inline="always", **_JIT)
def _margin(typ, p0):
    return p0 if (typ == SPHERE or typ == CAPSULE) else 0.0


@njit(**_JIT)
def _closest_triangle(ax, ay, az, bx, by, bz, cx, cy, cz):
    """Closest point to the origin on triangle abc (Ericson, Real-Time Collision Detection
    5.1.5). Returns (x, y, z, mask) with mask bits 1, 2, 4 for the vertices a, b, c kept."""
    abx = bx - ax
    aby = by - ay
    abz = bz - az
    acx = cx - ax
    acy = cy - ay
    acz = cz - az
    d1 = -(abx * ax + aby * ay + abz * az)
    d2 = -(acx * ax + acy * ay + acz * az)
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, 1
    d3 = -(abx * bx + aby * by + abz * bz)
    d4 = -(acx * bx + acy * by + acz * bz)
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz, 2
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, 3
    d5 = -(abx * cx + aby * cy + abz * cz)
    d6 = -(acx * cx + acy * cy + acz * cz)
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz, 4
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, 5
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz), 6
    denom = va + vb + vc
    if not denom > 0.0:  # degenerate (collinear) triangle: fall back to its edges
        best = np.inf
        rx = ry = rz = 0.0
        rm = 0
        for e in range(3):
            if e == 0:
                px, py, pz, qx, qy, qz, m = ax, ay, az, bx, by, bz, 3
            elif e == 1:
                px, py, pz, qx, qy, qz, m = ax, ay, az, cx, cy, cz, 5
            else:
                px, py, pz, qx, qy, qz, m = bx, by, bz, cx, cy, cz, 6
            ex = qx - px
            ey = qy - py
            ez = qz - pz
            ee = ex * ex + ey * ey + ez * ez
            t = 0.0
            if ee > 0.0:
                t = min(1.0, max(0.0, -(px * ex + py * ey + pz * ez) / ee))
            x = px + t * ex
            y = py + t * ey
            z = pz + t * ez
            dd = x * x + y * y + z * z
            if dd < best:
                best = dd
                rx, ry, rz, rm = x, y, z, m
        return rx, ry, rz, rm
    denom = 1.0 / denom
    v = vb * denom
    w = vc * denom
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, 7


@njit(**_JIT)
def _gjk(ta, a0, a1, a2, Pa, ia, tb, b0, b1, b2, Pb, ib, hit, prune, simplex):
    """GJK distance between the cores of shapes A and B.

    Returns (d, status): status 0 = converged, d is the core distance (to GJK_TOLERANCE);
    1 = the cores overlap (d = 0); 2 = stopped early because d <= hit (d is an upper bound
    <= hit); 3 = stopped early because d > prune (d is a lower bound > prune).
    simplex: an (8, 3) scratch array (rows 0..3 used).
    """
    vx = Pa[ia, 0, 3] - Pb[ib, 0, 3]
    vy = Pa[ia, 1, 3] - Pb[ib, 1, 3]
    vz = Pa[ia, 2, 3] - Pb[ib, 2, 3]
    if vx == 0.0 and vy == 0.0 and vz == 0.0:
        return 0.0, 1  # the frames' origins lie in the cores: they share a point
    n = 0
    for _ in range(GJK_MAX_ITERATIONS):
        sax, say, saz = _support(ta, a0, a1, a2, Pa, ia, -vx, -vy, -vz)
        sbx, sby, sbz = _support(tb, b0, b1, b2, Pb, ib, vx, vy, vz)
        wx = sax - sbx
        wy = say - sby
        wz = saz - sbz
        vv = vx * vx + vy * vy + vz * vz
        vw = vx * wx + vy * wy + vz * wz
        nv = math.sqrt(vv)
        # v is a point of A - B: |v| is an upper bound of the distance, vw / |v| a lower one.
        if vw > prune * nv:
            return vw / nv, 3
        if nv - vw / nv <= GJK_TOLERANCE or vv - vw <= 1e-14 * vv:
            return nv, 0
        if n > 0:
            dup = False
            for i in range(n):
                if simplex[i, 0] == wx and simplex[i, 1] == wy and simplex[i, 2] == wz:
                    dup = True
            if dup:
                return nv, 0
        simplex[n, 0] = wx
        simplex[n, 1] = wy
        simplex[n, 2] = wz
        n += 1
        # Closest point of the simplex to the origin; keep the smallest sub-simplex holding it.
        if n == 1:
            vx, vy, vz = wx, wy, wz
        elif n == 2:
            ax, ay, az = simplex[0, 0], simplex[0, 1], simplex[0, 2]
            ex = wx - ax
            ey = wy - ay
            ez = wz - az
            ee = ex * ex + ey * ey + ez * ez
            t = -(ax * ex + ay * ey + az * ez) / ee if ee > 0.0 else 0.0
            if t <= 0.0:
                n = 1
                vx, vy, vz = ax, ay, az
            elif t >= 1.0:
                n = 1
                simplex[0, 0], simplex[0, 1], simplex[0, 2] = wx, wy, wz
                vx, vy, vz = wx, wy, wz
            else:
                vx, vy, vz = ax + t * ex, ay + t * ey, az + t * ez
        elif n == 3:
            x, y, z, m = _closest_triangle(simplex[0, 0], simplex[0, 1], simplex[0, 2],
                                           simplex[1, 0], simplex[1, 1], simplex[1, 2],
                                           wx, wy, wz)
            vx, vy, vz = x, y, z
            n = _keep(simplex, 3, m)
        else:
            # Tetrahedron: the origin is inside unless it is beyond one of the faces.
            best = np.inf
            bm = 0
            inside = True
            bx_ = by_ = bz_ = 0.0
            for f in range(4):
                # face f omits vertex f
                i0 = 1 if f == 0 else 0
                i1 = 2 if f <= 1 else 1
                i2 = 3 if f <= 2 else 2
                px, py, pz = simplex[i0, 0], simplex[i0, 1], simplex[i0, 2]
                qx, qy, qz = simplex[i1, 0], simplex[i1, 1], simplex[i1, 2]
                rx, ry, rz = simplex[i2, 0], simplex[i2, 1], simplex[i2, 2]
                ux, uy, uz = qx - px, qy - py, qz - pz
                wx2, wy2, wz2 = rx - px, ry - py, rz - pz
                nx = uy * wz2 - uz * wy2
                ny = uz * wx2 - ux * wz2
                nz = ux * wy2 - uy * wx2
                s_origin = -(nx * px + ny * py + nz * pz)
                s_vertex = (nx * (simplex[f, 0] - px) + ny * (simplex[f, 1] - py)
                            + nz * (simplex[f, 2] - pz))
                outside = s_origin * s_vertex < 0.0 or abs(s_vertex) <= 1e-30
                if outside:
                    inside = False
                    x, y, z, m = _closest_triangle(px, py, pz, qx, qy, qz, rx, ry, rz)
                    dd = x * x + y * y + z * z
                    if dd < best:
                        best = dd
                        bx_, by_, bz_ = x, y, z
                        # map the face's vertex bits back to simplex indices
                        bm = 0
                        if m & 1:
                            bm |= 1 << i0
                        if m & 2:
                            bm |= 1 << i1
                        if m & 4:
                            bm |= 1 << i2
            if inside:
                return 0.0, 1
            vx, vy, vz = bx_, by_, bz_
            n = _keep(simplex, 4, bm)
        dd = vx * vx + vy * vy + vz * vz
        if dd <= 1e-24:
            return 0.0, 1
        if hit >= 0.0 and dd <= hit * hit:
            return math.sqrt(dd), 2
    return math.sqrt(vx * vx + vy * vy + vz * vz), 0


@njit(inline="always", **_JIT)
def _keep(simplex, n, mask):
    """Compact the simplex to the vertices whose bits are set in mask; returns the count."""
    k = 0
    for i in range(n):
        if mask & (1 << i):
            if k != i:
                simplex[k, 0] = simplex[i, 0]
                simplex[k, 1] = simplex[i, 1]
                simplex[k, 2] = simplex[i, 2]
            k += 1
    return k


@njit(inline="always", **_JIT)
def _point_segment(px, py, pz, P, ip, hl):
    """Distance of a point to the segment of half-length hl along P's local z."""
    dx = px - P[ip, 0, 3]
    dy = py - P[ip, 1, 3]
    dz = pz - P[ip, 2, 3]
    t = dx * P[ip, 0, 2] + dy * P[ip, 1, 2] + dz * P[ip, 2, 2]
    t = min(hl, max(-hl, t))
    ex = dx - t * P[ip, 0, 2]
    ey = dy - t * P[ip, 1, 2]
    ez = dz - t * P[ip, 2, 2]
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@njit(**_JIT)
def _segment_segment(Pa, ia, ha, Pb, ib, hb):
    """Distance between the axis segments of two capsules (Ericson 5.1.9)."""
    d1x, d1y, d1z = 2 * ha * Pa[ia, 0, 2], 2 * ha * Pa[ia, 1, 2], 2 * ha * Pa[ia, 2, 2]
    d2x, d2y, d2z = 2 * hb * Pb[ib, 0, 2], 2 * hb * Pb[ib, 1, 2], 2 * hb * Pb[ib, 2, 2]
    p1x, p1y, p1z = Pa[ia, 0, 3] - 0.5 * d1x, Pa[ia, 1, 3] - 0.5 * d1y, Pa[ia, 2, 3] - 0.5 * d1z
    p2x, p2y, p2z = Pb[ib, 0, 3] - 0.5 * d2x, Pb[ib, 1, 3] - 0.5 * d2y, Pb[ib, 2, 3] - 0.5 * d2z
    rx, ry, rz = p1x - p2x, p1y - p2y, p1z - p2z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-30
    if a <= eps and e <= eps:
        s = 0.0
        t = 0.0
    elif a <= eps:
        s = 0.0
        t = min(1.0, max(0.0, f / e))
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= eps:
            t = 0.0
            s = min(1.0, max(0.0, -c / a))
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denom = a * e - b * b
            s = min(1.0, max(0.0, (b * f - c * e) / denom)) if denom > 1e-20 * a * e else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(1.0, max(0.0, -c / a))
            elif t > 1.0:
                t = 1.0
                s = min(1.0, max(0.0, (b - c) / a))
    cx = p1x + d1x * s - (p2x + d2x * t)
    cy = p1y + d1y * s - (p2y + d2y * t)
    cz = p1z + d1z * s - (p2z + d2z * t)
    return math.sqrt(cx * cx + cy * cy + cz * cz)


@njit(inline="always", **_JIT)
def _point_box(px, py, pz, P, ip, h0, h1, h2):
    """Distance of a world point to a box (0 inside)."""
    dx = px - P[ip, 0, 3]
    dy = py - P[ip, 1, 3]
    dz = pz - P[ip, 2, 3]
    lx = abs(dx * P[ip, 0, 0] + dy * P[ip, 1, 0] + dz * P[ip, 2, 0]) - h0
    ly = abs(dx * P[ip, 0, 1] + dy * P[ip, 1, 1] + dz * P[ip, 2, 1]) - h1
    lz = abs(dx * P[ip, 0, 2] + dy * P[ip, 1, 2] + dz * P[ip, 2, 2]) - h2
    lx = max(lx, 0.0)
    ly = max(ly, 0.0)
    lz = max(lz, 0.0)
    return math.sqrt(lx * lx + ly * ly + lz * lz)


@njit(**_JIT)
def _obb_separated(Pa, ia, ha0, ha1, ha2, Pb, ib, hb0, hb1, hb2, scratch):
    """Separating-axis test of two oriented boxes (the boxes' frames Pa[ia], Pb[ib]).
    True only where the boxes are certainly apart (15 axes, a small epsilon for parallel
    edges). scratch: (8, 3) work array (rows 4..6 and 7 used)."""
    eps = 1e-9
    R = scratch[4:7]
    t = scratch[7]
    dx = Pb[ib, 0, 3] - Pa[ia, 0, 3]
    dy = Pb[ib, 1, 3] - Pa[ia, 1, 3]
    dz = Pb[ib, 2, 3] - Pa[ia, 2, 3]
    for i in range(3):
        t[i] = Pa[ia, 0, i] * dx + Pa[ia, 1, i] * dy + Pa[ia, 2, i] * dz
        for j in range(3):
            R[i, j] = Pa[ia, 0, i] * Pb[ib, 0, j] + Pa[ia, 1, i] * Pb[ib, 1, j] + Pa[ia, 2, i] * Pb[ib, 2, j]
    ha = (ha0, ha1, ha2)
    hb = (hb0, hb1, hb2)
    for i in range(3):
        if abs(t[i]) > (ha[i] + hb[0] * (abs(R[i, 0]) + eps) + hb[1] * (abs(R[i, 1]) + eps)
                        + hb[2] * (abs(R[i, 2]) + eps)):
            return True
    for j in range(3):
        tb = t[0] * R[0, j] + t[1] * R[1, j] + t[2] * R[2, j]
        if abs(tb) > ha[0] * (abs(R[0, j]) + eps) + ha[1] * (abs(R[1, j]) + eps) + ha[2] * (abs(R[2, j]) + eps) + hb[j]:
            return True
    for i in range(3):
        i1 = (i + 1) % 3
        i2 = (i + 2) % 3
        for j in range(3):
            j1 = (j + 1) % 3
            j2 = (j + 2) % 3
            proj = abs(t[i2] * R[i1, j] - t[i1] * R[i2, j])
            ra = ha[i1] * (abs(R[i2, j]) + eps) + ha[i2] * (abs(R[i1, j]) + eps)
            rb = hb[j1] * (abs(R[i, j2]) + eps) + hb[j2] * (abs(R[i, j1]) + eps)
            if proj > ra + rb:
                return True
    return False


# ====================================================================== pair queries
@njit(**_JIT)
def _core_distance(ta, a0, a1, a2, Pa, ia, tb, b0, b1, b2, Pb, ib, hit, prune, simplex):
    """(core distance, status) as `_gjk`, with closed forms where they exist."""
    if ta == SPHERE and tb == SPHERE:
        dx = Pa[ia, 0, 3] - Pb[ib, 0, 3]
        dy = Pa[ia, 1, 3] - Pb[ib, 1, 3]
        dz = Pa[ia, 2, 3] - Pb[ib, 2, 3]
        return math.sqrt(dx * dx + dy * dy + dz * dz), 0
    if ta == SPHERE and tb == CAPSULE:
        return _point_segment(Pa[ia, 0, 3], Pa[ia, 1, 3], Pa[ia, 2, 3], Pb, ib, b1), 0
    if ta == CAPSULE and tb == SPHERE:
        return _point_segment(Pb[ib, 0, 3], Pb[ib, 1, 3], Pb[ib, 2, 3], Pa, ia, a1), 0
    if ta == CAPSULE and tb == CAPSULE:
        return _segment_segment(Pa, ia, a1, Pb, ib, b1), 0
    if ta == SPHERE and tb == BOX:
        return _point_box(Pa[ia, 0, 3], Pa[ia, 1, 3], Pa[ia, 2, 3], Pb, ib, b0, b1, b2), 0
    if ta == BOX and tb == SPHERE:
        return _point_box(Pb[ib, 0, 3], Pb[ib, 1, 3], Pb[ib, 2, 3], Pa, ia, a0, a1, a2), 0
    return _gjk(ta, a0, a1, a2, Pa, ia, tb, b0, b1, b2, Pb, ib, hit, prune, simplex)


@njit(**_JIT)
def _half(typ, p0, p1, p2):
    """Half extents of the box that holds a shape, in its frame."""
    if typ == BOX:
        return p0, p1, p2
    if typ == CYLINDER:
        return p0, p0, p1
    if typ == SPHERE:
        return p0, p0, p0
    return p0, p0, p1 + p0  # capsule


@njit(**_JIT)
def _pair_collide(ta, a0, a1, a2, Pa, ia, ra, tb, b0, b1, b2, Pb, ib, rb, margin, simplex):
    """True when shapes A and B are closer than margin (>= 0): touching counts.
    ra, rb: bounding-sphere radii about the frames' origins."""
    dx = Pa[ia, 0, 3] - Pb[ib, 0, 3]
    dy = Pa[ia, 1, 3] - Pb[ib, 1, 3]
    dz = Pa[ia, 2, 3] - Pb[ib, 2, 3]
    reach = ra + rb + margin
    if dx * dx + dy * dy + dz * dz > reach * reach:
        return False
    ha0, ha1, ha2 = _half(ta, a0, a1, a2)
    hb0, hb1, hb2 = _half(tb, b0, b1, b2)
    if _obb_separated(Pa, ia, ha0 + margin, ha1 + margin, ha2 + margin, Pb, ib, hb0, hb1, hb2, simplex):
        return False
    if ta == BOX and tb == BOX and margin == 0.0:
        return True  # the separating-axis test is exact for two boxes
    ma = _margin(ta, a0)
    mb = _margin(tb, b0)
    thr = margin + ma + mb
    # Cylinders between their inscribed and circumscribed capsules.
    if (ta == CYLINDER or ta == CAPSULE or ta == SPHERE) and (tb == CYLINDER or tb == CAPSULE or tb == SPHERE) \
            and (ta == CYLINDER or tb == CYLINDER):
        oa = a1 if ta != SPHERE else 0.0
        ob = b1 if tb != SPHERE else 0.0
        d_out = _capsule_like(ta, Pa, ia, oa, tb, Pb, ib, ob)
        if d_out - a0 - b0 > margin:
            return False  # circumscribed capsules (or the sphere) are apart
        # The inscribed capsule of a cylinder (radius r, half-length h): radius min(r, h),
        # half-length h - min(r, h).
        ria = min(a0, a1) if ta == CYLINDER else a0
        rib = min(b0, b1) if tb == CYLINDER else b0
        ina = a1 - ria if ta == CYLINDER else oa
        inb = b1 - rib if tb == CYLINDER else ob
        d_in = _capsule_like(ta, Pa, ia, ina, tb, Pb, ib, inb)
        if d_in - ria - rib <= margin:
            return True  # inscribed capsules touch
    d, status = _core_distance(ta, a0, a1, a2, Pa, ia, tb, b0, b1, b2, Pb, ib, thr, thr, simplex)
    if status == 1 or status == 2:
        return True
    if status == 3:
        return False
    return d <= thr


@njit(inline="always", **_JIT)
def _capsule_like(ta, Pa, ia, ha, tb, Pb, ib, hb):
    """Distance of the axis segments (half-lengths ha, hb; 0 for a sphere's point)."""
    if ha == 0.0 and hb == 0.0:
        dx = Pa[ia, 0, 3] - Pb[ib, 0, 3]
        dy = Pa[ia, 1, 3] - Pb[ib, 1, 3]
        dz = Pa[ia, 2, 3] - Pb[ib, 2, 3]
        return math.sqrt(dx * dx + dy * dy + dz * dz)
    if ha == 0.0:
        return _point_segment(Pa[ia, 0, 3], Pa[ia, 1, 3], Pa[ia, 2, 3], Pb, ib, hb)
    if hb == 0.0:
        return _point_segment(Pb[ib, 0, 3], Pb[ib, 1, 3], Pb[ib, 2, 3], Pa, ia, ha)
    return _segment_segment(Pa, ia, ha, Pb, ib, hb)


@njit(**_JIT)
def _pair_distance(ta, a0, a1, a2, Pa, ia, tb, b0, b1, b2, Pb, ib, prune, simplex):
    """(distance, exact): the signed distance of A and B; exact False when GJK stopped
    because the distance is certainly above prune (then it is a lower bound)."""
    ma = _margin(ta, a0)
    mb = _margin(tb, b0)
    d, status = _core_distance(ta, a0, a1, a2, Pa, ia, tb, b0, b1, b2, Pb, ib, -1.0, prune + ma + mb, simplex)
    return d - ma - mb, status != 3


def pair_distance(ta, pa, Pa, tb, pb, Pb) -> float:
    """Signed distance of two shapes (type codes, params (3,), 4x4 poses): > 0 apart."""
    return _pair_distance_k(int(ta), np.asarray(pa, float), np.ascontiguousarray(Pa, float).reshape(1, 4, 4), 0,
                            int(tb), np.asarray(pb, float), np.ascontiguousarray(Pb, float).reshape(1, 4, 4), 0)


def pair_collide(ta, pa, Pa, tb, pb, Pb, margin=0.0) -> bool:
    """True when two shapes (as `pair_distance`) are closer than margin (touching counts)."""
    return _pair_collide_k(int(ta), np.asarray(pa, float), np.ascontiguousarray(Pa, float).reshape(1, 4, 4), 0,
                           int(tb), np.asarray(pb, float), np.ascontiguousarray(Pb, float).reshape(1, 4, 4), 0,
                           float(margin))


@njit(**_JIT)
def _pair_distance_k(ta, pa, Pa, ia, tb, pb, Pb, ib):
    simplex = np.empty((8, 3))
    d, _ = _pair_distance(ta, pa[0], pa[1], pa[2], Pa, ia, tb, pb[0], pb[1], pb[2], Pb, ib, np.inf, simplex)
    return d


@njit(**_JIT)
def _pair_collide_k(ta, pa, Pa, ia, tb, pb, Pb, ib, margin):
    simplex = np.empty((8, 3))
    ha0, ha1, ha2 = _half(ta, pa[0], pa[1], pa[2])
    hb0, hb1, hb2 = _half(tb, pb[0], pb[1], pb[2])
    ra = math.sqrt(ha0 * ha0 + ha1 * ha1 + ha2 * ha2)
    rb = math.sqrt(hb0 * hb0 + hb1 * hb1 + hb2 * hb2)
    return _pair_collide(ta, pa[0], pa[1], pa[2], Pa, ia, ra, tb, pb[0], pb[1], pb[2], Pb, ib, rb, margin, simplex)


# ====================================================================== the checker's kernels
# Geometry arrays (robot G primitives, obstacles O): type (int), params (., 3), radius (.,)
# of the bounding sphere about the primitive's centre; robot poses come posed per
# configuration (N, G, 4, 4), obstacle poses are (O, 4, 4). Meshes (type MESH) are skipped
# here: the checker sends their pairs to fcl.

@njit(**_JIT)
def _collides_one(gp, gtype, gpar, grad, otype, opar, opose, orad, omargin, env_geoms,
                  pairs, pair_on, simplex):
    for g in range(gp.shape[0]):
        tg = gtype[g]
        if tg == MESH or not env_geoms[g]:
            continue
        cx = gp[g, 0, 3]
        cy = gp[g, 1, 3]
        cz = gp[g, 2, 3]
        for o in range(otype.shape[0]):
            to = otype[o]
            if to == MESH or omargin[o] < 0.0:
                continue
            dx = cx - opose[o, 0, 3]
            dy = cy - opose[o, 1, 3]
            dz = cz - opose[o, 2, 3]
            reach = grad[g] + orad[o] + omargin[o]
            if dx * dx + dy * dy + dz * dz > reach * reach:
                continue
            if _pair_collide(tg, gpar[g, 0], gpar[g, 1], gpar[g, 2], gp, g, grad[g],
                             to, opar[o, 0], opar[o, 1], opar[o, 2], opose, o, orad[o],
                             omargin[o], simplex):
                return True
    for p in range(pairs.shape[0]):
        if not pair_on[p]:
            continue
        a = pairs[p, 0]
        b = pairs[p, 1]
        ta = gtype[a]
        tb = gtype[b]
        if ta == MESH or tb == MESH:
            continue
        dx = gp[a, 0, 3] - gp[b, 0, 3]
        dy = gp[a, 1, 3] - gp[b, 1, 3]
        dz = gp[a, 2, 3] - gp[b, 2, 3]
        reach = grad[a] + grad[b]
        if dx * dx + dy * dy + dz * dz > reach * reach:
            continue
        if _pair_collide(ta, gpar[a, 0], gpar[a, 1], gpar[a, 2], gp, a, grad[a],
                         tb, gpar[b, 0], gpar[b, 1], gpar[b, 2], gp, b, grad[b], 0.0, simplex):
            return True
    return False


@njit(**_JIT)
def in_collision_batch(q, base, root, fi, ff, n_links, glink, gorigin,
                       gtype, gpar, grad, otype, opar, opose, orad, omargin, env_geoms,
                       pairs, pair_on, out):
    """out (N,) bool <- some primitive pair of configuration n collides.

    omargin (O,): per obstacle the margin (padding) within which it counts as a collision,
    negative to skip the obstacle; env_geoms (G,) bool: robot primitives tested against
    obstacles (all False to skip the environment); pair_on (P,): self pairs tested."""
    links = np.empty((n_links, 4, 4))
    gp = np.empty((glink.shape[0], 4, 4))
    simplex = np.empty((8, 3))
    sc = np.empty((2, fi.shape[0]))
    for n in range(q.shape[0]):
        _fk_one(q, n, base, root, fi, ff, links, 0, sc, False)
        _pose_geoms_one(links, glink, gorigin, gp)
        out[n] = _collides_one(gp, gtype, gpar, grad, otype, opar, opose, orad, omargin,
                               env_geoms, pairs, pair_on, simplex)


@njit(**_JIT)
def in_collision_posed(gps, gtype, gpar, grad, otype, opar, opose, orad, omargin, env_geoms,
                       pairs, pair_on, out):
    """As `in_collision_batch` for primitives already posed: gps (N, G, 4, 4)."""
    simplex = np.empty((8, 3))
    for n in range(gps.shape[0]):
        out[n] = _collides_one(gps[n], gtype, gpar, grad, otype, opar, opose, orad, omargin,
                               env_geoms, pairs, pair_on, simplex)


@njit(**_JIT)
def colliding_pair_mask(gp, gtype, gpar, grad, otype, opar, opose, orad, omargin, env_geoms,
                        pairs, pair_on, env_out, self_out):
    """One configuration (gp: (G, 4, 4)): env_out (G, O) and self_out (P,) <- which pairs
    collide (mesh pairs left False)."""
    simplex = np.empty((8, 3))
    for g in range(gp.shape[0]):
        if gtype[g] == MESH or not env_geoms[g]:
            continue
        for o in range(otype.shape[0]):
            if otype[o] == MESH or omargin[o] < 0.0:
                continue
            env_out[g, o] = _pair_collide(gtype[g], gpar[g, 0], gpar[g, 1], gpar[g, 2], gp, g, grad[g],
                                          otype[o], opar[o, 0], opar[o, 1], opar[o, 2], opose, o,
                                          orad[o], omargin[o], simplex)
    for p in range(pairs.shape[0]):
        a = pairs[p, 0]
        b = pairs[p, 1]
        if not pair_on[p] or gtype[a] == MESH or gtype[b] == MESH:
            continue
        self_out[p] = _pair_collide(gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], gp, a, grad[a],
                                    gtype[b], gpar[b, 0], gpar[b, 1], gpar[b, 2], gp, b, grad[b],
                                    0.0, simplex)


@njit(inline="always", **_JIT)
def _point_box_at(px, py, pz, poses, i, h0, h1, h2):
    """`_point_box` against the box of poses[i] (no array view: views cost a refcount)."""
    dx = px - poses[i, 0, 3]
    dy = py - poses[i, 1, 3]
    dz = pz - poses[i, 2, 3]
    lx = max(abs(dx * poses[i, 0, 0] + dy * poses[i, 1, 0] + dz * poses[i, 2, 0]) - h0, 0.0)
    ly = max(abs(dx * poses[i, 0, 1] + dy * poses[i, 1, 1] + dz * poses[i, 2, 1]) - h1, 0.0)
    lz = max(abs(dx * poses[i, 0, 2] + dy * poses[i, 1, 2] + dz * poses[i, 2, 2]) - h2, 0.0)
    return math.sqrt(lx * lx + ly * ly + lz * lz)


@njit(inline="always", **_JIT)
def _lower_bound(A, i, ta, a0, a1, a2, ra, B, j, tb, b0, b1, b2, rb):
    """A cheap lower bound of the distance of primitives A[i] and B[j]: their bounding
    spheres, and each one's bounding sphere against the other's box."""
    ax = A[i, 0, 3]
    ay = A[i, 1, 3]
    az = A[i, 2, 3]
    bx = B[j, 0, 3]
    by = B[j, 1, 3]
    bz = B[j, 2, 3]
    dx = ax - bx
    dy = ay - by
    dz = az - bz
    lb = math.sqrt(dx * dx + dy * dy + dz * dz) - ra - rb
    hb0, hb1, hb2 = _half(tb, b0, b1, b2)
    lb = max(lb, _point_box_at(ax, ay, az, B, j, hb0, hb1, hb2) - ra)
    ha0, ha1, ha2 = _half(ta, a0, a1, a2)
    lb = max(lb, _point_box_at(bx, by, bz, A, i, ha0, ha1, ha2) - rb)
    return lb


@njit(**_JIT)
def _distances_one(gp, gtype, gpar, grad, otype, opar, opose, orad, env_on, env_geoms,
                   pairs, pair_on, lbs, idx, simplex, best0=np.inf, ordered=True):
    """Branch and bound over the active pairs of one configuration: exact distances in
    increasing order of the pairs' lower bounds until a bound reaches the best found.

    Returns (distance, kind, a, b): the minimum signed distance, kind 0 (robot primitive a
    against obstacle b), 1 (self pair a, b) or -1 (no pair, or none below best0: pairs whose
    bound reaches best0 are never computed). ordered=False skips sorting the bounds (for a
    tight best0, when few pairs are below it, the sort costs more than it saves)."""
    G = gp.shape[0]
    O = otype.shape[0]  # noqa: E741 (the obstacle count, as in the comments above)
    P = pairs.shape[0]
    m = 0
    for g in range(G):
        if gtype[g] == MESH or not env_geoms[g]:
            continue
        for o in range(O):
            if otype[o] == MESH or not env_on[o]:
                continue
            lbs[m] = _lower_bound(gp, g, gtype[g], gpar[g, 0], gpar[g, 1], gpar[g, 2], grad[g],
                                  opose, o, otype[o], opar[o, 0], opar[o, 1], opar[o, 2], orad[o])
            idx[m] = g * O + o
            m += 1
    for p in range(P):
        a = pairs[p, 0]
        b = pairs[p, 1]
        if not pair_on[p] or gtype[a] == MESH or gtype[b] == MESH:
            continue
        lbs[m] = _lower_bound(gp, a, gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], grad[a],
                              gp, b, gtype[b], gpar[b, 0], gpar[b, 1], gpar[b, 2], grad[b])
        idx[m] = G * O + p
        m += 1
    best = best0
    kind = -1
    ba = -1
    bb = -1
    if m == 0:
        return best, kind, ba, bb
    order = np.argsort(lbs[:m]) if ordered else np.arange(m)
    for k in range(m):
        i = order[k]
        if lbs[i] >= best:
            if ordered:
                break
            continue
        code = idx[i]
        if code < G * O:
            a = code // O
            o = code % O
            d, exact = _pair_distance(gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], gp, a,
                                      otype[o], opar[o, 0], opar[o, 1], opar[o, 2], opose, o,
                                      best, simplex)
            if exact and d < best:
                best, kind, ba, bb = d, 0, a, o
        else:
            p = code - G * O
            a = pairs[p, 0]
            b = pairs[p, 1]
            d, exact = _pair_distance(gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], gp, a,
                                      gtype[b], gpar[b, 0], gpar[b, 1], gpar[b, 2], gp, b,
                                      best, simplex)
            if exact and d < best:
                best, kind, ba, bb = d, 1, a, b
    return best, kind, ba, bb


@njit(**_JIT)
def min_distance_batch(gps, gtype, gpar, grad, otype, opar, opose, orad, env_on, env_geoms,
                       pairs, pair_on, dist, kind, ia, ib):
    """Per configuration of gps (N, G, 4, 4): the minimum signed distance over the active
    pairs (dist), and which pair (kind 0: primitive ia vs obstacle ib; 1: primitives ia, ib;
    -1: none, dist = inf)."""
    G = gps.shape[1]
    cap = G * otype.shape[0] + pairs.shape[0] + 1
    lbs = np.empty(cap)
    idx = np.empty(cap, np.int64)
    simplex = np.empty((8, 3))
    for n in range(gps.shape[0]):
        d, k, a, b = _distances_one(gps[n], gtype, gpar, grad, otype, opar, opose, orad, env_on,
                                    env_geoms, pairs, pair_on, lbs, idx, simplex)
        dist[n] = d
        kind[n] = k
        ia[n] = a
        ib[n] = b


@njit(**_JIT)
def min_distance_over(gps, gtype, gpar, grad, otype, opar, opose, orad, env_on, env_geoms,
                      pairs, pair_on, out_i):
    """The minimum of `min_distance_batch` over all N configurations of gps, the running
    minimum bounding every configuration's search (most pairs of most configurations are never
    computed). Returns the distance (inf: none); out_i (4,) <- kind, ia, ib and the first
    configuration where it occurs (-1s when none)."""
    G = gps.shape[1]
    cap = G * otype.shape[0] + pairs.shape[0] + 1
    lbs = np.empty(cap)
    idx = np.empty(cap, np.int64)
    simplex = np.empty((8, 3))
    best = np.inf
    for k in range(4):
        out_i[k] = -1
    for n in range(gps.shape[0]):
        d, k, a, b = _distances_one(gps[n], gtype, gpar, grad, otype, opar, opose, orad, env_on,
                                    env_geoms, pairs, pair_on, lbs, idx, simplex, best, n == 0)
        if k >= 0 and d < best:
            best = d
            out_i[0] = k
            out_i[1] = a
            out_i[2] = b
            out_i[3] = n
    return best


@njit(**_JIT)
def env_clearance_batch(gps, gtype, gpar, grad, otype, opar, opose, orad, pad, cutoff, out, nearest):
    """Per configuration n and robot primitive g: out[n, g] <- the minimum over obstacles o
    with a finite pad[g, o] of max(distance, 0) - pad[g, o]; exact where it is below
    cutoff[n, g], elsewhere a lower bound >= cutoff[n, g] (so a question "is it at least c?"
    pays exact distances only near c). nearest[n, g]: the obstacle of that minimum (-1: none;
    inf in out). Mesh primitives and obstacles are skipped (the checker adds them)."""
    G = gps.shape[1]
    O = otype.shape[0]  # noqa: E741
    lbs = np.empty(O + 1)
    ids = np.empty(O + 1, np.int64)
    simplex = np.empty((8, 3))
    for n in range(gps.shape[0]):
        for g in range(G):
            out[n, g] = np.inf
            nearest[n, g] = -1
            if gtype[g] == MESH:
                continue
            m = 0
            for o in range(O):
                if otype[o] == MESH or not (pad[g, o] < np.inf):
                    continue
                lb = _lower_bound(gps[n], g, gtype[g], gpar[g, 0], gpar[g, 1], gpar[g, 2], grad[g],
                                  opose, o, otype[o], opar[o, 0], opar[o, 1], opar[o, 2], orad[o])
                lbs[m] = max(lb, 0.0) - pad[g, o]
                ids[m] = o
                m += 1
            best = np.inf
            best_o = -1
            cut = cutoff[n, g]
            for _ in range(m):
                k = 0
                for i in range(1, m):
                    if lbs[i] < lbs[k]:
                        k = i
                lb = lbs[k]
                if lb == np.inf:
                    break
                o = ids[k]
                bound = min(best, cut)
                if lb >= bound:
                    if lb < best:  # a lower bound >= cutoff is the answer
                        best = lb
                        best_o = o
                    break
                lbs[k] = np.inf
                d, exact = _pair_distance(gtype[g], gpar[g, 0], gpar[g, 1], gpar[g, 2], gps[n], g,
                                          otype[o], opar[o, 0], opar[o, 1], opar[o, 2], opose, o,
                                          bound + pad[g, o], simplex)
                val = max(d, 0.0) - pad[g, o]
                if val < best:  # exact, or a lower bound above min(best, cut): see the docstring
                    best = val
                    best_o = o
            out[n, g] = best
            nearest[n, g] = best_o


@njit(**_JIT)
def self_distance_batch(gps, gtype, gpar, grad, pairs, cutoff, out):
    """out[n, p] <- max(distance, 0) of the primitives pairs[p] at configuration n, exact
    where below cutoff[n, p], elsewhere a lower bound >= cutoff[n, p] (meshes: skipped)."""
    simplex = np.empty((8, 3))
    for n in range(gps.shape[0]):
        gp = gps[n]
        for p in range(pairs.shape[0]):
            a = pairs[p, 0]
            b = pairs[p, 1]
            if gtype[a] == MESH or gtype[b] == MESH:
                out[n, p] = np.inf
                continue
            lb = max(_lower_bound(gp, a, gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], grad[a],
                                  gp, b, gtype[b], gpar[b, 0], gpar[b, 1], gpar[b, 2], grad[b]), 0.0)
            if lb >= cutoff[n, p]:
                out[n, p] = lb
                continue
            d, exact = _pair_distance(gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], gp, a,
                                      gtype[b], gpar[b, 0], gpar[b, 1], gpar[b, 2], gp, b,
                                      cutoff[n, p], simplex)
            out[n, p] = max(d, 0.0)


@njit(**_JIT)
def motion_bounds(steps, child, axis, prismatic, chain, length, radius, link_poses, geometry_poses,
                  pair_a, pair_b, shared, world, rel):
    """The per-step motion bounds of `edges.MotionBound.bounds` (its docstring has the
    derivation), compiled: steps (N-1, J) |dtheta_j|; link_poses (N, L, 4, 4) and
    geometry_poses (N, G, 4, 4) of the N configurations; chain (G, K): each primitive's moving
    joints root first, padded with J. world (N-1, G) <- lambda_g; rel (N-1, P) <- lambda_ab of
    the self pairs (pair_a, pair_b), whose chains share their first shared[p] joints (a tree:
    the joints that move one primitive and not the other are the rest of its chain).
    Work per step: O(G K + P), the chain's suffix sums giving each joint's mu."""
    n_pts = link_poses.shape[0]
    J = child.shape[0]
    G = chain.shape[0]
    K = chain.shape[1]
    P = pair_a.shape[0]
    perp = np.zeros((n_pts, G, K))
    for n in range(n_pts):
        for g in range(G):
            gx = geometry_poses[n, g, 0, 3]
            gy = geometry_poses[n, g, 1, 3]
            gz = geometry_poses[n, g, 2, 3]
            for k in range(K):
                j = chain[g, k]
                if j >= J:
                    break
                c = child[j]
                ux = (link_poses[n, c, 0, 0] * axis[j, 0] + link_poses[n, c, 0, 1] * axis[j, 1]
                      + link_poses[n, c, 0, 2] * axis[j, 2])
                uy = (link_poses[n, c, 1, 0] * axis[j, 0] + link_poses[n, c, 1, 1] * axis[j, 1]
                      + link_poses[n, c, 1, 2] * axis[j, 2])
                uz = (link_poses[n, c, 2, 0] * axis[j, 0] + link_poses[n, c, 2, 1] * axis[j, 1]
                      + link_poses[n, c, 2, 2] * axis[j, 2])
                vx = gx - link_poses[n, c, 0, 3]
                vy = gy - link_poses[n, c, 1, 3]
                vz = gz - link_poses[n, c, 2, 3]
                al = vx * ux + vy * uy + vz * uz
                perp[n, g, k] = math.sqrt(max(vx * vx + vy * vy + vz * vz - al * al, 0.0))
    tail = np.zeros((G, K + 1))  # tail[g, k]: the contributions of chain positions >= k
    for n in range(n_pts - 1):
        for g in range(G):
            mu = 0.0  # how far the joints below position k move the box centre
            acc = 0.0
            for k in range(K - 1, -1, -1):
                j = chain[g, k]
                if j >= J:
                    tail[g, k] = 0.0
                    continue
                if prismatic[j]:
                    reach = 1.0
                else:
                    reach = min(length[j, g], 0.5 * (perp[n, g, k] + perp[n + 1, g, k] + mu)) + radius[g]
                acc += steps[n, j] * reach
                tail[g, k] = acc
                mu += steps[n, j] * length[j, g]
            world[n, g] = acc
        for p in range(P):
            rel[n, p] = tail[pair_a[p], shared[p]] + tail[pair_b[p], shared[p]]


@njit(**_JIT)
def step_displacements(gps, radius, out):
    """out (N-1,): per step of N posed geometry sets (N, G, 4, 4), the largest over the
    primitives of |centre displacement| + rotation angle x circumradius (an upper bound of how
    far any point of the primitive's box moved); trace(R0^T R1) gives the angle."""
    for n in range(gps.shape[0] - 1):
        worst = 0.0
        for g in range(gps.shape[1]):
            dx = gps[n + 1, g, 0, 3] - gps[n, g, 0, 3]
            dy = gps[n + 1, g, 1, 3] - gps[n, g, 1, 3]
            dz = gps[n + 1, g, 2, 3] - gps[n, g, 2, 3]
            tr = 0.0
            for i in range(3):
                for j in range(3):
                    tr += gps[n, g, i, j] * gps[n + 1, g, i, j]
            c = min(1.0, max(-1.0, 0.5 * (tr - 1.0)))
            d = math.sqrt(dx * dx + dy * dy + dz * dz) + math.acos(c) * radius[g]
            if d > worst:
                worst = d
        out[n] = worst


def warm_up():
    """Run every kernel the checker and the model use once on tiny inputs, so compilation (or loading it from the disk
    cache) happens here and not in the first plan. Returns the seconds it took."""
    import time

    t0 = time.perf_counter()
    eye = np.eye(4)
    fi = np.array([[0, 1, J_REV_Z, 0, -1], [1, 2, J_REV_GENERAL, 0, -1], [1, 3, J_PRISMATIC, 0, -1],
                   [1, 4, J_FIXED, 0, -1], [1, 5, J_REV_X, 0, -1], [1, 6, J_REV_Y, 0, 0]], np.int64)
    ff = np.zeros((6, 18))
    ff[:, [0, 4, 8]] = 1.0
    ff[:, 12:15] = (0.0, 0.6, 0.8)
    ff[:, 15] = 1.0
    q = np.zeros((1, 1))
    fk_batch(q, eye, 0, fi, ff, np.empty((1, 7, 4, 4)))
    glink = np.array([1, 2, 3, 4], np.int64)
    gorigin = np.tile(eye, (4, 1, 1))
    gtype = np.array([BOX, CYLINDER, SPHERE, CAPSULE], np.int64)
    gpar = np.full((4, 3), 0.1)
    grad = np.full(4, 0.2)
    gps = np.empty((1, 4, 4, 4))
    pose_geometries(q, eye, 0, fi, ff, 7, glink, gorigin, gps)
    links = np.empty((1, 7, 4, 4))
    fk_batch(q, eye, 0, fi, ff, links)
    geometries_from_links(links, glink, gorigin, gps)
    opose = np.tile(eye, (4, 1, 1))
    opose[:, 0, 3] = (0.3, 0.6, 0.9, 1.2)
    omargin = np.zeros(4)
    env_geoms = np.ones(4, np.bool_)
    pairs = np.array([[0, 1], [0, 2], [1, 3]], np.int64)
    pair_on = np.ones(3, np.bool_)
    out = np.empty(1, np.bool_)
    in_collision_batch(q, eye, 0, fi, ff, 7, glink, gorigin, gtype, gpar, grad, gtype, gpar,
                       opose, grad, omargin, env_geoms, pairs, pair_on, out)
    in_collision_posed(gps, gtype, gpar, grad, gtype, gpar, opose, grad, omargin, env_geoms,
                       pairs, pair_on, out)
    colliding_pair_mask(gps[0], gtype, gpar, grad, gtype, gpar, opose, grad, omargin, env_geoms,
                        pairs, pair_on, np.zeros((4, 4), np.bool_), np.zeros(3, np.bool_))
    env_on = np.ones(4, np.bool_)
    min_distance_batch(gps, gtype, gpar, grad, gtype, gpar, opose, grad, env_on, env_geoms,
                       pairs, pair_on, np.empty(1), np.empty(1, np.int64), np.empty(1, np.int64),
                       np.empty(1, np.int64))
    min_distance_over(gps, gtype, gpar, grad, gtype, gpar, opose, grad, env_on, env_geoms,
                      pairs, pair_on, np.empty(4, np.int64))
    env_clearance_batch(gps, gtype, gpar, grad, gtype, gpar, opose, grad, np.zeros((4, 4)), np.full((1, 4), np.inf),
                        np.empty((1, 4)), np.empty((1, 4), np.int64))
    self_distance_batch(gps, gtype, gpar, grad, pairs, np.full((1, 3), np.inf), np.empty((1, 3)))
    step_displacements(gps, grad, np.empty(0))
    motion_bounds(np.zeros((0, 2)), np.array([1, 2], np.int64), np.zeros((2, 3)), np.zeros(2, np.bool_),
                  np.full((4, 2), 2, np.int64), np.zeros((2, 4)), np.zeros(4), links, gps,
                  pairs[:, 0].copy(), pairs[:, 1].copy(), np.zeros(3, np.int64),
                  np.empty((0, 4)), np.empty((0, 3)))
    return time.perf_counter() - t0
