# SPDX-License-Identifier: BSD-3-Clause
"""An independent check of a planned path, for tests and for users who doubt a result.

It looks only at the configurations the planner returned and the request's parameters: the
densified path must start at the start and end at the goal, move no collision primitive
more than `resolution` between consecutive configurations, stay within the joint limits, be
collision-free, keep the safety margins (`padding`, `target_padding`, `target_object` of
the result's config) at every configuration, have every segment between consecutive
configurations certified to keep them (robot.edges: distances at the points and a bound on
how far any point of the robot moves along the straight joint-space segment; checking the
points alone does not prove the motion between them), keep the pointing error below
`tolerance` on every constrained edge, and have the fingers on the PMD subspace at every
waypoint but the start (and but an approach's waypoints with a given pre-grasp hand off the
subspace). A pick's stages after the grasp (close, lift, carry, place, release, retreat) are
certified by their own verifiers (method/stages.py `verify_after_grasp`), with the margins they
planned with. `verify_plan_report` also says what was checked and the minimum
clearance found, and where.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.method.constraint import PalmConstraint
from hand_arm_planning.hand.pmd import load_pmd_for
from hand_arm_planning.method.stages import pre_grasp_part, verify_after_grasp
from hand_arm_planning.robot.edges import margins_for
from hand_arm_planning.robot.validity import StateValidityChecker


@dataclass
class VerifyReport:
    """What verify_plan_report checked and found."""

    problems: list = field(default_factory=list)
    points: int = 0
    segments: int = 0
    certified_segments: int = 0
    margins: str = ""
    min_clearance: float | None = None  # to every obstacle but the target, at the points [m]
    min_clearance_link: str = ""
    min_clearance_obstacle: str = ""
    min_clearance_index: int | None = None
    target_object: str | None = None
    target_clearance: float | None = None
    segment_margin: float | None = None  # certified minimum of (distance - margin) between points

    def summary(self) -> str:
        if self.points == 0:
            return "; ".join(self.problems)

        def mm(v): return "n/a" if v is None else f"{v * 1000:.2f} mm"
        text = (f"checked {self.points} configurations and {self.segments} segments, "
                f"{self.certified_segments} certified ({self.margins}); minimum clearance {mm(self.min_clearance)}"
                f" ({self.min_clearance_link} - {self.min_clearance_obstacle}, configuration "
                f"{self.min_clearance_index}); certified margin left between the points >= "
                f"{'n/a' if self.segment_margin is None else f'{self.segment_margin * 1000:.3f} mm'}")
        if self.target_object:
            text += f"; target {self.target_object!r} at {mm(self.target_clearance)}"
        return text + (f"; {len(self.problems)} problem(s)" if self.problems else "; no problems")


def verify_plan(system, result, start, goal, pmd=None, resolution: float = 0.005,
                tolerance: float = 1e-6, subspace_tolerance: float = 1e-6) -> list[str]:
    """Problems found (an empty list for a good path).

    pmd: the PMD set for the subspace check; None loads the one the plan used
    (result.config['pmd_file'])."""
    return verify_plan_report(system, result, start, goal, pmd, resolution, tolerance, subspace_tolerance).problems


def margins_of_result(system, result, goal):
    """The safety margins a result was planned with (its config; 0 if it has none)."""
    return margins_of_config(system, result.config or {}, result.target_point, goal)


def margins_of_config(system, cfg: dict, target_point, goal, padding=None):
    """The reach's margins from a plan's config (a dict, as in its JSON), as the planner built
    them (method/problem.py request_margins): `padding` (default the config's, else 0) from
    everything, the target object (the config's, else the scene's, else the one the hand grasps
    at `goal`) at target_padding, relaxed where the goal is closer. ValueError names a bad value."""
    target_object = cfg.get("target_object") or system.scene.target_object
    return margins_for(system.checker, cfg.get("padding", 0.0) if padding is None else padding,
                       cfg.get("target_padding", 0.0), target_object or None, target_point=target_point, goal=goal)


def verify_plan_report(system, result, start, goal, pmd=None, resolution: float = 0.005,
                       tolerance: float = 1e-6, subspace_tolerance: float = 1e-6) -> VerifyReport:
    """verify_plan's checks, with what was checked (see VerifyReport)."""
    report, full = VerifyReport(), result
    if not result.success:
        report.problems.append(f"plan failed: {result.failure_reason}: {result.message}")
        return report
    # A pick: the reach and approach to the grasp as below, the stages after the grasp (the
    # object attached) by their own verifiers (method/stages.py).
    result, grasp_index = pre_grasp_part(result)
    if grasp_index is not None:
        report.problems.extend(verify_after_grasp(system, full, resolution))
    try:
        pmd = _pmd_of_result(system, result, pmd)
    except (ValueError, OSError) as exc:
        report.problems.append(f"pmd_file {result.config['pmd_file']!r} cannot be loaded: {exc}")
        return report
    path, wp, idx = np.asarray(result.path), np.asarray(result.waypoints), list(result.waypoint_index)
    _check_ends_and_waypoints(report, path, wp, idx, start, goal)
    _check_step_resolution(report, system, path, resolution)
    _check_limits_and_collisions(report, system, path)
    _check_safety_margins(report, system, result, path, goal)
    if result.constrained:
        _check_pointing(report, system, result, path, idx, tolerance)
    if pmd is not None and result.use_pmd:
        _check_pmd_subspace(report, system, result, wp, pmd, subspace_tolerance)
    return report


def _pmd_of_result(system, result, pmd):
    """pmd if given, else the PMD set the plan used (result.config['pmd_file']) or None."""
    if pmd is None and result.use_pmd and result.config.get("pmd_file"):
        return load_pmd_for(result.config["pmd_file"], system.hand_joint_names)
    return pmd


def _check_ends_and_waypoints(report, path, wp, idx, start, goal):
    """The path and its waypoints begin at the start and end at the goal; waypoints are on the path."""
    problems = report.problems
    if np.abs(path[0] - start).max() > 1e-9 or np.abs(wp[0] - start).max() > 1e-9:
        problems.append("path does not begin at the start")
    if np.abs(path[-1] - goal).max() > 1e-9 or np.abs(wp[-1] - goal).max() > 1e-9:
        problems.append("path does not end at the goal")
    if len(idx) != len(wp) or np.abs(path[idx] - wp).max() > 1e-12:
        problems.append("waypoints are not on the densified path")


def _check_step_resolution(report, system, path, resolution):
    """No collision primitive moves more than resolution between consecutive configurations."""
    steps = system.checker.displacement_bound(path)  # every consecutive pair, in one batch
    step = float(steps.max()) if len(steps) else 0.0
    if step > resolution * (1 + 1e-9):
        report.problems.append(f"a primitive moves {step * 1000:.2f} mm between checks "
                               f"(> {resolution * 1000:.2f} mm)")


def _check_limits_and_collisions(report, system, path):
    """Every configuration within the joint limits and collision-free (each counted on its own;
    the first offender described by the state validity checker)."""
    validity, problems = StateValidityChecker(system.checker), report.problems
    inside = system.model.within_limits(path)
    if not np.all(inside):
        problems.append(f"{np.sum(~inside)} configurations outside joint limits, first: "
                        + validity.limit_problem(path[np.argmin(inside)]))
    colliding = system.checker.in_collision(path)
    if np.any(colliding):
        problems.append(f"{colliding.sum()} configurations in collision, first: "
                        + validity.collision_problem(path[np.argmax(colliding)]))


def _check_safety_margins(report, system, result, path, goal):
    """Safety margins at the points and certified between them; the certificate's figures into report."""
    problems = report.problems
    try:
        margins = margins_of_result(system, result, goal)
    except ValueError as exc:
        problems.append(f"the result's safety margins cannot be rebuilt: {exc}")
        return
    validity = StateValidityChecker(system.checker, margins)
    cert = validity.certifier.certify_path(path)  # the points (the validity test) and the segments
    _record_certificate(report, cert, margins)
    if not np.all(cert.point_ok):
        i = int(np.argmin(cert.point_ok))
        problems.append(f"{int(np.sum(~cert.point_ok))} configurations inside the safety margin "
                        f"({margins.describe()}), first {i}: " + validity.margin_problem(path[i]))
    if not np.all(cert.certified):
        i = int(np.argmin(cert.certified))
        problems.append(f"{cert.segments - report.certified_segments} of {cert.segments} segments not "
                        f"certified to keep the safety margin ({margins.describe()}), first {i}-{i + 1}")


def _record_certificate(report, cert, margins):
    """What the path's certificate checked and found (counts, margins, clearances)."""
    report.points, report.segments = cert.points, cert.segments
    report.certified_segments = int(np.sum(cert.certified))
    report.margins = margins.describe()
    report.min_clearance, report.min_clearance_link = cert.min_clearance, cert.min_clearance_link
    report.min_clearance_obstacle = cert.min_clearance_obstacle
    report.min_clearance_index = cert.min_clearance_index
    report.target_object, report.target_clearance = margins.target, cert.target_clearance
    report.segment_margin = cert.segment_lower_bound


def _check_pointing(report, system, result, path, idx, tolerance):
    """The pointing error at most tolerance along every constrained edge."""
    target = np.asarray(result.target_point)
    sight = system.sight_pose(path)
    c = PalmConstraint(target, np.eye(4), sight[-1])
    err = c.pointing_error(sight)
    for e, (a, b) in enumerate(zip(idx, idx[1:])):
        if result.edge_constrained[e]:
            worst = err[a:b + 1].max()
            if worst > tolerance:
                report.problems.append(f"edge {e}: pointing error {worst:.3g} rad > {tolerance:g}")


def _check_pmd_subspace(report, system, result, wp, pmd, subspace_tolerance):
    """The fingers on the PMD subspace at every waypoint but the start (exemptions: a goal off
    the subspace, an approach's waypoints with a given pre-grasp hand off it). With a goal off
    the subspace, a waypoint may be off it by a share in [0, 1] of the goal's own offset (the
    pocket escape's way out of the goal's posture, method/pocket.py), and by nothing else."""
    approach = (result.goal_info or {}).get("approach") or {}
    # A given pre-grasp hand off the subspace: the approach's waypoints with it are exempt.
    off_hand = None if approach.get("pregrasp_on_subspace", True) else np.asarray(approach["pregrasp_hand"])
    goal_offset = None if result.goal_on_subspace else pmd.offset(np.asarray(wp[-1])[system.hand_index])
    for i, q in enumerate(wp[1:], start=1):
        if i == len(wp) - 1 and not result.goal_on_subspace:
            continue
        if off_hand is not None and np.abs(q[system.hand_index] - off_hand).max() <= 1e-12:
            continue
        res = pmd.offset(q[system.hand_index])
        if goal_offset is not None:
            share = float(np.clip(res @ goal_offset / (goal_offset @ goal_offset), 0.0, 1.0))
            res = res - share * goal_offset
        if np.linalg.norm(res) > subspace_tolerance:
            what = " (but for a share of the goal's offset)" if goal_offset is not None else ""
            report.problems.append(f"waypoint {i}: fingers {np.linalg.norm(res):.3g} rad off the PMD subspace{what}")
