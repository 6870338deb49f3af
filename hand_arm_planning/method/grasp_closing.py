# SPDX-License-Identifier: BSD-3-Clause
"""Closing a hand on an object until contact, many candidates in one batch (method/grasps.py's
generator): along the PMDs, then the finger joints, then the curl. No ROS here."""
from __future__ import annotations

import numpy as np

from hand_arm_planning.method.pick import closing_posture, fingers

# m: the closing measures distances exactly below this (lower bounds above: a root search step
# from a lower bound lands nearer its bracket's free end, and the bracket still holds). 2 cm
# before: as many grasps accepted for each of the bench's objects, their qualities within 2e-4,
# at 8-11 % less cold generation time (most fingers of a grasp are within 2 cm of the object).
CLOSE_CUTOFF = 0.008
GRID = 8  # closing motion: grid steps before the per-finger root search
ROOT_STEPS = 24  # root search iterations at most
BRACKET = 1e-3  # the root search gives up on a finger whose bracket is narrower (a share of the motion)


def hand_target_padding(checker, target) -> np.ndarray:
    """(G, O) margins that check the hand's primitives against the target alone (0) and nothing
    else (+inf): the closing's distances."""
    pad = checker.padding_only(target)
    pad[~checker.geometry_is_hand] = np.inf
    return pad


