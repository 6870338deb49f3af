"""Local planners (the paper's LOCALPLAN) for the hand-arm system, and edge densification.

Two ways to move between two configurations:
- on the constraint: the palm is interpolated linearly in (x, y, z, alpha), the fingers
  linearly in joint space (on the PMD subspace that is linear in the PMD coordinates too,
  Eq. 1 being affine), and the arm follows by closed-form IK, continuing the IK branch of
  the first endpoint; the edge is invalid if the branch would change (the last point must
  land on the second endpoint's arm configuration) or a joint would jump;
- in joint space: linear interpolation of all 19 joints (edges to the start, which is not
  on the constraint, and every edge of the unconstrained baseline).
Edges are densified so that no collision primitive moves more than `resolution` metres
between consecutive checked configurations, and checked coarse-to-fine (bisection order)
so that collisions are found early.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from hand_arm_planning.method.constraint import PalmConstraint
from hand_arm_planning.robot.system import HandArmSystem


@dataclass
class Edge:
    points: np.ndarray  # (M, dof) from the first endpoint to the second, both included
    cost: float
    constrained: bool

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
    """Validity of the motion between two nodes; returns an Edge or None."""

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
        self.collision_checks = 0
        self.local_plans = 0

    # ---------------------------------------------------------------- metrics
    def distance(self, keys: np.ndarray, key: np.ndarray) -> np.ndarray:
        """Weighted joint-space distance (keys are configurations)."""
        return np.sqrt((((keys - key) * self.weights) ** 2).sum(axis=-1))

    def path_cost(self, points: np.ndarray) -> float:
        return float(self.distance(points[1:], points[:-1]).sum()) if len(points) > 1 else 0.0

    def max_displacement(self, geom_poses: np.ndarray) -> float:
        """Upper bound of how far any primitive's point moves between consecutive poses."""
        dc = np.linalg.norm(np.diff(geom_poses[:, :, :3, 3], axis=0), axis=-1)
        r0, r1 = geom_poses[:-1, :, :3, :3], geom_poses[1:, :, :3, :3]
        rel = np.einsum("ngji,ngjk->ngik", r0, r1)
        cos = np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
        return float((dc + np.arccos(cos) * self.checker._geom_radius).max()) if len(dc) else 0.0

    # ---------------------------------------------------------------- interpolation
    def joint_space_points(self, qa, qb, n: int) -> np.ndarray:
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        return qa + t * (qb - qa)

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

    # ---------------------------------------------------------------- the local planner
    def connect(self, a, b) -> Edge | None:
        """LOCALPLAN(a, b): the edge if the motion is valid, else None."""
        self.local_plans += 1
        constrained = self.constraint is not None and a.palm is not None and b.palm is not None
        ends = self.checker.geometry_poses(np.stack([a.q, b.q]))
        # First guess of the step count from the endpoints' displacement, then refine.
        n = max(2, int(np.ceil(1.5 * self.max_displacement(ends) / self.resolution)))
        while True:
            if n > self.max_points:
                return None
            q = self._points(a, b, constrained, n)
            if q is None:
                return None
            gp = self.checker.geometry_poses(q)
            disp = self.max_displacement(gp)
            if disp <= self.resolution:
                break
            n = int(np.ceil(n * disp / self.resolution * 1.1)) + 1
        inner = q[1:-1]
        if len(inner) == 0:
            return Edge(q, self.path_cost(q), constrained)
        if not np.all(self.system.model.within_limits(inner)):
            return None
        order = bisection_order(len(inner))
        coarse = max(1, len(order) // 8)
        for chunk in (order[:coarse], order[coarse:]):
            if len(chunk) == 0:
                continue
            self.collision_checks += len(chunk)
            # The boxes were posed for the step bound already: reuse them.
            if np.any(self.checker.in_collision(inner[chunk], geometry_poses=gp[1:-1][chunk])):
                return None
        return Edge(q, self.path_cost(q), constrained)
