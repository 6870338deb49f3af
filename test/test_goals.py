# SPDX-License-Identifier: BSD-3-Clause
"""Grasp goals as palm poses, grasp candidates and a live world (issue 9's Python API), and
their safety margins (issue 20, points 2 and 3: a candidate the problem refuses is skipped
with its reason instead of failing the list; the IK choice prefers solutions that keep the
margins; the grasped object is the one the goal's hand holds, not the obstacle nearest to an
explicit target point). Every plan is checked by the independent verifier against the world
it was planned in."""
import threading

import numpy as np
import pytest

from hand_arm_planning.method.goals import GraspGoal, resolve_grasp_goal
from hand_arm_planning.resources import DEFAULT_ROBOT, data_path
from hand_arm_planning.robot.robot_file import load_robot_file

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.problem import goal_margin_problem
from hand_arm_planning.method.verify import verify_plan
from hand_arm_planning.robot.edges import grasped_obstacle
from hand_arm_planning.robot.scene import Obstacle, parse_obstacle
from hand_arm_planning.robot.system import bench_world_rebuild, load_system
from hand_arm_planning.robot.transforms import axis_angle_matrix, pose_matrix

# The default preshape: the robot file's (config/robots/tx90_sah.yaml).
DEFAULT_PRESHAPE = load_robot_file(data_path(DEFAULT_ROBOT)).default_preshape


@pytest.fixture()
def planner():
    return HandArmPlanner(load_system())  # its own world: these tests change it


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
    others = tuple(o.name for o in planner.scene.obstacles)
    margin = 2 * planner.config.padding
    n = len(path)
    for frac in (0.5, 0.4, 0.6, 0.3, 0.7):
        poses = model.fk(path[int(frac * (n - 1))], planner.system.scene.robot_base)
        for li in links:
            ob = Obstacle("blocker", "sphere", pose_matrix(poses[li][:3, 3], [0, 0, 0]), (0.03,))
            world = planner.system.with_obstacles(planner.scene.obstacles + [ob])
            gap = world.checker.clearance(np.stack([start, goal]), exclude_obstacles=others).distance
            if gap.min() > margin and world.checker.in_collision(path).any():
                return ob
    pytest.fail("no blocking sphere found")


def test_an_obstacle_across_the_path_is_avoided_and_removing_it_restores_the_path(planner, task):
    start, goal = task
    # Fresh roadmaps and no restarts: the world alone decides (the kept roadmap: test_roadmap_memory.py).
    fixed = {"seed": 1, "max_time": 60, "reuse_roadmap": False, "restart_after": 0.0}
    before = _checked(planner, planner.plan(start, goal, **fixed), start, goal)
    ob = _blocker(planner, before.path, start, goal)
    old_world = planner.system
    planner.scene.add_obstacles([ob])
    assert [o.name for o in planner.scene.obstacles][-1] == "blocker"
    assert old_world.checker.obstacle_names[-1] != "blocker"
    assert planner.system.checker.in_collision(before.path).any()  # the old path is now blocked
    avoid = _checked(planner, planner.plan(start, goal, **fixed), start, goal)
    assert not planner.system.checker.in_collision(avoid.path).any()
    planner.scene.remove_obstacles(["blocker"])
    again = _checked(planner, planner.plan(start, goal, **fixed), start, goal)
    assert np.array_equal(again.path, before.path)


def test_a_running_plan_keeps_its_world(planner, task):
    start, goal = task
    # Deterministic plans: no kept roadmap, and no restarts (they start after 1 s of wall time,
    # which two threads on 2 cores reach at different points of the search).
    fixed = {"seed": 1, "max_time": 60, "reuse_roadmap": False, "restart_after": 0.0}
    reference = planner.plan(start, goal, **fixed)
    ob = _blocker(planner, reference.path, start, goal)
    out = {}
    t = threading.Thread(target=lambda: out.setdefault("r", planner.plan(start, goal, **fixed)))
    t.start()
    planner.scene.add_obstacles([ob])  # while it plans (seed 1 takes seconds)
    t.join()
    assert np.array_equal(out["r"].path, reference.path)