def close_on_target(system, q_pre, pre, pmd, target, tol, lower, upper, frames=None):
    """Close every candidate's hand until contact with the target (within `tol`, never 0).

    1. Along the PMDs (as method/pick.close_hand: towards closing_posture, each finger on its
       own until one of its primitives touches, or until another finger blocks it); again for
       the fingers without contact, those in contact held. A finger still without contact
       then closes its own joints below its root (towards the limits nearer the target).
    2. The curl (the finger joints): in each finger that touches, the joints beyond the
       touching link keep closing (towards the limit that brings its outer primitives nearer
       the target) until one of those primitives touches too, as a human hand wraps.

    frames (N, 4, 4) or None: the hand moved rigidly by them (the palm's virtual poses).
    Returns (closed hands (N, H), contacts: per candidate a list of (finger, primitive,
    distance), the motion's waypoints (N, 4, H): the preshape, after the PMDs, after the
    finger joints, after the curl; each segment straight in joint space)."""
    kin, checker = system.kinematics, system.checker
    hi = kin.hand_index
    hand_fingers = fingers(system)
    n, n_f = len(q_pre), len(hand_fingers)
    if n == 0:
        return np.zeros((0, len(hi))), [], np.zeros((0, 4, len(hi)))
    end = np.array([closing_posture(pmd, p, lower, upper) for p in pre])
    joint_finger = np.zeros(len(hi), int)
    for f, finger in enumerate(hand_fingers):
        joint_finger[finger.joints] = f
    only_target = hand_target_padding(checker, target)
    cut = max(CLOSE_CUTOFF, 4 * tol)
    pa, pb = checker.self_pair_indices()
    geometry_finger = np.full(len(checker.geometry_links), -1)
    for f, finger in enumerate(hand_fingers):
        geometry_finger[finger.geometries] = f
    hand_pairs = np.flatnonzero((geometry_finger[pa] >= 0) | (geometry_finger[pb] >= 0))
    n_g = len(checker.geometry_links)

    finger_geoms = np.flatnonzero(geometry_finger >= 0)

    def measure(rows, hands, select, want):
        """Per row: (distance of each finger's selected primitives to the target, -1 where the
        finger is blocked by another part of the hand (n, F); the nearest primitive (n, F)),
        for the fingers `want` (n, F) (the others inf: no caller reads them)."""
        q = q_pre[rows].copy()
        q[:, hi] = hands
        asked = np.zeros((len(rows), n_g), bool)
        asked[:, finger_geoms] = select[rows][:, finger_geoms] & want[:, geometry_finger[finger_geoms]]
        # A blocked finger counts as inside (the search stops it short, free, with no contact).
        return checker.group_clearance(q, target, geometry_finger, asked, cut,
                                       frames=None if frames is None else frames[rows], pairs=hand_pairs,
                                       groups=n_f)

    grid = np.linspace(0.0, 1.0, GRID + 1)
    aim = 0.5 * tol

    def advance(start, stop_end, active, select):
        """The fingers `active` (n, F) move from `start` towards `stop_end` (n, H) on their own
        (a parameter s in [0, 1] each), the others held at `start`: a grid, then a root search
        (regula falsi with a bisection now and then) for the first s within `tol`. Returns
        (hands (n, H), found (n, F), primitive (n, F))."""
        moving = np.flatnonzero(active.any(axis=1))  # the candidates with a finger to move
        rows = np.repeat(moving, len(grid))
        s = np.where(np.repeat(active[moving], len(grid), axis=0), np.tile(grid, len(moving))[:, None], 0.0)

        def hands_at(r, s_r):
            return start[r] + (stop_end[r] - start[r]) * s_r[:, joint_finger]

        d = np.full((n, len(grid), n_f), np.inf)
        if len(moving):
            wanted = np.repeat(active[moving], len(grid), axis=0)
            d[moving] = measure(rows, hands_at(rows, s), select, wanted)[0].reshape(len(moving), len(grid), n_f)
        event = (d <= tol) & active[:, None]
        has = event.any(axis=1)
        first = np.argmax(event, axis=1)
        stop = np.where(active, 1.0, 0.0)
        at0 = has & (first == 0) & (d[:, 0] > 0)  # within the tolerance already (not touching): a contact at 0
        stop[has & (first == 0)] = 0.0  # touching at the start: no contact (the filters reject it)
        search = has & (first > 0)
        lo = np.where(search, grid[np.maximum(first - 1, 0)], 0.0)
        hi_s = np.where(search, grid[first], 1.0)
        d_lo = np.take_along_axis(d, np.maximum(first - 1, 0)[:, None], axis=1)[:, 0]
        d_hi = np.take_along_axis(d, first[:, None], axis=1)[:, 0]
        found = at0.copy()
        for it in range(ROOT_STEPS):
            # A bracket this narrow holds no contact within the tolerance: the finger meets the hand
            # (a blocked finger's distance jumps to -1) or the object's surface too steeply.
            todo = search & ~found & (hi_s - lo > BRACKET)
            if not todo.any():
                break
            with np.errstate(invalid="ignore"):  # a finger not moving here has no distances (inf): bisected
                frac = np.clip((d_lo - aim) / np.maximum(d_lo - d_hi, 1e-12), 0.02, 0.98)
            # Bisected too: a blocked end (-1 is no distance) and a finger not moving here (inf).
            frac = np.where(np.isfinite(frac) & (d_hi > -0.5), frac, 0.5)
            if it % 3 == 2:
                frac = np.full_like(frac, 0.5)  # the bracket always shrinks
            mid = lo + (hi_s - lo) * frac
            r = np.flatnonzero(todo.any(axis=1))
            s_rows = np.where(todo[r], mid[r], np.where(found[r] | ~active[r], stop[r], lo[r]))
            dm, _ = measure(r, hands_at(r, s_rows), select, todo[r])
            hit = (dm > 0) & (dm <= tol) & todo[r]
            out = (dm > tol) & todo[r]
            into = (dm <= 0) & todo[r]
            rr = r[:, None] * np.ones(n_f, int)
            stop[rr[hit], np.nonzero(hit)[1]] = mid[r][hit]
            found[rr[hit], np.nonzero(hit)[1]] = True
            lo[rr[out], np.nonzero(out)[1]] = mid[r][out]
            d_lo[rr[out], np.nonzero(out)[1]] = dm[out]
            hi_s[rr[into], np.nonzero(into)[1]] = mid[r][into]
            d_hi[rr[into], np.nonzero(into)[1]] = dm[into]
        stop = np.where(search & ~found, lo, stop)  # no contact found: held where it was free
        hands = hands_at(np.arange(n), stop)
        arg = np.zeros((n, n_f), int)
        if len(moving):
            dd, arg[moving] = measure(moving, hands[moving], select, found[moving])
            found[moving] &= (dd > 0) & (dd <= tol)
        return hands, found, arg

    every = np.ones((n, n_g), bool)
    contacts = [[] for _ in range(n)]
    # 1. Along the PMDs: every finger at once, then those without a contact again.
    hands, found, arg = advance(pre, end, np.ones((n, n_f), bool), every)
    again = ~found & found.any(axis=1, keepdims=True)
    if again.any():
        hands, found2, arg2 = advance(hands, end, again, every)  # the others are held
        take = again & found2
        found, arg = found | take, np.where(take, arg2, arg)
    waypoints = [pre.copy(), hands.copy()]
    # The finger joints: a finger still without contact closes its joints below its root
    # (the abduction or the thumb's roll held), towards the limits nearer the target.
    beyond_joints, beyond_geoms, root_joints = _beyond(system, hand_fingers)
    missing = ~found & np.ones((n, 1), bool)
    if missing.any():
        moving = {f: root_joints[f] for f in range(n_f) if len(root_joints[f])}
        active = missing & np.array([f in moving for f in range(n_f)])[None]
        target_hands = _towards_target(measure, hands, active, moving, every, lower, upper)
        hands, found4, arg4 = advance(hands, target_hands, active, every)
        found, arg = found | found4, np.where(found4, arg4, arg)
    for i, f in zip(*np.nonzero(found)):
        contacts[i].append((int(f), int(arg[i, f])))
    waypoints.append(hands.copy())
    # 2. The curl: the joints beyond each touching primitive's link, towards their limit nearer the target.
    select = np.zeros((n, n_g), bool)
    curling = np.zeros((n, n_f), bool)
    moving = {}
    for i, f in zip(*np.nonzero(found)):
        g = int(arg[i, f])
        js, gs = beyond_joints.get(g, ()), beyond_geoms.get(g, ())
        if len(js) and len(gs):
            curling[i, f] = True
            select[i, gs] = True
            moving[(i, f)] = js
    if curling.any():
        curl_end = _towards_target(measure, hands, curling, moving, select, lower, upper)
        curled, found3, arg3 = advance(hands, curl_end, curling, select)
        hands = np.where(curling[:, joint_finger], curled, hands)
        for i, f in zip(*np.nonzero(found3)):
            contacts[i].append((int(f), int(arg3[i, f])))
    # Every contact's distance at the final hand (the curl may have moved a touching link away).
    q = q_pre.copy()
    q[:, hi] = hands
    gp = checker.geometry_poses(q)
    if frames is not None:
        gp = frames[:, None] @ gp
    d_all = checker.geometry_clearance(geometry_poses=gp, padding=only_target, cutoff=cut)[0]
    out = []
    for i in range(n):
        keep = []
        for f, g in contacts[i]:
            if 0 < d_all[i, g] <= tol and (f, g) not in [(a, b) for a, b, _ in keep]:
                keep.append((f, g, float(d_all[i, g])))
        out.append(keep)
    waypoints.append(hands.copy())
    return hands, out, np.stack(waypoints, axis=1)


