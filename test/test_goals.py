# SPDX-License-Identifier: BSD-3-Clause
"""Grasp goals as palm poses, grasp candidates and a live world (issue 9's Python API).
Every plan is checked by the independent verifier against the world it was planned in."""
import threading

import numpy as np
import pytest

from hand_arm_planning.method.goals import DEFAULT_PRESHAPE, GraspGoal
from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.verify import verify_plan
from hand_arm_planning.robot.scene import Obstacle
from hand_arm_planning.robot.system import bench_world_rebuild, load_system
from hand_arm_planning.robot.transforms import pose_matrix


@pytest.fixture()
def planner():
    return HandArmPlanner(load_system())  # its own world: these tests change it


@pytest.fixture(scope="module")
def task(system):
    return system.scene.configuration("start"), system.scene.configuration("goal")


def _hand(system, q):
    return {n: float(v) for n, v in zip(system.hand_joint_names, q[system.hand_index])}


def _checked(planner, r, start, goal=None):
    assert r.success, r.message
    goal = r.path[-1] if goal is None else goal
    assert verify_plan(planner.system, r, start, goal) == []
    return r


def test_default_preshape_is_within_limits_free_and_on_the_pmd_subspace(system, planner):
    names = system.hand_joint_names
    assert sorted(DEFAULT_PRESHAPE) == sorted(names)
    q = system.scene.configuration("goal")
    q[system.hand_index] = [DEFAULT_PRESHAPE[n] for n in names]
    assert system.model.within_limits(q[None])[0]
    assert not system.checker.in_collision(q[None], categories={"hand"})[0]
    pmd = planner._pmd(planner.config.pmd_file)
    assert pmd.project(q[system.hand_index])[1] < 1e-6


def test_pose_goal_from_the_scene_goal_lands_on_the_pose_and_branch(planner, task):
    start, goal = task
    kin = planner.system.kinematics
    pose = kin.palm_pose(goal)
    r = _checked(planner, planner.plan(start, GraspGoal(pose, _hand(planner.system, goal)), seed=1, max_time=60), start)
    end = kin.palm_pose(r.path[-1])
    assert np.linalg.norm(end[:3, 3] - pose[:3, 3]) < 1e-6
    angle = np.arccos(np.clip((np.trace(pose[:3, :3].T @ end[:3, :3]) - 1) / 2, -1, 1))
    assert angle < 1e-6
    assert r.goal_info["type"] == "pose" and r.goal_info["branch"] == kin.branch_of(goal) == kin.branch_of(r.path[-1])
    assert np.abs(r.path[-1] - goal).max() < 1e-6  # the IK solution nearest the start is the scene's goal arm
    info = r.goal_info
    assert info["solutions"] >= 1 and info["branches_reachable"] <= 8
    assert info["rejected"]["limits"] + info["rejected"]["collision"] == len(info["rejections"])
    assert all(x["reason"] in ("limits", "collision") for x in info["rejections"])
    # The default preshape is used when none is given; P_W is 0.14 m along the goal's line of sight.
    r2 = planner.plan(start, GraspGoal(pose), seed=1, max_time=60)
    _checked(planner, r2, start)
    assert r2.goal_info["preshape"] == "default"
    hand = r2.path[-1][planner.system.hand_index]
    assert np.allclose(hand, [DEFAULT_PRESHAPE[n] for n in planner.system.hand_joint_names])
    sight = kin.sight_pose(r2.path[-1])
    assert np.allclose(r2.target_point, sight[:3, 3] + 0.14 * sight[:3, 0], atol=1e-9)


def _blocker(planner, path, start, goal):
    """A sphere on the path, at a link's origin in its middle part, that leaves start and goal
    free by more than the planner's margin (the palm's positions on an approach lie where the
    goal's forearm ends up, so every link is tried, from the path's middle outwards)."""
    model = planner.system.model
    links = [model.link_index[name] for name in dict.fromkeys(planner.system.checker.geometry_links)]
    others = tuple(o.name for o in planner.obstacles)
    margin = 2 * planner.config.padding
    n = len(path)
    for frac in (0.5, 0.4, 0.6, 0.3, 0.7):
        poses = model.fk(path[int(frac * (n - 1))], planner.system.scene.robot_base)
        for li in links:
            ob = Obstacle("blocker", "sphere", pose_matrix(poses[li][:3, 3], [0, 0, 0]), (0.03,))
            world = planner.system.with_obstacles(planner.obstacles + [ob])
            gap = world.checker.clearance(np.stack([start, goal]), exclude_obstacles=others).distance
            if gap.min() > margin and world.checker.in_collision(path).any():
                return ob
    pytest.fail("no blocking sphere found")


