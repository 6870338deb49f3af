# SPDX-License-Identifier: BSD-3-Clause
"""The motion validator: edges between configurations, densified and certified to keep the
safety margins between their points (docs/safety.md). The collision checker owns it
(`CollisionChecker.motion_validator(margins)`: certify_edges, edge_valid, certify_path, ...),
as Drake's collision checker owns its edges; the planners' local planners call it.

The motion between two consecutive configurations q0, q1 of a path is the straight joint-space
segment q(s) = q0 + s (q1 - q0), s in [0, 1] (what a controller interpolating linearly
between trajectory points executes; see `trajectory.interpolation_deviation` for cubic).
`robot/motion_bound.py` bounds how far any point of each primitive moves along it (lambda_g,
and lambda_ab for a self pair); `robot/margins.py` gives the margins.

Certification (conservative advancement, after Schwarzer, Saha and Latombe's exact path
checking): let e_g = min over obstacles o of (dist(g, o) - margin_go), a function of the
configuration that changes no faster than the points of g move. At s it is at least
max(e_g(q0) - s lambda_g, e_g(q1) - (1 - s) lambda_g) >= (e_g(q0) + e_g(q1) - lambda_g) / 2.
So the segment keeps every margin (distance > margin everywhere on it) when

    lambda_g < e_g(q0) + e_g(q1)     for every primitive g,

and lambda_ab < d_ab(q0) + d_ab(q1) for every checked self pair (margin 0, the checker's
allowed pairs excluded). A segment that fails is split (`certify_edges`: points of the edge's
interpolation are inserted, as many as lambda over the clearances asks, at most MAX_SPLIT - 1
a round) until it passes, a point violates a margin, or the edge would need more than
max_points points. Distances are the checker's exact ones (compiled kernels: closed forms or
GJK to 1e-10 m; fcl for meshes) minus CollisionChecker.DISTANCE_TOLERANCE wherever they are
small enough to matter, lower bounds (bounding spheres, each sphere against the other's box)
elsewhere: both err on the safe side.

Subdividing an edge is done one way for both of its passes (`split_parameters`): the
densification (`densify`: no primitive moves more than a resolution between consecutive
points) and the certification; the inner points are checked coarse to fine
(`bisection_order`) so that an edge through an obstacle is refuted early.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from hand_arm_planning.robot.margins import (Margins, grasped_obstacle, margins_for, nearest_obstacle,
                                             static_geometries)
from hand_arm_planning.robot.motion_bound import MotionBound, motion_bound_for

# The bound and the margins are the certificate's parts; callers of the former single module
# import them from here too.
__all__ = ["MAX_SPLIT", "SPLIT_SAFETY", "Densified", "EdgeCertifier", "EdgeVerdict", "Margins", "Motion",
           "MotionBound", "MotionValidator", "PathCertificate", "bisection_order", "densify", "grasped_obstacle",
           "margins_for", "motion_bound_for", "nearest_obstacle", "split_parameters", "static_geometries"]

# Certification splits a failing step into up to MAX_SPLIT parts at once, SPLIT_SAFETY x as
# many as its bound over its ends' clearances says (the motion within a step is not uniform).
MAX_SPLIT = 16
SPLIT_SAFETY = 1.25
# Densification: sub-steps per step that moves too far, DENSIFY_SAFETY x as many as its
# displacement over the resolution says (5 % to spare).
DENSIFY_SAFETY = 1.05
CONTACT = 1e-9  # a point's test: "is the clearance above this?" (exact distances only near it)


# ------------------------------------------------------------------------------- subdivision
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


def split_parameters(t, steps, parts):
    """Split steps of an interpolation into equal parts of its parameter: steps (k,) the
    indices of the steps (from point i to i + 1) of the parameters t (M,), parts (k,) >= 1.
    Returns (at (n,), tm (n,)): the new points' parameters tm, each to go after point at
    (in order: np.insert(q, at + 1, ...) puts them in place)."""
    parts = np.asarray(parts, int)
    extra = parts - 1
    at = np.repeat(np.asarray(steps, int), extra)
    frac = _ranges(np.ones(len(extra), int), extra) / np.repeat(parts, extra)  # 1/m .. (m-1)/m
    return at, t[at] + frac * (t[at + 1] - t[at])


# ------------------------------------------------------------------------------- densification
@dataclass(frozen=True)
class Densified:
    """A densified interpolation (`densify`): configurations q (M, dof) at interpolation
    parameters t (M,) (0 at the first end, 1 at the last, increasing), with their geometry
    poses (M, G, 4, 4) and link poses (M, L, 4, 4)."""

    q: np.ndarray
    t: np.ndarray
    geometry_poses: np.ndarray
    link_poses: np.ndarray


def densify(checker, points, q_from, q_to, resolution: float, max_points: int = 4000, refine=None):
    """Subdivide an interpolation until no primitive moves more than `resolution` per step
    (`CollisionChecker.displacement_bound`).

    points(n) -> (n+1, dof) configurations at the parameters t = 0, 1/n, ..., 1 from
    q_from to q_to, or None when the interpolation itself fails. The first step count
    comes from the endpoints' displacement. Steps that still move too far are then
    subdivided in place (`split_parameters`) by refine(t (k,), left (k, dof), right (k, dof))
    -> (k, dof) configurations at parameters t between their neighbours, or None (then, and
    without `refine`, the whole interpolation is redone with a larger n): an edge that curves
    only in part gets points only there, and no pass is thrown away.

    Returns a `Densified` (q, t, geometry poses, link poses), or None (the interpolation
    failed, or more than max_points steps would be needed)."""
    resolution = float(resolution)
    ends = checker.displacement_bound(np.stack([q_from, q_to]))
    n = max(2, int(np.ceil(1.5 * float(ends.max()) / resolution)))
    q = None
    while True:
        if q is None:
            if n > max_points:
                return None
            q = points(n)
            if q is None:
                return None
            t = np.linspace(0.0, 1.0, len(q))
            lp = checker.link_poses(q)
            gp = checker.geometry_poses_from_links(lp)
        disp = checker.displacement_bound(geometry_poses=gp)
        worst = float(disp.max()) if len(disp) else 0.0
        if worst <= resolution:
            return Densified(q, t, gp, lp)
        far = np.nonzero(disp > resolution)[0]
        parts = np.ceil(disp[far] * (DENSIFY_SAFETY / resolution)).astype(int)
        if len(q) - 1 + int((parts - 1).sum()) > max_points:
            return None
        new_q = None
        if refine is not None:
            at, tm = split_parameters(t, far, parts)
            new_q = refine(tm, q[at], q[at + 1])
        if new_q is None:  # redo the whole interpolation, finer
            n = int(np.ceil((len(q) - 1) * worst / resolution * 1.1)) + 1
            q = None
            continue
        new_lp = checker.link_poses(new_q)
        new_gp = checker.geometry_poses_from_links(new_lp)
        q = np.insert(q, at + 1, new_q, axis=0)
        t = np.insert(t, at + 1, tm)
        lp = np.insert(lp, at + 1, new_lp, axis=0)
        gp = np.insert(gp, at + 1, new_gp, axis=0)


# ------------------------------------------------------------------------------- certification
@dataclass
class Motion:
    """An edge to certify (`MotionValidator.certify_edges`; any object with these attributes
    will do, e.g. the local planner's Edge): its points (M, dof) from one end to the other,
    both included; params (M,) their interpolation parameters (None: evenly spaced);
    refine(t (k,), left (k, dof), right (k, dof)) -> (k, dof) the interpolation's
    configurations at parameters t between neighbours, or None (refine None: the edge cannot
    be split); link_poses (M, L, 4, 4) of the points if known (saves a forward kinematics)."""

    points: np.ndarray
    params: np.ndarray | None = None
    refine: object = None
    link_poses: np.ndarray | None = None

    @classmethod
    def straight(cls, q0, q1) -> "Motion":
        """The straight joint-space segment q0-q1 (its ends only; split on the segment)."""
        q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
        return cls(np.stack([q0, q1]), np.array([0.0, 1.0]), lambda t, left, right: q0 + t[:, None] * (q1 - q0))


@dataclass(frozen=True)
class EdgeVerdict:
    """`certify_edges`' answer for one edge: valid (every segment certified, every point keeps
    the margins); points (M', dof) and params (M',) the certified points (the edge's with the
    inserted ones) when valid, the edge's own otherwise."""

    valid: bool
    points: np.ndarray
    params: np.ndarray | None


