# SPDX-License-Identifier: BSD-3-Clause
"""The hand-arm planner: the paper's PRM with its samplers and local planner plugged in.

    planner = HandArmPlanner.from_files(scene="two_cans.yaml")
    result = planner.plan(start, goal, max_time=5.0, seed=1)

`goal` is a 19-vector, a {joint: value} dict, a `GraspGoal` (palm pose + preshape,
method/goals.py) or a list of GraspGoal candidates. Any of them may have an approach
(method/approach.py: `approach_distance` > 0): the plan then reaches the pre-grasp and moves
the palm straight in; `PlanResult.phases` says where each part of `path` is. `plan` never raises for a bad request:
it returns a PlanResult with success=False and a failure reason from FAILURE_REASONS, with a
message that names the offending field.

The world can change between plans (`add_obstacles`, `remove_obstacles`,
`replace_obstacles`, `set_obstacles`, `update_obstacles`); each plan keeps the world it started
with. Each of these is one step under the planner's world lock. Besides the callers (the
node's `~/obstacles` markers, through `update_obstacles`), a pick-and-place plan writes the
world: it puts the placed object into the next plan's world (`replace_obstacles`).
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.hand.pmd import SamplingError, load_pmd_for, resolve_pmd_path
from hand_arm_planning.method.approach import approach_request, build_approach, reach_problem
from hand_arm_planning.method.constraint import warm_up as constraint_warm_up
from hand_arm_planning.method.goals import GraspGoal, resolve_grasp_goal
from hand_arm_planning.method.pick import append_pick, build_pick
from hand_arm_planning.method.place import append_place, build_place, check_place_request, plan_carry
from hand_arm_planning.method.parameters import PlannerConfig  # noqa: F401 (re-exported)
from hand_arm_planning.method.pocket import escape_pocket, escape_problem, join_escape
from hand_arm_planning.method.problem import (Node, PlanningFailure, PlanningProblem,  # noqa: F401
                                              check_configuration, goal_margin_problem, make_problem)
from hand_arm_planning.method.search import search, smooth
from hand_arm_planning.planning.stop import StopCondition
from hand_arm_planning.robot.scene import Obstacle, parse_obstacle
from hand_arm_planning.robot.system import HandArmSystem, load_system
from hand_arm_planning.yamlio import duplicates, listing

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
                "roadmap_palm_positions": arr(self.roadmap_palm_positions)}


class HandArmPlanner:
    def __init__(self, system: HandArmSystem, config: PlannerConfig | None = None):
        self._system = system  # the current world; a plan takes it once, at its start
        self.config = config or PlannerConfig.from_yaml()
        self._pmd_cache = {}
        constraint_warm_up()  # the constraint map's compiled kernel: loaded here, not in the first plan
        self._world_lock = threading.Lock()

    @property
    def system(self) -> HandArmSystem:
        """The current world (read-only: it changes only through add_obstacles,
        remove_obstacles, replace_obstacles, set_obstacles and update_obstacles, under the
        world lock)."""
        return self._system

    @classmethod
    def from_files(cls, urdf=None, scene=None, config=None, collision_config=None) -> "HandArmPlanner":
        return cls(load_system(urdf, scene, collision_config), PlannerConfig.from_yaml(config))

    @property
    def palm_to_sight(self) -> np.ndarray:
        return self.system.kinematics.palm_to_sight

    # ---------------------------------------------------------------- the world
    @property
    def obstacles(self) -> list[Obstacle]:
        """The current world's obstacles (the scene's, as changed since)."""
        return self.system.obstacles

    def add_obstacles(self, obstacles) -> None:
        """Add obstacles (scene.Obstacle, or dicts in the scene file's obstacle format); a name
        already in the world is a ValueError naming it (use replace_obstacles)."""
        new = _as_obstacles(obstacles, "add_obstacles")
        with self._world_lock:
            have = {o.name for o in self.system.obstacles}
            clash = sorted({o.name for o in new} & have)
            if clash:
                raise ValueError(f"add_obstacles: obstacle name(s) {listing(clash)} already in the world "
                                 "(replace_obstacles changes them)")
            self._system = self._system.with_obstacles(self._system.obstacles + new)

    def remove_obstacles(self, names) -> None:
        """Remove obstacles by name; unknown names are a ValueError naming them (nothing removed)."""
        names = [names] if isinstance(names, str) else list(names)
        with self._world_lock:
            have = [o.name for o in self.system.obstacles]
            unknown = sorted(set(names) - set(have))
            if unknown:
                raise ValueError(f"remove_obstacles: unknown obstacle name(s) {listing(unknown)}; the world has "
                                 f"{listing(have)}")
            self._system = self._system.with_obstacles([o for o in self._system.obstacles if o.name not in set(names)])

    def replace_obstacles(self, obstacles) -> None:
        """Replace obstacles by name (in place), adding those whose name is new."""
        new = _as_obstacles(obstacles, "replace_obstacles")
        with self._world_lock:
            by_name = {o.name: o for o in new}
            kept = [by_name.pop(o.name, o) for o in self.system.obstacles]
            self._system = self._system.with_obstacles(kept + [o for o in new if o.name in by_name])

    def set_obstacles(self, obstacles) -> HandArmSystem:
        """The world's obstacles become exactly `obstacles` (scene.Obstacle or dicts; unique
        names); returns the new world. Built before the swap, under the world lock: a plan
        starting now sees all of it or none, and an error leaves the world as it was."""
        new = _as_obstacles(obstacles, "set_obstacles")
        with self._world_lock:
            self._system = self._system.with_obstacles(new)
            return self._system

    def update_obstacles(self, change) -> HandArmSystem | None:
        """One atomic read-modify-write of the world: `change(obstacles)` gets a copy of the
        current obstacles and returns the new list (scene.Obstacle or dicts; unique names), or
        None to leave the world as it is. It runs under the world lock, so no other write (a
        place's replace_obstacles, another update) comes between its read and the swap. An
        exception in `change`, or a list that cannot be built, leaves the world as it was and
        propagates. `change` must not call this planner's world API (the lock is not
        reentrant). Returns the new world, or None when `change` returned None."""
        with self._world_lock:
            new = change(list(self._system.obstacles))
            if new is None:
                return None
            self._system = self._system.with_obstacles(_as_obstacles(new, "update_obstacles"))
            return self._system

    # ---------------------------------------------------------------- helpers
    def _pmd(self, path: str):
        full = resolve_pmd_path(path)
        if full not in self._pmd_cache:
            self._pmd_cache[full] = load_pmd_for(full, self.system.hand_joint_names)
        return self._pmd_cache[full]

    # ---------------------------------------------------------------- planning
    def plan(self, start, goal, cancel=None, **overrides) -> PlanResult:
        """Plan from start to goal; see PlanResult and the module docstring.

        cancel: an optional threading.Event; once set, planning stops (samplers, roadmap and
        smoothing ask the same stop condition) and returns failure_reason 'cancelled'."""
        t0 = time.perf_counter()
        system = self.system  # this plan's world, whatever happens to self.system meanwhile
        names = list(system.model.joint_names)
        try:
            cfg = self.config.updated(**overrides)
        except ValueError as exc:
            return PlanResult(False, names, "invalid_request", str(exc))
        stop = StopCondition(cfg.max_time, cancel, start=t0)

        try:
            if isinstance(goal, (list, tuple)) and any(isinstance(g, GraspGoal) for g in goal):
                return self._timed(self._plan_candidates(system, cfg, start, list(goal), stop), stop)
            goal_info = {}
            try:
                approach = approach_request(cfg, system.kinematics, goal if isinstance(goal, GraspGoal) else None)
            except ValueError as exc:
                raise PlanningFailure("invalid_request", str(exc)) from None
            if isinstance(goal, GraspGoal):
                qs = check_configuration(system, start, "start", "start_invalid")
                goal, goal_info = self._resolve(system, cfg, goal, qs, "goal")
            return self._timed(self._plan_to(system, cfg, start, goal, stop, goal_info, approach), stop)
        except SamplingError as exc:  # e.g. a user's PMD box that holds no posture within limits
            return self._failed(cfg, names, "sampling_failed", str(exc), stop)
        except PlanningFailure as f:
            return self._failed(cfg, names, f.reason, str(f), stop, goal_info=f.goal_info)

    @staticmethod
    def _timed(result: PlanResult, stop) -> PlanResult:
        """total_time: the whole call, the result's statistics and clearance included."""
        result.stats["total_time"] = stop.elapsed()
        return result

    def _failed(self, cfg, names, reason, message, stop, **extra) -> PlanResult:
        return PlanResult(False, names, reason, message, constrained=cfg.constrained, use_pmd=cfg.use_pmd,
                          stats={"total_time": stop.elapsed()}, config=cfg.as_dict(), **extra)

    @staticmethod
    def _resolve(system, cfg, grasp: GraspGoal, qs, where):
        try:
            res = resolve_grasp_goal(system, grasp, qs, where, goal_margin_problem(system, cfg))
        except ValueError as exc:
            raise PlanningFailure("invalid_request", str(exc)) from None
        if res.q is None:
            raise PlanningFailure(res.reason, res.message, res.info)
        return res.q, res.info

    def _plan_to(self, system, cfg, start, goal, stop, goal_info, approach) -> PlanResult:
        """One goal configuration: build the problem, then run the paper's algorithm on it; with
        an approach, first the approach (checked at once), then the roadmap to its pre-grasp."""
        problem = make_problem(system, cfg, start, goal, stop, self._pmd)
        goal_info = goal_info or {"type": "configuration", "branch": system.kinematics.branch_of(problem.goal)}
        path_to = pick = place = None
        try:  # a place without a pick or without a lift, refused before anything is built
            check_place_request(cfg)
        except PlanningFailure as f:
            return self._failed(cfg, list(system.model.joint_names), f.reason, str(f), stop, goal_info=goal_info)
        if cfg.close:  # the close and lift at the grasp, checked before any roadmap (method/pick.py)
            try:
                pick = build_pick(problem, self._pmd(cfg.pmd_file))
            except PlanningFailure as f:
                return self._failed(cfg, list(system.model.joint_names), f.reason, str(f), stop,
                                    goal_info={**goal_info, **f.goal_info})
        if approach.distance > 0:
            try:
                path_to = build_approach(problem, approach, self._pmd(cfg.pmd_file))
            except PlanningFailure as f:
                return self._failed(cfg, list(system.model.joint_names), f.reason, str(f), stop,
                                    goal_info={**goal_info, **f.goal_info})
            goal_info = {**goal_info, "approach": path_to.info}
        if cfg.place_pose is not None:  # put-down, release and retreat, checked now (method/place.py)
            pre = (path_to.pregrasp.q if path_to is not None else problem.goal)[system.kinematics.hand_index]
            try:
                place = build_place(system, cfg, pick, problem.goal, pre,
                                    approach.distance if approach.distance > 0 else cfg.lift_distance)
            except PlanningFailure as f:
                return self._failed(cfg, list(system.model.joint_names), f.reason, str(f), stop,
                                    goal_info={**goal_info, **f.goal_info})
        if path_to is not None:
            problem = reach_problem(problem, path_to)
        escape, pocket = escape_pocket(problem)  # a goal in a pocket: the roadmap goes to the way out's exit
        problem, escape = escape_problem(problem, escape)
        result = solve(problem, path_to, escape)
        result.goal_info = goal_info
        if pocket.get("in_pocket"):
            result.goal_info = {**goal_info, "pocket": pocket}
        if pick is not None and result.success:
            append_pick(result, pick)
        if place is not None and result.success:
            try:
                carry = plan_carry(system, cfg, pick, place, stop, solve)
            except PlanningFailure as f:
                return self._failed(cfg, list(system.model.joint_names), f.reason, str(f), stop, goal_info=goal_info)
            append_place(result, place, carry)
            self.replace_obstacles([place.placed])  # the next plan's world has the object where it was put
        return result

    def _plan_candidates(self, system, cfg, start, goals, stop) -> PlanResult:
        """Grasp candidates: each resolved by IK (unreachable or colliding ones skipped with
        their reason), the rest tried nearest-first (the IK solution's joint distance to the
        start's arm). Time: the k-th tried of n gets an equal share of what is left,
        remaining / (n - k), so time a fast failure leaves goes to the next ones."""
        names = list(system.model.joint_names)
        bad = [i for i, g in enumerate(goals) if not isinstance(g, GraspGoal)]
        if bad:
            raise PlanningFailure("invalid_request", f"goal[{bad[0]}]: a list of grasp candidates holds only "
                                  f"GraspGoal objects, got {type(goals[bad[0]]).__name__}")
        qs = check_configuration(system, start, "start", "start_invalid")
        resolved, cands, approaches = [], [], []
        margin_problem = goal_margin_problem(system, cfg)
        for i, g in enumerate(goals):
            try:
                approaches.append(approach_request(cfg, system.kinematics, g, f"goal[{i}]"))
                res = resolve_grasp_goal(system, g, qs, f"goal[{i}]", margin_problem)
            except ValueError as exc:
                raise PlanningFailure("invalid_request", str(exc)) from None
            resolved.append(res)
            cands.append({"index": i, "status": "not_tried" if res.q is not None else "skipped",
                          "reason": res.reason, "message": res.message, "distance": res.distance,
                          "goal_info": res.info})
        order = sorted((i for i, r in enumerate(resolved) if r.q is not None), key=lambda i: resolved[i].distance)
        for k, i in enumerate(order):
            part = stop.child(stop.remaining() / (len(order) - k))
            try:
                r = self._plan_to(system, cfg, qs, resolved[i].q, part, resolved[i].info, approaches[i])
            except PlanningFailure as f:  # this candidate's request is refused (e.g. inside the margin): the next
                cands[i].update(status="skipped", reason=f.reason, message=str(f))
                continue
            if r.failure_reason == "approach_blocked":  # known at once: the next candidate gets the time
                cands[i].update(status="skipped", reason=r.failure_reason, message=r.message,
                                goal_info=r.goal_info)
                continue
            if r.success:
                cands[i].update(status="used", reason=None, message="ok")
                r.candidates = cands
                r.stats["total_time"] = stop.elapsed()
                r.message = f"planned to candidate {i}" + "".join(
                    f"; goal[{c['index']}] {c['status']}: {c['reason']}" for c in cands if c["status"] != "not_tried"
                    and c["index"] != i)
                return r
            cands[i].update(status="failed", reason=r.failure_reason, message=r.message)
            if stop.cancel is not None and stop.cancel.is_set():
                break
        tried = [c for c in cands if c["status"] == "failed"]
        if not tried:  # every candidate skipped: their one reason, else goal_unreachable
            reasons = {c["reason"] for c in cands}
            reason = reasons.pop() if len(reasons) == 1 else "goal_unreachable"
        elif any(c["reason"] == "cancelled" for c in tried):
            reason = "cancelled"
        else:
            reason = "timeout" if any(c["reason"] == "timeout" for c in tried) else tried[-1]["reason"]
        message = f"none of the {len(goals)} grasp candidates could be planned: " + "; ".join(
            f"goal[{c['index']}] {c['status']}: {c['reason']}: {c['message']}" for c in cands)
        return self._failed(cfg, names, reason, message, stop, candidates=cands)


