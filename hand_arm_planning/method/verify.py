"""An independent check of a planned path, for tests and for users who doubt a result.

It looks only at the configurations the planner returned: the densified path must start
at the start and end at the goal, move no collision primitive more than `resolution`
between consecutive configurations (so checking them is checking the motion), stay within
the joint limits, be collision-free, keep the pointing error below `tolerance` on every
constrained edge, and have the fingers on the PMD subspace at every waypoint but the start.
"""
from __future__ import annotations

import numpy as np

from hand_arm_planning.method.constraint import PalmConstraint
from hand_arm_planning.hand.pmd import load_pmd_for


def verify_plan(system, result, start, goal, pmd=None, resolution: float = 0.005,
                tolerance: float = 1e-6, subspace_tolerance: float = 1e-6) -> list[str]:
    """Problems found (an empty list for a good path).

    pmd: the PMD set for the subspace check; None loads the one the plan used
    (result.config['pmd_file'])."""
    problems = []
    if not result.success:
        return [f"plan failed: {result.failure_reason}: {result.message}"]
    if pmd is None and result.use_pmd and result.config.get("pmd_file"):
        try:
            pmd = load_pmd_for(result.config["pmd_file"], system.hand_joint_names)
        except (ValueError, OSError) as exc:
            return [f"pmd_file {result.config['pmd_file']!r} cannot be loaded: {exc}"]
    path, wp, idx = np.asarray(result.path), np.asarray(result.waypoints), list(result.waypoint_index)
    m = system.model
    if np.abs(path[0] - start).max() > 1e-9 or np.abs(wp[0] - start).max() > 1e-9:
        problems.append("path does not begin at the start")
    if np.abs(path[-1] - goal).max() > 1e-9 or np.abs(wp[-1] - goal).max() > 1e-9:
        problems.append("path does not end at the goal")
    if len(idx) != len(wp) or np.abs(path[idx] - wp).max() > 1e-12:
        problems.append("waypoints are not on the densified path")
    steps = system.checker.displacement_bound(path)  # every consecutive pair, in one batch
    step = float(steps.max()) if len(steps) else 0.0
    if step > resolution * (1 + 1e-9):
        problems.append(f"a primitive moves {step * 1000:.2f} mm between checks (> {resolution * 1000:.2f} mm)")
    inside = m.within_limits(path)
    if not np.all(inside):
        problems.append(f"{np.sum(~inside)} configurations outside joint limits, first: "
                        + "; ".join(m.limit_violations(path[np.argmin(inside)])))
    colliding = system.checker.in_collision(path)
    if np.any(colliding):
        bad = path[np.argmax(colliding)]
        problems.append(f"{colliding.sum()} configurations in collision, first: "
                        + ", ".join(str(p) for p in system.checker.colliding_pairs(bad)))
    if result.constrained:
        target = np.asarray(result.target_point)
        sight = system.sight_pose(path)
        c = PalmConstraint(target, np.eye(4), sight[-1])
        err = c.pointing_error(sight)
        for e, (a, b) in enumerate(zip(idx, idx[1:])):
            if result.edge_constrained[e]:
                worst = err[a:b + 1].max()
                if worst > tolerance:
                    problems.append(f"edge {e}: pointing error {worst:.3g} rad > {tolerance:g}")
    if pmd is not None and result.use_pmd:
        for i, q in enumerate(wp[1:], start=1):
            if i == len(wp) - 1 and not result.goal_on_subspace:
                continue
            _, res = pmd.project(q[system.hand_index])
            if np.abs(res).max() > subspace_tolerance:
                problems.append(f"waypoint {i}: fingers {np.abs(res).max():.3g} rad off the PMD subspace")
    return problems