def test_start_or_goal_colliding_with_the_new_world_names_the_pair(planner, task):
    start, goal = task
    kin = planner.system.kinematics
    planner.scene.add_obstacles([{"name": "on_start", "type": "sphere", "radius": 0.03,
                                  "xyz": kin.palm_pose(start)[:3, 3].tolist()}])
    r = planner.plan(start, goal)
    assert r.failure_reason == "start_invalid" and "<-> on_start" in r.message
    planner.scene.replace_obstacles([{"name": "on_start", "type": "sphere", "radius": 0.03,
                                      "xyz": kin.palm_pose(goal)[:3, 3].tolist()}])
    assert len(planner.scene.obstacles) == len(load_system().obstacles) + 1  # replaced, not added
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
        planner.scene.remove_obstacles(["nothing"])
    name = planner.scene.obstacles[0].name
    with pytest.raises(ValueError, match=f"'{name}'.*already in the world"):
        planner.scene.add_obstacles([planner.scene.obstacles[0]])
    with pytest.raises(ValueError, match=r"add_obstacles\[0\].*radius"):
        planner.scene.add_obstacles([{"name": "x", "type": "sphere"}])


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
    """The node once set `planner.system` directly, past the world lock; the world
    now changes only through the planner's locked API (set_obstacles for the node's markers)."""
    with pytest.raises(AttributeError):
        planner.system = planner.system.with_obstacles([])
    scene = list(planner.scene.obstacles)
    ball = {"name": "det/1", "type": "sphere", "radius": 0.05, "xyz": [1.5, -1.5, 0.5]}
    world = planner.scene.set_obstacles(scene + [ball])
    assert world is planner.system and [o.name for o in planner.scene.obstacles][-1] == "det/1"
    with pytest.raises(ValueError, match="duplicate obstacle name"):
        planner.scene.set_obstacles(scene + [ball, ball])
    assert planner.system is world  # an error leaves the world as it was
    errors = []

    def writer(k):
        try:
            for i in range(10):
                planner.scene.set_obstacles(scene + [dict(ball, name=f"t{k}/{i}")])
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)
    threads = [threading.Thread(target=writer, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(planner.scene.obstacles) == len(scene) + 1


def _ball(name, x=1.5):
    return {"name": name, "type": "sphere", "radius": 0.02, "xyz": [x, -1.5, 0.5]}


def test_update_obstacles_is_one_read_modify_write(planner):
    """update_obstacles: the change sees the world as it is, a copy; None, an exception in the
    change or a list that cannot be built leaves the world as it was."""
    before = planner.system
    names = [o.name for o in planner.scene.obstacles]
    seen = []

    def add_one(current):
        seen.append([o.name for o in current])
        current.append(parse_obstacle(_ball("u/1"), "test"))  # a copy: the world is not touched here
        assert [o.name for o in planner.scene.obstacles] == names
        return current
    world = planner.scene.update_obstacles(add_one)
    assert seen == [names] and world is planner.system and [o.name for o in planner.scene.obstacles] == names + ["u/1"]
    assert [o.name for o in before.obstacles] == names  # the old world (a running plan's) is unchanged
    planner.scene.replace_obstacles([_ball("u/1", x=1.6)])
    planner.scene.update_obstacles(lambda current: seen.append({o.name: o for o in current}["u/1"]))
    assert seen[-1].pose[0, 3] == pytest.approx(1.6)  # the replaced obstacle, not the one added first
    now = planner.system

    def broken(current):
        current.clear()
        raise RuntimeError("change failed")
    with pytest.raises(RuntimeError, match="change failed"):
        planner.scene.update_obstacles(broken)
    assert planner.system is now
    with pytest.raises(ValueError, match="duplicate obstacle name"):
        planner.scene.update_obstacles(lambda current: current + current[-1:])
    assert planner.system is now and planner.scene.update_obstacles(lambda current: None) is None
    assert planner.system is now


def test_update_obstacles_holds_off_other_writers(planner):
    """A write that comes while a change runs (a place applied to the scene, replace_obstacles,
    from the planning thread) waits for it and then acts on its result: neither change is lost."""
    entered, placed = threading.Event(), threading.Event()

    def place():
        entered.wait(5.0)
        planner.scene.replace_obstacles([_ball("placed_can", x=1.7)])
        placed.set()
    placer = threading.Thread(target=place)
    placer.start()

    def markers(current):
        entered.set()
        assert not placed.wait(0.2)  # the place's write waits for the lock
        return current + [parse_obstacle(_ball("marker/0"), "test")]
    planner.scene.update_obstacles(markers)
    placer.join(5.0)
    assert placed.is_set() and {"placed_can", "marker/0"} <= {o.name for o in planner.scene.obstacles}


def test_concurrent_world_writes_lose_nothing(planner):
    """Issue 20 point 7: update_obstacles from several threads, against replace_obstacles and
    add_obstacles from others, each adding its own obstacles; at the end all are there."""
    scene = [o.name for o in planner.scene.obstacles]
    start, errors, rounds = threading.Barrier(6), [], 15

    def writer(kind, k):
        try:
            start.wait(5.0)
            for i in range(rounds):
                ball = _ball(f"{kind}{k}/{i}", x=1.5 + 0.01 * i)
                if kind == "update":
                    planner.scene.update_obstacles(lambda current: current + [parse_obstacle(ball, "test")])
                elif kind == "replace":
                    planner.scene.replace_obstacles([ball])
                else:
                    planner.scene.add_obstacles([ball])
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)
    jobs = [("update", k) for k in range(3)] + [("replace", 0), ("replace", 1), ("add", 0)]
    threads = [threading.Thread(target=writer, args=job) for job in jobs]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60.0)
    assert not errors
    names = [o.name for o in planner.scene.obstacles]
    expected = scene + [f"{kind}{k}/{i}" for kind, k in jobs for i in range(rounds)]
    assert sorted(names) == sorted(expected) and len(names) == len(set(names))
    assert list(planner.system.checker.obstacle_names) == names  # the checker built for this very list


