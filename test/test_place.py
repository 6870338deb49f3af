# SPDX-License-Identifier: BSD-3-Clause
"""A pick's place (issue 18, section 1.4): carry, put down, release, retreat; checked from the
scene and the path (python-fcl for the carried can), by verify_plan, and the world after it."""
import fcl
import numpy as np
import pytest

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.verify import verify_plan
from hand_arm_planning.robot.collision import _fcl_geometry

PLACE = [-0.55, 1.0, 0.5603, 0.0, 0.0, 0.0, 1.0]  # on the table, 11 cm from where the can stood
APPROACH = 0.06


@pytest.fixture(scope="module")
def placed(system, task):
    start, goal = task
    planner = HandArmPlanner(system)  # its own: applying the place moves the can in its scene
    r = planner.plan(start, goal, approach_distance=APPROACH, close=True, place_pose=PLACE, seed=1)
    assert r.success, r.message
    # The plan wrote nothing: the scene changes once the plan is applied (as the node does once
    # it has published the trajectory).
    assert {o.name: o for o in planner.scene.obstacles}["goal_can"].pose[0, 3] == pytest.approx(-0.47)
    assert [o.name for o in r.moved_obstacles] == ["goal_can"]
    assert planner.scene.apply(r)
    return planner, r


def _fcl(o, pose):
    return fcl.CollisionObject(_fcl_geometry(o.type, o.size, o.mesh_file, o.mesh_scale),
                               fcl.Transform(pose[:3, :3], pose[:3, 3]))


def test_place_phases_verified_and_the_world_after_it(placed, system, task):
    planner, r = placed
    start, goal = task
    assert [p["name"] for p in r.phases] == ["reach", "approach", "close", "lift", "carry", "place", "release",
                                             "retreat"]
    for a, b in zip(r.phases, r.phases[1:]):
        assert a["end"] == b["start"]
    assert verify_plan(system, r, start, goal) == []
    can = {o.name: o for o in planner.scene.obstacles}["goal_can"]
    np.testing.assert_allclose(can.pose[:3, 3], PLACE[:3], atol=1e-9)
    assert {o.name: o for o in system.obstacles}["goal_can"].pose[0, 3] == pytest.approx(-0.47)  # the plan's world kept


def test_the_can_is_carried_rigidly_and_put_down_at_the_place_pose(placed, system):
    _, r = placed
    kin = system.kinematics
    can = {o.name: o for o in system.obstacles}["goal_can"]
    ph = {p["name"]: p for p in r.phases}
    path = r.path
    grasp_palm_to_can = np.linalg.inv(kin.palm_pose(path[ph["close"]["end"]])) @ can.pose
    held = path[ph["lift"]["start"]:ph["place"]["end"] + 1]
    carried = kin.palm_pose(held) @ grasp_palm_to_can
    np.testing.assert_allclose(carried[-1][:3, 3], PLACE[:3], atol=1e-6)
    np.testing.assert_allclose(carried[-1][:3, :3], np.eye(3), atol=1e-6)
    # the carried can keeps the padding from every obstacle until the put-down starts (python-fcl)
    pad = r.config["padding"]
    carry = carried[ph["carry"]["start"] - ph["lift"]["start"]:ph["carry"]["end"] - ph["lift"]["start"] + 1]
    for pose in carry:
        for o in system.obstacles:
            if o.name != "goal_can":
                d = fcl.distance(_fcl(can, pose), _fcl(o, o.pose), fcl.DistanceRequest(), fcl.DistanceResult())
                assert d > pad, (o.name, d)
    # the fingers do not move from the close's end to the put-down's end
    hand = held[:, system.hand_index]
    assert np.abs(hand - hand[0]).max() <= 1e-9


