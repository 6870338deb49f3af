# SPDX-License-Identifier: BSD-3-Clause
"""The reach: the paper's roadmap search on a built problem, its smoothing and the densified
result (`solve`); the pick's stages (method/stages.py) run it for the reach and the carry."""
from __future__ import annotations

import dataclasses

import numpy as np

from hand_arm_planning.method.pocket import join_escape
from hand_arm_planning.method.problem import PlanningProblem
from hand_arm_planning.method.result import PlanResult
from hand_arm_planning.method.search import search, smooth


def solve(problem: PlanningProblem, approach=None, escape=None, restart=None, memory=None) -> PlanResult:
    """The roadmap search on a built problem (method/search.py: the paper's Algorithms 3-4,
    eager or with lazy edges, or RRT-Connect on the same chart, by `planner` and `lazy`), then
    the paper's smoothing and the densified result; `escape` (method/pocket.Escape, its exit
    the problem's goal: the way into the goal's pocket) and `approach` (method/approach.Approach,
    its pre-grasp the goal the escape leads to) are appended to the path, in that order.

    Restarts (`restart_after` > 0): a search without a path after restart_after seconds is
    thrown away and run again (the random stream going on), each next one given twice as long,
    as randomized searches restart so that a roadmap grown the wrong way early is not grown on
    for good. restart(problem, escape) -> (problem, escape) may change the next run's problem
    (the reach: the goal's pocket's way out, when the pocket test said there is none). The
    result's stats["restarts"] counts them.

    memory (method/roadmap_memory.RoadmapMemory): the first run starts from the roadmap kept
    from earlier plans where it fits (a restart builds afresh), and the last run's roadmap is
    kept; stats "roadmap" ('built' or 'reused'; a reuse: roadmap_kept_nodes / _edges it started
    from, roadmap_world_changed, roadmap_dropped_nodes) and roadmap_size_nodes / _edges (kept now)."""
    whole, budget, restarts = problem.stop, float(problem.config.restart_after), 0
    kept, info = memory.recall(problem) if memory is not None else (None, {"roadmap": "built"})
    while True:
        part = whole.child(budget) if budget > 0 else whole
        run = dataclasses.replace(problem, stop=part, kept_roadmap=kept if restarts == 0 else None)
        result, outcome = _solve_once(run, approach, escape)
        if result.success or budget <= 0 or part.reason != "timeout" or whole.stop():
            if not result.success and part is not whole and whole.stop():
                # the whole run's reason, not the part's: a cancel (preemption, ~/cancel) that
                # came as the part's time ran out is a cancel, not a timeout
                result = _failure(dataclasses.replace(run, stop=whole), outcome, approach)
            result.stats["restarts"] = restarts
            if "first_path_time" in result.stats:
                result.stats["first_path_time"] += part.start - whole.start
            result.stats.update(info if restarts == 0 else {"roadmap": "built"})
            if memory is not None and outcome is not None and outcome.lazy is not None:
                memory.keep(problem, outcome.roadmap, outcome.lazy.certified, kept if restarts == 0 else None)
                result.stats["roadmap_size_nodes"], result.stats["roadmap_size_edges"] = memory.size
            return result
        restarts += 1
        budget *= 2
        if restart is not None:
            problem, escape = restart(problem, escape)


def _solve_once(problem: PlanningProblem, approach=None, escape=None):
    """(PlanResult, the search's outcome or None): one search, its smoothing, the result."""
    cfg, stop = problem.config, problem.stop
    outcome = search(problem)
    if not outcome.success:
        return _failure(problem, outcome, approach), outcome
    first_path_time = stop.elapsed()
    path, added = outcome.path, 0
    if cfg.smoothing:  # only shortens a path already found: it stops at max_time or cancel too
        path, added, _ = smooth(problem, outcome)
        path, escape = join_escape(problem, outcome.roadmap, path, escape)  # a pocket's way in, shortened too
    return _assemble(problem, outcome, path, added, first_path_time, approach, escape), outcome


def _stats(problem: PlanningProblem, outcome) -> dict:
    local, t = problem.local, problem.timers
    split = outcome.split
    if split is None:  # eager: every connect call interpolates and certifies
        edges = {"edges_created": local.space.local_plans, "edges_checked": local.validator.validations}
    else:
        edges = {"edges_created": split.interpolations, "edges_checked": split.validations,
                 "interpolation_time": t.get("interpolate", 0.0), "validation_time": t.get("validate", 0.0)}
    n_nodes, n_edges = _graph_size(outcome)
    return {"nodes": n_nodes, "edges": n_edges,
            "iterations": outcome.iterations, "palm_samples": problem.counts["palm"],
            "local_plans": local.space.local_plans, **edges, "planner": problem.config.planner,
            "lazy": problem.config.lazy,
            # lazy PRM: candidate-path edges refuted (of them by a probe, before interpolation), A* runs
            **{k: v for k, v in outcome.stats.items()
               if k in ("edges_refuted", "edges_probe_refuted", "searches", "restarts")},
            "target_object": problem.target_object or "", "target_object_from": problem.target_object_from,
            "finger_draws": problem.fingers.attempts + problem.counts.get("pocket_finger_draws", 0),
            "collision_checks": local.validator.collision_checks,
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
    palms, sights = kin.palm_and_sight_poses(dense)
    palm_xyz = palms[:, :3, 3]
    stats = _stats(problem, outcome)
    stats.update(
        total_time=problem.stop.elapsed(), first_path_time=first_path_time,
        path_nodes_before_smoothing=len(outcome.path), path_nodes=len(path), smoothing_edges_added=added,
        path_length=local.space.path_cost(dense),
        joint_path_length=float(np.linalg.norm(np.diff(dense, axis=0), axis=1).sum()),
        palm_path_length=float(np.linalg.norm(np.diff(palm_xyz, axis=0), axis=1).sum()),
        max_pointing_error=float(problem.constraint.pointing_error(sights[index[1]:]).max())
        if len(index) > 1 else 0.0)
    if approach is not None:
        stats["approach_points"] = len(dense) - reach_end
    if escape is not None:
        stats.update(pocket_escape_nodes=len(escape.nodes), pocket_escape_points=reach_end - index[len(path) - 1])
    # min_clearance and where (issue 10), from the edges' own (kept on them: a reused edge's once)
    stats.update(local.certifier.path_clearance_along([(e, e.runs_from(q_from)) for q_from, e in steps]))
    return PlanResult(True, list(problem.system.model.joint_names), None, "ok", waypoints, dense, index, edge_c,
                      stats=stats, phases=phases, **_common(problem, outcome))
