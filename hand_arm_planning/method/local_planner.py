# SPDX-License-Identifier: BSD-3-Clause
"""The local planner (the paper's LOCALPLAN) of the hand-arm system, composed along OMPL's
lines of three small parts:
- the state space (method/state_space.py): distance, densified interpolation on the
  constraint chart or in joint space (`interpolate`: the unchecked Edge, None when the
  interpolation itself fails: IK branch change, a joint jump, joint limits);
- the motion validator (method/motion_validator.py): certification of edges by the collision
  checker's API (`validate`, `validate_many`: many edges in one batch, the answer cached in
  `edge.status`), the node test `configurations_clear` and the cheap `probe_many`;
- the path post-processing (method/path_processing.py): `refine_ends`.
`connect(a, b)` is interpolate and validate. Lazy planners use the parts separately:
interpolate first, certify only the edges a candidate path needs.
"""
from __future__ import annotations

from hand_arm_planning.method.constraint import PalmConstraint
from hand_arm_planning.method.motion_validator import PROBE_FRACTIONS, HandArmMotionValidator
from hand_arm_planning.method.path_processing import refine_ends
from hand_arm_planning.method.state_space import EDGE_STATUSES, Edge, HandArmStateSpace, palm_between
from hand_arm_planning.robot.margins import Margins
from hand_arm_planning.robot.system import HandArmSystem

__all__ = ["EDGE_STATUSES", "PROBE_FRACTIONS", "Edge", "HandArmLocalPlanner", "palm_between"]


class HandArmLocalPlanner:
    """The state space, the motion validator and the path post-processing of one problem,
    with the methods the planners call (`space` and `validator` are the parts)."""

    def __init__(self, system: HandArmSystem, constraint: PalmConstraint | None,
                 resolution: float = 0.005, max_joint_step: float = 0.2, hand_weight: float = 0.5,
                 max_points: int = 4000, margins: Margins | None = None):
        self.space = HandArmStateSpace(system, constraint, resolution, max_joint_step, hand_weight, max_points)
        self.validator = HandArmMotionValidator(self.space, margins)
        self.system, self.checker, self.constraint = system, system.checker, constraint
        self.resolution, self.max_joint_step, self.max_points = (self.space.resolution, self.space.max_joint_step,
                                                                 self.space.max_points)
        self.weights = self.space.weights
        self.certifier = self.validator.certifier  # the checker's MotionValidator with these margins
        self.margins = self.validator.margins

    # ---------------------------------------------------------------- counts
    @property
    def collision_checks(self) -> int:
        """Configurations whose clearance was queried."""
        return self.validator.collision_checks

    @property
    def local_plans(self) -> int:
        """Interpolations attempted."""
        return self.space.local_plans

    @property
    def validations(self) -> int:
        """Edges validated (not counting cached answers)."""
        return self.validator.validations

    # ---------------------------------------------------------------- state space
    def distance(self, keys, key):
        return self.space.distance(keys, key)

    def path_cost(self, points) -> float:
        return self.space.path_cost(points)

    def is_constrained(self, a, b) -> bool:
        return self.space.is_constrained(a, b)

    def constrained_points(self, a, b, n: int):
        return self.space.constrained_points(a, b, n)

    def interpolate(self, a, b, keep_poses: bool = False) -> Edge | None:
        return self.space.interpolate(a, b, keep_poses)

    # ---------------------------------------------------------------- motion validator
    def configurations_clear(self, q):
        return self.validator.configurations_clear(q)

    def validate(self, edge: Edge) -> bool:
        return self.validator.validate(edge)

    def validate_many(self, edges) -> list[bool]:
        return self.validator.validate_many(edges)

    def probe_many(self, pairs, fractions=None) -> list[bool]:
        return self.validator.probe_many(pairs, fractions)

    # ---------------------------------------------------------------- both, and after
    def connect(self, a, b) -> Edge | None:
        """LOCALPLAN(a, b): the edge if the motion is certified, else None."""
        edge = self.interpolate(a, b, keep_poses=True)
        if edge is None or not self.validate(edge):
            return None
        return edge

    def refine_ends(self, edges, levels: int = 4) -> list[bool]:
        """path_processing.refine_ends of a list of valid edges, certified by this validator."""
        return refine_ends(edges, self.validate_many, levels)
