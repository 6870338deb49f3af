# SPDX-License-Identifier: BSD-3-Clause
"""Compiled motion bounds: how far any point of a primitive can move along a step of an edge
(`motion_bounds`, the derivation is in `robot/edges.py`'s `MotionBound`), and the cheaper
per-step displacement bound of posed primitives (`step_displacements`).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from hand_arm_planning.robot.kernels.jit import JIT_OPTIONS

__all__ = ["motion_bounds", "step_displacements"]


@njit(**JIT_OPTIONS)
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


@njit(inline="always", **JIT_OPTIONS)
def _moved_by(gps, n, g, radius):
    """How far any point of primitive g's box can lie from where it was at configuration
    n - 1 of posed geometry sets gps (N, G, 4, 4): |centre displacement| + rotation angle x
    circumradius; trace(R0^T R1) gives the angle."""
    dx = gps[n, g, 0, 3] - gps[n - 1, g, 0, 3]
    dy = gps[n, g, 1, 3] - gps[n - 1, g, 1, 3]
    dz = gps[n, g, 2, 3] - gps[n - 1, g, 2, 3]
    tr = 0.0
    for i in range(3):
        for j in range(3):
            tr += gps[n - 1, g, i, j] * gps[n, g, i, j]
    c = min(1.0, max(-1.0, 0.5 * (tr - 1.0)))
    return math.sqrt(dx * dx + dy * dy + dz * dz) + math.acos(c) * radius[g]


@njit(**JIT_OPTIONS)
def step_displacements(gps, radius, out):
    """out (N-1,): per step of N posed geometry sets (N, G, 4, 4), the largest over the
    primitives of `_moved_by` (an upper bound of how far any point of the primitive's box moved)."""
    for n in range(gps.shape[0] - 1):
        worst = 0.0
        for g in range(gps.shape[1]):
            d = _moved_by(gps, n + 1, g, radius)
            if d > worst:
                worst = d
        out[n] = worst
