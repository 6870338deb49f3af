# SPDX-License-Identifier: BSD-3-Clause
"""Place (issue 18, section 1.4): carry the held object to a place pose, put it down, release, retreat.

With `place_pose` set (the object's world pose: x, y, z, qx, qy, qz, qw) a pick (method/pick.py)
goes on after the lift:

- carry: the paper's PRM from the lifted configuration to the pre-place (the place's palm,
  `lift_distance` back along `lift_direction`), the object attached (robot/attached.py: it keeps
  `padding` from everything), the fingers held (a PMD set with one direction of a negligible
  box around the closed hand); the palm keeps the line-of-sight constraint while carrying when
  `carry_constrained` is true (the constraint's P_W: 0.14 m along the pre-place's line of sight).
- place: the lift in reverse, onto the place pose: a straight palm line with the orientation held,
  certified with the object attached; the obstacles it comes to stand on at the place pose
  (`support_obstacles` there) are exempt from its padding.
- release: the fingers open straight in joint space back to the pre-grasp hand (the approach's;
  without an approach, the preshape), certified in the world with the object standing at the
  place pose (the hand kept off it, the rest at `padding`).
- retreat: the palm straight back along the place's line of sight (orientation held) by the
  approach distance (without an approach, `lift_distance`), certified with the hand keeping
  `target_padding` from the placed object beyond its starting distance.

Everything but the carry is built and checked before any roadmap: a place pose inside another
obstacle, out of the arm's reach or whose put-down is blocked is `invalid_request` at once. A
successful place's result holds the object at its new pose (`moved_obstacles`); the planning
scene takes it once the plan is executed (PlanningScene.apply).
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.hand.pmd import PmdSet
from hand_arm_planning.method.local_planner import HandArmLocalPlanner
from hand_arm_planning.method.pick import (HeldOrientation, certified_polyline, build_lift, lift_direction,
                                           lift_margins)
from hand_arm_planning.method.problem import Node, PlanningFailure, make_problem
from hand_arm_planning.robot.attached import support_obstacles
from hand_arm_planning.robot.edges import EdgeCertifier, densify, margins_for
from hand_arm_planning.robot.transforms import quaternion_rotation

PLACE_PHASES = ("carry", "place", "release", "retreat")
HELD_FINGERS_BOX = 1e-12  # rad: the carry's PMD box around the closed hand (the fingers do not move)


@dataclass
class Place:
    """A checked place: the put-down (pre-place -> place), release and retreat configurations,
    the placed object, and what is reported; the carry is planned later (`plan_carry`)."""

    lower: np.ndarray
    release: np.ndarray
    retreat: np.ndarray
    placed: object  # scene.Obstacle at the place pose
    info: dict = field(default_factory=dict)

    @property
    def preplace(self) -> np.ndarray:
        return self.lower[0]


def place_matrix(values) -> np.ndarray:
    """The 4x4 world pose of place_pose (x, y, z, qx, qy, qz, qw); ValueError naming it."""
    v = np.asarray(values, float)
    out = np.eye(4)
    out[:3, :3] = quaternion_rotation(v[3:], "place_pose")
    out[:3, 3] = v[:3]
    return out


def check_place_request(cfg) -> None:
    """invalid_request for a place that cannot work whatever the scene: one without a pick, or
    without a lift (the carry would start with the object standing on its support)."""
    if cfg.place_pose is not None and not cfg.close:
        raise PlanningFailure("invalid_request", "place_pose: a place needs a pick (close: true)")
    if cfg.place_pose is not None and not cfg.lift_distance > 0:
        raise PlanningFailure("invalid_request", f"place_pose needs lift_distance > 0: with lift_distance "
                              f"{cfg.lift_distance:g} m the carry would start with the object standing on its support")


def build_place(system, cfg, pick, q_grasp, pregrasp_hand, retreat_distance) -> Place:
    """The put-down, release and retreat at cfg.place_pose for a checked pick (module docstring;
    the planner has checked the request, `check_place_request`)."""
    attached, kin = pick.attached, system.kinematics
    try:
        pose = place_matrix(cfg.place_pose)
    except ValueError as exc:
        raise PlanningFailure("invalid_request", str(exc)) from None
    placed = attached.obstacle_at(pose)
    others = [o for o in system.scene.obstacles if o.name != attached.name]
    world = system.with_obstacles(others + [placed])
    # Standing on a surface is touching it: inside means still touching it 2 contact tolerances up.
    raised = pose.copy()
    raised[:3, 3] += 2 * max(cfg.contact_tolerance, 1e-4) * lift_direction(cfg)
    inside = [o.name for o in others if system.checker.obstacles_touch(attached.obstacle_at(raised), o)]
    if inside:
        raise PlanningFailure("invalid_request", f"place_pose {np.round(cfg.place_pose, 4).tolist()}: "
                              f"{attached.name!r} there is inside {inside}")
    palm = pose @ np.linalg.inv(attached.palm_to_object)
    closed = pick.close[-1][kin.hand_index]
    # The object's supports there: those it rests on (any IK solution poses it the same way).
    probe = _arm_for(system, palm, pick.close[-1], closed, lambda q: np.ones(len(q), bool))
    if probe is None:
        raise PlanningFailure("invalid_request", f"place_pose {np.round(cfg.place_pose, 4).tolist()}: the palm "
                              f"that holds {attached.name!r} there, at {np.round(palm[:3, 3], 4).tolist()}, is out "
                              "of the arm's workspace (no IK solution within the joint limits)")
    supports = support_obstacles(attached, probe, cfg.padding, lift_direction(cfg))
    cert = EdgeCertifier(attached.system.checker, lift_margins(attached, cfg.padding, supports))
    q_place = _arm_for(system, palm, pick.close[-1], closed, cert.points_ok)
    if q_place is None:
        raise PlanningFailure("invalid_request", f"place_pose {np.round(cfg.place_pose, 4).tolist()}: every arm "
                              f"solution that holds {attached.name!r} there breaks a margin or collides: "
                              + cert.describe_point(probe))
    try:
        lower = build_lift(attached, cfg, q_place, supports)[::-1]  # the put-down: a lift in reverse
    except PlanningFailure as f:
        raise PlanningFailure("invalid_request" if f.reason == "lift_blocked" else f.reason,
                              f"place_pose: the put-down (the lift onto it, reversed) fails: {f}") from None
    q_open = kin.configuration(q_place[kin.arm_index], pregrasp_hand)
    dense = densify(world.checker, lambda n: q_place + np.linspace(0.0, 1.0, n + 1)[:, None] * (q_open - q_place),
                    q_place, q_open, cfg.resolution)
    margins = release_margins(world, cfg.padding, placed.name, q_place)
    release = certified_polyline(EdgeCertifier(world.checker, margins), dense.q,
                                 "place_pose: the release (opening the fingers)", "invalid_request")
    retreat = _retreat(world, cfg, q_open, placed.name, retreat_distance)
    info = {"place_pose": list(cfg.place_pose), "supports": supports, "retreat_distance": retreat_distance}
    return Place(lower, release, retreat, placed, info)


def release_margins(world, padding: float, placed: str, q_place):
    """The release's margins (to plan it and to verify it), in the world with the object placed:
    the hand kept off it (no contact), the rest `padding`."""
    return margins_for(world.checker, padding, 0.0, placed, goal=q_place)


def retreat_margins(world, padding: float, target_padding: float, placed: str, q_open):
    """The retreat's margins (to plan it and to verify it): `target_padding` from the placed
    object beyond its distance at the opened hand, the rest `padding`."""
    return margins_for(world.checker, padding, target_padding, placed, goal=q_open)


def carry_margins(attached, padding: float):
    """The carry's margins (to plan it and to verify it): the attached system keeps `padding`
    from everything, the held object included."""
    return lift_margins(attached, padding, [])


def _arm_for(system, palm, q_ref, hand, valid):
    """The configuration with the palm at `palm` and this hand: of the arm solutions the nearest
    to q_ref's for which valid(configurations) holds (None: none does or none exists)."""
    kin = system.kinematics
    sols = kin.arm_solutions(palm, q_ref)
    if len(sols) == 0:
        return None
    q = np.stack([kin.configuration(a, hand) for a in sols])
    ok = np.nonzero(valid(q))[0]
    return q[ok[0]] if len(ok) else None


