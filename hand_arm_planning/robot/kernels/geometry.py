# SPDX-License-Identifier: BSD-3-Clause
"""Compiled geometry of the convex primitives: support functions, GJK on the shapes' cores,
closed-form point/segment/box closest points, and the separating-axis test of two boxes.

Shapes are described as a *core* and a *margin* (the radius added around the core):
box (core: the box, margin 0), cylinder (the cylinder, 0), sphere (its centre point, r),
capsule (its axis segment, r). The distance of two shapes is the distance of their cores
minus both margins, so sphere and capsule pairs have closed forms and every other pair goes
through GJK on the cores (support functions of boxes, cylinders, points and segments).

Conventions of the pose arrays: (..., 4, 4) homogeneous matrices; a shape's local frame has
its centre at the origin and, for cylinders and capsules, its axis along local z. The
queries built on these (distances, collision tests) are in `queries.py`.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from hand_arm_planning.robot.kernels.jit import JIT_OPTIONS

__all__ = ["BOX", "CYLINDER", "SPHERE", "CAPSULE", "MESH", "TYPE_CODES", "GJK_TOLERANCE", "GJK_MAX_ITERATIONS"]

BOX, CYLINDER, SPHERE, CAPSULE, MESH = 0, 1, 2, 3, 4
TYPE_CODES = {"box": BOX, "cylinder": CYLINDER, "sphere": SPHERE, "capsule": CAPSULE, "mesh": MESH}

GJK_TOLERANCE = 1e-10  # m: GJK stops when its upper and lower distance bounds are this close
GJK_MAX_ITERATIONS = 128


@njit(inline="always", **JIT_OPTIONS)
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


@njit(inline="always", **JIT_OPTIONS)
def _margin(typ, p0):
    return p0 if (typ == SPHERE or typ == CAPSULE) else 0.0


@njit(**JIT_OPTIONS)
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


@njit(**JIT_OPTIONS)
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


@njit(inline="always", **JIT_OPTIONS)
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


@njit(inline="always", **JIT_OPTIONS)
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


@njit(**JIT_OPTIONS)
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


@njit(inline="always", **JIT_OPTIONS)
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


@njit(**JIT_OPTIONS)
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


@njit(**JIT_OPTIONS)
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


@njit(**JIT_OPTIONS)
def _half(typ, p0, p1, p2):
    """Half extents of the box that holds a shape, in its frame."""
    if typ == BOX:
        return p0, p1, p2
    if typ == CYLINDER:
        return p0, p0, p1
    if typ == SPHERE:
        return p0, p0, p0
    return p0, p0, p1 + p0  # capsule


@njit(inline="always", **JIT_OPTIONS)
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


@njit(inline="always", **JIT_OPTIONS)
def _point_box_at(px, py, pz, poses, i, h0, h1, h2):
    """`_point_box` against the box of poses[i] (no array view: views cost a refcount)."""
    dx = px - poses[i, 0, 3]
    dy = py - poses[i, 1, 3]
    dz = pz - poses[i, 2, 3]
    lx = max(abs(dx * poses[i, 0, 0] + dy * poses[i, 1, 0] + dz * poses[i, 2, 0]) - h0, 0.0)
    ly = max(abs(dx * poses[i, 0, 1] + dy * poses[i, 1, 1] + dz * poses[i, 2, 1]) - h1, 0.0)
    lz = max(abs(dx * poses[i, 0, 2] + dy * poses[i, 1, 2] + dz * poses[i, 2, 2]) - h2, 0.0)
    return math.sqrt(lx * lx + ly * ly + lz * lz)
