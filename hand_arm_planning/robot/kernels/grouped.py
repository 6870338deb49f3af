# SPDX-License-Identifier: BSD-3-Clause
"""A compiled grouped clearance: per configuration, the robot's primitives moved rigidly by a
frame, each group of primitives' (a hand's fingers') clearance to one obstacle, and the groups
a touching pair of primitives blocks. The grasp closing (method/grasp_closing.py, through
`CollisionChecker.group_clearance`) asks this thousands of times, mostly about one finger or
two: in one pass it saves a numpy 4x4 product per primitive, every distance no asked group
needs and the per-group reductions.

The distances are `env_clearance_batch`'s (exact below the cutoff, a lower bound >= it
above) and the contacts `self_distance_batch`'s with a cutoff of 0, so the results match the
checker's general queries. Meshes are not handled here (the checker answers those itself).
The poses come in (`pose_geometries`' output): the forward kinematics inlined here would
double this kernel's compile time (5 s instead of 3 s on a cold numba cache).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from hand_arm_planning.robot.kernels.jit import JIT_OPTIONS
from hand_arm_planning.robot.kernels.queries import _lower_bound, _pair_distance

__all__ = ["group_clearance_batch"]


@njit(**JIT_OPTIONS)
def group_clearance_batch(gps, frames, gtype, gpar, grad, otype, opar, opose, orad, o, group, select, cutoff,
                          pairs, tol, dist, arg):
    """Per configuration n (primitive poses gps (N, G, 4, 4), moved by frames[n] (N, 4, 4)):

    dist[n, f] <- min over the primitives g of group f (group[g] == f) with select[n, g] of
    max(distance to obstacle o, 0) - tol (exact below cutoff, else a lower bound >= cutoff -
    tol; inf: none selected), arg[n, f] <- that primitive (the first of equal values; -1:
    none); then -1.0 in dist[n, f] where a pair of pairs (P, 2) whose primitives touch
    (distance <= tol) has a primitive in group f, for the groups with a primitive selected
    (the others stay inf: a caller selects only what it asks about)."""
    G = gps.shape[1]
    F = dist.shape[1]
    gp = np.empty((G, 4, 4))
    simplex = np.empty((8, 3))
    used = np.zeros(G, np.bool_)
    blocked = np.zeros(F, np.bool_)
    for g in range(G):
        used[g] = group[g] >= 0
    for p in range(pairs.shape[0]):
        used[pairs[p, 0]] = True
        used[pairs[p, 1]] = True
    for n in range(gps.shape[0]):
        for g in range(G):
            if not used[g]:
                continue
            for r in range(3):  # frames[n] @ gps[n, g]
                for c in range(4):
                    v = frames[n, r, 0] * gps[n, g, 0, c] + frames[n, r, 1] * gps[n, g, 1, c] \
                        + frames[n, r, 2] * gps[n, g, 2, c]
                    if c == 3:
                        v += frames[n, r, 3]
                    gp[g, r, c] = v
            for c in range(4):
                gp[g, 3, c] = gps[n, g, 3, c]
        for f in range(F):
            dist[n, f] = np.inf
            arg[n, f] = -1
            blocked[f] = False
        for g in range(G):
            f = group[g]
            if f < 0 or not select[n, g]:
                continue
            lb = max(_lower_bound(gp, g, gtype[g], gpar[g, 0], gpar[g, 1], gpar[g, 2], grad[g],
                                  opose, o, otype[o], opar[o, 0], opar[o, 1], opar[o, 2], orad[o]), 0.0)
            if lb >= cutoff:
                val = lb  # a lower bound >= the cutoff is the answer
            else:
                d, _ = _pair_distance(gtype[g], gpar[g, 0], gpar[g, 1], gpar[g, 2], gp, g,
                                      otype[o], opar[o, 0], opar[o, 1], opar[o, 2], opose, o, cutoff, simplex)
                val = max(d, 0.0)
            val -= tol
            if val < dist[n, f]:
                dist[n, f] = val
                arg[n, f] = g
        for p in range(pairs.shape[0]):
            a = pairs[p, 0]
            b = pairs[p, 1]
            fa = group[a]
            fb = group[b]
            if (fa < 0 or blocked[fa] or arg[n, fa] < 0) and (fb < 0 or blocked[fb] or arg[n, fb] < 0):
                continue  # nothing asked about left to block
            lb = _lower_bound(gp, a, gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], grad[a],
                              gp, b, gtype[b], gpar[b, 0], gpar[b, 1], gpar[b, 2], grad[b])
            if lb > tol:
                continue
            d, _ = _pair_distance(gtype[a], gpar[a, 0], gpar[a, 1], gpar[a, 2], gp, a,
                                  gtype[b], gpar[b, 0], gpar[b, 1], gpar[b, 2], gp, b, tol, simplex)
            if max(d, 0.0) <= tol:
                if fa >= 0 and arg[n, fa] >= 0:
                    blocked[fa] = True
                if fb >= 0 and arg[n, fb] >= 0:
                    blocked[fb] = True
        for f in range(F):
            if blocked[f]:
                dist[n, f] = -1.0
