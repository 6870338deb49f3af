# SPDX-License-Identifier: BSD-3-Clause
"""How far the robot's collision primitives move along a straight joint-space step.

The motion between two consecutive configurations q0, q1 of a path is the straight joint-space
segment q(s) = q0 + s (q1 - q0), s in [0, 1]. The bound (conservative advancement, after
Schwarzer, Saha and Latombe's exact path checking): a point p of a primitive g moves with
velocity dp/ds = sum_j dtheta_j u_j x (p - o_j) over the moving joints j that carry g (u_j the
axis, o_j a point on it; mimic joints count with their multiplier), so along the segment it
travels at most

    lambda_g = sum_j |dtheta_j| R_jg,        R_jg >= max over s of dist(p(s), axis j).

R_jg: the primitive lies within its box's circumradius r_g of its box centre c_g, and the
distance of c_g to axis j changes only through the joints after j (the axis is fixed in j's
own frame), each moving c_g at most |dtheta_k| L_kg per unit s, where L_kg is a fixed chain
length bounding |c_g - o_k| in every configuration (the sum of the joint origin offsets
from k down to g's link plus c_g's offset in it). With a0, a1 the distances of c_g to the axis
at both ends and mu_jg = sum_{k after j} |dtheta_k| L_kg, the distance at s is at most
min(a0 + s mu, a1 + (1 - s) mu) <= (a0 + a1 + mu) / 2, so

    R_jg = min(L_jg, (a0 + a1 + mu_jg) / 2) + r_g.

Self-collision pairs (a, b) use their relative displacement: the joints both links share move
them rigidly together, so only the joints that carry one of them and not the other count,
lambda_ab = sum_{j carries a only} |dtheta_j| R_ja + sum_{j carries b only} |dtheta_j| R_jb.
`robot/edges.py` certifies motions with these bounds.
"""
from __future__ import annotations

import numpy as np

from hand_arm_planning.robot.kernels.motion import motion_bounds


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
