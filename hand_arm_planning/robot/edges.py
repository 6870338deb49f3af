# SPDX-License-Identifier: BSD-3-Clause
"""Certified motions: a safety margin kept along a path, proved between the checked points.

The motion between two consecutive configurations q0, q1 of a path is the straight joint-space
segment q(s) = q0 + s (q1 - q0), s in [0, 1] (what a controller interpolating linearly
between trajectory points executes; see `trajectory.interpolation_deviation` for cubic).

The bound (conservative advancement, after Schwarzer, Saha and Latombe's exact path checking):
a point p of a primitive g moves with velocity dp/ds = sum_j dtheta_j u_j x (p - o_j) over the
moving joints j that carry g (u_j the axis, o_j a point on it; mimic joints count with their
multiplier), so along the segment it travels at most

    lambda_g = sum_j |dtheta_j| R_jg,        R_jg >= max over s of dist(p(s), axis j).

R_jg: the primitive lies within its box's circumradius r_g of its box centre c_g, and the
distance of c_g to axis j changes only through the joints after j (the axis is fixed in j's
own frame), each moving c_g at most |dtheta_k| L_kg per unit s, where L_kg is a fixed chain
length bounding |c_g - o_k| in every configuration (the sum of the joint origin offsets
from k down to g's link plus c_g's offset in it). With a0, a1 the distances of c_g to the axis
at both ends and mu_jg = sum_{k after j} |dtheta_k| L_kg, the distance at s is at most
min(a0 + s mu, a1 + (1 - s) mu) <= (a0 + a1 + mu) / 2, so

    R_jg = min(L_jg, (a0 + a1 + mu_jg) / 2) + r_g.

Certification: let e_g = min over obstacles o of (dist(g, o) - margin_go), a function of the
configuration that changes no faster than the points of g move. At s it is at least
max(e_g(q0) - s lambda_g, e_g(q1) - (1 - s) lambda_g) >= (e_g(q0) + e_g(q1) - lambda_g) / 2.
So the segment keeps every margin (distance > margin everywhere on it) when

    lambda_g < e_g(q0) + e_g(q1)     for every primitive g,

and a segment that fails is split (the local planner inserts points of its interpolation:
as many as lambda over the clearances asks, at most MAX_SPLIT - 1 a round) until it passes or a
point violates a margin. Self-collision pairs (a, b)
(margin 0, the checker's allowed pairs excluded) use the same test with their relative
displacement: the joints both links share move them rigidly together, so only the joints
that carry one of them and not the other count, lambda_ab = sum_{j carries a only} |dtheta_j|
R_ja + sum_{j carries b only} |dtheta_j| R_jb. Distances are the checker's exact ones (compiled kernels:
closed forms or GJK to 1e-10 m; fcl for meshes) minus CollisionChecker.DISTANCE_TOLERANCE
wherever they are small enough to matter, lower bounds (bounding spheres, each sphere against
the other's box) elsewhere: both err on the safe side.

Margins (`Margins`): `padding` between every moving primitive and every obstacle;
`target_padding` between the hand's primitives and the target object (the one being
grasped); for the target, a goal that sits closer than its margin relaxes that margin to
half the goal's distance, per primitive (the goal must be contact-free, never inside the
margin of another obstacle). Primitives no joint moves (the fixed base) keep margin 0: the
scene puts them where they are.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.robot.kernels.motion import motion_bounds
from hand_arm_planning.yamlio import excerpt


# ------------------------------------------------------------------------------- motion bound
def motion_bound_for(checker) -> "MotionBound":
    """The checker's MotionBound (`CollisionChecker.motion_bound`): built once per robot, a
    few ms; every plan's certifiers use it."""
    return checker.motion_bound


