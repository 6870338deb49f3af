# SPDX-License-Identifier: BSD-3-Clause
"""The rest of a pick (issue 18): close the hand on the target object, attach it, lift it.

With the planner parameter `close` true, a plan to a grasp goes on after the reach and the
approach (method/approach.py):

- close: from the preshape (the plan's goal hand) the fingers close along a closing motion,
  the preshape moved to the PMD box's closing end along the PMD directions (the corner
  opposite approach.open_end), or straight in joint space to `grasp_posture` (every hand joint)
  when that is set. Each finger (the joints from one palm joint down) moves on its own along
  that motion until it touches the target object (distance within `contact_tolerance`, never
  0: no penetration) or reaches its end, or would come within `padding` of anything else or
  touch another link (it then stops short, without contact). One batch of distance queries
  (compiled kernels, the checker's per-primitive clearance to the target alone) on a grid
  along the motion, then a per-finger bisection, every finger in the same batch. The motion
  (each finger stopping at its own parameter) is certified like any edge: the hand keeps a
  margin of 0 from the target (no contact), the rest `padding`. At least two contacts, the
  thumb's among them, are needed, else failure `grasp_failed` naming the fingers that reached
  the object. The contacts are reported: finger, link, distance, point (world; the object's
  nearest point, python-fcl).
- attach: from the closed grasp on the object is a link of the robot fixed to the palm
  (robot/attached.py): the grasp-time palm-to-object transform carries it; hand-object pairs
  are allowed, object-environment pairs keep `padding` except the object's support (what it
  stands on, `support_obstacles`), which the lift may leave from contact.
- lift: the palm straight along `lift_direction` by `lift_distance`, its orientation held
  (`HeldOrientation`, the local planner's palm-line interpolation with the arm by the
  closed-form IK on the grasp's branch, as the approach's line), certified with the object
  attached. A lift the arm cannot reach is `invalid_request`; one the certification refutes,
  `lift_blocked` naming the link (the object's is `attached:<name>`) and the obstacle.

Everything is built and checked before the roadmap (as the approach is): a grasp that cannot
close or a lift that is blocked fails at once. The stages `close` and `lift` (method/stages.py)
plan them with the functions here and verify them again for verify_plan, with the same margins.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.method.approach import open_end
from hand_arm_planning.method.local_planner import HandArmLocalPlanner
from hand_arm_planning.method.problem import Node, PlanningFailure
from hand_arm_planning.method.search import arm_on_branch
from hand_arm_planning.robot.attached import AttachedObject, attach_object, support_obstacles
from hand_arm_planning.robot.edges import EdgeCertifier, densify, margins_for
from hand_arm_planning.robot.model import LIMIT_TOLERANCE  # the one joint-limit tolerance

PICK_PHASES = ("close", "lift")  # the phases a pick adds after the approach
AFTER_GRASP = ("close", "lift", "carry", "place", "release", "retreat")  # method/place.py adds the last four
BISECTION_STEPS = 40  # per finger: the contact bracket shrinks to 2^-40 of a grid step


@dataclass
class Finger:
    """One finger: its name, the positions of its joints in the hand vector and its primitives."""

    name: str
    joints: list
    geometries: list
    thumb: bool = False  # the finger of the robot file's hand.thumb joint


@dataclass
class Pick:
    """A checked close and lift: the close's configurations (from the preshape), the lift's
    (from the closed hand; None: no lift), the attached object, the contacts, what is reported."""

    close: np.ndarray
    lift: np.ndarray | None
    attached: AttachedObject
    contacts: list
    supports: list
    info: dict = field(default_factory=dict)


class HeldOrientation:
    """The lift's chart for the local planner: palm poses at positions (x, y, z) with one fixed
    orientation (the 4th coordinate, the roll, is unused and 0); no target point to avoid."""

    min_distance = -np.inf

    def __init__(self, rotation):
        self.rotation = np.asarray(rotation, float)[:3, :3]

    def distance_to_target(self, xyz) -> np.ndarray:
        return np.full(len(np.atleast_2d(xyz)), np.inf)

    def palm_pose_on_constraint(self, xyz, alpha=None) -> np.ndarray:
        xyz = np.atleast_2d(np.asarray(xyz, float))
        out = np.tile(np.eye(4), (len(xyz), 1, 1))
        out[:, :3, :3] = self.rotation
        out[:, :3, 3] = xyz
        return out

    def coordinates(self, palm_pose) -> np.ndarray:
        return np.append(np.asarray(palm_pose, float)[:3, 3], 0.0)


def fingers(system) -> list[Finger]:
    """The hand's fingers: each palm joint's subtree (its actuated joints and its primitives)."""
    model, kin, checker = system.model, system.kinematics, system.checker
    palm = kin.palm_link

    def root(link):
        """The child link of the palm joint above `link` (None: the palm or above it)."""
        below = None
        while link in model.parent_joint and link != palm:
            joint = model.parent_joint[link]
            below, link = joint, joint.parent
        return below.name if link == palm and below is not None else None

    out = {}
    for i, name in enumerate(kin.hand_joint_names):
        r = root(model.joints[[j.name for j in model.joints].index(name)].child)
        finger = out.setdefault(r, Finger(_finger_name(r), [], []))
        finger.joints.append(i)
        finger.thumb = finger.thumb or name == kin.robot.thumb_joint
    for g, link in enumerate(checker.geometry_links):
        r = root(link)
        if r in out:
            out[r].geometries.append(g)
    return list(out.values())


def _finger_name(joint: str) -> str:
    parts = joint.split("_")
    return parts[1] if len(parts) > 2 else joint


def closing_posture(pmd, preshape, lower, upper) -> np.ndarray:
    """The default closing motion's end: the preshape moved to the PMD box's closing end (the
    corner opposite `open_end`) along the PMD directions, within the joint limits."""
    e, _ = pmd.project(preshape)
    return np.clip(preshape + pmd.directions @ (-open_end(pmd) - e), lower, upper)


def pick_target(problem) -> str:
    """The obstacle to grasp: the problem's target object; invalid_request without one."""
    target = problem.target_object
    if not target:
        raise PlanningFailure("invalid_request", "close: no target object to grasp (set target_object; the scene "
                              "has none and no obstacle is near the goal hand)")
    return target