def test_release_opens_to_the_pregrasp_and_retreat_backs_out_along_the_line_of_sight(placed, system):
    _, r = placed
    kin = system.kinematics
    ph = {p["name"]: p for p in r.phases}
    release = r.path[ph["release"]["start"]:ph["release"]["end"] + 1]
    np.testing.assert_allclose(release[-1][system.hand_index], r.goal_info["approach"]["pregrasp_hand"], atol=1e-12)
    assert np.abs(release[:, system.arm_index] - release[0, system.arm_index]).max() == 0.0
    retreat = r.path[ph["retreat"]["start"]:ph["retreat"]["end"] + 1]
    sight = kin.sight_pose(retreat)
    axis = sight[0, :3, 0]
    rel = sight[:, :3, 3] - sight[0, :3, 3]
    back = -(rel @ axis)
    assert back[-1] == pytest.approx(APPROACH, abs=1e-6) and np.all(np.diff(back) > 0)
    assert np.linalg.norm(rel + back[:, None] * axis, axis=1).max() <= 1e-6
    assert np.abs(sight[:, :3, :3] - sight[0, :3, :3]).max() <= 1e-9


def test_bad_place_requests_are_invalid_requests_naming_what_is_wrong(system, task):
    start, goal = task
    planner = HandArmPlanner(system)
    r = planner.plan(start, goal, close=True, place_pose=[-0.35, 1.18, 0.5603, 0, 0, 0, 1])  # into the stack
    assert r.failure_reason == "invalid_request" and "there is inside [" in r.message and "'can_low'" in r.message
    assert "'table'" not in r.message  # standing on the table is no fault
    r = planner.plan(start, goal, close=True, place_pose=[3.0, 3.0, 0.5, 0, 0, 0, 1])
    assert r.failure_reason == "invalid_request" and "workspace" in r.message
    r = planner.plan(start, goal, place_pose=PLACE)
    assert r.failure_reason == "invalid_request" and "close" in r.message
    r = planner.plan(start, goal, close=True, place_pose=[-0.55, 1.0, 0.5603, 0, 0, 0, 0])
    assert r.failure_reason == "invalid_request" and "place_pose" in r.message and "zero" in r.message
    assert {o.name: o for o in planner.scene.obstacles}["goal_can"].pose[0, 3] == pytest.approx(-0.47)  # unchanged