@dataclass
class PathCertificate:
    """What `certify_path` checked and found."""

    points: int
    segments: int
    certified: np.ndarray  # (points - 1,) bool: the segment provably keeps the margins
    point_ok: np.ndarray  # (points,) bool: margins kept and no self-collision at the point
    min_clearance: float  # exact, at the points, to every obstacle but the target (moving parts)
    min_clearance_link: str
    min_clearance_obstacle: str
    min_clearance_index: int
    target_clearance: float | None  # exact minimum to the target at the points (None: no target)
    segment_lower_bound: float  # certified minimum of (distance - margin) between the points

    @property
    def ok(self) -> bool:
        return bool(np.all(self.certified) and np.all(self.point_ok))


class MotionValidator:
    """Certification of edges and paths with given margins (module docstring); one per set of
    margins (`CollisionChecker.motion_validator(margins)`).

    `checked`: the configurations whose clearance `certify_edges` has queried."""

    def __init__(self, checker, margins: Margins | None = None, bound: MotionBound | None = None):
        self.checker = checker
        self.bound = bound or motion_bound_for(checker)
        self.margins = margins if margins is not None else margins_for(checker, 0.0)
        self.pad = self.margins.matrix
        self.pairs = np.arange(len(self.checker.self_pairs))
        self.checked = 0

    def evaluate(self, q):
        """(q (N, dof), link poses, geometry poses): one forward kinematics."""
        q = np.atleast_2d(np.asarray(q, float))
        lp = self.checker.link_poses(q)
        return q, lp, self.checker.geometry_poses_from_links(lp)

    @staticmethod
    def cutoffs(lam_env, lam_self, inside=None):
        """Per point, the value below which its clearance must be exact: a little above the
        bound of either adjacent step (`inside`: (N-1,) False for steps to ignore)."""
        def adjacent(lam):
            lam = lam if inside is None else np.where(inside[:, None], lam, 0.0)
            cut = np.zeros((len(lam) + 1, lam.shape[1]))
            cut[:-1] = lam
            cut[1:] = np.maximum(cut[1:], lam)
            return cut * (1.0 + 1e-9) + 1e-9
        return adjacent(lam_env), adjacent(lam_self)

    def values(self, gp, cut_env, cut_self):
        """Padded clearance e (N, G) and self-pair distances s (N, P) at configurations with
        geometry poses gp, exact below the cutoffs ((N, G), (N, P) or numbers), lower bounds
        above."""
        env, _ = self.checker.geometry_clearance(geometry_poses=gp, padding=self.pad, cutoff=cut_env)
        slf = self.checker.self_clearance(geometry_poses=gp, cutoff=cut_self)  # every checked pair (self.pairs)
        return env, slf

    def points_ok(self, q) -> np.ndarray:
        """(N,) every margin kept and no self-collision at the configurations q (N, dof): the
        clearances at the CONTACT cutoff above 0 (`values`; compiled in one pass where the
        robot and the world have no meshes, `CollisionChecker.margins_kept`)."""
        kept = self.checker.margins_kept(q, self.pad, CONTACT)
        return kept if kept is not None else self.posed_points_ok(self.checker.geometry_poses(q))

    def posed_points_ok(self, gp) -> np.ndarray:
        """`points_ok` of configurations posed as gp (N, G, 4, 4): the clearances at the
        CONTACT cutoff (`values`) above 0."""
        env, slf = self.values(gp, CONTACT, CONTACT)
        return (env > 0).all(axis=1) & (slf > 0).all(axis=1)

    def point_values(self, gp, lam_env, lam_self):
        """values() with the cutoffs of consecutive points' steps lam (N-1, .)."""
        cut_env, cut_self = self.cutoffs(lam_env, lam_self)
        return self.values(gp, cut_env, cut_self)

    def check(self, q, lp=None, gp=None):
        """(point_ok (N,), certified (N-1,), env (N, G), self (N, P), lam_env, lam_self)."""
        if lp is None:
            q, lp, gp = self.evaluate(q)
        lam_env, lam_self = self.bound.bounds(q, lp, gp)
        env, slf = self.point_values(gp, lam_env, lam_self)
        point_ok = np.all(env > 0, axis=1) & np.all(slf > 0, axis=1)
        certified = (np.all(lam_env < env[:-1] + env[1:], axis=1)
                     & np.all(lam_self < slf[:-1] + slf[1:], axis=1))
        return point_ok, certified, env, slf, lam_env, lam_self

    def closest(self, q, cutoff: float = 1.0) -> tuple[list, list]:
        """What a configuration (dof,) is closest to: ([(link, obstacle, distance, margin)] of
        every primitive, smallest distance - margin first, exact where that is below `cutoff`
        m; [(link a, link b)] of the self pairs that touch)."""
        gp = self.checker.geometry_poses(np.asarray(q, float)[None])
        env, nearest = self.checker.geometry_clearance(geometry_poses=gp, padding=self.pad, cutoff=cutoff)
        slf = self.checker.self_clearance(geometry_poses=gp, pairs=self.pairs, cutoff=1e-9)
        links, names = self.checker.geometry_links, self.checker.obstacle_names
        world = []
        for g in np.argsort(env[0]):
            if not np.isfinite(env[0, g]):
                break
            o = nearest[0, g]
            margin = float(self.pad[g, o])
            world.append((links[g], names[o], float(env[0, g]) + margin, margin))
        pairs = self.checker.self_pairs
        return world, [tuple(pairs[p][:2]) for p in np.nonzero(slf[0] <= 0)[0]]

    def describe_point(self, q) -> str:
        """'' when the configuration (dof,) keeps every margin and no self pair touches, else
        which primitive is how close to what (the closest offence first)."""
        world, touching = self.closest(q, cutoff=1e-9)
        out = [f"{link} is {d * 1000:.2f} mm from {obstacle} (margin {margin * 1000:g} mm)"
               for link, obstacle, d, margin in world if d - margin <= 0]
        out += [f"{a} touches {b}" for a, b in touching]
        return "; ".join(out)

    def path_clearance(self, path) -> dict:
        """The exact minimum clearance at the configurations of a path (N, dof): to every
        obstacle but the target, of the moving primitives (min_clearance, _link, _obstacle,
        _index), and to the target (target_clearance; None without a target)."""
        q = np.atleast_2d(np.asarray(path, float))
        names = self.checker.obstacle_names
        target = self.margins.target
        static = [self.checker.geometry_links[g] for g in np.nonzero(static_geometries(self.checker))[0]]
        gp = self.checker.geometry_poses(q)  # one FK for both minima
        d, link, other, k = self.checker.min_clearance(q, exclude_obstacles=[target] if target else [],
                                                       exclude_links=static, geometry_poses=gp)
        out = {"min_clearance": float(d), "min_clearance_link": link, "min_clearance_obstacle": other,
               "min_clearance_index": max(k, 0), "target_object": target, "target_clearance": None}
        if target is not None:
            out["target_clearance"] = float(self.checker.min_clearance(
                q, exclude_obstacles=[n for n in names if n != target], geometry_poses=gp)[0])
        return out

    def path_clearance_along(self, edges) -> dict:
        """`path_clearance` of the path through `edges` [(edge, forward)] (its points, the
        shared ends once, each edge forward or reversed), from each edge's own minimum: those
        are computed once per world and target and kept on the edge (`clearance_memo`, valid
        while its points are the same array), so a path through a kept roadmap's edges pays
        only for its new ones. The index is where the minimum first occurs in the path but
        within a reversed edge (its last occurrence there, where there are ties)."""
        best, where, offset, target_best = np.inf, ("", "", 0), 0, np.inf
        target = self.margins.target
        for edge, forward in edges:
            memo = getattr(edge, "clearance_memo", None)
            if memo is None or memo[0] is not self.checker or memo[1] != target or memo[2] is not edge.points:
                memo = (self.checker, target, edge.points, self.path_clearance(edge.points))
                edge.clearance_memo = memo
            c, n = memo[3], len(edge.points)
            if c["min_clearance"] < best:
                k = c["min_clearance_index"] if forward else n - 1 - c["min_clearance_index"]
                best, where = c["min_clearance"], (c["min_clearance_link"], c["min_clearance_obstacle"], offset + k)
            if c["target_clearance"] is not None:
                target_best = min(target_best, c["target_clearance"])
            offset += n - 1
        return {"min_clearance": float(best), "min_clearance_link": where[0], "min_clearance_obstacle": where[1],
                "min_clearance_index": int(where[2]), "target_object": target,
                "target_clearance": None if target is None else float(target_best)}

    def edge_valid(self, q0, q1, max_points: int = 100000) -> bool:
        """Is the straight joint-space segment q0-q1 certified (`certify_segment`)?"""
        return self.certify_segment(q0, q1, max_points)[0]

    def certify_segment(self, q0, q1, max_points: int = 100000):
        """Certify the straight joint-space segment q0-q1 (`certify_edges` of `Motion.straight`:
        split on the segment where it must be). Returns (certified, points (M, dof): the
        certified points, or the two ends when it is not)."""
        verdict = self.certify_edges([Motion.straight(q0, q1)], max_points)[0]
        return verdict.valid, verdict.points

    def interpolation_check(self, path, deviation) -> dict:
        """Does an interpolation that strays at most `deviation` (M-1, dof) per joint from each
        straight segment of `path` (M, dof) (e.g. trajectory.interpolation_deviation) stay in
        the certified tube? Along a certified segment every primitive keeps
        distance - margin >= slack = (e0 + e1 - lambda) / 2 to every obstacle; the interpolated
        robot is within eps = sum_j |dev_j| (L_jg + r_g) of a configuration on the segment
        (MotionBound.deviation_bound), so its clearance is >= margin + slack - eps.

        Returns eps_max [m] (the largest eps), worst_ratio (max eps / (margin + slack); < 1:
        no contact anywhere) and the segments where the ratio is >= 1."""
        q, lp, gp = self.evaluate(path)
        _, _, env, slf, lam_env, lam_self = self.check(q, lp, gp)
        eps = self.bound.deviation_bound(deviation)  # (M-1, G)
        slack = 0.5 * (env[:-1] + env[1:] - lam_env)
        finite = np.where(np.isfinite(self.pad), self.pad, np.inf)
        room = slack + finite.min(axis=1)[None, :]
        ratio = np.where(room > 0, eps / np.maximum(room, 1e-300), np.inf)
        self_slack = 0.5 * (slf[:-1] + slf[1:] - lam_self)
        a, b = self.checker.self_pair_indices()
        self_ratio = (eps[:, a] + eps[:, b]) / np.maximum(self_slack, 1e-300)
        worst = float(max(ratio.max(initial=0.0), self_ratio.max(initial=0.0)))
        bad = np.nonzero(np.any(ratio >= 1, axis=1) | np.any(self_ratio >= 1, axis=1))[0]
        return {"eps_max": float(eps.max(initial=0.0)), "worst_ratio": worst, "segments_outside": bad.tolist()}

    def certify_path(self, path) -> PathCertificate:
        """Certify every segment of a path (N, dof) and measure its clearance at the points."""
        q, lp, gp = self.evaluate(path)
        point_ok, certified, env, slf, lam_env, lam_self = self.check(q, lp, gp)
        c = self.path_clearance(q)
        seg = np.min(0.5 * (np.concatenate([env[:-1] + env[1:] - lam_env, slf[:-1] + slf[1:] - lam_self], axis=1)),
                     initial=np.inf)
        return PathCertificate(len(q), len(q) - 1, certified, point_ok, c["min_clearance"], c["min_clearance_link"],
                               c["min_clearance_obstacle"], c["min_clearance_index"], c["target_clearance"],
                               float(seg))

    def certify_edges(self, edges, max_points: int = 4000) -> list[EdgeVerdict]:
        """Certify many edges (`Motion`s) in one batch; an `EdgeVerdict` per edge.

        Stage 1: the coarse eighth of every edge's inner points (in bisection order), one
        forward kinematics and one distance query for all; an edge with a point inside a margin
        is refuted. Stage 2: every other point of the survivors, then the segment test (the
        configuration-dependent step bound); the segments that fail are split in rounds
        (`_split_rounds`; all edges' new points of a round in one batch)."""
        edges = list(edges)
        verdicts: list = [None] * len(edges)
        if not edges:
            return verdicts
        checker = self.checker
        sizes = [len(e.points) for e in edges]
        offs = np.concatenate([[0], np.cumsum(sizes)])
        q = np.concatenate([e.points for e in edges])
        if all(e.link_poses is not None for e in edges):
            lp = np.concatenate([e.link_poses for e in edges])
        else:
            lp = checker.link_poses(q)  # one FK for all edges
        gp = checker.geometry_poses_from_links(lp)
        # Stage 1: the coarse inner points. Is one inside a margin? (fcl only near 0)
        none = [np.zeros(0, int)]
        coarse = []
        for i in range(len(edges)):
            order = bisection_order(sizes[i] - 2) + 1
            coarse.append(offs[i] + order[:max(1, len(order) // 8)] if len(order) else none[0])
        coarse = np.concatenate(coarse + none)
        alive = np.ones(len(edges), bool)
        if len(coarse):
            self.checked += len(coarse)
            bad = ~self.posed_points_ok(gp[coarse])
            alive[np.searchsorted(offs, coarse[bad], side="right") - 1] = False
        for i in np.nonzero(~alive)[0]:
            verdicts[i] = EdgeVerdict(False, edges[i].points, edges[i].params)
        live = np.nonzero(alive)[0]
        if len(live) == 0:
            return verdicts
        # Stage 2: every point of the survivors, with the configuration-dependent step bound
        # (compiled, from the poses at hand): its cutoffs are tighter than the configuration-
        # free bound's, so fewer distances need to be exact (12-14 % less certification time
        # than that bound first and this one where it failed; the same steps certified).
        if len(live) < len(edges):  # (the poses are large: not copied when every edge is alive)
            idx = np.concatenate([np.arange(offs[i], offs[i + 1]) for i in live])
            q, lp, gp = q[idx], lp[idx], gp[idx]
        loffs = np.concatenate([[0], np.cumsum([sizes[i] for i in live])])
        inside = np.ones(len(q) - 1, bool)
        inside[loffs[1:-1] - 1] = False  # steps from one edge's last point to the next's first
        lam_env, lam_self = self.bound.bounds(q, lp, gp)
        cut_env, cut_self = self.cutoffs(lam_env, lam_self, inside)
        self.checked += len(q)
        env, slf = self.values(gp, cut_env, cut_self)
        point_ok = (env > 0).all(axis=1) & (slf > 0).all(axis=1)  # (array methods: no numpy wrapper call)
        states = []
        for k, i in enumerate(live):
            a, b = loffs[k], loffs[k + 1]
            if not point_ok[a:b].all():
                verdicts[i] = EdgeVerdict(False, edges[i].points, edges[i].params)
                continue
            states.append(_EdgeState(i, edges[i], q[a:b], env[a:b], slf[a:b], lam_env[a:b - 1], lam_self[a:b - 1]))
        self._split_rounds(states, verdicts, max_points)
        return verdicts

    def _split_rounds(self, states, verdicts, max_points: int) -> None:
        """Certify the segments of the edges under certification; split those that fail, in
        batched rounds, writing each edge's verdict.

        A failing step (its motion bound lambda not below the two ends' clearances e0 + e1) is
        split into m = ceil(SPLIT_SAFETY x max lambda / (e0 + e1)) equal parts (2 to
        MAX_SPLIT) of its interpolation in one round, where plain bisection would need about
        log2 of that many rounds: a round costs far more than its points (near the grasp,
        where the hand is a fraction of a millimetre from the target, up to 9 rounds). A step
        that passes stays certified (its ends and bound do not change), so a round tests only
        the sub-steps of the steps split in the round before (`_EdgeState`: their bounds and
        their ends' values; the edge's points and parameters in full)."""
        checker = self.checker
        while states:
            work = []
            for st in states:
                den_e = st.e0 + st.e1
                den_s = st.s0 + st.s1
                bad = np.nonzero(~((st.lam_env < den_e).all(axis=1) & (st.lam_self < den_s).all(axis=1)))[0]
                if len(bad) == 0:
                    verdicts[st.index] = EdgeVerdict(True, st.q, st.t)
                    continue
                # Every point keeps its margins here (e > 0), so the ratios are finite.
                ratio = np.maximum((st.lam_env[bad] / den_e[bad]).max(axis=1, initial=0.0),
                                   (st.lam_self[bad] / den_s[bad]).max(axis=1, initial=0.0))
                parts = np.clip(np.ceil(ratio * SPLIT_SAFETY), 2, MAX_SPLIT).astype(int)
                if len(st.q) + int((parts - 1).sum()) > max_points or st.edge.refine is None:
                    # too many points, or an edge that cannot be refined
                    verdicts[st.index] = EdgeVerdict(False, st.edge.points, st.edge.params)
                    continue
                steps = st.steps[bad]
                at, tm = split_parameters(st.t, steps, parts)
                qm = st.edge.refine(tm, st.q[at], st.q[at + 1])
                if qm is None:
                    verdicts[st.index] = EdgeVerdict(False, st.edge.points, st.edge.params)
                else:
                    work.append(_Split(st, bad, steps, parts, at, tm, qm))
            if not work:
                return
            # Each split step as a block of its end points with the new points between them
            # (rows of the edge with its new points inserted); one FK for all blocks of all
            # edges (the end points' poses computed again: cheaper than carrying every point's
            # poses from round to round) and one bound computation, the steps across blocks
            # dropped.
            for w in work:
                w.q = np.insert(w.st.q, w.at + 1, w.qm, axis=0)
                w.start = w.steps + _offsets(w.parts - 1)  # each split step's first point, new indices
                w.rows = _ranges(w.start, w.parts + 1)
            q_rows = np.concatenate([w.q[w.rows] for w in work])
            lp_rows = checker.link_poses(q_rows)
            gp_rows = checker.geometry_poses_from_links(lp_rows)
            lam_e_rows, lam_s_rows = self.bound.bounds(q_rows, lp_rows, gp_rows)
            all_parts = np.concatenate([w.parts for w in work])
            keep = np.ones(len(lam_e_rows), bool)
            keep[(np.cumsum(all_parts + 1) - 1)[:-1]] = False  # each block's last row to the next block
            lam_e_sub, lam_s_sub = lam_e_rows[keep], lam_s_rows[keep]  # the sub-steps, block by block
            # Cutoffs of the new points: a little above their two sub-steps' bounds.
            inner = _ranges(_offsets(all_parts), all_parts - 1)
            cut_e = np.maximum(lam_e_sub[inner], lam_e_sub[inner + 1]) * (1 + 1e-9) + 1e-9
            cut_s = np.maximum(lam_s_sub[inner], lam_s_sub[inner + 1]) * (1 + 1e-9) + 1e-9
            new_rows = _ranges(_offsets(all_parts + 1) + 1, all_parts - 1)  # the blocks' inner rows
            self.checked += len(new_rows)
            em, sm = self.values(gp_rows[new_rows], cut_e, cut_s)
            nxt, sub_pos, new_pos = [], 0, 0
            for w in work:
                st, n_sub = w.st, int(w.parts.sum())
                new = slice(new_pos, new_pos + len(w.at))
                new_pos += len(w.at)
                e_m, s_m = em[new], sm[new]
                if not ((e_m > 0).all() and (s_m > 0).all()):
                    verdicts[st.index] = EdgeVerdict(False, st.edge.points, st.edge.params)
                else:
                    # The next round's candidates: the sub-steps, each block's values its split
                    # step's two ends with the new points between them.
                    first = _offsets(w.parts + 1)  # each block's first row
                    mid = _ranges(first + 1, w.parts - 1)
                    heads = _ranges(first, w.parts)  # each sub-step's first row
                    st.e0, st.e1 = _block_values(st.e0[w.bad], st.e1[w.bad], e_m, first, w.parts, mid, heads)
                    st.s0, st.s1 = _block_values(st.s0[w.bad], st.s1[w.bad], s_m, first, w.parts, mid, heads)
                    st.lam_env = lam_e_sub[sub_pos:sub_pos + n_sub]
                    st.lam_self = lam_s_sub[sub_pos:sub_pos + n_sub]
                    st.steps = _ranges(w.start, w.parts)
                    st.q, st.t = w.q, np.insert(st.t, w.at + 1, w.tm)
                    nxt.append(st)
                sub_pos += n_sub
            states = nxt


def _block_values(v0, v1, v_new, first, parts, mid, heads):
    """(values at the first ends, at the last ends) of the sub-steps of split steps: block by
    block, a split step's first end's values v0, its new points' v_new, its last end's v1."""
    rows = np.empty((len(first) + int(parts.sum()), v0.shape[1]))
    rows[first] = v0
    rows[first + parts] = v1
    rows[mid] = v_new
    return rows[heads], rows[heads + 1]


EdgeCertifier = MotionValidator  # the former name (callers and docs before issue 20 point 11)


class _EdgeState:
    """An edge under certification (`index` in the batch): its points q and parameters t, and
    the steps still to certify (`steps`: indices into them) with their bounds lam_env, lam_self
    and their ends' values e0, e1 (env) and s0, s1 (self pairs)."""

    def __init__(self, index, edge, q, env, slf, lam_env, lam_self):
        self.index, self.edge, self.q = index, edge, q
        self.steps = np.arange(len(q) - 1)
        self.e0, self.e1, self.s0, self.s1 = env[:-1], env[1:], slf[:-1], slf[1:]
        self.lam_env, self.lam_self = lam_env, lam_self
        self.t = edge.params if edge.params is not None else np.linspace(0.0, 1.0, len(q))


class _Split:
    """One round's split of an edge under certification: its failing candidates `bad` (the
    steps `steps` of its points), the parts of each, the new points (inserted after `at`, at
    parameters tm: configurations qm) and the edge's points with them (q), `start` of each
    split step in those and the block `rows` of each."""

    def __init__(self, st, bad, steps, parts, at, tm, qm):
        self.st, self.bad, self.steps, self.parts, self.at, self.tm, self.qm = st, bad, steps, parts, at, tm, qm
        self.q = self.start = self.rows = None