def attach_to_close(system, cfg, target, close, contacts, finger_info) -> Pick:
    """The pick after the close: the object attached at the closed hand, what it stands on there
    (the supports the lift may leave from contact); the lift is planned next."""
    attached = attach_object(system, target, close[-1])
    direction = lift_direction(cfg)
    supports = support_obstacles(attached, close[-1], cfg.padding, direction)
    info = {"fingers": finger_info, "supports": supports, "lift_distance": cfg.lift_distance,
            "lift_direction": direction.tolist()}
    return Pick(close, None, attached, contacts, supports, info)


def lift_direction(cfg) -> np.ndarray:
    d = np.asarray(cfg.lift_direction, float)
    return d / np.linalg.norm(d)


def close_margins(system, padding: float, target: str, q_grasp):
    """The close's margins (to plan it and to verify it): the hand 0 from the target (no
    contact), the rest `padding`."""
    return margins_for(system.checker, padding, 0.0, target, goal=q_grasp)


def close_hand(system, cfg, pmd, q_grasp, target):
    """(configurations (M, dof) from q_grasp to the closed hand, contacts, per-finger info);
    PlanningFailure grasp_failed / invalid_request."""
    kin, checker = system.kinematics, system.checker
    hi = kin.hand_index
    lower, upper = system.model.lower[hi], system.model.upper[hi]
    pre = q_grasp[hi]
    if cfg.grasp_posture is not None:
        end = np.asarray(cfg.grasp_posture, float)
        if end.shape != pre.shape:
            raise PlanningFailure("invalid_request", f"grasp_posture: {end.size} values for the {len(pre)} hand joints "
                                  f"({', '.join(kin.hand_joint_names)})")
        outside = (end < lower - LIMIT_TOLERANCE) | (end > upper + LIMIT_TOLERANCE)
        bad = [kin.hand_joint_names[i] for i in np.nonzero(outside)[0]]
        if bad:
            raise PlanningFailure("invalid_request", f"grasp_posture: outside the joint limits at {bad}")
    else:
        end = closing_posture(pmd, pre, lower, upper)
    hand_fingers = fingers(system)
    joint_finger = np.zeros(len(pre), int)
    for f, finger in enumerate(hand_fingers):
        joint_finger[finger.joints] = f
    margins = close_margins(system, cfg.padding, target, q_grasp)
    o_target = checker.obstacle_names.index(target)
    only_target = checker.padding_only(target)
    others = margins.matrix.copy()
    others[:, o_target] = np.inf
    pa, pb = checker.self_pair_indices()

    def at(s):
        """Configurations (N, dof) with finger f at parameter s[:, f] of the closing motion."""
        s = np.atleast_2d(s)
        q = np.repeat(q_grasp[None], len(s), axis=0)
        q[:, hi] = pre + (end - pre) * s[:, joint_finger]
        return q

    def measure(s):
        """Per configuration and finger: (distance to the target, blocked by anything else)."""
        gp = checker.geometry_poses(at(s))
        d_target = checker.geometry_clearance(geometry_poses=gp, padding=only_target)[0]
        free = checker.geometry_clearance(geometry_poses=gp, padding=others, cutoff=1e-9)[0] > 0
        touching = checker.self_clearance(geometry_poses=gp, cutoff=1e-9) <= 0
        bad = ~free
        for p in np.nonzero(touching.any(axis=0))[0]:
            bad[touching[:, p], pa[p]] = True
            bad[touching[:, p], pb[p]] = True
        d = np.stack([d_target[:, f.geometries].min(axis=1) for f in hand_fingers], axis=1)
        blocked = np.stack([bad[:, f.geometries].any(axis=1) for f in hand_fingers], axis=1)
        return d, blocked

    k = int(max(16, np.ceil(2.0 * float(checker.displacement_bound(at(np.array([[0.0], [1.0]]) * np.ones(
        len(hand_fingers))))[0]) / cfg.resolution)))
    grid = np.linspace(0.0, 1.0, k + 1)
    tol = cfg.contact_tolerance
    n_f = len(hand_fingers)
    stop, status = np.ones(n_f), ["limit"] * n_f
    moving = np.ones(n_f, bool)
    while moving.any():  # a round per stopping event: the fingers stopped so far hold still
        d, blocked = measure(np.minimum(grid[:, None], stop[None]))
        event = (d <= tol) | blocked
        event[:, ~moving] = False
        if not event.any():
            break  # the rest close to their ends
        i = int(np.argmax(event.any(axis=1)))
        hit = np.nonzero(event[i])[0]
        if i == 0:
            f = hit[0]
            if not (0 < d[0, f] <= tol and not blocked[0, f]):
                raise PlanningFailure("invalid_request", f"close: the {hand_fingers[f].name} finger is already "
                                      + ("blocked" if blocked[0, f] else "in contact") + " at the preshape")
        searching = np.zeros(n_f, bool)
        lo, hi_s = np.full(n_f, grid[max(i - 1, 0)]), np.full(n_f, grid[i])
        for f in hit:
            if 0 < d[i, f] <= tol and not blocked[i, f]:
                stop[f], status[f] = grid[i], "contact"
            elif blocked[i, f] and d[i, f] > tol:
                stop[f], status[f] = grid[i - 1], "blocked"
            else:
                searching[f] = True
            moving[f] = False
        base = np.minimum(grid[max(i - 1, 0)], stop)
        for _ in range(BISECTION_STEPS):  # the contacts within the step, all searching fingers in one batch
            if not searching.any():
                break
            mid = 0.5 * (lo + hi_s)
            s = np.where(searching, mid, base)
            dm, bm = measure(s[None])
            for f in np.nonzero(searching)[0]:
                if 0 < dm[0, f] <= tol and not bm[0, f]:
                    stop[f], status[f], searching[f] = mid[f], "contact", False
                elif dm[0, f] > tol and not bm[0, f]:
                    lo[f] = mid[f]
                else:
                    hi_s[f] = mid[f]
        for f in np.nonzero(searching)[0]:  # no contact found in the bracket: stop where it was free
            stop[f], status[f] = lo[f], "blocked"
    # The motion: all fingers along the grid, each held at its stop.
    ts = np.unique(np.concatenate([grid[grid < stop.max()], stop]))
    points = at(np.minimum(ts[:, None], stop[None]))
    points = certified_polyline(EdgeCertifier(checker, margins), points, "close: the closing motion")
    d_end = measure(stop[None])[0][0]
    info, contacts = [], []
    gp_end = checker.geometry_poses(points[-1][None])[0]
    for f, finger in enumerate(hand_fingers):
        entry = {"finger": finger.name, "status": status[f], "closed": float(stop[f]), "distance": float(d_end[f])}
        info.append(entry)
        if status[f] == "contact":
            g = finger.geometries[int(np.argmin(
                checker.geometry_clearance(geometry_poses=gp_end[None], padding=only_target)[0][0, finger.geometries]))]
            contacts.append({"finger": finger.name, "thumb": finger.thumb, "link": checker.geometry_links[g],
                             "distance": float(d_end[f]),
                             "point": checker.nearest_obstacle_point(g, gp_end[g], target)})
    touching = [c["finger"] for c in contacts]
    if len(contacts) < 2 or not any(c["thumb"] for c in contacts):
        raise PlanningFailure("grasp_failed", f"close: {len(contacts)} finger(s) reached {target!r} "
                              f"({', '.join(touching) or 'none'}); a grasp needs the thumb and an opposing finger "
                              "(" + "; ".join(f"{e['finger']}: {e['status']} at {e['closed']:.3f} of the closing "
                                              f"motion, {e['distance'] * 1000:.2f} mm from it" for e in info) + ")",
                              {"close": {"fingers": info}})
    return points, contacts, info


