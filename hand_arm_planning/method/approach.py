# SPDX-License-Identifier: BSD-3-Clause
"""A grasp's approach (issue 17): a pre-grasp, then the palm straight in along the line of sight.

A grasp goal may have an approach of `approach_distance` metres (a GraspGoal's own, else
the planner parameter; 0: the paper's direct reach, no approach). Then:

- the pre-grasp palm is the grasp palm moved back along the goal's line of sight x_p by the
  distance. x_p still points at P_W there (P_W lies on that line), so the paper's constraint
  holds on the whole approach exactly, with the goal's roll (alpha = 0);
- the pre-grasp hand is the goal's `pregrasp` (13 joints), or by default the preshape moved
  the share `pregrasp_open` of the way towards the PMD box's open end (`open_end`: the box
  corner where the sum of the joint angles, flexion positive, is least) along the PMD
  directions (so a preshape on the PMD subspace gives a pre-grasp on it). Where that would
  leave the joint limits or make the hand touch itself, the opening is reduced (the share
  used is reported in goal_info['approach']['pregrasp_open_used']). When that pre-grasp's
  corridor is blocked, the openings along each PMD direction alone and along all but one are
  tried in turn (`opening_masks`), the first free one kept (`pregrasp_directions`);
- the arm at the pre-grasp is the closed-form IK solution on the goal's branch;
- the approach is one or two constrained edges of the local planner: the palm on the straight
  line (x, y, z) from the pre-grasp to the grasp (alpha constant), the arm by the IK on that
  branch, the fingers kept at the pre-grasp until the last `approach_finger_share` of the
  line and moved linearly to the preshape along it. They are densified and certified like any
  edge (`HandArmLocalPlanner.validate_many`: the target object keeps `target_padding`, the
  rest `padding`).

The approach is built and checked before any roadmap: every point of its corridor in one
batch first; a point inside a margin fails the plan at once with `approach_blocked`, naming
the link, the obstacle and the distance along the approach. The planner then plans to the
pre-grasp (`reach` phase) and appends the approach (`approach` phase).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.method.goals import hand_vector
from hand_arm_planning.method.local_planner import HandArmLocalPlanner
from hand_arm_planning.method.problem import Node, PlanningFailure, PlanningProblem
from hand_arm_planning.method.search import arm_on_branch
from hand_arm_planning.yamlio import excerpt


@dataclass
class ApproachRequest:
    """What a goal asks for: the distance (m; 0: no approach) and the pre-grasp hand (None:
    the default, opened by `pregrasp_open`)."""

    distance: float = 0.0
    pregrasp: np.ndarray | None = None
    where: str = "goal"


@dataclass
class Approach:
    """A checked approach: its nodes (pre-grasp, [fingers start closing], grasp), its certified
    edges and what is reported (`info`)."""

    nodes: list
    edges: list
    info: dict = field(default_factory=dict)

    @property
    def pregrasp(self) -> Node:
        return self.nodes[0]


def approach_request(cfg, kinematics, goal=None, where: str = "goal") -> ApproachRequest:
    """The approach a goal asks for: a GraspGoal's own approach_distance / pregrasp, else the
    planner parameters. ValueError naming the field for a bad value."""
    distance = getattr(goal, "approach_distance", None)
    field_name = f"{where}.approach_distance"
    if distance is None:
        distance, field_name = cfg.approach_distance, "approach_distance"
    if isinstance(distance, (bool, np.bool_)) or not isinstance(distance, (int, float, np.integer, np.floating)):
        raise ValueError(f"{field_name} must be a number of metres >= 0, got {excerpt(distance)}")
    distance = float(distance)
    if not np.isfinite(distance) or distance < 0:
        raise ValueError(f"{field_name} must be a finite number of metres >= 0, got {excerpt(distance)}")
    pregrasp = getattr(goal, "pregrasp", None)
    if pregrasp is not None:
        pregrasp = hand_vector(pregrasp, kinematics, f"{where}.pregrasp")
    return ApproachRequest(distance, pregrasp, where)


def open_end(pmd) -> np.ndarray:
    """The PMD box's open end: the corner (k,) where the sum of the joint angles is least."""
    return -pmd.lambdas * np.sign(pmd.directions.sum(axis=0))