def solve(problem: PlanningProblem, approach=None, escape=None) -> PlanResult:
    """The roadmap search on a built problem (method/search.py: the paper's Algorithms 3-4,
    eager or with lazy edges, or RRT-Connect on the same chart, by `planner` and `lazy`), then
    the paper's smoothing and the densified result; `escape` (method/pocket.Escape, its exit
    the problem's goal: the way into the goal's pocket) and `approach` (method/approach.Approach,
    its pre-grasp the goal the escape leads to) are appended to the path, in that order."""
    cfg, stop = problem.config, problem.stop
    outcome = search(problem)
    if not outcome.success:
        return _failure(problem, outcome, approach)
    first_path_time = stop.elapsed()
    path, added = outcome.path, 0
    if cfg.smoothing:  # only shortens a path already found: it stops at max_time or cancel too
        path, added, _ = smooth(problem, outcome)
        path, escape = join_escape(problem, outcome.roadmap, path, escape)  # a pocket's way in, shortened too
    return _assemble(problem, outcome, path, added, first_path_time, approach, escape)


def _stats(problem: PlanningProblem, outcome) -> dict:
    local, t = problem.local, problem.timers
    split = outcome.split
    if split is None:  # eager: every connect call interpolates and certifies
        edges = {"edges_created": local.local_plans, "edges_checked": local.validations}
    else:
        edges = {"edges_created": split.interpolations, "edges_checked": split.validations,
                 "interpolation_time": t.get("interpolate", 0.0), "validation_time": t.get("validate", 0.0)}
    n_nodes, n_edges = _graph_size(outcome)
    return {"nodes": n_nodes, "edges": n_edges,
            "iterations": outcome.iterations, "palm_samples": problem.counts["palm"],
            "local_plans": local.local_plans, **edges, "planner": problem.config.planner,
            "lazy": problem.config.lazy,
            # lazy PRM: candidate-path edges refuted (of them by a probe, before interpolation), A* runs
            **{k: v for k, v in outcome.stats.items()
               if k in ("edges_refuted", "edges_probe_refuted", "searches")},
            "target_object": problem.target_object or "", "target_object_from": problem.target_object_from,
            "finger_draws": problem.fingers.attempts + problem.counts.get("pocket_finger_draws", 0),
            "collision_checks": local.collision_checks,
            "sampling_time": t["sampling"],
            "local_planning_time": t["local"] + t.get("interpolate", 0.0) + t.get("validate", 0.0)}