class MotionBound:
    """lambda_g (world) and lambda_ab (relative) of straight joint-space steps (see above)."""

    def __init__(self, checker):
        model = checker.model
        self.checker = checker
        moving = [j for j in model.joints if j.type != "fixed"]
        self.joint_names = [j.name for j in moving]
        self._child = np.array([model.link_index[j.child] for j in moving], int)
        self._axis = np.array([j.axis for j in moving], float).reshape(-1, 3)
        self._prismatic = np.array([j.type == "prismatic" for j in moving], bool)
        src, mult = [], []
        for j in moving:
            if j.mimic is not None:
                src.append(model.joint_index(j.mimic))
                mult.append(j.multiplier)
            else:
                src.append(model.joint_index(j.name))
                mult.append(1.0)
        self._src, self._mult = np.array(src, int), np.array(mult, float)
        jindex = {j.name: i for i, j in enumerate(moving)}

        links = checker.geometry_links
        g_count, j_count = len(links), len(moving)
        # Chain of each geometry's link: the joints from the root down, fixed ones included.
        carries = np.zeros((j_count, g_count), bool)
        depth = np.zeros(j_count, int)
        length = np.zeros((j_count, g_count))  # L_jg: fixed bound of |c_g - o_j|
        q0 = np.clip(np.zeros(model.dof), model.lower, model.upper)
        lp0 = checker.link_poses(q0)[0]
        gp0 = checker.geometry_poses_from_links(lp0[None])[0]
        for g, link in enumerate(links):
            chain = []
            name = link
            while name in model.parent_joint:
                j = model.parent_joint[name]
                chain.append(j)
                name = j.parent
            chain.reverse()  # root first
            offset = float(np.linalg.norm(gp0[g, :3, 3] - lp0[model.link_index[link], :3, 3]))
            below = offset  # sum of the origin offsets strictly below the current joint
            for j in reversed(chain):
                if j.type != "fixed":
                    carries[jindex[j.name], g] = True
                    length[jindex[j.name], g] = below
                below += float(np.linalg.norm(j.origin[:3, 3]))
            for d, j in enumerate(chain):
                if j.type != "fixed":
                    depth[jindex[j.name]] = d
        self.carries = carries
        self.length = length
        self.radius = checker.geometry_radius
        # The chain layout used by the bounds: per primitive its moving joints root first,
        # padded to K with a dummy joint (index J, step 0).
        chains = [sorted(np.nonzero(carries[:, g])[0], key=lambda j: depth[j]) for g in range(g_count)]
        k_max = max([len(c) for c in chains] + [1])
        self._chain = np.full((g_count, k_max), j_count, int)
        for g, c in enumerate(chains):
            self._chain[g, :len(c)] = c
        real = self._chain < j_count
        lengths = np.vstack([length, np.zeros((1, g_count))])
        self._chain_length = np.where(real, lengths[self._chain, np.arange(g_count)[:, None]], 0.0)  # (G, K)
        self._chain_prismatic = np.append(self._prismatic, False)[self._chain]
        # Self pairs: the number of moving joints both chains share (a common prefix of both).
        ia, ib = checker.self_pair_indices()
        self._pair_a, self._pair_b = ia, ib
        self._kernel_args = None  # the compiled bounds' arrays, packed on first use
        self._shared = np.array([int(np.sum(carries[:, a] & carries[:, b])) for a, b in zip(ia, ib)], int)

    def joint_steps(self, q) -> np.ndarray:
        """(N-1, J) |dtheta_j| of every moving joint (mimic joints with their multiplier)."""
        q = np.asarray(q, float)
        return np.abs(np.diff(q[:, self._src], axis=0) * self._mult)

    def contributions(self, q, link_poses, geometry_poses) -> np.ndarray:
        """(N-1, G, K) |dtheta_j| R_jg of every step, primitive and joint of its chain (root
        first; `_chain` says which joint, padding contributes 0)."""
        steps = self.joint_steps(q)
        g_count, k_max = self._chain.shape
        if len(steps) == 0:
            return np.zeros((0, g_count, k_max))
        frames = link_poses[:, self._child]  # (N, J, 4, 4): each joint's frame (its child link's)
        o = np.concatenate([frames[..., :3, 3], np.zeros((len(q), 1, 3))], axis=1)[:, self._chain]
        axes = np.einsum("njab,jb->nja", frames[..., :3, :3], self._axis)
        u = np.concatenate([axes, np.zeros((len(q), 1, 3))], axis=1)[:, self._chain]  # (N, G, K, 3)
        v = geometry_poses[..., :3, 3][:, :, None, :] - o
        along = (v * u).sum(axis=-1)
        perp = np.sqrt(np.clip((v * v).sum(axis=-1) - along ** 2, 0.0, None))  # (N, G, K)
        st = np.concatenate([steps, np.zeros((len(steps), 1))], axis=1)[:, self._chain]  # (N-1, G, K)
        moved = st * self._chain_length  # joint k moves the box centre at most this much
        # mu at position k: the joints below it on the chain.
        mu = np.cumsum(moved[:, :, ::-1], axis=2)[:, :, ::-1] - moved
        reach = np.minimum(self._chain_length, 0.5 * (perp[:-1] + perp[1:] + mu)) + self.radius[None, :, None]
        reach = np.where(self._chain_prismatic, 1.0, reach)
        return st * reach

    def bounds(self, q, link_poses=None, geometry_poses=None):
        """(lambda (N-1, G) world, lambda (N-1, P) relative for the checker's self pairs).

        Without poses: the configuration-free bound R_jg = L_jg + r_g (no FK, larger). With
        poses: compiled (`kernels/motion.py` `motion_bounds`); `bounds_reference` is the numpy version."""
        if link_poses is None:
            st = np.concatenate([self.joint_steps(q), np.zeros((len(q) - 1, 1))], axis=1)[:, self._chain]
            c = st * np.where(self._chain_prismatic, 1.0, self._chain_length + self.radius[:, None])
            return self._sum_bounds(c)
        steps = np.ascontiguousarray(self.joint_steps(q))
        n, g_count, p_count = max(len(steps), 0), self.carries.shape[1], len(self._pair_a)
        world, rel = np.empty((n, g_count)), np.empty((n, p_count))
        if n:
            if self._kernel_args is None:
                self._kernel_args = (np.ascontiguousarray(self._child, np.int64), np.ascontiguousarray(self._axis),
                                     np.ascontiguousarray(self._prismatic), np.ascontiguousarray(self._chain, np.int64),
                                     np.ascontiguousarray(self.length), np.ascontiguousarray(self.radius),
                                     np.ascontiguousarray(self._pair_a, np.int64),
                                     np.ascontiguousarray(self._pair_b, np.int64),
                                     np.ascontiguousarray(self._shared, np.int64))
            ch, ax, pr, chain, ln, rd, pa, pb, sh = self._kernel_args
            motion_bounds(steps, ch, ax, pr, chain, ln, rd, np.ascontiguousarray(link_poses, dtype=float),
                          np.ascontiguousarray(geometry_poses, dtype=float), pa, pb, sh, world, rel)
        return world, rel

    def bounds_reference(self, q, link_poses, geometry_poses):
        """`bounds` with poses, in numpy (the reference the compiled kernel is tested against)."""
        return self._sum_bounds(self.contributions(q, link_poses, geometry_poses))

    def _sum_bounds(self, c):
        """World and relative bounds from per-chain contributions c (N-1, G, K)."""
        world = c.sum(axis=2)
        # Suffix sums along each chain: the joints below the shared prefix of a pair's chains.
        tail = np.concatenate([np.cumsum(c[:, :, ::-1], axis=2)[:, :, ::-1], np.zeros(c.shape[:2] + (1,))], axis=2)
        rel = tail[:, self._pair_a, self._shared] + tail[:, self._pair_b, self._shared]
        return world, rel

    def step_bounds(self, left, right, lp_left, lp_right, gp_left, gp_right):
        """bounds() of k independent steps left[i] -> right[i] (arrays with a leading k)."""
        k = len(left)
        def inter(a, b): return np.stack([a, b], axis=1).reshape((2 * k,) + a.shape[1:])
        world, rel = self.bounds(inter(left, right), inter(lp_left, lp_right), inter(gp_left, gp_right))
        return world[::2], rel[::2]

    def world_bound(self, q) -> np.ndarray:
        """(N-1, G) lambda_g of the straight steps between the rows of q (N, dof)."""
        q = np.atleast_2d(np.asarray(q, float))
        lp = self.checker.link_poses(q)
        return self.bounds(q, lp, self.checker.geometry_poses_from_links(lp))[0]

    def deviation_bound(self, dq) -> np.ndarray:
        """(M, G) how far any point of each primitive can lie from where it would be if the
        configuration were off by at most |dq| (M, dof) per joint: sum_j |dq_j| (L_jg + r_g),
        valid in every configuration (the fixed chain lengths)."""
        d = np.abs(np.atleast_2d(dq))[:, self._src] * np.abs(self._mult)
        reach = np.where(self._prismatic[:, None], 1.0, self.length + self.radius[None])
        return d @ (reach * self.carries)


