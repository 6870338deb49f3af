"""Local planners (the paper's LOCALPLAN) for the hand-arm system, and edge densification.

Two ways to move between two configurations:
- on the constraint: the palm is interpolated linearly in (x, y, z, alpha), the fingers
  linearly in joint space (on the PMD subspace that is linear in the PMD coordinates too,
  Eq. 1 being affine), and the arm follows by closed-form IK, continuing the IK branch of
  the first endpoint; the edge is invalid if the branch would change (the last point must
  land on the second endpoint's arm configuration) or a joint would jump;
- in joint space: linear interpolation of all 19 joints (edges to the start, which is not
  on the constraint, and every edge of the unconstrained baseline).
Edges are densified (`CollisionChecker.densify`) so that no collision primitive moves more
than `resolution` metres between consecutive checked configurations, and checked
coarse-to-fine (bisection order) so that collisions are found early.

The work is split for lazy planners: `interpolate(a, b)` builds the densified Edge without
any collision check (None when the interpolation itself fails: IK branch change, a joint
jump, joint limits), `validate(edge)` checks it once and caches the answer in
`edge.status`, `validate_many(edges)` checks many edges in one batch (one forward
kinematics and one collision call per stage for all of them), and `connect(a, b)` is both.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.method.constraint import PalmConstraint
from hand_arm_planning.robot.system import HandArmSystem


EDGE_STATUSES = ("unchecked", "valid", "invalid")


@dataclass
class Edge:
    points: np.ndarray  # (M, dof) from the first endpoint to the second, both included
    cost: float
    constrained: bool
    status: str = "unchecked"  # 'unchecked' | 'valid' | 'invalid' (set by validate)
    # The points' geometry poses, kept from the densification only until the edge is
    # validated (connect uses them; lazy planners do not keep them: memory).
    geometry_poses: np.ndarray | None = field(default=None, repr=False, compare=False)

    def oriented(self, q_from: np.ndarray) -> np.ndarray:
        """The points in the direction that starts at q_from."""
        if np.abs(self.points[0] - q_from).max() <= np.abs(self.points[-1] - q_from).max():
            return self.points
        return self.points[::-1]


def bisection_order(n: int) -> np.ndarray:
    """Indices 0..n-1 ordered coarse to fine: the middle, then the middles of each half, ..."""
    out, queue = [], deque([(0, n - 1)])
    while queue:
        lo, hi = queue.popleft()
        if lo > hi:
            continue
        mid = (lo + hi) // 2
        out.append(mid)
        queue.append((lo, mid - 1))
        queue.append((mid + 1, hi))
    return np.array(out, int)


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


class HandArmLocalPlanner:
    """Validity of the motion between two nodes: interpolate, validate, connect."""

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
        self.collision_checks = 0  # configurations checked for collision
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
        pa, pb = a.palm, b.palm
        xyz = pa[:3] + t[:, None] * (pb[:3] - pa[:3])
        # Roll the short way round: alphas 2 pi apart are the same palm orientation.
        alpha = pa[3] + t * _wrap(pb[3] - pa[3])
        if np.any(c.distance_to_target(xyz) < c.min_distance):
            return None
        palms = c.palm_pose_on_constraint(xyz, alpha)
        q = a.q + t[:, None] * (b.q - a.q)  # fingers linear; the arm is replaced below
        arm = sys_.arm_index
        branches, reach = sys_.kinematics.arm_branches(palms)
        # The branch of the first endpoint, followed along the edge with unwrapped angles.
        first = np.abs(_wrap(branches[0] - a.q[arm])).max(axis=1)
        first[~reach[0]] = np.inf
        bi = int(np.argmin(first))
        if first[bi] > 1e-6 or not np.all(reach[:, bi]):
            return None
        steps = _wrap(np.diff(branches[:, bi], axis=0))
        if np.abs(steps).max() > self.max_joint_step:
            return None  # a singularity or a branch change makes the arm jump
        arm_q = a.q[arm] + np.concatenate([np.zeros((1, 6)), np.cumsum(steps, axis=0)])
        if np.abs(arm_q[-1] - b.q[arm]).max() > 1e-6:
            return None  # b lies on another branch (or another turn of joints 4 and 6)
        q[:, arm] = arm_q
        q[0], q[-1] = a.q, b.q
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

        keep_poses: keep the points' geometry poses on the edge for its validation (saves one
        forward kinematics; `connect` does it, lazy planners should not: memory)."""
        self.local_plans += 1
        constrained = self.is_constrained(a, b)
        dense = self.checker.densify(lambda n: self._points(a, b, constrained, n), a.q, b.q,
                                     self.resolution, self.max_points)
        if dense is None:
            return None
        q, gp = dense
        if len(q) > 2 and not np.all(self.system.model.within_limits(q[1:-1])):
            return None
        return Edge(q, self.path_cost(q), constrained, geometry_poses=gp if keep_poses else None)

    # ---------------------------------------------------------------- validation
    def validate(self, edge: Edge) -> bool:
        """Collision check of an edge's inner points; the answer is cached in edge.status."""
        return self.validate_many([edge])[0]

    def validate_many(self, edges) -> list[bool]:
        """validate() of many edges at once: the coarse eighth of every edge's points (in
        bisection order) in one forward kinematics and one collision call, then the rest of
        the edges that survived in one more. Cached answers are reused."""
        todo = []
        for e in edges:
            if e.status not in EDGE_STATUSES:
                raise ValueError(f"edge status must be one of {EDGE_STATUSES}, got {e.status!r}")
            if e.status == "unchecked":
                if len(e.points) <= 2:
                    e.status = "valid"  # no inner point: the endpoints are nodes, checked already
                    e.geometry_poses = None
                else:
                    todo.append(e)
        self.validations += len(todo)
        orders = [bisection_order(len(e.points) - 2) + 1 for e in todo]  # indices into e.points
        stages = [[o[:max(1, len(o) // 8)] for o in orders], [o[max(1, len(o) // 8):] for o in orders]]
        alive = list(range(len(todo)))
        for stage in stages:
            alive = [i for i in alive if len(stage[i])]
            if not alive:
                break
            q = np.concatenate([todo[i].points[stage[i]] for i in alive])
            if all(todo[i].geometry_poses is not None for i in alive):
                gp = np.concatenate([todo[i].geometry_poses[stage[i]] for i in alive])
            else:
                gp = None
            self.collision_checks += len(q)
            hit = self.checker.in_collision(q, geometry_poses=gp)
            bounds = np.cumsum([0] + [len(stage[i]) for i in alive])
            survivors = []
            for i, lo, hi in zip(alive, bounds[:-1], bounds[1:]):
                if np.any(hit[lo:hi]):
                    todo[i].status = "invalid"
                else:
                    survivors.append(i)
            alive = survivors
        for e in todo:
            if e.status == "unchecked":
                e.status = "valid"
            e.geometry_poses = None
        return [e.status == "valid" for e in edges]

    # ---------------------------------------------------------------- the local planner
    def connect(self, a, b) -> Edge | None:
        """LOCALPLAN(a, b): the edge if the motion is valid, else None."""
        edge = self.interpolate(a, b, keep_poses=True)
        if edge is None or not self.validate(edge):
            return None
        return edge
