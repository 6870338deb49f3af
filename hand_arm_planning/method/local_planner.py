# SPDX-License-Identifier: BSD-3-Clause
"""Local planners (the paper's LOCALPLAN) for the hand-arm system: densified, certified edges.

Two ways to move between two configurations:
- on the constraint: the palm is interpolated linearly in (x, y, z, alpha), the fingers
  linearly in joint space (on the PMD subspace that is linear in the PMD coordinates too,
  Eq. 1 being affine), and the arm follows by closed-form IK, continuing the IK branch of
  the first endpoint; the edge is invalid if the branch would change (the last point must
  land on the second endpoint's arm configuration) or a joint would jump;
- in joint space: linear interpolation of all 19 joints (edges to the start, which is not
  on the constraint, and every edge of the unconstrained baseline).
Edges are densified (`CollisionChecker.densify`) so that no collision primitive moves more
than `resolution` metres between consecutive configurations (subdivided in place where the
first, uniform pass was not fine enough). The motion between two
consecutive configurations is the straight joint-space segment (what a controller
interpolating the trajectory linearly executes); an edge is valid only when every segment
is certified to keep the safety margins (`robot.edges`: distance queries at the points and
a bound on how far any point of each link moves along the segment, conservative
advancement). A segment that cannot be certified is split: points of its interpolation (on
the constraint for constrained edges) are inserted, as many as its bound over its ends'
clearances asks (2 to MAX_SPLIT parts a round), until it is certified or a point violates a
margin. Points are checked coarse-to-fine (bisection order) so that an edge through an
obstacle is refuted early; before an edge is even interpolated, `probe_many` looks at a few
points of its interpolation (lazy planners refute most candidate edges that way).

The work is split for lazy planners: `interpolate(a, b)` builds the densified Edge without
any collision check (None when the interpolation itself fails: IK branch change, a joint
jump, joint limits), `validate(edge)` certifies it once and caches the answer in
`edge.status` (its points gain the inserted points), `validate_many(edges)` does many
edges in one batch (one forward kinematics and one distance query per stage for all of
them), and `connect(a, b)` is both.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from hand_arm_planning.method.constraint import PalmConstraint
from hand_arm_planning.robot.angles import wrap_angle
from hand_arm_planning.robot.edges import EdgeCertifier, Margins
from hand_arm_planning.robot.ik import FOLLOW_OK, follow_branch
from hand_arm_planning.robot.system import HandArmSystem


EDGE_STATUSES = ("unchecked", "valid", "invalid")
# Certification splits a failing step into up to MAX_SPLIT parts at once, SPLIT_SAFETY x as
# many as its bound over its ends' clearances says (the motion within a step is not uniform).
MAX_SPLIT = 16
SPLIT_SAFETY = 1.25
# Where `probe_many` looks along an edge before it is interpolated: 7 points catch 97 % of
# the edges certification refutes (3 points: 90 %; two-can task).
PROBE_FRACTIONS = (0.5, 0.25, 0.75, 0.125, 0.375, 0.625, 0.875)


@dataclass
class Edge:
    points: np.ndarray  # (M, dof) from the first endpoint to the second, both included
    cost: float
    constrained: bool
    status: str = "unchecked"  # 'unchecked' | 'valid' | 'invalid' (set by validate)
    # The points' link poses, kept from the densification only until the edge is validated
    # (connect uses them; lazy planners do not keep them: memory).
    link_poses: np.ndarray | None = field(default=None, repr=False, compare=False)
    # Interpolation parameter of each point (0 at the first node, 1 at the second) and
    # refine(t (k,), left (k, dof), right (k, dof)) -> (k, dof) configurations at t or None:
    # how validation inserts points.
    params: np.ndarray | None = field(default=None, repr=False, compare=False)
    refine: object = field(default=None, repr=False, compare=False)

    def oriented(self, q_from: np.ndarray) -> np.ndarray:
        """The points in the direction that starts at q_from."""
        if np.abs(self.points[0] - q_from).max() <= np.abs(self.points[-1] - q_from).max():
            return self.points
        return self.points[::-1]


@lru_cache(maxsize=4096)
def _bisection_order(n: int) -> np.ndarray:
    out, queue = [], deque([(0, n - 1)])
    while queue:
        lo, hi = queue.popleft()
        if lo > hi:
            continue
        mid = (lo + hi) // 2
        out.append(mid)
        queue.append((lo, mid - 1))
        queue.append((mid + 1, hi))
    order = np.array(out, int)
    order.setflags(write=False)  # shared by every caller (cached)
    return order


def bisection_order(n: int) -> np.ndarray:
    """Indices 0..n-1 ordered coarse to fine: the middle, then the middles of each half, ...
    (read-only: cached per n, every edge of a length shares it)."""
    return _bisection_order(int(n))


def _offsets(counts) -> np.ndarray:
    """Where each of consecutive runs of `counts` items starts (the exclusive cumulative sum)."""
    counts = np.asarray(counts, int)
    return np.cumsum(counts) - counts


def _ranges(starts, counts) -> np.ndarray:
    """The concatenation of arange(s, s + c) over the pairs of starts and counts."""
    counts = np.asarray(counts, int)
    return np.repeat(starts, counts) + (np.arange(int(counts.sum())) - np.repeat(_offsets(counts), counts))


def palm_between(pa, pb, t):
    """(x, y, z) (..., 3) and alpha (...) at parameters t of the palm's interpolation from
    pa to pb ((x, y, z, alpha) arrays broadcast against t's shape): linear, the roll the short
    way round (alphas 2 pi apart are the same palm orientation)."""
    t = np.asarray(t, float)[..., None]
    xyz = pa[..., :3] + t * (pb[..., :3] - pa[..., :3])
    alpha = pa[..., 3:] + t * wrap_angle(pb[..., 3:] - pa[..., 3:])
    return xyz, alpha[..., 0]


class HandArmLocalPlanner:
    """Validity of the motion between two nodes: interpolate, validate, connect."""

    def __init__(self, system: HandArmSystem, constraint: PalmConstraint | None,
                 resolution: float = 0.005, max_joint_step: float = 0.2, hand_weight: float = 0.5,
                 max_points: int = 4000, margins: Margins | None = None):
        self.system = system
        self.checker = system.checker
        self.constraint = constraint
        self.resolution = float(resolution)
        self.max_joint_step = float(max_joint_step)
        self.max_points = int(max_points)
        self.weights = np.ones(system.model.dof)
        self.weights[system.hand_index] = hand_weight
        # The margins kept along every edge (None: no padding, contact-free only).
        self.certifier = EdgeCertifier(self.checker, margins)
        self.margins = self.certifier.margins
        self.collision_checks = 0  # configurations whose clearance was queried
        self.local_plans = 0  # interpolations attempted
        self.validations = 0  # edges validated (not counting cached answers)

    # ---------------------------------------------------------------- metrics
    def distance(self, keys: np.ndarray, key: np.ndarray) -> np.ndarray:
        """Weighted joint-space distance (keys are configurations)."""
        return np.sqrt((((keys - key) * self.weights) ** 2).sum(axis=-1))

    def path_cost(self, points: np.ndarray) -> float:
        return float(self.distance(points[1:], points[:-1]).sum()) if len(points) > 1 else 0.0

    # ---------------------------------------------------------------- interpolation
    def joint_space_points(self, qa, qb, n: int) -> np.ndarray:
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        q = qa + t * (qb - qa)
        q[0], q[-1] = qa, qb  # exactly the nodes (qa + 1 * (qb - qa) may differ from qb by round-off)
        return q

    def constrained_points(self, a, b, n: int) -> np.ndarray | None:
        """n+1 configurations on the constraint from node a to node b, or None."""
        sys_, c = self.system, self.constraint
        t = np.linspace(0.0, 1.0, n + 1)
        xyz, alpha = palm_between(a.palm, b.palm, t)
        if np.any(c.distance_to_target(xyz) < c.min_distance):
            return None
        palms = c.palm_pose_on_constraint(xyz, alpha)
        q = a.q + t[:, None] * (b.q - a.q)  # fingers linear; the arm is replaced below
        arm = sys_.arm_index
        branches, reach = sys_.kinematics.arm_branches(palms)
        # The branch of the first endpoint, followed along the edge with unwrapped angles;
        # None on a singularity or branch change (a joint jump), or when b is on another
        # branch (or another turn of joints 4 and 6).
        code, arm_q = follow_branch(branches, reach, a.q[arm], b.q[arm], self.max_joint_step)
        if code != FOLLOW_OK:
            return None
        q[:, arm] = arm_q
        q[0], q[-1] = a.q, b.q
        return q

    def constrained_midpoints(self, a, b, t, left, right) -> np.ndarray | None:
        """Configurations on the constraint at parameters t (k,) of the edge a-b, on the arm
        branch of their neighbours `left` and `right` (k, dof); None if one is off it."""
        sys_, c = self.system, self.constraint
        palms = c.palm_pose_on_constraint(*palm_between(a.palm, b.palm, t))
        q = a.q + t[:, None] * (b.q - a.q)
        arm = sys_.arm_index
        branches, reach = sys_.kinematics.arm_branches(palms)  # (k, 8, 6), (k, 8)
        lo = left[:, None, arm] + wrap_angle(branches - left[:, None, arm])
        step = np.maximum(np.abs(lo - left[:, None, arm]).max(axis=2), np.abs(lo - right[:, None, arm]).max(axis=2))
        step[~reach] = np.inf
        bi = np.argmin(step, axis=1)
        best = step[np.arange(len(t)), bi]
        if np.any(best > self.max_joint_step):
            return None
        q[:, arm] = lo[np.arange(len(t)), bi]
        if not np.all(self.system.model.within_limits(q)):
            return None
        return q

    def _points(self, a, b, constrained: bool, n: int):
        return self.constrained_points(a, b, n) if constrained else self.joint_space_points(a.q, b.q, n)

    def is_constrained(self, a, b) -> bool:
        """Whether the edge a-b moves on the constraint (else linearly in joint space)."""
        return self.constraint is not None and a.palm is not None and b.palm is not None

    def interpolate(self, a, b, keep_poses: bool = False) -> Edge | None:
        """The densified edge from node a to node b, not checked for collision (status
        'unchecked'); None when the interpolation fails (IK branch change, a joint jump,
        more than max_points steps, or a configuration outside the joint limits).

        keep_poses: keep the points' link poses on the edge for its validation (saves one
        forward kinematics; `connect` does it, lazy planners should not: memory)."""
        self.local_plans += 1
        constrained = self.is_constrained(a, b)
        if constrained:
            def refine(t, left, right):
                return self.constrained_midpoints(a, b, t, left, right)
        else:
            def refine(t, left, right):
                return a.q + t[:, None] * (b.q - a.q)  # on the straight edge: its segments do not change
        dense = self.checker.densify(lambda n: self._points(a, b, constrained, n), a.q, b.q,
                                     self.resolution, self.max_points, refine=refine)
        if dense is None:
            return None
        q = dense.q
        if len(q) > 2 and not np.all(self.system.model.within_limits(q[1:-1])):
            return None
        return Edge(q, self.path_cost(q), constrained, link_poses=dense.link_poses if keep_poses else None,
                    params=dense.t, refine=refine)

    def probe_many(self, pairs, fractions=None) -> list[bool]:
        """A cheap test of edges not yet interpolated: per node pair (a, b), False when the
        interpolation a-b certainly passes through a configuration that breaks a margin or
        self-collides (at the parameters `fractions`, default PROBE_FRACTIONS); True otherwise
        (no evidence: the edge still has to be interpolated and certified). All pairs in one
        batch: one IK, one forward kinematics and one distance query.

        A constrained edge's configuration at t is that of the palm pose at t on the arm's IK
        branch of a (the branch the interpolation follows; the turn of a joint does not change
        the geometry), so a probe that fails is a point of the edge's curve. The densified edge
        is the polyline through points of that curve; it could only be certified where a margin
        is broken by less than the polyline's deviation from the curve (refuting it then is
        conservative)."""
        pairs = list(pairs)
        if not pairs:
            return []
        t = np.asarray(PROBE_FRACTIONS if fractions is None else fractions, float)
        sys_, kin = self.system, self.system.kinematics
        arm = sys_.arm_index
        qa = np.stack([a.q for a, _ in pairs])[:, None]
        qb = np.stack([b.q for _, b in pairs])[:, None]
        q = qa + t[None, :, None] * (qb - qa)  # (pairs, t, dof): the fingers (and joint-space edges)
        constrained = np.array([self.is_constrained(a, b) for a, b in pairs], bool)
        known = np.ones(len(pairs), bool)
        idx = np.nonzero(constrained)[0]
        if len(idx):
            c = self.constraint
            pa = np.stack([pairs[i][0].palm for i in idx])[:, None]
            pb = np.stack([pairs[i][1].palm for i in idx])[:, None]
            xyz, alpha = palm_between(pa, pb, t)  # (k, t, 3), (k, t)
            palms = c.palm_pose_on_constraint(xyz.reshape(-1, 3), alpha.reshape(-1))
            branches, reach = kin.arm_branches(palms)  # (n t, 8, 6), (n t, 8)
            branch = np.repeat([self._branch(pairs[i][0]) for i in idx], len(t))
            rows = np.arange(len(branch))
            arm_q = branches[rows, branch].reshape(len(idx), len(t), -1)
            reached = reach[rows, branch].reshape(len(idx), len(t)).all(axis=1)
            reached &= c.distance_to_target(xyz.reshape(-1, 3)).reshape(len(idx), len(t)).min(axis=1) >= c.min_distance
            q[np.ix_(idx, np.arange(len(t)), arm)] = arm_q
            known[idx[~reached]] = False  # the interpolation itself decides those
        self.collision_checks += int(known.sum()) * len(t)
        clear = np.ones(len(pairs), bool)
        if known.any():
            ok = self.configurations_clear(q[known].reshape(-1, q.shape[2])).reshape(-1, len(t))
            clear[known] = ok.all(axis=1)
        return clear.tolist()

    def _branch(self, node) -> int:
        branch = getattr(node, "ik_branch", None)
        if branch is None:
            branch = self.system.kinematics.branch_of(node.q)
        return int(branch)

    # ---------------------------------------------------------------- validation
    def configurations_clear(self, q) -> np.ndarray:
        """(N,) True where configurations keep every margin and are free of self-collision
        (what every node must satisfy; joint limits not checked here)."""
        q = np.atleast_2d(np.asarray(q, float))
        if len(q) == 0:
            return np.zeros(0, bool)
        return self.certifier.points_ok(q)

    def validate(self, edge: Edge) -> bool:
        """Certify an edge (see the module docstring); the answer is cached in edge.status."""
        return self.validate_many([edge])[0]

    def validate_many(self, edges) -> list[bool]:
        """validate() of many edges at once. Stage 1: the coarse eighth of every edge's inner
        points (in bisection order), one forward kinematics and one distance query for all;
        an edge with a point inside a margin is refuted. Stage 2: every other point of the
        survivors, then the segment test; segments that fail are split in rounds (`_bisect`;
        all edges' new points of a round in one batch). Cached answers are reused."""
        todo = []
        for e in edges:
            if e.status not in EDGE_STATUSES:
                raise ValueError(f"edge status must be one of {EDGE_STATUSES}, got {e.status!r}")
            if e.status == "unchecked":
                todo.append(e)
        self.validations += len(todo)
        if todo:
            self._certify(todo)
        return [e.status == "valid" for e in edges]

    def _certify(self, todo):
        cert, checker = self.certifier, self.checker
        sizes = [len(e.points) for e in todo]
        offs = np.concatenate([[0], np.cumsum(sizes)])
        q = np.concatenate([e.points for e in todo])
        if all(e.link_poses is not None for e in todo):
            lp = np.concatenate([e.link_poses for e in todo])
        else:
            lp = checker.link_poses(q)  # one FK for all edges
        gp = checker.geometry_poses_from_links(lp)
        for e in todo:
            e.link_poses = None
        # Stage 1: the coarse inner points. Is one inside a margin? (fcl only near 0)
        none = [np.zeros(0, int)]
        coarse = []
        for i in range(len(todo)):
            order = bisection_order(sizes[i] - 2) + 1
            coarse.append(offs[i] + order[:max(1, len(order) // 8)] if len(order) else none[0])
        coarse = np.concatenate(coarse + none)
        alive = np.ones(len(todo), bool)
        if len(coarse):
            self.collision_checks += len(coarse)
            tiny = 1e-9
            e1, s1 = cert.values(gp[coarse], np.full((len(coarse), gp.shape[1]), tiny),
                                 np.full((len(coarse), len(cert.pairs)), tiny))
            bad = ~(np.all(e1 > 0, axis=1) & np.all(s1 > 0, axis=1))
            alive[np.searchsorted(offs, coarse[bad], side="right") - 1] = False
        for i in np.nonzero(~alive)[0]:
            todo[i].status = "invalid"
        live = np.nonzero(alive)[0]
        if len(live) == 0:
            return
        # Stage 2: every point of the survivors. The configuration-free step bound first (no
        # extra work); only the steps it cannot certify get the configuration-dependent one.
        idx = np.concatenate([np.arange(offs[i], offs[i + 1]) for i in live])
        q, lp, gp = q[idx], lp[idx], gp[idx]
        loffs = np.concatenate([[0], np.cumsum([sizes[i] for i in live])])
        inside = np.ones(len(q) - 1, bool)
        inside[loffs[1:-1] - 1] = False  # steps from one edge's last point to the next's first
        lam_env, lam_self = cert.bound.bounds(q)
        cut_env, cut_self = cert.cutoffs(lam_env, lam_self, inside)
        self.collision_checks += len(q)
        env, slf = cert.values(gp, cut_env, cut_self)
        point_ok = np.all(env > 0, axis=1) & np.all(slf > 0, axis=1)
        need = np.nonzero(inside & ~(np.all(lam_env < env[:-1] + env[1:], axis=1)
                                     & np.all(lam_self < slf[:-1] + slf[1:], axis=1)))[0]
        if len(need):
            lam_env[need], lam_self[need] = cert.bound.step_bounds(q[need], q[need + 1], lp[need], lp[need + 1],
                                                                   gp[need], gp[need + 1])
        states = []
        for k, i in enumerate(live):
            a, b = loffs[k], loffs[k + 1]
            if not np.all(point_ok[a:b]):
                todo[i].status = "invalid"
                continue
            states.append(_EdgeState(todo[i], q[a:b], lp[a:b], gp[a:b], env[a:b], slf[a:b],
                                     lam_env[a:b - 1], lam_self[a:b - 1]))
        self._bisect(states)

    def _bisect(self, states):
        """Certify the segments of the edges; split those that fail, in batched rounds.

        A failing step (its motion bound lambda not below the two ends' clearances e0 + e1) is
        split into m = ceil(SPLIT_SAFETY x max lambda / (e0 + e1)) equal parts (2 to
        MAX_SPLIT) of its interpolation in one round, where plain bisection would need about
        log2 of that many rounds: a round costs far more than its points (near the grasp,
        where the hand is a fraction of a millimetre from the target, up to 9 rounds)."""
        cert, checker = self.certifier, self.checker
        while states:
            work = []
            for st in states:
                den_e = st.env[:-1] + st.env[1:]
                den_s = st.slf[:-1] + st.slf[1:]
                bad = np.nonzero(~(np.all(st.lam_env < den_e, axis=1) & np.all(st.lam_self < den_s, axis=1)))[0]
                if len(bad) == 0:
                    st.edge.status = "valid"
                    st.edge.points, st.edge.params = st.q, st.t
                    continue
                # Every point keeps its margins here (e > 0), so the ratios are finite.
                ratio = np.maximum(np.max(st.lam_env[bad] / den_e[bad], axis=1, initial=0.0),
                                   np.max(st.lam_self[bad] / den_s[bad], axis=1, initial=0.0))
                parts = np.clip(np.ceil(ratio * SPLIT_SAFETY), 2, MAX_SPLIT).astype(int)
                extra = parts - 1
                if len(st.q) + int(extra.sum()) > self.max_points or st.edge.refine is None:
                    st.edge.status = "invalid"  # too many points, or an edge that cannot be refined
                    continue
                at = np.repeat(bad, extra)
                frac = _ranges(np.ones(len(extra), int), extra) / np.repeat(parts, extra)  # 1/m .. (m-1)/m
                tm = st.t[at] + frac * (st.t[at + 1] - st.t[at])
                qm = st.edge.refine(tm, st.q[at], st.q[at + 1])
                if qm is None:
                    st.edge.status = "invalid"
                else:
                    work.append(_Split(st, bad, parts, at, tm, qm))
            if not work:
                return
            # One FK for all new points.
            qm_all = np.concatenate([w.qm for w in work])
            lpm_all = checker.link_poses(qm_all)
            gpm_all = checker.geometry_poses_from_links(lpm_all)
            # Each split step as a block of its end points with the new points between them
            # (rows of the edge with its new points inserted); all blocks of all edges in one
            # bound computation, the steps across blocks dropped.
            pos = 0
            for w in work:
                w.new = slice(pos, pos + len(w.at))
                pos += len(w.at)
                w.q = np.insert(w.st.q, w.at + 1, w.qm, axis=0)
                w.lp = np.insert(w.st.lp, w.at + 1, lpm_all[w.new], axis=0)
                w.gp = np.insert(w.st.gp, w.at + 1, gpm_all[w.new], axis=0)
                w.start = w.bad + _offsets(w.parts - 1)  # each split step's first point, new indices
                w.rows = _ranges(w.start, w.parts + 1)
            lam_e_rows, lam_s_rows = cert.bound.bounds(np.concatenate([w.q[w.rows] for w in work]),
                                                       np.concatenate([w.lp[w.rows] for w in work]),
                                                       np.concatenate([w.gp[w.rows] for w in work]))
            all_parts = np.concatenate([w.parts for w in work])
            keep = np.ones(len(lam_e_rows), bool)
            keep[(np.cumsum(all_parts + 1) - 1)[:-1]] = False  # each block's last row to the next block
            lam_e_sub, lam_s_sub = lam_e_rows[keep], lam_s_rows[keep]  # the sub-steps, block by block
            # Cutoffs of the new points: a little above their two sub-steps' bounds.
            inner = _ranges(_offsets(all_parts), all_parts - 1)
            cut_e = np.maximum(lam_e_sub[inner], lam_e_sub[inner + 1]) * (1 + 1e-9) + 1e-9
            cut_s = np.maximum(lam_s_sub[inner], lam_s_sub[inner + 1]) * (1 + 1e-9) + 1e-9
            self.collision_checks += len(qm_all)
            em, sm = cert.values(gpm_all, cut_e, cut_s)
            nxt, sub_pos = [], 0
            for w in work:
                st, n_sub = w.st, int(w.parts.sum())
                e_m, s_m = em[w.new], sm[w.new]
                if not (np.all(e_m > 0) and np.all(s_m > 0)):
                    st.edge.status = "invalid"
                else:
                    counts = np.ones(len(st.q) - 1, int)
                    counts[w.bad] = w.parts
                    lam_env = np.repeat(st.lam_env, counts, axis=0)
                    lam_self = np.repeat(st.lam_self, counts, axis=0)
                    steps = _ranges(w.start, w.parts)
                    lam_env[steps] = lam_e_sub[sub_pos:sub_pos + n_sub]
                    lam_self[steps] = lam_s_sub[sub_pos:sub_pos + n_sub]
                    st.q, st.lp, st.gp, st.t = w.q, w.lp, w.gp, np.insert(st.t, w.at + 1, w.tm)
                    st.env = np.insert(st.env, w.at + 1, e_m, axis=0)
                    st.slf = np.insert(st.slf, w.at + 1, s_m, axis=0)
                    st.lam_env, st.lam_self = lam_env, lam_self
                    nxt.append(st)
                sub_pos += n_sub
            states = nxt

    def refine_ends(self, edges, levels: int = 4) -> list[bool]:
        """Grade valid edges' first and last segments: insert points at 1/2, 1/4, ...,
        1/2^levels of them (on each edge's interpolation), so that at the path's corners
        (waypoints) consecutive points are close and a controller's cubic interpolation cuts
        the corner by little (trajectory.interpolation_deviation). Only the two refined
        segments are certified again (the rest of an edge already is), all edges' in one
        batch; an edge whose refined segments fail keeps its points. Returns, per edge,
        whether points were added."""
        pieces, plans = [], []
        for edge in edges:
            plans.append(None)
            if edge.status != "valid" or edge.refine is None or len(edge.points) < 2 or levels < 1:
                continue
            q, t = edge.points, edge.params
            frac = 0.5 ** np.arange(1, levels + 1)
            t_lo = t[0] + frac[::-1] * (t[1] - t[0])
            t_hi = t[-1] - frac * (t[-1] - t[-2])
            new_lo = edge.refine(t_lo, np.repeat(q[:1], levels, 0), np.repeat(q[1:2], levels, 0))
            new_hi = edge.refine(t_hi, np.repeat(q[-2:-1], levels, 0), np.repeat(q[-1:], levels, 0))
            if new_lo is None or new_hi is None:
                continue
            if len(q) == 2:  # one segment: both gradings in it, in order
                pts = np.concatenate([q[:1], new_lo, new_hi, q[-1:]])
                params = np.concatenate([t[:1], t_lo, t_hi, t[-1:]])
                keep = np.concatenate([[True], np.diff(params) > 0])
                parts = [(pts[keep], params[keep])]
            else:
                parts = [(np.concatenate([q[:1], new_lo, q[1:2]]), np.concatenate([t[:1], t_lo, t[1:2]])),
                         (np.concatenate([q[-2:-1], new_hi, q[-1:]]), np.concatenate([t[-2:-1], t_hi, t[-1:]]))]
            plans[-1] = (edge, len(pieces), len(parts))
            pieces += [Edge(p, 0.0, edge.constrained, params=pt, refine=edge.refine) for p, pt in parts]
        ok = self.validate_many(pieces) if pieces else []
        added = []
        for plan in plans:
            if plan is None or not all(ok[plan[1]:plan[1] + plan[2]]):
                added.append(False)
                continue
            edge, first, count = plan
            if count == 1:
                edge.points, edge.params = pieces[first].points, pieces[first].params
            else:
                lo, hi = pieces[first], pieces[first + 1]
                edge.points = np.concatenate([lo.points[:-1], edge.points[1:-1], hi.points[1:]])
                edge.params = np.concatenate([lo.params[:-1], edge.params[1:-1], hi.params[1:]])
            added.append(True)
        return added

    def connect(self, a, b) -> Edge | None:
        """LOCALPLAN(a, b): the edge if the motion is certified, else None."""
        edge = self.interpolate(a, b, keep_poses=True)
        if edge is None or not self.validate(edge):
            return None
        return edge


class _EdgeState:
    """An edge under certification: its points with their poses, values and step bounds."""

    def __init__(self, edge, q, lp, gp, env, slf, lam_env, lam_self):
        self.edge, self.q, self.lp, self.gp = edge, q, lp, gp
        self.env, self.slf, self.lam_env, self.lam_self = env, slf, lam_env, lam_self
        self.t = edge.params if edge.params is not None else np.linspace(0.0, 1.0, len(q))


class _Split:
    """One round's split of an edge under certification: its failing steps `bad`, the parts
    of each, the new points (inserted after `at`, at parameters tm: configurations qm) and,
    once posed, the edge's rows with them (q, lp, gp), `start` of each split step in those and
    the block `rows` of each; `new`: the new points' slice in the round's batch."""

    def __init__(self, st, bad, parts, at, tm, qm):
        self.st, self.bad, self.parts, self.at, self.tm, self.qm = st, bad, parts, at, tm, qm
        self.new = self.q = self.lp = self.gp = self.start = self.rows = None
