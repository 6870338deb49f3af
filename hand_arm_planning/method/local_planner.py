# SPDX-License-Identifier: BSD-3-Clause
"""The local planner (the paper's LOCALPLAN) of the hand-arm system, composed along OMPL's
lines of three small parts:
- the state space (method/state_space.py): distance, densified interpolation on the
  constraint chart or in joint space (`interpolate`: the unchecked Edge, None when the
  interpolation itself fails: IK branch change, a joint jump, joint limits);
- the motion validator (method/motion_validator.py): certification of edges by the collision
  checker's API (`validate`, `validate_many`: many edges in one batch, the answer cached in
  `edge.status`) and the cheap `probe_many`; its state validity checker (robot/validity.py,
  `validity`) is the node test;
- the path post-processing (method/path_processing.py): `refine_ends`.
`connect(a, b)` is interpolate and validate. Every other call goes to the parts themselves
(`space`, `validator`, `validity`); lazy planners use them separately: interpolate first,
certify only the edges a candidate path needs.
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
    """The state space, the motion validator and the path post-processing of one problem.

    The parts are called directly: `space` (distance, interpolate, path_cost, ...),
    `validator` (validate, validate_many, probe_many, its counts) and `validity` (the state
    validity checker with the same margins: `valid`, `clear`, `describe`); this class adds
    what composes them (`connect`, `refine_ends`)."""

    def __init__(self, system: HandArmSystem, constraint: PalmConstraint | None,
                 resolution: float = 0.005, max_joint_step: float = 0.2, hand_weight: float = 0.5,
                 max_points: int = 4000, margins: Margins | None = None):
        self.space = HandArmStateSpace(system, constraint, resolution, max_joint_step, hand_weight, max_points)
        self.validator = HandArmMotionValidator(self.space, margins)
        self.validity = self.validator.validity
        self.system, self.checker, self.constraint = system, system.checker, constraint
        self.resolution, self.max_joint_step, self.max_points = (self.space.resolution, self.space.max_joint_step,
                                                                 self.space.max_points)
        self.weights = self.space.weights
        self.certifier = self.validator.certifier  # the checker's MotionValidator with these margins
        self.margins = self.validator.margins

    @classmethod
    def from_config(cls, system: HandArmSystem, chart, cfg, margins: Margins) -> "HandArmLocalPlanner":
        """The local planner of a stage: its chart (the palm constraint, a held orientation, or
        None in joint space) and margins, the resolution, joint step and hand weight of `cfg`
        (a PlannerConfig)."""
        return cls(system, chart, cfg.resolution, cfg.max_joint_step, cfg.hand_weight, margins=margins)

    def connect(self, a, b) -> Edge | None:
        """LOCALPLAN(a, b): the edge if the motion is certified, else None."""
        edge = self.space.interpolate(a, b, keep_poses=True)
        if edge is None or not self.validator.validate(edge):
            return None
        return edge

    def refine_ends(self, edges, levels: int = 4) -> list[bool]:
        """path_processing.refine_ends of a list of valid edges, certified by this validator."""
        return refine_ends(edges, self.validator.validate_many, levels)