# ------------------------------------------------------------------------------- margins
@dataclass
class Margins:
    """Safety margins [m] of each robot primitive against each obstacle.

    matrix: (G, O) the margins used (goal relaxation applied); target: the target obstacle's
    name (None: no target); padding / target_padding: the requested values."""

    padding: float
    target_padding: float
    target: str | None
    matrix: np.ndarray
    relaxed: list = field(default_factory=list)  # (link, obstacle, margin) relaxed at the goal
    target_source: str = "none"  # where `target` came from: 'target_object', 'goal hand', 'target_point', 'none'

    def describe(self) -> str:
        t = f", target {self.target!r} {self.target_padding * 1000:g} mm for the hand" if self.target else ""
        return f"padding {self.padding * 1000:g} mm{t}"


def static_geometries(checker) -> np.ndarray:
    """(G,) True for the primitives that no joint moves (the robot's fixed base)."""
    model = checker.model
    out = []
    for link in checker.geometry_links:
        moving = False
        while link in model.parent_joint:
            j = model.parent_joint[link]
            moving |= j.type != "fixed"
            link = j.parent
        out.append(not moving)
    return np.array(out, bool)


def nearest_obstacle(checker, point) -> str | None:
    """The name of the obstacle nearest to a point (distance 0 inside it; ties: the first)."""
    d = checker.point_distances(point)
    return checker.obstacle_names[int(np.argmin(d))] if len(d) else None


