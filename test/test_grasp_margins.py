# SPDX-License-Identifier: BSD-3-Clause
"""Safety margins of grasp goals (issue 20, points 2 and 3): a candidate the problem refuses
is skipped with its reason instead of failing the list; the IK choice prefers solutions that
keep the margins; the grasped object is the one the goal's hand holds, not the obstacle
nearest to an explicit target point. Every plan is checked by the independent verifier."""
import numpy as np
import pytest

from hand_arm_planning.method.goals import GraspGoal, resolve_grasp_goal
from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.problem import goal_margin_problem
from hand_arm_planning.method.verify import verify_plan
from hand_arm_planning.robot.edges import grasped_obstacle
from hand_arm_planning.robot.scene import parse_obstacle
from hand_arm_planning.robot.system import load_system
from hand_arm_planning.robot.transforms import axis_angle_matrix


@pytest.fixture()
def planner():
    return HandArmPlanner(load_system())  # its own world: these tests change it


@pytest.fixture(scope="module")
def task(system):
    return system.scene.configuration("start"), system.scene.configuration("goal")


def _hand(system, q):
    return {n: float(v) for n, v in zip(system.hand_joint_names, q[system.hand_index])}


def _sphere(name, centre, radius):
    return parse_obstacle({"name": name, "type": "sphere", "radius": float(radius), "xyz": list(centre)}, "test")


def _clearance_to(world, q, name):
    """(G,) exact distance of each robot primitive to obstacle `name` at q."""
    ch = world.checker
    pad = ch.padding_matrix(0.0, [n for n in ch.obstacle_names if n != name])
    return ch.geometry_clearance(np.asarray(q, float)[None], pad)[0][0]


def test_explicit_target_point_elsewhere_still_grasps_the_held_can(planner, task):
    """target_point 0.5 m beyond the can along the line of sight (a camera marker): the target
    object used to be the obstacle nearest P_W (the table), the can got the full margin and the
    goal was refused 'inside the safety margin'. The goal's hand holds goal_can: it is taken."""
    start, goal = task
    system = planner.system
    sight = system.kinematics.sight_pose(goal)
    far = sight[:3, 3] + 0.64 * sight[:3, 0]
    assert grasped_obstacle(system.checker, goal) == "goal_can"
    r = planner.plan(start, goal, target_point=far.tolist(), seed=1, max_time=60)
    assert r.success, r.message
    assert verify_plan(system, r, start, goal) == []
    assert r.stats["target_object"] == "goal_can" and r.stats["target_object_from"] == "goal hand"
    r = planner.plan(start, goal, target_point=far.tolist(), target_object="table", seed=1, max_time=5)
    assert not r.success and r.failure_reason == "goal_invalid"  # the explicit override still rules
    assert "target 'table'" in r.message and "target_object parameter" in r.message


def test_a_candidate_the_problem_refuses_is_skipped_not_the_list(planner, task):
    """Candidate 0 is refused by make_problem (its line of sight misses the target point given),
    candidate 1 (turned about the vertical through P_W) plans: the list plans candidate 1; it
    used to fail as a whole with an empty candidate list."""
    start, goal = task
    system = planner.system
    pose = system.palm_pose(goal)
    sight = system.kinematics.sight_pose(goal)
    can = next(o for o in system.obstacles if o.name == "goal_can").pose[:3, 3]
    # P_W: the point of the line of sight nearest the can's (vertical) axis, so that turning
    # about the vertical through it is (nearly) turning about the can
    o, d = sight[:3, 3], sight[:3, 0]
    t = float(np.dot((can - o)[:2], d[:2]) / np.dot(d[:2], d[:2]))
    target = o + t * d
    shifted = pose.copy()
    shifted[:3, 3] += 0.02 * pose[:3, 1]
    turn = np.eye(4)
    turn[:3, :3] = axis_angle_matrix(np.array([0.0, 0.0, 1.0]), 0.1)
    turn[:3, 3] = target - turn[:3, :3] @ target
    hand = _hand(system, goal)
    r = planner.plan(start, [GraspGoal(shifted, hand), GraspGoal(turn @ pose, hand)], target_point=target.tolist(),
                     seed=1, max_time=60)
    assert r.success, r.message
    assert [c["status"] for c in r.candidates] == ["skipped", "used"]
    assert r.candidates[0]["reason"] == "target_invalid" and "line of sight" in r.candidates[0]["message"]
    assert "goal[0] skipped: target_invalid" in r.message
    assert verify_plan(system, r, start, r.path[-1]) == []
    alone = planner.plan(start, [GraspGoal(shifted, hand)], target_point=target.tolist(), max_time=5)
    assert not alone.success and alone.failure_reason == "target_invalid" and alone.candidates


def test_ik_choice_prefers_a_solution_that_keeps_the_margin(planner, task):
    """An obstacle 3 mm from the nearest IK solution (free of contact, inside the 5 mm padding)
    and far from another: the other is chosen; it used to be the nearest, which then failed."""
    start, goal = task
    system = planner.system
    pose = system.palm_pose(goal)
    hand = _hand(system, goal)
    base = resolve_grasp_goal(system, GraspGoal(pose, hand), start)
    sols = system.kinematics.arm_solutions(pose, start)
    q = system.kinematics.configuration(sols, np.tile(goal[system.hand_index], (len(sols), 1)))
    q = q[system.checker.valid(q)]
    assert len(q) >= 2 and np.allclose(q[0], base.q)
    gp = system.checker.geometry_poses(q[:2])[:, :, :3, 3]
    g = int(np.argmax(np.linalg.norm(gp[0] - gp[1], axis=1)))  # the primitive the two place farthest apart
    away = (gp[0, g] - gp[1, g]) / np.linalg.norm(gp[0, g] - gp[1, g])
    centre = gp[0, g] + 0.1 * away
    probe = system.with_obstacles(list(system.obstacles) + [_sphere("probe", centre, 0.001)])
    radius = 0.001 + _clearance_to(probe, q[0], "probe").min() - 0.003
    world = system.with_obstacles(list(system.obstacles) + [_sphere("probe", centre, radius)])
    near = _clearance_to(world, q[0], "probe").min()
    assert 0.002 < near < 0.004 and _clearance_to(world, q[1], "probe").min() > 0.01
    assert _clearance_to(world, start, "probe").min() > 0.01
    planner.add_obstacles([_sphere("probe", centre, radius)])
    plain = resolve_grasp_goal(planner.system, GraspGoal(pose, hand), start)
    assert np.allclose(plain.q, q[0])  # contact only: the nearest, 3 mm from the sphere
    chosen = resolve_grasp_goal(planner.system, GraspGoal(pose, hand), start,
                                margin_problem=goal_margin_problem(planner.system, planner.config))
    assert not np.allclose(chosen.q, q[0]) and chosen.info["rejected"]["margin"] >= 1
    assert goal_margin_problem(planner.system, planner.config)(chosen.q) == ""
    r = planner.plan(start, GraspGoal(pose, hand), seed=1, max_time=5)
    assert r.failure_reason != "goal_invalid", r.message
    assert r.goal_info["branch"] == chosen.info["branch"] and r.goal_info["rejected"]["margin"] >= 1
