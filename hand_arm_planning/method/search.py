# SPDX-License-Identifier: BSD-3-Clause
"""The roadmap search of the hand-arm planner: the paper's eager PRM, the lazy PRM, or
RRT-Connect on the same chart, all over the same samplers and local planner.

The planner builds the pieces (start and goal nodes, the sampler, the local planner, the stop
condition: a `SearchProblem`, method/problem.py's PlanningProblem) and calls `search`; it gets
back a roadmap, the path's node indices and counts, whichever algorithm ran, so the result
(PlanResult) is assembled the same way for all. The algorithms (planning/) know nothing about
hands: they get the local-planner protocol (`planning.functions.PlannerFunctions`) made here.

- planner 'prm', lazy false: Algorithms 3-4 as in the paper (every neighbour checked when a
  node is added); Table II uses this;
- planner 'prm', lazy true: planning/prm.py's build_lazy_prm: neighbours interpolated only,
  A*, the candidate path's edges checked longest first;
- planner 'rrt_connect': planning/rrt_connect.py on the chart (x, y, z, alpha) + fingers: a
  tree from the start and one from the goal; every step moves the palm linearly in
  (x, y, z, alpha) and the fingers linearly towards a sample, the arm following by IK on the
  branch of the node it grows from (the constrained local planner); edges from the start are
  in joint space, as in the PRM. The paper names RRTs as future work.
Smoothing (the paper's) follows in every case: eager with `connect`, lazy with interpolation
and certification of the shortened path only.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from hand_arm_planning.method.state_space import palm_between
from hand_arm_planning.planning.functions import PlannerFunctions
from hand_arm_planning.planning.prm import (LazyEdges, PrmOptions, Roadmap, build_lazy_prm, build_prm, longest_first,
                                            smooth_path, smooth_path_lazy)
from hand_arm_planning.planning.rrt_connect import rrt_connect

PLANNERS = ("prm", "rrt_connect")
EDGE_ORDERS = ("longest", "shortest", "goal_first")


def edge_priority(order: str, distance, goal_key):
    """The lazy PRM's validation order: 'longest' (default: a long edge sweeps more space, so
    it is the likeliest to collide, and a colliding edge costs a few coarse checks whatever its
    length), 'shortest', or 'goal_first' (the edges nearest the goal first: its region is the
    cluttered one)."""
    if order == "longest":
        return longest_first
    if order == "shortest":
        return lambda e, a=None, b=None: float(e.cost)
    if order == "goal_first":
        return lambda e, a, b: float(min(distance(np.stack([a, b]), goal_key)))
    raise ValueError(f"lazy_edge_order must be one of {EDGE_ORDERS}, got {order!r}")


class SplitLocalPlanner:
    """interpolate / validate over the hand-arm local planner's parts (`space.interpolate`
    makes an unchecked edge, `validator.validate` certifies it; method/local_planner.py), timed and
    counted: `interpolations` (edges created or tried), `validations` (edges certified)."""

    def __init__(self, local, timers: dict | None = None):
        self.local = local
        self.timers = timers if timers is not None else {}
        self.timers.setdefault("interpolate", 0.0)
        self.timers.setdefault("validate", 0.0)
        self.interpolations = 0
        self.validations = 0

    def interpolate(self, a, b):
        t = time.perf_counter()
        self.interpolations += 1
        try:
            return self.local.space.interpolate(a, b)
        finally:
            self.timers["interpolate"] += time.perf_counter() - t

    def validate(self, edge) -> bool:
        t = time.perf_counter()
        if getattr(edge, "status", "unchecked") == "unchecked":
            self.validations += 1
        try:
            return bool(self.local.validator.validate(edge))
        finally:
            self.timers["validate"] += time.perf_counter() - t

    def probe_many(self, pairs) -> list:
        """local.validator.probe_many, timed as validation (a probe is the first look of a check)."""
        t = time.perf_counter()
        try:
            return self.local.validator.probe_many(pairs)
        finally:
            self.timers["validate"] += time.perf_counter() - t

    def validate_many(self, edges) -> list:
        t = time.perf_counter()
        self.validations += sum(getattr(e, "status", "unchecked") == "unchecked" for e in edges)
        try:
            return list(self.local.validator.validate_many(edges))
        finally:
            self.timers["validate"] += time.perf_counter() - t


@dataclass
class SearchOutcome:
    success: bool
    roadmap: Roadmap
    path: list | None
    iterations: int
    stats: dict = field(default_factory=dict)
    lazy: LazyEdges | None = None  # the lazy searches' edge checker (smoothing goes on with it); None: eager
    split: SplitLocalPlanner | None = None  # the lazy searches' timed interpolate / validate
    tree_nodes: int | None = None  # rrt_connect: the nodes of both trees (the roadmap holds the path only)
    tree_edges: int | None = None  # rrt_connect: the edges of both trees


def ik_branch_label(system, constrained: bool):
    """node -> the index of the IK branch its arm is on (cached on the node), or
    None for nodes off the constraint (the start: its edges are in joint space, any branch).
    The constrained local planner follows one branch, so nodes on different branches never
    connect: with this label the PRM does not try them."""
    if not constrained:
        return None
    kin = system.kinematics

    def label(node):
        if node.palm is None:
            return None
        if node.ik_branch is None:
            node.ik_branch = kin.branch_of(node.q)
        return node.ik_branch

    return label


def arm_on_branch(system, palm_pose, arm_ref, branch: int):
    """The arm solution for palm_pose on IK branch `branch` within the joint
    limits, each joint's turn (+- 2 pi k) nearest arm_ref (which also minimises the largest
    joint difference, as the palm sampler's choice does), or None when that branch does not
    reach the pose or no turn of some joint is within its limits."""
    arm, ok = system.kinematics.nearest_arm_solutions(palm_pose[None], arm_ref, branch)
    return arm[0] if ok[0] else None


class SearchProblem(Protocol):
    """What `search` reads of a problem (method/problem.py's PlanningProblem is one)."""

    config: object  # PlannerConfig: planner, lazy, k_neighbors, ...
    system: object  # HandArmSystem
    local: object  # HandArmLocalPlanner: its parts space, validator, validity
    start_node: object
    goal_node: object
    rng: np.random.Generator
    stop: Callable[[], bool]
    timers: dict

    def sample(self) -> list: ...

    def connect(self, a, b): ...

    def distance(self, keys, key): ...


def _functions(problem: SearchProblem, split: SplitLocalPlanner | None = None) -> PlannerFunctions:
    """The local-planner protocol of a problem: eager (connect) without `split`, else lazy (its
    timed interpolate / validate / probe_many)."""
    cfg = problem.config
    label = ik_branch_label(problem.system, problem.local.constraint is not None) \
        if cfg.same_branch_neighbors else None
    fns = PlannerFunctions(distance=problem.distance, sample=problem.sample, should_stop=problem.stop,
                           key=lambda n: n.q, connect=problem.connect, label=label)
    if split is None:
        return fns
    return fns.updated(interpolate=split.interpolate, validate=split.validate, probe_many=split.probe_many)


def search(problem: SearchProblem) -> SearchOutcome:
    """Run the configured algorithm (config.planner, config.lazy) up to a first path."""
    cfg = problem.config
    planner = cfg.planner
    lazy = bool(cfg.lazy)
    options = PrmOptions(k_neighbors=cfg.k_neighbors, endpoint_probability=cfg.endpoint_probability,
                         goal_neighbors=cfg.goal_neighbors or None)
    if planner == "prm" and not lazy:
        out = build_prm(problem.start_node, problem.goal_node, _functions(problem), problem.rng, options)
        return SearchOutcome(out.success, out.roadmap, out.path, out.iterations,
                             {"edges_created": out.edges_created, "edges_checked": out.edges_checked})
    split = SplitLocalPlanner(problem.local, problem.timers)
    priority = edge_priority(cfg.lazy_edge_order, problem.distance, np.asarray(problem.goal_node.q, float))
    if planner == "prm":
        options = PrmOptions(options.k_neighbors, options.endpoint_probability, options.goal_neighbors, priority,
                             skip_same_component=not bool(cfg.lazy_cycles),
                             defer_interpolation=bool(cfg.defer_interpolation))
        out = build_lazy_prm(problem.start_node, problem.goal_node, _functions(problem, split), problem.rng, options,
                             kept=problem.kept_roadmap)
        # The build's own edge checker goes on to smoothing: its edge_priority, certified and
        # probed edges and counts (a rebuilt one dropped the priority: lazy_edge_order).
        return SearchOutcome(out.success, out.roadmap, out.path, out.iterations,
                             {"edges_created": out.edges_created, "edges_checked": out.edges_checked,
                              "edges_refuted": out.refuted, "edges_probe_refuted": out.probe_refuted,
                              "searches": out.searches}, lazy=out.lazy, split=split)
    if planner == "rrt_connect":
        return _rrt(problem, split, priority)
    raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}")