def follow_closing(system, cfg, q_grasp, hands, target):
    """A given closing motion (hand waypoints (K, H) from the preshape to the closed hand, a
    generated grasp's, method/grasps.py): (configurations (M, dof), contacts, per-finger info)
    as close_hand's, and the corners (indices into the configurations where the motion turns,
    [] when it is one straight line). Each segment is certified to keep the close's margins; the
    contacts are the fingers within contact_tolerance of the target at its end (the thumb and
    another finger required). PlanningFailure grasp_failed otherwise."""
    kin, checker = system.kinematics, system.checker
    hi = kin.hand_index
    hands = np.atleast_2d(np.asarray(hands, float))
    if hands.shape[1] != len(hi) or not np.allclose(hands[0], q_grasp[hi], atol=1e-9):
        raise PlanningFailure("invalid_request", "close: the grasp's closing motion must start at its preshape "
                              f"({len(hi)} hand joints)")
    q = np.repeat(q_grasp[None], len(hands), axis=0)
    q[:, hi] = hands
    margins = close_margins(system, cfg.padding, target, q_grasp)
    cert = EdgeCertifier(checker, margins)
    # Straight from the preshape to the closed hand where that is free (a trajectory through one
    # straight segment does not overshoot at corners), else through the waypoints, each corner a
    # rest point of the trajectory (Segment.corners).
    straight = q[[0, -1]]
    try:
        points, corners = _dense(checker, certified_polyline(cert, straight, "close"), cfg.resolution), []
    except PlanningFailure:
        points = _dense(checker, certified_polyline(cert, q, "close: the grasp's closing motion"), cfg.resolution)
        corners = [int(np.argmin(np.abs(points - w).max(axis=1))) for w in q[1:-1]]
    only_target = checker.padding_only(target)
    gp_end = checker.geometry_poses(points[-1][None])
    d = checker.geometry_clearance(geometry_poses=gp_end, padding=only_target)[0][0]
    tol = cfg.contact_tolerance
    info, contacts = [], []
    for finger in fingers(system):
        g = finger.geometries[int(np.argmin(d[finger.geometries]))]
        touching = 0 < d[g] <= tol
        info.append({"finger": finger.name, "status": "contact" if touching else "free", "closed": 1.0,
                     "distance": float(d[g])})
        if touching:
            contacts.append({"finger": finger.name, "thumb": finger.thumb, "link": checker.geometry_links[g],
                             "distance": float(d[g]),
                             "point": checker.nearest_obstacle_point(g, gp_end[0, g], target)})
    touching = [c["finger"] for c in contacts]
    if len(contacts) < 2 or not any(c["thumb"] for c in contacts):
        raise PlanningFailure("grasp_failed", f"close: the grasp's closing motion ends with {len(contacts)} finger(s) "
                              f"on {target!r} ({', '.join(touching) or 'none'}); a grasp needs the thumb and an "
                              "opposing finger", {"close": {"fingers": info}})
    return points, contacts, info, corners


