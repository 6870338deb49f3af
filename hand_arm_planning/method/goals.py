# SPDX-License-Identifier: BSD-3-Clause
"""Grasp goals as a grasp planner gives them: a palm pose and a hand preshape.

    GraspGoal(palm_pose, preshape=None, approach_distance=None, pregrasp=None)

palm_pose: the 4x4 pose of the palm frame (the robot file's `palm_link`, `sah_palm` on the
SAH) in the scene's world frame. preshape: the hand joints by name ({joint: radians}, all of
them), or None for the robot file's `default_preshape`.
approach_distance (m) and pregrasp (the hand joints by name): the goal's approach
(method/approach.py); None takes the planner parameters `approach_distance` and
`pregrasp_open`.

The arm goal comes from the IK (`resolve_grasp_goal`): every solution within the joint
limits (the TX90's closed form: up to 8 branches, each with its 2 pi equivalents of joints 1,
4 and 6; the numeric IK: the distinct solutions from its seeds), those
in collision with the preshape (the world or the robot itself) dropped, and the one nearest
the start's arm kept, preferring those that keep the request's safety margins (padding) over
those only free of contact (the planner's joint distance: Euclidean over the arm joints, the
hand being the same for all). The result says which branch was used and why the others were
not (`GoalResolution.info`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.robot.scene import MAX_LENGTH
from hand_arm_planning.robot.validity import StateValidityChecker
from hand_arm_planning.yamlio import excerpt


@dataclass
class GraspGoal:
    palm_pose: np.ndarray  # 4x4 world pose of the palm link
    preshape: dict | None = None  # {hand joint: radians} (all of them) or None: the robot's default_preshape
    approach_distance: float | None = None  # m; None: the planner parameter approach_distance
    pregrasp: dict | None = None  # {hand joint: radians} (all of them); None: opened by pregrasp_open
    # The closing motion (hand waypoints (K, hand joints), the first the preshape): the close follows it
    # instead of closing along the PMDs (a generated grasp's, method/grasps.py); None: closed.
    closing: np.ndarray | None = None


@dataclass
class ObjectGoal:
    """Pick an obstacle of the world by name: its grasps are generated (method/grasps.py), ranked
    by quality, and the best `grasp_count` tried in order (the planner's grasp candidates)."""

    name: str


@dataclass
class GoalResolution:
    """The arm goal found for a grasp goal, or why there is none (q is None then)."""

    q: np.ndarray | None
    reason: str | None = None  # None | 'goal_unreachable' | 'goal_invalid'
    message: str = ""
    distance: float = np.inf  # joint distance of the chosen arm solution to the start's arm
    info: dict = field(default_factory=dict)


def check_goal_configuration(system, q, where: str = "goal") -> np.ndarray:
    """A goal configuration `q` (the system's joint order) free of collision and within the
    joint limits; ValueError '<where> is invalid: <the colliding pair or the joint>' otherwise."""
    problem = StateValidityChecker(system.checker).describe(q, margins=False)
    if problem:
        raise ValueError(f"{where} is invalid: {problem}")
    return q


def check_grasp_goal(goal, kinematics, where: str = "goal") -> tuple[np.ndarray, np.ndarray]:
    """(palm pose 4x4, hand vector in the system's hand order); ValueError naming the field
    (`goal.palm_pose`, `goal.preshape`, a joint) otherwise."""
    if not isinstance(goal, GraspGoal):
        raise ValueError(f"{where}: expected a GraspGoal, got {type(goal).__name__}")
    try:
        pose = np.array(goal.palm_pose, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}.palm_pose must be a 4x4 matrix of numbers, got {excerpt(goal.palm_pose)}") from None
    if pose.shape != (4, 4):
        raise ValueError(f"{where}.palm_pose must be a 4x4 matrix, got shape {pose.shape}")
    if not np.all(np.isfinite(pose)):
        raise ValueError(f"{where}.palm_pose contains NaN or inf")
    far = [f"{axis}={v:g}" for axis, v in zip("xyz", pose[:3, 3]) if abs(v) > MAX_LENGTH]
    if far:
        raise ValueError(f"{where}.palm_pose: position {', '.join(far)} m is beyond the limit of {MAX_LENGTH:g} m")
    rot = pose[:3, :3]
    err = np.abs(rot.T @ rot - np.eye(3)).max()
    if err > 1e-6:
        raise ValueError(f"{where}.palm_pose: the rotation is not orthonormal (max |R^T R - I| = {err:.3g})")
    if np.linalg.det(rot) < 0:
        raise ValueError(f"{where}.palm_pose: the rotation is a reflection (det < 0)")
    if np.abs(pose[3] - [0, 0, 0, 1]).max() > 1e-9:
        raise ValueError(f"{where}.palm_pose: the bottom row must be [0, 0, 0, 1], got {pose[3].tolist()}")
    pre = kinematics.default_preshape if goal.preshape is None else goal.preshape
    hand = hand_vector(pre, kinematics, f"{where}.preshape")
    # The rotation made exactly orthonormal (the nearest rotation, by SVD): the 1e-6 accepted
    # above would otherwise reach the IK and the constraint as a slightly non-rigid pose.
    u, _, vt = np.linalg.svd(rot)
    pose[:3, :3] = u @ vt
    return pose, hand


def hand_vector(values, kinematics, where: str) -> np.ndarray:
    """{hand joint: radians} (all of them, within the joint limits) -> the hand vector in the
    system's hand order; ValueError naming `where` and the joint otherwise (the model's one
    joint check, RobotModel.joint_values)."""
    names = kinematics.hand_joint_names
    values = kinematics.model.joint_values(values, where, names, limits=True, kind="hand joint")
    return np.array([values[n] for n in names])


def resolve_grasp_goal(system, goal: GraspGoal, start: np.ndarray, where: str = "goal",
                       margin_problem=None) -> GoalResolution:
    """The arm goal for a grasp goal (see the module docstring). ValueError for bad input.

    margin_problem(q) -> '' when the configuration keeps the request's safety margins, else
    what is too close (method/problem.goal_margin_problem): the solutions that keep them are
    preferred over those only free of contact (counted in info['rejected']['margin']); when
    none does, the nearest contact-free one is kept (the planner then names the margin)."""
    kin, checker = system.kinematics, system.checker
    pose, hand = check_grasp_goal(goal, kin, where)
    start = np.asarray(start, float)
    sols, sol_branch, reachable, limited = kin.goal_report(pose, start[kin.arm_index])  # nearest the start first
    info = {"type": "pose", "preshape": "default" if goal.preshape is None else "given",
            "branches_reachable": reachable, "solutions": int(len(sols)),
            "rejected": {"limits": len(limited), "collision": 0, "margin": 0},
            "rejections": [{"branch": b, "reason": "limits"} for b in limited], "branch": None}
    if not reachable:
        return GoalResolution(None, "goal_unreachable", f"{where}: no IK branch reaches the palm pose "
                              f"(out of the arm's reach)", info=info)
    q = kin.configuration(sols, np.tile(hand, (len(sols), 1))) if len(sols) else np.zeros((0, system.model.dof))
    ok = StateValidityChecker(checker).valid(q, margins=False) if len(q) else np.zeros(0, bool)
    first_pairs = None
    rejected = np.flatnonzero(~ok)
    for i, gp in zip(rejected, checker.geometry_poses(q[rejected])):  # one FK for all of them
        pairs = [str(p) for p in checker.colliding_pairs(q[i], geometry_poses=gp)]
        first_pairs = first_pairs or pairs
        info["rejected"]["collision"] += 1
        info["rejections"].append({"branch": sol_branch[i], "reason": "collision", "pairs": pairs})
    if not ok.any():
        if not len(sols):
            return GoalResolution(None, "goal_unreachable", f"{where}: {reachable} IK branch(es) reach "
                                  "the palm pose, none within the joint limits", info=info)
        return GoalResolution(None, "goal_invalid", f"{where}: every IK solution within limits "
                              f"({len(sols)}) collides with the preshape, e.g. in collision: "
                              f"{', '.join(first_pairs)}", info=info)
    free = np.flatnonzero(ok)  # sols are sorted nearest the start first
    i = int(free[0])
    if margin_problem is not None:
        for k in free:
            problem = margin_problem(q[k])
            if not problem:
                i = int(k)
                break
            info["rejected"]["margin"] += 1
            info["rejections"].append({"branch": sol_branch[k], "reason": "margin", "detail": problem})
        else:  # none keeps the margins: the nearest contact-free one (the planner names the margin)
            i = int(free[0])
    dist = float(np.linalg.norm(sols[i] - start[kin.arm_index]))
    info.update(branch=sol_branch[i], distance=dist)
    return GoalResolution(q[i].copy(), None, "ok", dist, info)