def _graph_size(outcome) -> tuple[int, int]:
    """(nodes, edges) of what the search built: rrt_connect's two trees (its roadmap holds the
    path only), else the roadmap."""
    if outcome.tree_nodes is not None:
        return outcome.tree_nodes, outcome.tree_edges
    return len(outcome.roadmap.nodes), len(outcome.roadmap.edges)


def _common(problem: PlanningProblem, outcome) -> dict:
    cfg, kin = problem.config, problem.system.kinematics
    palms = kin.palm_pose(np.stack([n.q for n in outcome.roadmap.nodes]))[:, :3, 3]
    return dict(target_point=problem.target, constrained=cfg.constrained, use_pmd=cfg.use_pmd,
                goal_on_subspace=problem.goal_on_subspace, goal_subspace_residual=problem.goal_subspace_residual,
                config=cfg.as_dict(), roadmap_palm_positions=palms)


def _failure(problem: PlanningProblem, outcome, approach=None) -> PlanResult:
    stop, cfg = problem.stop, problem.config
    stats = _stats(problem, outcome)
    stats["total_time"] = stop.elapsed()
    if stop.reason == "cancelled":
        reason, message = "cancelled", f"cancelled after {stats['total_time']:.2f} s"
    else:
        nodes, edges = _graph_size(outcome)
        graph = "in the two trees" if outcome.tree_nodes is not None else "in the roadmap"
        reason, message = "timeout", (f"no path within max_time={cfg.max_time} s "
                                      f"({nodes} nodes, {edges} edges {graph})")
    if problem.interrupted:
        message += f"; finger sampling was cut short: {problem.interrupted}"
    if approach is not None:
        message += f" to the pre-grasp ({approach.info['distance']:g} m before the grasp; the approach is free)"
    return PlanResult(False, list(problem.system.model.joint_names), reason, message, stats=stats,
                      **_common(problem, outcome))