# --------------------------------------------------------------------------- margins (issue 20)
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
    planner.scene.add_obstacles([_sphere("probe", centre, radius)])
    plain = resolve_grasp_goal(planner.system, GraspGoal(pose, hand), start)
    assert np.allclose(plain.q, q[0])  # contact only: the nearest, 3 mm from the sphere
    chosen = resolve_grasp_goal(planner.system, GraspGoal(pose, hand), start,
                                margin_problem=goal_margin_problem(planner.system, planner.config))
    assert not np.allclose(chosen.q, q[0]) and chosen.info["rejected"]["margin"] >= 1
    assert goal_margin_problem(planner.system, planner.config)(chosen.q) == ""
    r = planner.plan(start, GraspGoal(pose, hand), seed=1, max_time=5)
    assert r.failure_reason != "goal_invalid", r.message
    assert r.goal_info["branch"] == chosen.info["branch"] and r.goal_info["rejected"]["margin"] >= 1


def test_a_hand_far_from_everything_grasps_nothing(planner, task):
    """Issue 20 point 3: the grasped object is the one the hand is at; a goal hand in free space
    (the start's, 21 cm from the nearest obstacle) grasps none, so the request has no target
    object and every obstacle keeps the full padding; a pick there is refused naming
    target_object. Within the reach the nearest enclosing obstacle is taken as before."""
    from hand_arm_planning.method.problem import request_margins
    from hand_arm_planning.robot.margins import GRASP_REACH, static_geometries

    start, goal = task
    system = planner.system
    hand = system.checker.geometry_is_hand
    far = system.checker.geometry_clearance(start[None], 0.0)[0][0][hand].min()
    assert far > GRASP_REACH
    assert grasped_obstacle(system.checker, start) is None
    assert grasped_obstacle(system.checker, start, reach=far + 1e-3) is not None  # the reach is what decides
    margins, source = request_margins(system, planner.config, start)
    moving = ~static_geometries(system.checker)
    assert margins.target is None and source == "none" and np.all(margins.matrix[moving] == planner.config.padding)
    r = planner.plan(goal, start, seed=1, max_time=5)  # from the grasp to free space: the can's full margin
    assert r.failure_reason == "start_invalid" and "no target object: the goal's hand is near no obstacle" in r.message
    elsewhere = start.copy()
    elsewhere[0] += 0.2  # the arm turned: the hand still in free space
    assert grasped_obstacle(system.checker, elsewhere) is None
    r = planner.plan(start, elsewhere, close=True, seed=1, max_time=5)
    assert r.failure_reason == "invalid_request" and "target_object" in r.message, r.message


def test_the_request_margins_kept_for_the_next_ask_follow_the_world_and_the_request(planner, task):
    """request_margins keeps its newest answer (the goal's IK choice asks, then make_problem
    asks again): the same request gets equal margins, each a copy of its own; another world
    (a can moved next to the goal's hand) or another padding gets its own."""
    import dataclasses

    from hand_arm_planning.method.problem import request_margins

    start, goal = task
    system, cfg = planner.system, planner.config
    a, _ = request_margins(system, cfg, goal)
    a.matrix[:] = -1.0  # a caller changing its copy changes nobody else's
    b, _ = request_margins(system, cfg, goal)
    assert b.target == "goal_can" and (b.matrix >= 0).all() and b.matrix is not a.matrix
    fresh = system.with_obstacles(list(system.scene.obstacles))  # the same obstacles, a new world
    assert np.array_equal(request_margins(fresh, cfg, goal)[0].matrix, b.matrix)
    palm = system.kinematics.palm_pose(goal)[:3, 3]
    near = Obstacle("near_can", "cylinder", pose_matrix(palm + [0.0, 0.0, 0.25]), (0.03, 0.1))
    moved = system.with_obstacles(list(system.scene.obstacles) + [near])
    c, _ = request_margins(moved, cfg, goal)
    assert c.matrix.shape[1] == b.matrix.shape[1] + 1
    wider = dataclasses.replace(cfg, padding=cfg.padding + 0.002)
    d, _ = request_margins(system, wider, goal)
    o = next(k for k, n in enumerate(system.checker.obstacle_names) if n != b.target)
    moving = d.matrix[:, o] > 0
    assert moving.any() and np.allclose(d.matrix[moving, o], b.matrix[moving, o] + 0.002)