def default_pregrasp(pmd, preshape, share: float, lower, upper, hand_free, mask=None) -> tuple[np.ndarray, float]:
    """(pre-grasp hand, share used): the preshape moved `share` of the way to the PMD box's
    open end along the PMD directions (only those where `mask` is True; None: all), the share
    reduced to stay within [lower, upper] and halved (up to 6 times) while hand_free(posture)
    is False."""
    e, _ = pmd.project(preshape)
    delta = open_end(pmd) - e
    if mask is not None:
        delta = np.where(mask, delta, 0.0)
    step = pmd.directions @ delta  # the posture's change at share 1
    s = float(share)
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(step > 0, (upper - preshape) / step, np.where(step < 0, (lower - preshape) / step, np.inf))
    s = max(0.0, min(s, float(np.min(room, initial=np.inf))))
    for _ in range(7):
        hand = np.clip(preshape + s * step, lower, upper)
        if s == 0.0 or hand_free(hand):
            return hand, s
        s *= 0.5
    return preshape.copy(), 0.0


def opening_masks(k: int) -> list:
    """The default pre-grasp's candidate openings, tried in order: every PMD direction towards
    the open end, then each one alone, then all but one."""
    every = np.ones(k, bool)
    out = [every] + [np.eye(k, dtype=bool)[i] for i in range(k)] + [~np.eye(k, dtype=bool)[i] for i in range(k)]
    seen, unique = set(), []
    for m in out:
        if m.any() and m.tobytes() not in seen:
            seen.add(m.tobytes())
            unique.append(m)
    return unique


def build_approach(problem: PlanningProblem, request: ApproachRequest, pmd) -> Approach:
    """The approach to problem.goal (see the module docstring), checked; PlanningFailure
    ('approach_blocked', 'goal_unreachable' or 'invalid_request') otherwise."""
    system, cfg, kin = problem.system, problem.config, problem.system.kinematics
    checker, where, d = system.checker, request.where, request.distance
    qg = problem.goal
    grasp_hand = qg[kin.hand_index]
    lower, upper = system.model.lower[kin.hand_index], system.model.upper[kin.hand_index]

    def hand_free(hand):
        return bool(checker.valid(kin.configuration(qg[kin.arm_index], hand), categories=("hand",))[0])

    info = {"distance": d, "finger_share": cfg.approach_finger_share}
    if request.pregrasp is not None:
        if not hand_free(request.pregrasp):
            pairs = ", ".join(str(p) for p in checker.colliding_pairs(kin.configuration(qg[kin.arm_index],
                                                                                        request.pregrasp)))
            raise PlanningFailure("invalid_request", f"{where}.pregrasp: the hand collides with itself ({pairs})")
        candidates = [(request.pregrasp, {"pregrasp": "given"})]
    else:
        candidates = []
        for mask in opening_masks(pmd.k):
            hand, used = default_pregrasp(pmd, grasp_hand, cfg.pregrasp_open, lower, upper, hand_free, mask)
            candidates.append((hand, {"pregrasp": "default", "pregrasp_open": cfg.pregrasp_open,
                                      "pregrasp_open_used": used,
                                      "pregrasp_directions": np.flatnonzero(mask).tolist()}))

    c = problem.constraint
    local = problem.local
    if local.constraint is None:  # the unconstrained baseline: the approach still follows the line
        local = HandArmLocalPlanner.from_config(system, c, cfg, problem.local.margins)
    branch = kin.branch_of(qg)
    sight = kin.sight_pose(qg)
    axis = sight[:3, 0]
    grasp_palm = kin.palm_pose(qg)
    grasp_node = Node(qg, c.coordinates(grasp_palm), "goal", ik_branch=branch)

    def node_at(back, hand, kind):
        """The node `back` m behind the grasp on the line of sight, with the given hand."""
        pose = grasp_palm.copy()
        pose[:3, 3] -= back * axis
        arm = arm_on_branch(system, pose, qg[kin.arm_index], branch)
        if arm is None:
            raise PlanningFailure("goal_unreachable", f"{where}: the approach's palm {back:.4g} m back from the grasp "
                                  f"(approach_distance {d:g} m) is out of the arm's reach on the goal's IK branch "
                                  f"{branch}", {"approach": info})
        return Node(kin.configuration(arm, hand), c.coordinates(pose), kind, ik_branch=branch)

    first_failure = None
    for pre_hand, what in candidates:  # the first whose corridor is free
        attempt = dict(info, **what, pregrasp_hand=pre_hand.tolist(),
                       pregrasp_on_subspace=bool(pmd.project(pre_hand)[1] <= cfg.subspace_tolerance))
        try:
            return _corridor(local, node_at, grasp_node, pre_hand, d, cfg.approach_finger_share, where, branch,
                             attempt)
        except PlanningFailure as f:
            first_failure = first_failure or f
            if f.reason != "approach_blocked":
                raise
    raise first_failure