def grasped_obstacle(checker, goal) -> str | None:
    """The obstacle the hand grasps at the goal configuration: of the obstacles nearest to
    some hand primitive, the one the hand's primitives are nearest to on average (distances
    clipped at 0: touched counts as enclosed). Fingers closed around a can are all within a
    few mm of it, while the table under it is near the fingertips only. None without obstacles."""
    names = checker.obstacle_names
    if not names:
        return None
    q = np.asarray(goal, float)[None]
    hand = checker.geometry_is_hand
    _, nearest = checker.geometry_clearance(q, 0.0)
    best, best_score = None, np.inf
    for o in dict.fromkeys(int(i) for i in nearest[0][hand]):  # first-seen order: ties keep the first
        only = checker.padding_matrix(0.0, [n for k, n in enumerate(names) if k != o])
        d = checker.geometry_clearance(q, only)[0][0][hand]
        score = float(np.clip(d, 0.0, None).mean())
        if score < best_score:
            best, best_score = names[o], score
    return best


def margins_for(checker, padding: float, target_padding: float = 0.0, target_object: str | None = None,
                target_point=None, goal=None) -> Margins:
    """The margins of a planning problem (see the module docstring).

    target_object: the obstacle being grasped (an explicit choice); None: the one the goal's
    hand grasps (`grasped_obstacle`) when a goal is given, else the one nearest to
    target_point (if given), else no target. goal: the goal configuration, whose distance to
    the target relaxes the target's margin where it is smaller. Margins.target_source says
    which rule chose the target. ValueError names a bad value."""
    values = {}
    for name, v in (("padding", padding), ("target_padding", target_padding)):
        try:
            fv = float(v)
        except (TypeError, ValueError):
            fv = np.nan
        if isinstance(v, bool) or not np.isfinite(fv) or fv < 0:
            raise ValueError(f"{name} must be a number >= 0 (m), got {excerpt(v)}")
        values[name] = fv
    padding, target_padding = values["padding"], values["target_padding"]
    names = checker.obstacle_names
    if target_object is not None and target_object not in names:
        raise ValueError(f"target_object {target_object!r} is not an obstacle of the scene; "
                         f"its obstacles are {names}")
    target, source = target_object, "target_object"
    if target is None and goal is not None:
        target, source = grasped_obstacle(checker, goal), "goal hand"
    elif target is None and target_point is not None:
        target, source = nearest_obstacle(checker, target_point), "target_point"
    if target is None:
        source = "none"
    pad = np.full((len(checker.geometry_links), len(names)), padding)
    relaxed = []
    if target is not None:
        t = names.index(target)
        pad[checker.geometry_is_hand, t] = target_padding
        if goal is not None:
            only_target = checker.padding_matrix(0.0, [n for n in names if n != target])
            d = checker.geometry_clearance(np.asarray(goal, float)[None], only_target)[0][0]
            for g in np.nonzero(d < pad[:, t])[0]:
                pad[g, t] = 0.5 * max(float(d[g]), 0.0)
                relaxed.append((checker.geometry_links[g], target, float(pad[g, t])))
    pad[static_geometries(checker)] = 0.0
    return Margins(padding, target_padding, target, pad, relaxed, source)