def test_an_obstacle_across_the_path_is_avoided_and_removing_it_restores_the_path(planner, task):
    start, goal = task
    before = _checked(planner, planner.plan(start, goal, seed=1, max_time=60), start, goal)
    ob = _blocker(planner, before.path, start, goal)
    old_world = planner.system
    planner.add_obstacles([ob])
    assert [o.name for o in planner.obstacles][-1] == "blocker" and old_world.checker.obstacle_names[-1] != "blocker"
    assert planner.system.checker.in_collision(before.path).any()  # the old path is now blocked
    avoid = _checked(planner, planner.plan(start, goal, seed=1, max_time=60), start, goal)
    assert not planner.system.checker.in_collision(avoid.path).any()
    planner.remove_obstacles(["blocker"])
    again = _checked(planner, planner.plan(start, goal, seed=1, max_time=60), start, goal)
    assert np.array_equal(again.path, before.path)


def test_a_running_plan_keeps_its_world(planner, task):
    start, goal = task
    reference = planner.plan(start, goal, seed=1, max_time=60)
    ob = _blocker(planner, reference.path, start, goal)
    out = {}
    t = threading.Thread(target=lambda: out.setdefault("r", planner.plan(start, goal, seed=1, max_time=60)))
    t.start()
    planner.add_obstacles([ob])  # while it plans (seed 1 takes seconds)
    t.join()
    assert np.array_equal(out["r"].path, reference.path)


def test_start_or_goal_colliding_with_the_new_world_names_the_pair(planner, task):
    start, goal = task
    kin = planner.system.kinematics
    planner.add_obstacles([{"name": "on_start", "type": "sphere", "radius": 0.03,
                            "xyz": kin.palm_pose(start)[:3, 3].tolist()}])
    r = planner.plan(start, goal)
    assert r.failure_reason == "start_invalid" and "<-> on_start" in r.message
    planner.replace_obstacles([{"name": "on_start", "type": "sphere", "radius": 0.03,
                                "xyz": kin.palm_pose(goal)[:3, 3].tolist()}])
    assert len(planner.obstacles) == len(load_system().obstacles) + 1  # replaced, not added
    r = planner.plan(start, goal)
    assert r.failure_reason == "goal_invalid" and "<-> on_start" in r.message
    r = planner.plan(start, GraspGoal(kin.palm_pose(goal)))
    assert r.failure_reason == "goal_invalid" and "<-> on_start" in r.message
    rej = r.goal_info["rejections"]
    assert r.goal_info["rejected"]["collision"] == r.goal_info["solutions"] >= 1
    assert all(x["reason"] == "collision" and any("on_start" in p for p in x["pairs"]) for x in rej
               if x["reason"] == "collision")


def test_world_edits_refuse_bad_names(planner):
    with pytest.raises(ValueError, match=r"unknown obstacle name\(s\) \['nothing'\]"):
        planner.remove_obstacles(["nothing"])
    name = planner.obstacles[0].name
    with pytest.raises(ValueError, match=f"'{name}'.*already in the world"):
        planner.add_obstacles([planner.obstacles[0]])
    with pytest.raises(ValueError, match=r"add_obstacles\[0\].*radius"):
        planner.add_obstacles([{"name": "x", "type": "sphere"}])


def _colliding_preshape(system, goal):
    hand = _hand(system, goal)
    hand["sah_thumb_proximal"] = float(np.radians(70))
    return hand


def test_candidates_skip_unreachable_and_colliding_then_plan_the_third(planner, task):
    start, goal = task
    kin = planner.system.kinematics
    pose = kin.palm_pose(goal)
    far = pose.copy()
    far[:3, 3] += [3.0, 0.0, 0.0]
    goals = [GraspGoal(far), GraspGoal(pose, _colliding_preshape(planner.system, goal)),
             GraspGoal(pose, _hand(planner.system, goal))]
    r = _checked(planner, planner.plan(start, goals, seed=1, max_time=60), start, goal)
    c = r.candidates
    assert [x["status"] for x in c] == ["skipped", "skipped", "used"]
    assert c[0]["reason"] == "goal_unreachable" and "reach" in c[0]["message"]
    assert c[1]["reason"] == "goal_invalid" and "in collision: " in c[1]["message"]
    assert "sah_thumb_distal_link" in c[1]["message"] and c[1]["goal_info"]["rejected"]["collision"] >= 1
    assert "planned to candidate 2" in r.message