def _towards_target(measure, hands, active, moving, select, lower, upper, step: float = 0.05):
    """The end of a finger-joint motion: per active (candidate, finger), its joints `moving`
    (a dict by finger, or by (candidate, finger)) at the joint limits on the side where a small
    step brings the finger's selected primitives nearer the target; the rest as `hands`."""
    n = len(hands)
    up_h, down_h, end = hands.copy(), hands.copy(), hands.copy()
    pairs = list(zip(*np.nonzero(active)))

    def joints(i, f):
        return moving[(i, f)] if (i, f) in moving else moving[f]

    for i, f in pairs:
        js = joints(i, f)
        up_h[i, js] = np.minimum(hands[i, js] + step, upper[js])
        down_h[i, js] = np.maximum(hands[i, js] - step, lower[js])
    d_up, _ = measure(np.arange(n), up_h, select, active)
    d_down, _ = measure(np.arange(n), down_h, select, active)
    for i, f in pairs:
        js = joints(i, f)
        end[i, js] = upper[js] if d_up[i, f] <= d_down[i, f] else lower[js]
    return end


def _beyond(system, hand_fingers):
    """Per hand primitive: the hand joints (indices) whose child links lie below its link, and
    the finger's primitives on those links (the parts that still curl once it touches); per
    finger: its joints below its root joint's child link (all but the abduction, the roll)."""
    model, kin, checker = system.model, system.kinematics, system.checker
    names = list(kin.hand_joint_names)
    joints = {j.name: j for j in model.joints}

    def below(link, top):
        """True when `link` lies strictly below `top` in the kinematic tree."""
        while link in model.parent_joint:
            link = model.parent_joint[link].parent
            if link == top:
                return True
        return False

    out_j, out_g = {}, {}
    for finger in hand_fingers:
        for g in finger.geometries:
            top = checker.geometry_links[g]
            js = [i for i in finger.joints if below(joints[names[i]].child, top)]
            gs = [h for h in finger.geometries if below(checker.geometry_links[h], top)]
            out_j[g], out_g[g] = np.array(js, int), np.array(gs, int)
    roots = []
    for finger in hand_fingers:
        top = min((joints[names[i]] for i in finger.joints), key=lambda j: link_depth(model, j.child))
        roots.append(np.array([i for i in finger.joints if below(joints[names[i]].child, top.child)], int))
    return out_j, out_g, roots


def link_depth(model, link) -> int:
    """How many joints lie between `link` and the model's root."""
    n = 0
    while link in model.parent_joint:
        link = model.parent_joint[link].parent
        n += 1
    return n