def _assemble(problem: PlanningProblem, outcome, path, added, first_path_time, approach=None,
              escape=None) -> PlanResult:
    """The densified path from the roadmap's edges (then the pocket escape's, reversed: into the
    pocket, then the approach's), its waypoints and statistics (of the whole motion)."""
    rm, kin, local = outcome.roadmap, problem.system.kinematics, problem.local
    steps = [(rm.nodes[a].q, rm.edge(a, b)) for a, b in zip(path, path[1:])]
    nodes = [rm.nodes[i].q for i in path]
    reach_edges = len(steps)
    if escape is not None:
        steps += [(n.q, e) for n, e in zip(escape.nodes, escape.edges)]
        nodes += [n.q for n in escape.nodes[1:]]
        reach_edges = len(steps)
    if approach is not None:
        steps += [(n.q, e) for n, e in zip(approach.nodes, approach.edges)]
        nodes += [n.q for n in approach.nodes[1:]]
    # Short segments at the corners: cubic interpolation stays close (issue 10).
    local.refine_ends([e for _, e in steps])
    dense, index, edge_c = [nodes[0][None]], [0], []
    for q_from, e in steps:
        pts = e.oriented(q_from)
        dense.append(pts[1:])
        index.append(index[-1] + len(pts) - 1)
        edge_c.append(bool(e.constrained))
    dense = np.concatenate(dense)
    waypoints = np.stack(nodes)
    reach_end = index[reach_edges]
    phases = [{"name": "reach", "start": 0, "end": reach_end}]
    if approach is not None:
        phases.append({"name": "approach", "start": reach_end, "end": len(dense) - 1})
    palm_xyz = kin.palm_pose(dense)[:, :3, 3]
    stats = _stats(problem, outcome)
    stats.update(
        total_time=problem.stop.elapsed(), first_path_time=first_path_time,
        path_nodes_before_smoothing=len(outcome.path), path_nodes=len(path), smoothing_edges_added=added,
        path_length=local.path_cost(dense),
        joint_path_length=float(np.linalg.norm(np.diff(dense, axis=0), axis=1).sum()),
        palm_path_length=float(np.linalg.norm(np.diff(palm_xyz, axis=0), axis=1).sum()),
        max_pointing_error=float(problem.constraint.pointing_error(kin.sight_pose(dense[index[1]:])).max())
        if len(index) > 1 else 0.0)
    if approach is not None:
        stats["approach_points"] = len(dense) - reach_end
    if escape is not None:
        stats.update(pocket_escape_nodes=len(escape.nodes), pocket_escape_points=reach_end - index[len(path) - 1])
    stats.update(local.certifier.path_clearance(dense))  # min_clearance and where (issue 10)
    return PlanResult(True, list(problem.system.model.joint_names), None, "ok", waypoints, dense, index, edge_c,
                      stats=stats, phases=phases, **_common(problem, outcome))


def _as_obstacles(items, where) -> list[Obstacle]:
    if isinstance(items, (Obstacle, dict)):
        items = [items]
    out = []
    for i, o in enumerate(items):
        out.append(o if isinstance(o, Obstacle) else parse_obstacle(o, f"{where}[{i}]"))
    dup = duplicates(o.name for o in out)  # linear: a perception pipeline may send thousands
    if dup:
        raise ValueError(f"{where}: duplicate obstacle name(s) {listing(dup)}")
    return out
