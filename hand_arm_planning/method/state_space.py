# SPDX-License-Identifier: BSD-3-Clause
"""The hand-arm state space (OMPL's StateSpace): distances between configurations and the
interpolation of the motion between two nodes, densified; no collision check here
(method/motion_validator.py certifies the edges it makes).

Two ways to move between two configurations:
- on the constraint: the palm is interpolated linearly in (x, y, z, alpha), the fingers
  linearly in joint space (on the PMD subspace that is linear in the PMD coordinates too,
  Eq. 1 being affine), and the arm follows by IK (`kinematics.follow_arm`: the closed form
  continues the IK branch of the first endpoint, the numeric IK solves each point from the
  joint-space interpolation); the edge is invalid if the branch would change (the last point
  must land on the second endpoint's arm configuration) or a joint would jump;
- in joint space: linear interpolation of all the joints (edges to the start, which is not
  on the constraint, and every edge of the unconstrained baseline).
Edges are densified (`robot.edges.densify`) so that no collision primitive moves more
than `resolution` metres between consecutive configurations (subdivided in place where the
first, uniform pass was not fine enough); each edge keeps its points' interpolation
parameters and how to insert more (`Edge.refine`: on the constraint for constrained edges, on
the straight line for joint-space ones), which its certification and the path's
post-processing use.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.method.constraint import PalmConstraint
from hand_arm_planning.robot.angles import wrap_angle
from hand_arm_planning.robot.edges import densify
from hand_arm_planning.robot.ik import FOLLOW_OK
from hand_arm_planning.robot.system import HandArmSystem

EDGE_STATUSES = ("unchecked", "valid", "invalid")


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
    # path_processing.refine_ends graded its end segments to this many levels (0: not yet).
    ends_refined: int = field(default=0, repr=False, compare=False)
    # MotionValidator.path_clearance_along: its points' exact clearance, per world and target.
    clearance_memo: object = field(default=None, repr=False, compare=False)

    def runs_from(self, q_from: np.ndarray) -> bool:
        """Whether the points start at q_from (nearer their first end than their last)."""
        return bool(np.abs(self.points[0] - q_from).max() <= np.abs(self.points[-1] - q_from).max())

    def oriented(self, q_from: np.ndarray) -> np.ndarray:
        """The points in the direction that starts at q_from."""
        return self.points if self.runs_from(q_from) else self.points[::-1]


def palm_between(pa, pb, t):
    """(x, y, z) (..., 3) and alpha (...) at parameters t of the palm's interpolation from
    pa to pb ((x, y, z, alpha) arrays broadcast against t's shape): linear, the roll the short
    way round (alphas 2 pi apart are the same palm orientation)."""
    t = np.asarray(t, float)[..., None]
    xyz = pa[..., :3] + t * (pb[..., :3] - pa[..., :3])
    alpha = pa[..., 3:] + t * wrap_angle(pb[..., 3:] - pa[..., 3:])
    return xyz, alpha[..., 0]


class HandArmStateSpace:
    """Distance and interpolation between nodes (objects with .q (dof,), .palm (4,) or None
    off the constraint, and optionally .ik_branch)."""

    def __init__(self, system: HandArmSystem, constraint: PalmConstraint | None,
                 resolution: float = 0.005, max_joint_step: float = 0.2, hand_weight: float = 0.5,
                 max_points: int = 4000):
        self.system = system
        self.checker = system.checker
        self.constraint = constraint
        self.resolution = float(resolution)
        self.max_joint_step = float(max_joint_step)
        self.max_points = int(max_points)
        self.weights = np.ones(system.model.dof)
        self.weights[system.hand_index] = hand_weight
        self.local_plans = 0  # interpolations attempted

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
        # The arm continued from a's configuration along the edge (the closed form: a's branch,
        # unwrapped); None on a singularity or branch change (a joint jump), or when b is on
        # another branch (or another turn of a joint).
        code, arm_q = sys_.kinematics.follow_arm(palms, a.q[arm], b.q[arm], self.max_joint_step)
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
        arm_q, best = sys_.kinematics.arm_between(palms, left[:, arm], right[:, arm])
        if np.any(best > self.max_joint_step):
            return None
        q[:, arm] = arm_q
        if not np.all(self.system.model.within_limits(q)):
            return None
        return q

    def _points(self, a, b, constrained: bool, n: int):
        return self.constrained_points(a, b, n) if constrained else self.joint_space_points(a.q, b.q, n)

    def is_constrained(self, a, b) -> bool:
        """Whether the edge a-b moves on the constraint (else linearly in joint space)."""
        return self.constraint is not None and a.palm is not None and b.palm is not None

    def refiner(self, a, b, constrained: bool):
        """refine(t (k,), left (k, dof), right (k, dof)) -> configurations at parameters t of the
        edge from node a to node b (Edge.refine): on the constraint, or on the straight line."""
        if constrained:
            def refine(t, left, right):
                return self.constrained_midpoints(a, b, t, left, right)
        else:
            def refine(t, left, right):
                return a.q + t[:, None] * (b.q - a.q)  # on the straight edge: its segments do not change
        return refine

    def interpolate(self, a, b, keep_poses: bool = False) -> Edge | None:
        """The densified edge from node a to node b, not checked for collision (status
        'unchecked'); None when the interpolation fails (IK branch change, a joint jump,
        more than max_points steps, or a configuration outside the joint limits).

        keep_poses: keep the points' link poses on the edge for its validation (saves one
        forward kinematics; `connect` does it, lazy planners should not: memory)."""
        self.local_plans += 1
        constrained = self.is_constrained(a, b)
        refine = self.refiner(a, b, constrained)
        dense = densify(self.checker, lambda n: self._points(a, b, constrained, n), a.q, b.q,
                        self.resolution, self.max_points, refine=refine)
        if dense is None:
            return None
        q = dense.q
        if len(q) > 2 and not np.all(self.system.model.within_limits(q[1:-1])):
            return None
        return Edge(q, self.path_cost(q), constrained, link_poses=dense.link_poses if keep_poses else None,
                    params=dense.t, refine=refine)

    def configurations_between(self, pairs, t):
        """Configurations of the interpolations of node pairs (a, b) at parameters t (T,),
        not densified: (q (pairs, T, dof), known (pairs,) False where a constrained
        interpolation itself fails at one of them: out of the arm's reach on a's IK branch, or
        the palm too near the target). All pairs in one batch: one IK.

        A constrained edge's configuration at t is that of the palm pose at t on the arm's IK
        branch of a (the branch the interpolation follows; the turn of a joint does not change
        the geometry): a point of the curve whose polyline the densified edge is."""
        t = np.asarray(t, float)
        kin, n_t = self.system.kinematics, len(t)
        arm = self._arm_slice()
        qa = np.array([a.q for a, _ in pairs])[:, None]
        qb = np.array([b.q for _, b in pairs])[:, None]
        q = qa + t[None, :, None] * (qb - qa)  # (pairs, t, dof): the fingers (and joint-space edges)
        known = np.ones(len(pairs), bool)
        idx = [i for i, (a, b) in enumerate(pairs) if self.is_constrained(a, b)]
        if idx:
            c = self.constraint
            pa = np.array([pairs[i][0].palm for i in idx])[:, None]
            pb = np.array([pairs[i][1].palm for i in idx])[:, None]
            xyz, alpha = palm_between(pa, pb, t)  # (k, t, 3), (k, t)
            xyz = xyz.reshape(-1, 3)
            palms = c.palm_pose_on_constraint(xyz, alpha.reshape(-1))
            branch = np.repeat([self.branch(pairs[i][0]) for i in idx], n_t)
            all_constrained = len(idx) == len(pairs)
            sub = q if all_constrained else q[idx]
            arm_q, reach = kin.arm_along(palms, branch, sub[:, :, arm].reshape(len(branch), -1))
            reached = reach.reshape(len(idx), n_t).all(axis=1)
            reached &= c.distance_to_target(xyz).reshape(len(idx), n_t).min(axis=1) >= c.min_distance
            if all_constrained:
                q[:, :, arm] = arm_q.reshape(len(idx), n_t, -1)
            else:
                sub[:, :, arm] = arm_q.reshape(len(idx), n_t, -1)
                q[idx] = sub
            known[np.array(idx)[~reached]] = False  # the interpolation itself decides those
        return q, known

    def _arm_slice(self):
        """The arm's joints in a configuration vector: a slice where they are consecutive (basic
        indexing, no copy), else their indices."""
        arm = self.__dict__.get("_arm_columns")
        if arm is None:
            index = np.asarray(self.system.arm_index)
            consecutive = len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index)))
            arm = slice(int(index[0]), int(index[0]) + len(index)) if consecutive else index
            self._arm_columns = arm
        return arm

    def branch(self, node) -> int:
        """The IK branch of a node's arm (its ik_branch when it has one)."""
        branch = getattr(node, "ik_branch", None)
        if branch is None:
            branch = self.system.kinematics.branch_of(node.q)
        return int(branch)