# ------------------------------------------------------------------------------- certification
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


class EdgeCertifier:
    """Certification of paths and of edges' segments with given margins (module docstring)."""

    def __init__(self, checker, margins: Margins | None = None, bound: MotionBound | None = None):
        self.checker = checker
        self.bound = bound or motion_bound_for(checker)
        self.margins = margins if margins is not None else margins_for(checker, 0.0)
        self.pad = self.margins.matrix
        self.pairs = np.arange(len(self.checker.self_pairs))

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
        geometry poses gp, exact below the cutoffs (N, G), (N, P), lower bounds above."""
        env, _ = self.checker.geometry_clearance(geometry_poses=gp, padding=self.pad, cutoff=cut_env)
        slf = self.checker.self_clearance(geometry_poses=gp, pairs=self.pairs, cutoff=cut_self)
        return env, slf

    def points_ok(self, q) -> np.ndarray:
        """(N,) every margin kept and no self-collision at the configurations q (N, dof)."""
        gp = self.checker.geometry_poses(q)
        n = len(gp)
        env, slf = self.values(gp, np.full((n, gp.shape[1]), 1e-9), np.full((n, len(self.pairs)), 1e-9))
        return np.all(env > 0, axis=1) & np.all(slf > 0, axis=1)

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
        d, link, other, k = self.checker.min_clearance(q, exclude_obstacles=[target] if target else [],
                                                       exclude_links=static)
        out = {"min_clearance": float(d), "min_clearance_link": link, "min_clearance_obstacle": other,
               "min_clearance_index": max(k, 0), "target_object": target, "target_clearance": None}
        if target is not None:
            out["target_clearance"] = float(self.checker.min_clearance(
                q, exclude_obstacles=[n for n in names if n != target])[0])
        return out

    def certify_segment(self, q0, q1, max_points: int = 100000):
        """Conservative advancement on the straight joint-space segment q0-q1: bisect the
        steps that are not certified until all are, or a point violates a margin, or more
        than max_points would be needed. Returns (certified, points (M, dof))."""
        q = np.stack([np.asarray(q0, float), np.asarray(q1, float)])
        while True:
            point_ok, certified = self.check(q)[:2]
            if not np.all(point_ok):
                return False, q
            if np.all(certified):
                return True, q
            bad = np.nonzero(~certified)[0]
            if len(q) + len(bad) > max_points:
                return False, q
            q = np.insert(q, bad + 1, 0.5 * (q[bad] + q[bad + 1]), axis=0)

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
