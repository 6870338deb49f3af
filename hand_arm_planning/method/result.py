# SPDX-License-Identifier: BSD-3-Clause
"""What a plan returns: `PlanResult` (the densified path, its waypoints and phases, the statistics,
a pick's attached object and contacts) and the failure reasons it may carry."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FAILURE_REASONS = ("invalid_request", "start_invalid", "goal_invalid", "goal_unreachable",
                   "target_invalid", "approach_blocked", "grasp_failed", "lift_blocked", "sampling_failed", "timeout",
                   "cancelled")


@dataclass
class PlanResult:
    success: bool
    joint_names: list
    failure_reason: str | None = None
    message: str = ""
    waypoints: np.ndarray | None = None  # (W, dof): start, path nodes, goal
    path: np.ndarray | None = None  # (P, dof): every densified configuration along the path
    waypoint_index: list = field(default_factory=list)  # index of each waypoint in `path`
    edge_constrained: list = field(default_factory=list)  # per waypoint edge
    target_point: np.ndarray | None = None
    constrained: bool = True
    use_pmd: bool = True
    goal_on_subspace: bool = True
    goal_subspace_residual: float = 0.0
    stats: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    roadmap_palm_positions: np.ndarray | None = None  # (N, 3) world palm origins of all nodes
    goal_info: dict = field(default_factory=dict)  # the goal: type, IK branch, solutions, rejections
    candidates: list = field(default_factory=list)  # per GraspGoal candidate: index, status, reason, message
    # [{"name": "reach" | "approach", "start": i, "end": j}]: index ranges of `path` (shared ends);
    # one reach phase without an approach
    phases: list = field(default_factory=list)
    # A pick (close: true, method/pick.py): the obstacle held from the close on, the fingers'
    # contacts [{"finger", "link", "distance", "point"}] and the attachment (palm_to_object,
    # from_index into `path`, the supports it may leave from contact).
    attached_object: str | None = None
    contacts: list = field(default_factory=list)
    attachment: dict = field(default_factory=dict)
    # The obstacles the plan moved (a place's object at its place pose): the world after it is
    # the plan's with these replaced by name (PlanningScene.apply). Not in the JSON: the
    # attachment's place_pose says the same.
    moved_obstacles: list = field(default_factory=list)
    # An object goal (goals.ObjectGoal): the grasp used, {object, palm_pose, preshape, quality,
    # contacts, rank, tried, generated, candidates: [{palm_pose, quality}]}; {} otherwise.
    grasp: dict = field(default_factory=dict)

    def to_json_dict(self) -> dict:
        def arr(a): return None if a is None else np.asarray(a).tolist()
        return {"success": self.success, "failure_reason": self.failure_reason, "message": self.message,
                "joint_names": list(self.joint_names), "waypoints": arr(self.waypoints),
                "path": arr(self.path), "waypoint_index": list(self.waypoint_index),
                "edge_constrained": list(self.edge_constrained), "target_point": arr(self.target_point),
                "constrained": self.constrained, "use_pmd": self.use_pmd,
                "goal_on_subspace": self.goal_on_subspace,
                "goal_subspace_residual": self.goal_subspace_residual, "stats": self.stats,
                "config": self.config, "goal_info": self.goal_info, "candidates": self.candidates,
                "phases": [dict(p) for p in self.phases], "attached_object": self.attached_object,
                "contacts": [dict(c) for c in self.contacts], "attachment": dict(self.attachment),
                "roadmap_palm_positions": arr(self.roadmap_palm_positions),
                **({"grasp": self.grasp} if self.grasp else {})}