def test_all_candidates_unreachable_is_one_failure_listing_each(planner, task):
    start, goal = task
    pose = planner.system.kinematics.palm_pose(goal)
    goals = []
    for dx in (3.0, -3.0):
        p = pose.copy()
        p[:3, 3] += [dx, 0.0, 0.0]
        goals.append(GraspGoal(p))
    r = planner.plan(start, goals, max_time=5)
    assert not r.success and r.failure_reason == "goal_unreachable"
    assert "goal[0] skipped: goal_unreachable" in r.message and "goal[1] skipped: goal_unreachable" in r.message
    assert [x["status"] for x in r.candidates] == ["skipped", "skipped"]


@pytest.mark.parametrize("make, text", [
    (lambda p: GraspGoal(p * np.array([[1, 1, 1, 1], [1, 2, 1, 1], [1, 1, 1, 1], [1, 1, 1, 1]])),
     "goal.palm_pose: the rotation is not orthonormal"),
    (lambda p: GraspGoal(np.where(np.eye(4) == 1, np.nan, p)), "goal.palm_pose contains NaN"),
    (lambda p: GraspGoal(p[:3]), r"goal.palm_pose must be a 4x4 matrix, got shape \(3, 4\)"),
    (lambda p: GraspGoal(p, {**DEFAULT_PRESHAPE, "sah_pinky": 0.1}),
     r"goal.preshape: unknown hand joint\(s\) \['sah_pinky'\]"),
    (lambda p: GraspGoal(p, {"sah_thumb_roll": 0.1}), r"goal.preshape: missing hand joint"),
    (lambda p: GraspGoal(p, {**DEFAULT_PRESHAPE, "sah_ring_base": float("nan")}),
     "goal.preshape: non-finite value(s) sah_ring_base=nan"),
    (lambda p: GraspGoal(p, {**DEFAULT_PRESHAPE, "sah_ring_base": 2.0}),
     "goal.preshape: hand joint(s) outside their limits: sah_ring_base=2 outside"),
    (lambda p: GraspGoal("pose"), "goal.palm_pose must be a 4x4 matrix"),
    (lambda p: [GraspGoal(p), GraspGoal(p[:2])], r"goal\[1\].palm_pose must be a 4x4"),
    (lambda p: [GraspGoal(p), np.zeros(19)], r"goal\[1\]: a list of grasp candidates holds only GraspGoal"),
])
def test_bad_grasp_goals_are_invalid_requests_naming_the_field(planner, task, make, text):
    start, goal = task
    r = planner.plan(start, make(planner.system.kinematics.palm_pose(goal)))
    assert not r.success and r.failure_reason == "invalid_request"
    assert text.replace("\\", "") in r.message or __import__("re").search(text, r.message), r.message


def test_world_rebuild_figure_is_measured():
    out = bench_world_rebuild(n=20, repeats=2)
    assert out["obstacles"] == 20 and out["repeats"] == 2 and out["best_ms"] > 0


def test_the_planner_owns_the_live_world(planner):
    """Issue 20 point 7: the node set `planner.system` directly, past the world lock; the world
    now changes only through the planner's locked API (set_obstacles for the node's markers)."""
    with pytest.raises(AttributeError):
        planner.system = planner.system.with_obstacles([])
    scene = list(planner.obstacles)
    ball = {"name": "det/1", "type": "sphere", "radius": 0.05, "xyz": [1.5, -1.5, 0.5]}
    world = planner.set_obstacles(scene + [ball])
    assert world is planner.system and [o.name for o in planner.obstacles][-1] == "det/1"
    with pytest.raises(ValueError, match="duplicate obstacle name"):
        planner.set_obstacles(scene + [ball, ball])
    assert planner.system is world  # an error leaves the world as it was
    errors = []

    def writer(k):
        try:
            for i in range(10):
                planner.set_obstacles(scene + [dict(ball, name=f"t{k}/{i}")])
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)
    threads = [threading.Thread(target=writer, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(planner.obstacles) == len(scene) + 1
