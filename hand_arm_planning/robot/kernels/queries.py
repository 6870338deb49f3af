# SPDX-License-Identifier: BSD-3-Clause
"""Compiled distance and collision queries: one pair (`pair_distance`, `pair_collide`) and
the checker's batches (`in_collision_batch`/`_posed`, `colliding_pair_mask`,
`min_distance_batch`/`_over`, `env_clearance_batch`, `self_distance_batch`, `margins_kept_batch`).

Distances: `pair_distance` is exact (to 1e-10 m for GJK pairs) when the shapes are apart and
<= 0 when they touch or overlap. A negative value is the depth of the overlap of the margins
(spheres, capsules); overlapping cores give minus the sum of the margins (0 for box and
cylinder pairs): a contact flag with a penetration measure, not a penetration depth.
The shapes, their cores and margins are described in `geometry.py`.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from hand_arm_planning.robot.kernels.fk import _fk_one, _pose_geoms_one
from hand_arm_planning.robot.kernels.geometry import (BOX, CAPSULE, CYLINDER, MESH, SPHERE, _capsule_like,
                                                      _core_distance, _half, _margin, _obb_separated,
                                                      _point_box_at)
from hand_arm_planning.robot.kernels.jit import JIT_OPTIONS
from hand_arm_planning.robot.kernels.motion import _moved_by

__all__ = ["pair_distance", "pair_collide", "in_collision_batch", "in_collision_posed", "colliding_pair_mask",
           "min_distance_batch", "min_distance_over", "env_clearance_batch", "self_distance_batch",
           "margins_kept_batch"]


@njit(**JIT_OPTIONS)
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


@njit(**JIT_OPTIONS)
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


@njit(**JIT_OPTIONS)
def _pair_distance_k(ta, pa, Pa, ia, tb, pb, Pb, ib):
    simplex = np.empty((8, 3))
    d, _ = _pair_distance(ta, pa[0], pa[1], pa[2], Pa, ia, tb, pb[0], pb[1], pb[2], Pb, ib, np.inf, simplex)
    return d


@njit(**JIT_OPTIONS)
def _pair_collide_k(ta, pa, Pa, ia, tb, pb, Pb, ib, margin):
    simplex = np.empty((8, 3))
    ha0, ha1, ha2 = _half(ta, pa[0], pa[1], pa[2])
    hb0, hb1, hb2 = _half(tb, pb[0], pb[1], pb[2])
    ra = math.sqrt(ha0 * ha0 + ha1 * ha1 + ha2 * ha2)
    rb = math.sqrt(hb0 * hb0 + hb1 * hb1 + hb2 * hb2)
    return _pair_collide(ta, pa[0], pa[1], pa[2], Pa, ia, ra, tb, pb[0], pb[1], pb[2], Pb, ib, rb, margin, simplex)


# Geometry arrays (robot G primitives, obstacles O): type (int), params (., 3), radius (.,)
# of the bounding sphere about the primitive's centre; robot poses come posed per
# configuration (N, G, 4, 4), obstacle poses are (O, 4, 4). Meshes (type MESH) are skipped
# here: the checker sends their pairs to fcl.

@njit(**JIT_OPTIONS)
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


@njit(**JIT_OPTIONS)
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


@njit(**JIT_OPTIONS)
def in_collision_posed(gps, gtype, gpar, grad, otype, opar, opose, orad, omargin, env_geoms,
                       pairs, pair_on, out):
    """As `in_collision_batch` for primitives already posed: gps (N, G, 4, 4)."""
    simplex = np.empty((8, 3))
    for n in range(gps.shape[0]):
        out[n] = _collides_one(gps[n], gtype, gpar, grad, otype, opar, opose, orad, omargin,
                               env_geoms, pairs, pair_on, simplex)


@njit(**JIT_OPTIONS)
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


@njit(inline="always", **JIT_OPTIONS)
def _sphere_bound(A, i, ra, B, j, rb):
    """The bounding spheres' lower bound of the distance of primitives A[i] and B[j] (the
    first term of `_lower_bound`, at a third of its cost: enough for a pair far apart)."""
    dx = A[i, 0, 3] - B[j, 0, 3]
    dy = A[i, 1, 3] - B[j, 1, 3]
    dz = A[i, 2, 3] - B[j, 2, 3]
    return math.sqrt(dx * dx + dy * dy + dz * dz) - ra - rb


@njit(inline="always", **JIT_OPTIONS)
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


@njit(**JIT_OPTIONS)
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


@njit(**JIT_OPTIONS)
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


@njit(inline="always", **JIT_OPTIONS)
def _code_bound(code, gp, gtype, gpar, grad, otype, opar, opose, orad, pairs, G, n_obs):
    """`_lower_bound` of an active pair by its code: robot primitive g against obstacle o
    (g * O + o), or self pair p (G * O + p), with O = n_obs."""
    if code < G * n_obs:
        a = code // n_obs
        o = code % n_obs
        return _lower_bound(gp, a, gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], grad[a],
                            opose, o, otype[o], opar[o, 0], opar[o, 1], opar[o, 2], orad[o])
    a = pairs[code - G * n_obs, 0]
    b = pairs[code - G * n_obs, 1]
    return _lower_bound(gp, a, gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], grad[a],
                        gp, b, gtype[b], gpar[b, 0], gpar[b, 1], gpar[b, 2], grad[b])


@njit(inline="always", **JIT_OPTIONS)
def _code_distance(code, gp, gtype, gpar, grad, otype, opar, opose, orad, pairs, G, n_obs, prune, simplex):
    """`_pair_distance` of an active pair by its code (as `_code_bound`): (distance, exact,
    kind 0 / 1, a, b)."""
    if code < G * n_obs:
        a = code // n_obs
        o = code % n_obs
        d, exact = _pair_distance(gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], gp, a,
                                  otype[o], opar[o, 0], opar[o, 1], opar[o, 2], opose, o, prune, simplex)
        return d, exact, 0, a, o
    a = pairs[code - G * n_obs, 0]
    b = pairs[code - G * n_obs, 1]
    d, exact = _pair_distance(gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], gp, a,
                              gtype[b], gpar[b, 0], gpar[b, 1], gpar[b, 2], gp, b, prune, simplex)
    return d, exact, 1, a, b


@njit(**JIT_OPTIONS)
def min_distance_over(gps, gtype, gpar, grad, otype, opar, opose, orad, env_on, env_geoms,
                      pairs, pair_on, out_i):
    """The minimum of `min_distance_batch` over all N configurations of gps, the running
    minimum bounding every configuration's search (most pairs of most configurations are never
    computed). Returns the distance (inf: none); out_i (4,) <- kind, ia, ib and the first
    configuration where it occurs (-1s when none).

    Each pair carries a lower bound from one configuration to the next: its distance there
    (less DISTANCE_TOLERANCE's 1e-9, GJK's accuracy) or its bound, less how far its primitives
    moved between the two (`_moved_by`; obstacles stand still). A pair whose carried bound is
    not below the running minimum is skipped without even its own bound: along a path the
    pairs far from everything are looked at once in many configurations."""
    N = gps.shape[0]
    G = gps.shape[1]
    O = otype.shape[0]  # noqa: E741
    P = pairs.shape[0]
    cap = G * O + P + 1
    lbs = np.empty(cap)
    idx = np.empty(cap, np.int64)
    simplex = np.empty((8, 3))
    for k in range(4):
        out_i[k] = -1
    # The active pairs: robot primitive g against obstacle o (code g * O + o), then self pairs.
    m = 0
    for g in range(G):
        if gtype[g] == MESH or not env_geoms[g]:
            continue
        for o in range(O):
            if otype[o] != MESH and env_on[o]:
                idx[m] = g * O + o
                m += 1
    for p in range(P):
        if pair_on[p] and gtype[pairs[p, 0]] != MESH and gtype[pairs[p, 1]] != MESH:
            idx[m] = G * O + p
            m += 1
    if m == 0 or N == 0:
        return np.inf
    carried = np.empty(m)
    moved = np.zeros(G)
    best = np.inf
    # The last configuration's minimum first, a threshold for the whole pass: a path's minimum
    # is often at its end (the hand at the grasp), and a pair whose bound is above it is never
    # computed. The pass still records the first configuration where the minimum occurs (its
    # value is below the threshold, which is the last configuration's minimum plus 1e-12).
    thresh = np.inf
    if N > 1:
        last = gps[N - 1]
        for k in range(m):
            lbs[k] = _code_bound(idx[k], last, gtype, gpar, grad, otype, opar, opose, orad, pairs, G, O)
        for k in np.argsort(lbs[:m]):
            if lbs[k] >= thresh:
                break
            d, exact, kind, a, b = _code_distance(idx[k], last, gtype, gpar, grad, otype, opar, opose, orad, pairs,
                                                  G, O, thresh, simplex)
            if exact and d + 1e-12 < thresh:
                thresh = d + 1e-12
    # The first configuration: branch and bound in increasing order of the pairs' bounds.
    for k in range(m):
        lbs[k] = _code_bound(idx[k], gps[0], gtype, gpar, grad, otype, opar, opose, orad, pairs, G, O)
        carried[k] = lbs[k]
    order = np.argsort(lbs[:m])
    for n in range(N):
        if n > 0:
            for g in range(G):
                moved[g] = _moved_by(gps, n, g, grad)
            for k in range(m):
                code = idx[k]
                if code < G * O:
                    carried[k] -= moved[code // O]
                else:
                    carried[k] -= moved[pairs[code - G * O, 0]] + moved[pairs[code - G * O, 1]]
        gp = gps[n]
        for kk in range(m):
            k = order[kk] if n == 0 else kk
            bound = min(best, thresh)
            if carried[k] >= bound:
                if n == 0:
                    break  # in increasing order of the bounds: no later pair can be nearer
                continue
            if n > 0:
                carried[k] = max(carried[k], _code_bound(idx[k], gp, gtype, gpar, grad, otype, opar, opose, orad,
                                                         pairs, G, O))
                if carried[k] >= bound:
                    continue
            d, exact, kind, a, b = _code_distance(idx[k], gp, gtype, gpar, grad, otype, opar, opose, orad, pairs,
                                                  G, O, bound, simplex)
            carried[k] = max(carried[k], d - 1e-9 if exact else d)
            if exact and d < best:
                best = d
                out_i[0] = kind
                out_i[1] = a
                out_i[2] = b
                out_i[3] = n
    return best


@njit(**JIT_OPTIONS)
def env_clearance_batch(gps, gtype, gpar, grad, otype, opar, opose, orad, pad, cutoff, known, out, nearest):
    """Per configuration n and robot primitive g: out[n, g] <- the minimum over obstacles o
    with a finite pad[g, o] of max(distance, 0) - pad[g, o]; exact where it is below
    cutoff[n, g], elsewhere a lower bound >= cutoff[n, g] (so a question "is it at least c?"
    pays exact distances only near c). nearest[n, g]: the obstacle of that minimum (-1: none;
    inf in out). known (G, O): max(distance, 0) of the pairs whose distance is the same in every
    configuration (a fixed base's primitives), < 0 for the others. Mesh primitives and
    obstacles are skipped (the checker adds them)."""
    G = gps.shape[1]
    O = otype.shape[0]  # noqa: E741
    lbs = np.empty(O + 1)
    ids = np.empty(O + 1, np.int64)
    exact_lb = np.zeros(O + 1, np.bool_)
    simplex = np.empty((8, 3))
    for n in range(gps.shape[0]):
        gp = gps[n]
        for g in range(G):
            out[n, g] = np.inf
            nearest[n, g] = -1
            if gtype[g] == MESH:
                continue
            cut = cutoff[n, g]
            m = 0
            for o in range(O):
                if otype[o] == MESH or not (pad[g, o] < np.inf):
                    continue
                ids[m] = o
                if known[g, o] >= 0.0:  # the same distance in every configuration, exact
                    lbs[m] = known[g, o] - pad[g, o]
                    exact_lb[m] = True
                    m += 1
                    continue
                # The spheres' bound first: where it reaches the cutoff it is the answer's
                # candidate as it is (only its being >= cutoff matters), else the tighter one.
                lb = _sphere_bound(gp, g, grad[g], opose, o, orad[o])
                if max(lb, 0.0) - pad[g, o] < cut:
                    lb = _lower_bound(gp, g, gtype[g], gpar[g, 0], gpar[g, 1], gpar[g, 2], grad[g],
                                      opose, o, otype[o], opar[o, 0], opar[o, 1], opar[o, 2], orad[o])
                lbs[m] = max(lb, 0.0) - pad[g, o]
                exact_lb[m] = False
                m += 1
            best = np.inf
            best_o = -1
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
                if exact_lb[k]:
                    val = lb
                else:
                    d, exact = _pair_distance(gtype[g], gpar[g, 0], gpar[g, 1], gpar[g, 2], gp, g,
                                              otype[o], opar[o, 0], opar[o, 1], opar[o, 2], opose, o,
                                              bound + pad[g, o], simplex)
                    val = max(d, 0.0) - pad[g, o]
                if val < best:  # exact, or a lower bound above min(best, cut): see the docstring
                    best = val
                    best_o = o
            out[n, g] = best
            nearest[n, g] = best_o


@njit(**JIT_OPTIONS)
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
            cut = cutoff[n, p]
            # The spheres' bound first: most pairs of a hand are that far apart (it is a third of
            # the full bound's cost); the full bound where it does not reach the cutoff.
            lb = _sphere_bound(gp, a, grad[a], gp, b, grad[b])
            if lb >= cut:
                out[n, p] = max(lb, 0.0)
                continue
            lb = max(_lower_bound(gp, a, gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], grad[a],
                                  gp, b, gtype[b], gpar[b, 0], gpar[b, 1], gpar[b, 2], grad[b]), 0.0)
            if lb >= cut:
                out[n, p] = lb
                continue
            d, exact = _pair_distance(gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], gp, a,
                                      gtype[b], gpar[b, 0], gpar[b, 1], gpar[b, 2], gp, b,
                                      cut, simplex)
            out[n, p] = max(d, 0.0)


@njit(**JIT_OPTIONS)
def margins_kept_batch(q, base, root, fi, ff, n_links, glink, gorigin, gtype, gpar, grad, otype, opar, opose, orad,
                       collisions, omargin, env_geoms, pair_on, pad, known, pairs, contact, tol, out):
    """out (N,) bool <- configuration n keeps every margin and no self pair touches: what
    `env_clearance_batch` and `self_distance_batch` with the cutoff `contact` tell, less
    `tol` (the checker's DISTANCE_TOLERANCE), all above 0 (robot/edges.py MotionValidator.points_ok),
    from the configurations q (N, dof) themselves (forward kinematics here) and stopping at a
    configuration's first pair that does not keep its margin; with `collisions`, also nothing
    collides that `in_collision_batch` checks (omargin, env_geoms, pair_on as there), that test
    first. pad (G, O): the margins (+inf: not checked); known (G, O): the fixed base's distances
    (`env_clearance_batch`). Meshes: not handled (the checker asks this only without them)."""
    G = glink.shape[0]
    O = otype.shape[0]  # noqa: E741
    links = np.empty((n_links, 4, 4))
    gp = np.empty((G, 4, 4))
    sc = np.empty((2, fi.shape[0]))
    simplex = np.empty((8, 3))
    for n in range(q.shape[0]):
        _fk_one(q, n, base, root, fi, ff, links, 0, sc, False)
        _pose_geoms_one(links, glink, gorigin, gp)
        if collisions and _collides_one(gp, gtype, gpar, grad, otype, opar, opose, orad, omargin, env_geoms, pairs,
                                        pair_on, simplex):
            out[n] = False
            continue
        out[n] = _margins_kept_one(gp, gtype, gpar, grad, otype, opar, opose, orad, pad, known, pairs, contact, tol,
                                   G, O, simplex)


@njit(**JIT_OPTIONS)
def _margins_kept_one(gp, gtype, gpar, grad, otype, opar, opose, orad, pad, known, pairs, contact, tol, n_geom,
                      n_obs, simplex):
    for g in range(n_geom):
        for o in range(n_obs):
            if not (pad[g, o] < np.inf):
                continue
            if known[g, o] >= 0.0:
                if not (known[g, o] - pad[g, o] - tol > 0.0):
                    return False
                continue
            lb = _sphere_bound(gp, g, grad[g], opose, o, orad[o])
            if max(lb, 0.0) - pad[g, o] < contact:
                lb = _lower_bound(gp, g, gtype[g], gpar[g, 0], gpar[g, 1], gpar[g, 2], grad[g],
                                  opose, o, otype[o], opar[o, 0], opar[o, 1], opar[o, 2], orad[o])
            v = max(lb, 0.0) - pad[g, o]
            if v < contact:
                d, exact = _pair_distance(gtype[g], gpar[g, 0], gpar[g, 1], gpar[g, 2], gp, g,
                                          otype[o], opar[o, 0], opar[o, 1], opar[o, 2], opose, o,
                                          contact + pad[g, o], simplex)
                v = max(d, 0.0) - pad[g, o]
            if not (v - tol > 0.0):
                return False
    for p in range(pairs.shape[0]):
        a = pairs[p, 0]
        b = pairs[p, 1]
        lb = _sphere_bound(gp, a, grad[a], gp, b, grad[b])
        if lb < contact:
            lb = max(_lower_bound(gp, a, gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], grad[a],
                                  gp, b, gtype[b], gpar[b, 0], gpar[b, 1], gpar[b, 2], grad[b]), 0.0)
            if lb < contact:
                d, exact = _pair_distance(gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], gp, a,
                                          gtype[b], gpar[b, 0], gpar[b, 1], gpar[b, 2], gp, b, contact, simplex)
                lb = d
        if not (max(lb, 0.0) - tol > 0.0):
            return False
    return True