def _rrt(problem: SearchProblem, split: SplitLocalPlanner, priority) -> SearchOutcome:
    cfg, sys_, local, distance = problem.config, problem.system, problem.local, problem.distance
    start_node, goal_node, node_type = problem.start_node, problem.goal_node, type(problem.start_node)
    c = local.constraint
    arm, hand = sys_.kinematics.arm_index, sys_.kinematics.hand_index
    step = float(cfg.rrt_range)
    pending = []

    def draw():
        if not pending:
            pending.extend(problem.sample())
        return pending.pop() if pending else None

    def steer(a, target):
        d = float(distance(target.q[None], a.q)[0])
        if d <= step or a.palm is None or target.palm is None or c is None:
            return target  # edges to or from the start (joint space) are taken whole
        t = step / d
        xyz, alpha = palm_between(a.palm, target.palm, t)
        palm = np.append(xyz, alpha)
        if c.distance_to_target(palm[None, :3])[0] < c.min_distance:
            return None
        pose = c.palm_pose_on_constraint(palm[None, :3], palm[None, 3])
        arm_q = sys_.kinematics.arm_step(pose[0], a.q[arm])
        if arm_q is None:
            return None
        q = a.q.copy()
        q[arm] = arm_q
        q[hand] = a.q[hand] + t * (target.q[hand] - a.q[hand])
        return node_type(q, palm, "sample")

    def valid(node):
        if node.kind != "sample":
            return True
        q = node.q[None]
        return bool(sys_.model.within_limits(q)[0] and local.validity.clear(q)[0])

    fns = _functions(problem, split).updated(sample=draw, steer=steer, valid=valid, label=None, connect=None)
    out = rrt_connect(start_node, goal_node, fns)
    rm = Roadmap()
    nodes = int(sum(out.tree_sizes))
    trees = {"tree_nodes": nodes, "tree_edges": nodes - 2}  # every node but the two roots has its parent's edge
    stats = {"edges_created": out.edges_created, "edges_checked": out.edges_checked, **trees}
    if not out.success:
        rm.add_node(start_node, start_node.q)
        rm.add_node(goal_node, goal_node.q)
        return SearchOutcome(False, rm, None, out.iterations, stats, **trees)
    for n in out.nodes:
        rm.add_node(n, n.q)
    for i, e in enumerate(out.edges):
        rm.add_edge(i, i + 1, e)
    lazy = LazyEdges(rm, fns.updated(probe_many=None), priority)
    lazy.certified = {(i, i + 1) for i in range(len(out.edges))}
    lazy.checked = out.edges_checked
    return SearchOutcome(True, rm, list(range(len(out.nodes))), out.iterations, stats, lazy=lazy, split=split,
                         **trees)


def smooth(problem: SearchProblem, res: SearchOutcome):
    """The paper's smoothing of the first path: returns (path, shortcut edges added, edges checked)."""
    lazy = res.lazy
    if lazy is None:
        path, added = smooth_path(res.roadmap, res.path, _functions(problem))
        return path, added, None
    return smooth_path_lazy(res.roadmap, res.path, lazy, defer_interpolation=bool(problem.config.defer_smoothing))