def _dense(checker, points, resolution: float) -> np.ndarray:
    """The polyline, each straight segment subdivided (robot.edges.densify) until no primitive
    moves more than `resolution` between two points."""
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        def along(n, a=a, b=b):
            return a + (b - a) * np.linspace(0.0, 1.0, n + 1)[:, None]

        def between(t, left, right, a=a, b=b):
            return a + (b - a) * t[:, None]

        d = densify(checker, along, a, b, resolution, refine=between)
        if d is None:
            raise PlanningFailure("grasp_failed", "close: the grasp's closing motion needs more than "
                                  "4000 points at the resolution")
        out.append(d.q[1:])
    return np.concatenate(out)


def certified_polyline(cert: EdgeCertifier, points, what: str, reason: str = "grasp_failed") -> np.ndarray:
    """The polyline's points with those certification inserted: every straight segment is
    certified to keep the margins (bisected where needed); PlanningFailure `reason` else."""
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        ok, seg = cert.certify_segment(a, b, max_points=4000)
        if not ok:
            bad = seg[np.argmin(cert.check(seg)[0])] if len(seg) else a
            raise PlanningFailure(reason, f"{what} cannot be certified to keep the margins "
                                  f"({cert.margins.describe()}): {cert.describe_point(bad) or 'between the points'}")
        out.append(seg[1:])
    return np.concatenate(out)


