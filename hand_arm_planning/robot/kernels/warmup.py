# SPDX-License-Identifier: BSD-3-Clause
"""Compile (or load from numba's disk cache) every kernel of this package's `kernels` modules
once, on tiny inputs with the types the checker and the model pass."""
from __future__ import annotations

import time

import numpy as np

from hand_arm_planning.robot.kernels.fk import (J_FIXED, J_PRISMATIC, J_REV_GENERAL, J_REV_X, J_REV_Y, J_REV_Z,
                                                fk_batch, geometries_from_links, pose_geometries)
from hand_arm_planning.robot.kernels.geometry import BOX, CAPSULE, CYLINDER, SPHERE
from hand_arm_planning.robot.kernels.grouped import group_clearance_batch
from hand_arm_planning.robot.kernels.motion import motion_bounds, step_displacements
from hand_arm_planning.robot.kernels.path_profile import slowed_profile
from hand_arm_planning.robot.kernels.queries import (colliding_pair_mask, env_clearance_batch,
                                                     in_collision_batch, in_collision_posed, margins_kept_batch,
                                                     min_distance_batch, min_distance_over, self_distance_batch)
from hand_arm_planning.robot.kernels.splines import segment_extremes_batch

__all__ = ["warm_up"]


def warm_up():
    """Run every kernel the checker and the model use once on tiny inputs, so compilation (or loading it from the disk
    cache) happens here and not in the first plan. Returns the seconds it took."""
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
    margins_kept_batch(q, eye, 0, fi, ff, 7, glink, gorigin, gtype, gpar, grad, gtype, gpar, opose, grad, True,
                       omargin, env_geoms, pair_on, np.zeros((4, 4)), np.full((4, 4), -1.0), pairs, 1e-9, 1e-9, out)
    colliding_pair_mask(gps[0], gtype, gpar, grad, gtype, gpar, opose, grad, omargin, env_geoms,
                        pairs, pair_on, np.zeros((4, 4), np.bool_), np.zeros(3, np.bool_))
    env_on = np.ones(4, np.bool_)
    min_distance_batch(gps, gtype, gpar, grad, gtype, gpar, opose, grad, env_on, env_geoms,
                       pairs, pair_on, np.empty(1), np.empty(1, np.int64), np.empty(1, np.int64),
                       np.empty(1, np.int64))
    min_distance_over(gps, gtype, gpar, grad, gtype, gpar, opose, grad, env_on, env_geoms,
                      pairs, pair_on, np.empty(4, np.int64))
    env_clearance_batch(gps, gtype, gpar, grad, gtype, gpar, opose, grad, np.zeros((4, 4)), np.full((1, 4), np.inf),
                        np.full((4, 4), -1.0), np.empty((1, 4)), np.empty((1, 4), np.int64))
    self_distance_batch(gps, gtype, gpar, grad, pairs, np.full((1, 3), np.inf), np.empty((1, 3)))
    group_clearance_batch(gps, np.tile(eye, (1, 1, 1)), gtype, gpar, grad, gtype, gpar, opose, grad, 1,
                          np.array([0, 0, 1, -1], np.int64), np.ones((1, 4), np.bool_), 0.01, pairs, 1e-9,
                          np.empty((1, 2)), np.empty((1, 2), np.int64))
    step_displacements(gps, grad, np.empty(0))
    motion_bounds(np.zeros((0, 2)), np.array([1, 2], np.int64), np.zeros((2, 3)), np.zeros(2, np.bool_),
                  np.full((4, 2), 2, np.int64), np.zeros((2, 4)), np.zeros(4), links, gps,
                  pairs[:, 0].copy(), pairs[:, 1].copy(), np.zeros(3, np.int64),
                  np.empty((0, 4)), np.empty((0, 3)))
    ts = np.array([0.0, 0.1])
    qs = np.array([[0.0], [0.1]])
    ext = np.empty((1, 1))
    for quintic in (False, True):
        segment_extremes_batch(ts, qs, qs, qs, np.zeros(1, np.int64), quintic, True, ext, ext, ext)
    slowed_profile(ts, qs, qs, np.ones(1), np.ones(2), np.zeros(2), np.empty(2))
    return time.perf_counter() - t0