def _corridor(local, node_at, grasp_node, pre_hand, d, share, where, branch, info) -> Approach:
    """The approach with this pre-grasp hand, checked: every point of its corridor in one batch
    (a point inside a margin: approach_blocked), then its certification."""
    kin = local.system.kinematics
    nodes = [node_at(d, pre_hand, "pregrasp")]
    if share < 1.0:
        nodes.append(node_at(share * d, pre_hand, "approach"))
    nodes.append(grasp_node)
    edges = [local.space.interpolate(a, b, keep_poses=True) for a, b in zip(nodes, nodes[1:])]
    if any(e is None for e in edges):
        raise PlanningFailure("goal_unreachable", f"{where}: the arm cannot follow the approach's straight palm line "
                              f"on the goal's IK branch {branch} (a joint limit, a singularity or a branch change)",
                              {"approach": info})
    points = np.concatenate([edges[0].points] + [e.points[1:] for e in edges[1:]])
    clear = local.validity.clear(points)
    along = np.linalg.norm(kin.sight_pose(points)[:, :3, 3] - kin.sight_pose(points[0])[:3, 3], axis=1)
    if not np.all(clear):
        i = int(np.argmin(clear))
        raise _blocked(local, points[i], along[i], d, where, info, "")
    ok = local.validator.validate_many(edges)
    if not all(ok):  # every point keeps the margins, a motion between two of them could not be proved to
        k = ok.index(False)
        lo = sum(len(e.points) - 1 for e in edges[:k])
        part = points[lo:lo + len(edges[k].points)]
        left = [min((dist - margin for _, _, dist, margin in local.certifier.closest(q)[0]), default=np.inf)
                for q in part]
        i = lo + int(np.argmin(left))
        raise _blocked(local, points[i], along[i], d, where, info, " (between the points: not certified)")
    info["points"] = int(sum(len(e.points) - 1 for e in edges) + 1)
    return Approach(nodes, edges, info)


def _blocked(local, q, along, distance, where, info, note) -> PlanningFailure:
    world, touching = local.certifier.closest(q)
    if touching and (not world or world[0][2] - world[0][3] > 0):
        what = f"{touching[0][0]} touches {touching[0][1]}"
        info.update(blocked_link=touching[0][0], blocked_obstacle=touching[0][1])
    else:
        link, obstacle, dist, margin = world[0]
        what = f"{link} is {dist * 1000:.2f} mm from {obstacle} (margin {margin * 1000:g} mm)"
        info.update(blocked_link=link, blocked_obstacle=obstacle, blocked_clearance=dist)
    info["blocked_at"] = float(along)
    return PlanningFailure("approach_blocked", f"{where}: the approach is blocked {along:.4f} m along it "
                           f"({distance - along:.4f} m before the grasp, approach_distance {distance:g} m): "
                           f"{what}{note}", {"approach": info})


def reach_problem(problem: PlanningProblem, approach: Approach) -> PlanningProblem:
    """The problem of the reach phase: the same one, with the pre-grasp as its goal (the same
    constraint, margins, samplers and stop condition; the grasp's subspace flags kept)."""
    pre = approach.pregrasp
    return dataclasses.replace(problem, goal=pre.q, goal_node=Node(pre.q, pre.palm, "goal", ik_branch=pre.ik_branch))