def _retreat(world, cfg, q_open, placed, distance) -> np.ndarray:
    kin = world.kinematics
    if distance <= 0:
        return q_open[None]
    palm = kin.palm_pose(q_open)
    back = palm.copy()
    back[:3, 3] -= distance * kin.sight_pose(q_open)[:3, 0]
    branch = kin.branch_of(q_open)
    arm, ok = kin.nearest_arm_solutions(back[None], q_open[kin.arm_index], branch)
    if not ok[0]:
        raise PlanningFailure("invalid_request", f"place_pose: the retreat {distance:g} m back along the line of "
                              "sight leaves the arm's workspace")
    chart = HeldOrientation(palm)
    margins = retreat_margins(world, cfg.padding, cfg.target_padding, placed, q_open)
    local = HandArmLocalPlanner.from_config(world, chart, cfg, margins)
    a = Node(q_open, chart.coordinates(palm), "release", ik_branch=branch)
    b = Node(kin.configuration(arm[0], q_open[kin.hand_index]), chart.coordinates(back), "retreat", ik_branch=branch)
    edge = local.space.interpolate(a, b, keep_poses=True)
    if edge is None or not local.validator.validate_many([edge])[0]:
        raise PlanningFailure("invalid_request", f"place_pose: the retreat {distance:g} m back along the line of "
                              "sight from the released object is "
                              + ("not followable by the arm" if edge is None else "blocked"))
    return edge.points