def lift_margins(attached: AttachedObject, padding: float, supports):
    """The lift's margins on the attached system: `padding` everywhere, but the object's
    support (which it leaves from contact) is not checked against the object."""
    checker = attached.system.checker
    margins = margins_for(checker, padding)
    for name in supports:
        margins.matrix[attached.geometry_index, checker.obstacle_names.index(name)] = np.inf
    return margins


def build_lift(attached: AttachedObject, cfg, q_closed, supports) -> np.ndarray:
    """The lift's densified, certified configurations from q_closed (module docstring)."""
    system = attached.system
    kin = system.kinematics
    branch = kin.branch_of(q_closed)
    palm = kin.palm_pose(q_closed)
    top = palm.copy()
    top[:3, 3] += cfg.lift_distance * lift_direction(cfg)
    arm = arm_on_branch(system, top, q_closed[kin.arm_index], branch)
    if arm is None:
        raise PlanningFailure("invalid_request", f"lift_distance {cfg.lift_distance:g} m along lift_direction "
                              f"{list(cfg.lift_direction)} leaves the arm's workspace: the lifted palm at "
                              f"{np.round(top[:3, 3], 4).tolist()} is out of reach on the grasp's IK branch {branch}")
    chart = HeldOrientation(palm)
    local = HandArmLocalPlanner.from_config(system, chart, cfg, lift_margins(attached, cfg.padding, supports))
    a = Node(q_closed, chart.coordinates(palm), "grasp", ik_branch=branch)
    b = Node(kin.configuration(arm, q_closed[kin.hand_index]), chart.coordinates(top), "lift", ik_branch=branch)
    edge = local.space.interpolate(a, b, keep_poses=True)
    if edge is None:
        raise PlanningFailure("invalid_request", f"lift_distance {cfg.lift_distance:g} m: the arm cannot follow the "
                              f"lift's straight palm line on the grasp's IK branch {branch} (a joint limit, a "
                              "singularity or a branch change): it leaves the arm's workspace")
    if not local.validator.validate_many([edge])[0]:
        clear = local.validity.clear(edge.points)
        i = int(np.argmin(clear)) if not clear.all() else int(np.argmin(
            [min((d - m for _, _, d, m in local.certifier.closest(q)[0]), default=np.inf) for q in edge.points]))
        world, touching = local.certifier.closest(edge.points[i])
        what = (f"{touching[0][0]} touches {touching[0][1]}" if touching else
                f"{world[0][0]} is {world[0][2] * 1000:.2f} mm from {world[0][1]} (margin {world[0][3] * 1000:g} mm)")
        along = float(np.linalg.norm(kin.palm_pose(edge.points[i])[:3, 3] - palm[:3, 3]))
        raise PlanningFailure("lift_blocked", f"the lift of {attached.name!r} is blocked {along:.4f} m along it "
                              f"(lift_distance {cfg.lift_distance:g} m): {what}")
    return edge.points


def object_poses(system, result) -> np.ndarray | None:
    """(P, 4, 4) the attached object's world pose at every path point of a pick result (its
    scene pose before the grasp, carried by the palm from it); None without an attachment."""
    att = getattr(result, "attachment", None)
    if not att:
        return None
    path = np.asarray(result.path)
    start = next((o.pose for o in system.scene.obstacles if o.name == att["object"]), None)
    carried = system.kinematics.palm_pose(path) @ np.asarray(att["palm_to_object"])
    if start is not None:
        carried[:att["from_index"]] = start
    if att.get("until_index") is not None:  # placed: it stays where it was put down
        carried[att["until_index"]:] = np.asarray(att["place_pose"])
    return carried