def test_cli_plan_with_place(tmp_path):
    import json

    from hand_arm_planning.cli.main import main

    out = tmp_path / "place.json"
    assert main(["plan", "--approach", "0.06", "--place", *map(str, PLACE), "--seed", "1", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert [p["name"] for p in data["phases"]][-4:] == ["carry", "place", "release", "retreat"]
    assert data["config"]["close"] is True and data["config"]["place_pose"] == PLACE
    np.testing.assert_allclose(np.asarray(data["attachment"]["place_pose"])[:3, 3], PLACE[:3], atol=1e-9)
    assert main(["render", str(out), "--out", str(tmp_path / "place.png"), "--count", "2"]) == 0
    bad = tmp_path / "bad.json"
    assert main(["plan", "--place", "3", "3", "0.5", "0", "0", "0", "1", "--out", str(bad)]) == 1
    assert json.loads(bad.read_text())["failure_reason"] == "invalid_request"


def test_a_place_without_a_lift_is_refused_before_any_planning(system, task):
    """With lift_distance 0 the carry would start with the can standing on the table (start_invalid
    after the reach): refused at once, naming lift_distance, before the close and the roadmap."""
    start, goal = task
    planner = HandArmPlanner(system)
    r = planner.plan(start, goal, approach_distance=APPROACH, close=True, place_pose=PLACE, lift_distance=0.0,
                     seed=1)
    assert r.failure_reason == "invalid_request", r.message
    assert "lift_distance" in r.message and "place_pose" in r.message
    assert "pick" not in r.goal_info and "close_time" not in r.stats  # nothing was built or planned
    assert {o.name: o for o in planner.scene.obstacles}["goal_can"].pose[0, 3] == pytest.approx(-0.47)  # unchanged


def test_a_carry_whose_problem_is_refused_says_it_is_the_carry_and_keeps_its_reason(system, task):
    """The carry's make_problem refuses a pre-place outside the joint limits: the failure keeps
    its reason (goal_invalid) and says it is the carry's."""
    from types import SimpleNamespace

    from hand_arm_planning.method.place import plan_carry
    from hand_arm_planning.method.problem import PlanningFailure
    from hand_arm_planning.planning.stop import StopCondition

    start, _ = task
    planner = HandArmPlanner(system)
    pick = SimpleNamespace(attached=SimpleNamespace(system=system, name="goal_can"), lift=start[None], close=None)
    beyond = start.copy()
    beyond[0] = system.model.upper[0] + 0.5
    with pytest.raises(PlanningFailure) as info:
        plan_carry(system, planner.config, pick, SimpleNamespace(preplace=beyond), StopCondition(10.0),
                   lambda problem: pytest.fail("the carry was planned"))
    assert info.value.reason == "goal_invalid"
    assert str(info.value).startswith("carry to the place pose: ") and "joint_1" in str(info.value)


def test_release_and_retreat_are_collision_free_in_the_world_after_the_place_by_fcl(placed, system):
    """python-fcl, not the planner's checker: on the release and the retreat (densified 4x), no
    robot primitive touches any obstacle of the world after the place, and the moving ones keep
    the padding from everything but the placed can (which the open hand leaves)."""
    planner, r = placed
    world = planner.scene.obstacles  # the can stands at the place pose now
    pad = r.config["padding"]
    ph = {p["name"]: p for p in r.phases}
    segment = r.path[ph["release"]["start"]:ph["retreat"]["end"] + 1]
    s = np.linspace(0.0, 1.0, 5)[:-1, None, None]
    steps = segment[:-1][None] * (1 - s) + segment[1:][None] * s  # (4, M-1, dof)
    dense = np.concatenate([steps.transpose(1, 0, 2).reshape(-1, system.model.dof), segment[-1:]])
    model = system.model

    def moved_by_a_joint(link):
        while link in model.parent_joint:
            if model.parent_joint[link].type != "fixed":
                return True
            link = model.parent_joint[link].parent
        return False
    base_links = {link for link in model.link_names if not moved_by_a_joint(link)}
    obstacles = [(o, _fcl(o, o.pose)) for o in world]
    placed_can = next(o for o in world if o.name == "goal_can")
    link_poses = model.fk(dense, system.scene.robot_base)
    closest = np.inf
    for k in range(len(dense)):
        for g in model.geometries:
            pose = link_poses[k][model.link_index[g.link]] @ g.origin
            geometry = _fcl_geometry(g.type, g.size, None, (1, 1, 1))
            a = fcl.CollisionObject(geometry, fcl.Transform(pose[:3, :3], pose[:3, 3]))
            for o, b in obstacles:
                assert not fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()), (k, g.link, o.name)
                if o is placed_can or g.link in base_links:
                    continue
                d = fcl.distance(a, b, fcl.DistanceRequest(), fcl.DistanceResult())
                closest = min(closest, d)
                assert d >= pad - 1e-4, (k, g.link, o.name, d)
    assert np.isfinite(closest)


def test_a_place_whose_trajectory_is_dropped_leaves_the_world_as_it_was(system, placed):
    """The node's publish step (JobQueue.publish_unless_cancelled, then PlanningScene.apply when
    published, as planner_node does): a place preempted while it is timed publishes nothing and leaves the
    scene's can where it stood; the same place not preempted moves it."""
    import threading

    from hand_arm_planning.execution.jobs import JobQueue
    from hand_arm_planning.robot.planning_scene import PlanningScene

    _, r = placed
    scene = PlanningScene(system)
    published, timing, newer_submitted = [], threading.Event(), threading.Event()

    def run(job):
        if job.payload == "place, preempted while timed":
            timing.set()  # the plan is done; now it is timed, and a newer goal arrives
            assert newer_submitted.wait(30)
        if job.payload.startswith("place"):
            ok = queue.publish_unless_cancelled(job, lambda: published.append(job.payload))
            if ok:  # as planner_node: the world after the place, once published
                scene.apply(r)
            return ok, "published" if ok else "stale", {}
        return True, "a newer goal's plan", {}

    def can_x():
        return {o.name: o for o in scene.obstacles}["goal_can"].pose[0, 3]

    queue = JobQueue(run)
    try:
        stale = queue.submit("place, preempted while timed")
        assert timing.wait(30)
        newer = queue.submit("newer goal")
        newer_submitted.set()
        assert stale.done.wait(30) and newer.done.wait(30)
        assert not stale.success and stale.message.endswith("stale"), stale.message
        assert published == [] and can_x() == pytest.approx(-0.47)  # the world as it was
        done = queue.submit("place")
        assert done.done.wait(30) and done.success
        assert published == ["place"] and can_x() == pytest.approx(PLACE[0])  # the can where it was put
    finally:
        queue.shutdown(timeout=5.0)