def held_hand_pmd(system, hand) -> PmdSet:
    """A PMD set whose box holds only the closed hand (the carry's fingers do not move)."""
    names = system.kinematics.hand_joint_names
    return PmdSet(names, np.asarray(hand, float), np.eye(len(names))[:, :1], np.array([HELD_FINGERS_BOX]),
                  name="held hand")


def plan_carry(system, cfg, pick, place, stop, solve):
    """The carry: `solve` (planner.solve) on the attached system from the lift's end to the
    pre-place; PlanningFailure (the carry's reason, the message saying it is the carry's) when
    its problem is refused or it finds no path."""
    attached = pick.attached
    start = pick.lift[-1] if pick.lift is not None else pick.close[-1]
    # The carry's problem reads the roadmap section, with its own constraint and P_W (the
    # pre-place's line of sight); its margins are its own (carry_margins), not the request's.
    carry_cfg = cfg.updated(constrained=cfg.carry_constrained, target_point=None)
    pmd = held_hand_pmd(system, start[system.kinematics.hand_index])
    t0 = time.perf_counter()
    try:
        problem = make_problem(attached.system, carry_cfg, start, place.preplace, stop, lambda path: pmd,
                               carry_margins(attached, cfg.padding))
    except PlanningFailure as f:
        raise PlanningFailure(f.reason, f"carry to the place pose: {f}", f.goal_info) from None
    result = solve(problem)
    result.stats["carry_time"] = time.perf_counter() - t0
    if not result.success:
        raise PlanningFailure(result.failure_reason, f"carry of {attached.name!r} to the place: {result.message}")
    return result


def placed_world(system, name, pose):
    """The system with obstacle `name` moved to `pose`."""
    return system.with_obstacles([dataclasses.replace(o, pose=np.asarray(pose, float)) if o.name == name else o
                                  for o in system.scene.obstacles])
