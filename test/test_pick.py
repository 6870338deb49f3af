# SPDX-License-Identifier: BSD-3-Clause
"""The pick after the approach (issue 18): close, attach, lift. Checked from the scene and the
path alone (python-fcl for contact and penetration), and by verify_plan."""
import fcl
import numpy as np
import pytest

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.timed_plan import time_result
from hand_arm_planning.method.verify import verify_plan
from hand_arm_planning.robot.collision import _fcl_geometry
from hand_arm_planning.robot.scene import Obstacle
from hand_arm_planning.robot.transforms import pose_matrix

LIFT = 0.10


@pytest.fixture(scope="module")
def planner(system):
    return HandArmPlanner(system)


@pytest.fixture(scope="module")
def pick(planner, task):
    start, goal = task
    r = planner.plan(start, goal, approach_distance=0.06, close=True, lift_distance=LIFT, seed=1)
    assert r.success, r.message
    return r


def _fcl(kind, size, pose, mesh_file=None, scale=(1, 1, 1)):
    return fcl.CollisionObject(_fcl_geometry(kind, size, mesh_file, scale), fcl.Transform(pose[:3, :3], pose[:3, 3]))


def _hand_to_object(system, q, can, can_pose):
    """Per hand primitive at q: (link, python-fcl distance to the can at can_pose, collide?)."""
    out = []
    link_poses = system.model.fk(q[None], system.scene.robot_base)[0]
    obj = _fcl(can.type, can.size, can_pose)
    for g in system.model.geometries:
        if not g.link.startswith("sah_"):
            continue
        pose = link_poses[system.model.link_index[g.link]] @ g.origin
        a = _fcl(g.type, g.size, pose)
        d = fcl.distance(a, obj, fcl.DistanceRequest(), fcl.DistanceResult())
        hit = fcl.collide(a, obj, fcl.CollisionRequest(), fcl.CollisionResult())
        out.append((g.link, float(d), bool(hit)))
    return out


def test_pick_on_two_cans_has_its_phases_and_is_verified(pick, system, task):
    start, goal = task
    assert [p["name"] for p in pick.phases] == ["reach", "approach", "close", "lift"]
    for a, b in zip(pick.phases, pick.phases[1:]):
        assert a["end"] == b["start"] and a["start"] < a["end"]
    assert pick.phases[-1]["end"] == len(pick.path) - 1
    assert np.array_equal(pick.path[pick.phases[2]["start"]], goal)  # the close starts at the grasp
    assert pick.attached_object == "goal_can"
    assert verify_plan(system, pick, start, goal) == []
    data = pick.to_json_dict()
    assert data["attached_object"] == "goal_can" and len(data["contacts"]) == len(pick.contacts)


def test_close_touches_with_the_thumb_and_another_finger_without_penetration(pick, system):
    can = next(o for o in system.scene.obstacles if o.name == "goal_can")
    close = pick.path[pick.phases[2]["start"]:pick.phases[2]["end"] + 1]
    fingers = {c["finger"] for c in pick.contacts}
    assert len(fingers) >= 2 and "thumb" in fingers
    tol = pick.config["contact_tolerance"]
    final = {link: (d, hit) for link, d, hit in _hand_to_object(system, close[-1], can, can.pose)}
    for c in pick.contacts:  # each reported contact is one, by python-fcl
        d, hit = final[c["link"]]
        assert not hit and 0.0 < d <= tol + 1e-6, (c, d)
        assert abs(d - c["distance"]) <= 1e-5
        # the point lies on the can's surface (radius from its axis or on a cap)
        local = np.linalg.inv(can.pose) @ np.append(c["point"], 1.0)
        r, h = can.size[0], can.size[1] / 2
        assert np.hypot(local[0], local[1]) <= r + 1e-6 and abs(local[2]) <= h + 1e-6
        assert abs(np.hypot(local[0], local[1]) - r) <= 1e-5 or abs(abs(local[2]) - h) <= 1e-5  # fcl: GJK
    for q in close:  # no hand primitive penetrates the can anywhere on the close (0.5 mm allowed by the issue)
        for link, d, hit in _hand_to_object(system, q, can, can.pose):
            assert not hit or d > -0.0005, (link, d)


def test_lift_carries_the_can_rigidly_straight_up(pick, system):
    kin = system.kinematics
    can = next(o for o in system.scene.obstacles if o.name == "goal_can")
    lift = pick.path[pick.phases[3]["start"]:pick.phases[3]["end"] + 1]
    palms = kin.palm_pose(lift)
    grasp_palm_to_can = np.linalg.inv(palms[0]) @ can.pose  # from the scene, not from the result
    assert np.allclose(np.asarray(pick.attachment["palm_to_object"]), grasp_palm_to_can, atol=1e-9)
    rise = palms[:, :3, 3] - palms[0, :3, 3]
    assert abs(rise[-1, 2] - LIFT) <= 0.002 and np.abs(rise[:, :2]).max() <= 0.002
    assert np.all(np.diff(rise[:, 2]) >= -1e-9)
    assert np.abs(palms[:, :3, :3] - palms[0, :3, :3]).max() <= 1e-9  # orientation held
    from hand_arm_planning.method.pick import object_poses
    carried = object_poses(system, pick)[pick.phases[3]["start"]:]
    assert np.allclose(carried, palms @ grasp_palm_to_can, atol=1e-12)
    assert abs(carried[-1][2, 3] - can.pose[2, 3] - LIFT) <= 0.002
    # the can keeps the padding from every other obstacle but the table it stood on (python-fcl)
    pad = pick.config["padding"]
    others = [o for o in system.scene.obstacles if o.name not in ("goal_can", "table")]
    for pose in carried:
        obj = _fcl(can.type, can.size, pose)
        for o in others:
            d = fcl.distance(obj, _fcl(o.type, o.size, o.pose), fcl.DistanceRequest(), fcl.DistanceResult())
            assert d > pad, (o.name, d)
    assert pick.attachment["supports"] == ["table"]


def test_the_pick_is_timed_with_a_stop_at_every_phase_boundary(pick, system):
    timed = time_result(system.model, pick)
    assert timed.success
    assert [p["name"] for p in timed.phases] == ["reach", "approach", "close", "lift"]
    vel = timed.trajectory.velocities
    for p in timed.phases:
        for k in ("start_point", "end_point"):
            assert np.abs(vel[p[k]]).max() <= 1e-9
    times = [p["start_time"] for p in timed.phases]
    assert times == sorted(times) and times[-1] < timed.trajectory.time_from_start[-1]


def test_a_closing_motion_that_opens_the_hand_fails_naming_the_fingers(planner, system, task):
    start, goal = task
    from hand_arm_planning.method.approach import open_end
    pmd = planner._pmd(planner.config.pmd_file)
    hand = goal[system.hand_index]
    e, _ = pmd.project(hand)
    opened = np.clip(hand + pmd.directions @ (open_end(pmd) - e), system.model.lower[system.hand_index],
                     system.model.upper[system.hand_index])
    r = planner.plan(start, goal, close=True, grasp_posture=opened.tolist(), seed=1)
    assert not r.success and r.failure_reason == "grasp_failed"
    assert "finger(s) reached 'goal_can'" in r.message and "thumb" in r.message


def test_bad_pick_requests_are_invalid_requests_naming_the_field(planner, task):
    start, goal = task
    r = planner.plan(start, goal, close=True, lift_distance=1.0, lift_direction=[1.0, 0.0, 0.0])
    assert r.failure_reason == "invalid_request" and "workspace" in r.message and "lift_distance" in r.message
    r = planner.plan(start, goal, close=True, lift_direction=[0.0, 0.0, 0.0])
    assert r.failure_reason == "invalid_request" and "lift_direction" in r.message
    r = planner.plan(start, goal, close=True, target_object="no_such_can")
    assert r.failure_reason == "invalid_request" and "no_such_can" in r.message
    r = planner.plan(start, goal, close=True, grasp_posture=[9.0] * 13)
    assert r.failure_reason == "invalid_request" and "grasp_posture" in r.message
    r = planner.plan(start, goal, close=True, contact_tolerance=-1.0)
    assert r.failure_reason == "invalid_request" and "contact_tolerance" in r.message


def test_the_carried_can_keeps_the_padding_from_a_neighbour_it_does_not_stand_on(system, task):
    """A small block 3 mm beside the can's foot (far from the hand): within the 5 mm padding of the
    can, so the lift is blocked, naming the attached can; at 2 mm padding it lifts."""
    start, goal = task
    can = next(o for o in system.scene.obstacles if o.name == "goal_can")
    r0, h = can.size
    centre = can.pose[:3, 3] + [-(r0 + 0.008), 0.0, -h / 2 + 0.005]
    block = Obstacle("block", "box", pose_matrix(centre, (0, 0, 0)), (0.01, 0.01, 0.01))
    planner = HandArmPlanner(system.with_obstacles(system.obstacles + [block]))
    r = planner.plan(start, goal, close=True, seed=1)
    assert r.failure_reason == "lift_blocked", r.message
    assert "attached:goal_can is 3.00 mm from block" in r.message
    r = planner.plan(start, goal, close=True, padding=0.002, seed=1)
    assert r.success, r.message
    assert r.attachment["supports"] == ["table"]  # the block beside it is no support
    assert verify_plan(planner.system, r, start, goal) == []


def test_verify_plan_checks_the_carried_object(pick, system, task):
    """The same pick in a world with a block the carried can would sweep within the padding
    (a side block 3 mm from the can's foot, far from the hand): verify_plan reports the lift."""
    start, goal = task
    can = next(o for o in system.scene.obstacles if o.name == "goal_can")
    r0, h = can.size
    centre = can.pose[:3, 3] + [-(r0 + 0.008), 0.0, -h / 2 + 0.005]
    world = system.with_obstacles(system.obstacles + [Obstacle("block", "box", pose_matrix(centre, (0, 0, 0)),
                                                               (0.01, 0.01, 0.01))])
    problems = verify_plan(world, pick, start, goal)
    assert len(problems) == 1 and problems[0].startswith("lift:") and "'goal_can' attached" in problems[0]


def test_cli_plan_with_close_and_lift_writes_the_phases_and_contacts(tmp_path):
    import json

    from hand_arm_planning.cli.main import main

    out = tmp_path / "pick.json"
    assert main(["plan", "--approach", "0.06", "--close", "--lift", "0.08", "--seed", "1", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert [p["name"] for p in data["phases"]] == ["reach", "approach", "close", "lift"]
    assert data["attached_object"] == "goal_can" and len(data["contacts"]) >= 2
    assert data["config"]["lift_distance"] == 0.08 and data["config"]["close"] is True
    points = data["points"]
    for p in data["phases"]:
        for k in ("start_point", "end_point"):
            assert max(abs(v) for v in points[p[k]]["velocities"]) <= 1e-9
    assert data["phases"][-1]["end_point"] == len(points) - 1
    # render: the phases' boundaries drawn, the can where it is carried
    from hand_arm_planning.cli.render import scene_along
    from hand_arm_planning.robot.system import load_system

    system = load_system()
    path = np.asarray(data["path"])
    scene_at = scene_along(system, path, data["attachment"])
    can = {o.name: o for o in system.scene.obstacles}["goal_can"]
    lifted = {o.name: o for o in scene_at(len(path) - 1).obstacles}["goal_can"]
    assert lifted.pose[2, 3] - can.pose[2, 3] == pytest.approx(0.08, abs=0.002)
    assert np.array_equal({o.name: o for o in scene_at(0).obstacles}["goal_can"].pose, can.pose)
    assert main(["render", str(out), "--out", str(tmp_path / "pick.png"), "--count", "3"]) == 0
    assert (tmp_path / "pick.png").stat().st_size > 1000
    data["attachment"]["from_index"] = len(path) + 5
    (tmp_path / "broken.json").write_text(json.dumps(data))
    assert main(["render", str(tmp_path / "broken.json"), "--out", str(tmp_path / "x.png")]) == 2
    assert main(["plan", "--close", "--lift", "-1", "--out", str(tmp_path / "bad.json")]) == 1
    bad = json.loads((tmp_path / "bad.json").read_text())
    assert bad["failure_reason"] == "invalid_request" and "lift_distance" in bad["message"]


def test_a_pick_without_any_object_to_grasp_is_an_invalid_request(system, task):
    start, goal = task
    empty = HandArmPlanner(system.with_obstacles([]))
    r = empty.plan(start, goal, close=True)
    assert r.failure_reason == "invalid_request" and "no target object" in r.message
    assert empty.plan(start, goal, max_time=30, seed=1).success  # the same request without close plans


def test_a_given_closing_motion_must_start_at_the_preshape(system):
    """follow_closing (a generated grasp's closing motion): refused when it does not start at
    the grasp's own hand, naming the preshape."""
    from hand_arm_planning.method.parameters import PlannerConfig
    from hand_arm_planning.method.pick import follow_closing
    from hand_arm_planning.method.problem import PlanningFailure

    goal = system.scene.configuration("goal")
    hand = goal[system.kinematics.hand_index]
    with pytest.raises(PlanningFailure, match="must start at its preshape") as info:
        follow_closing(system, PlannerConfig(), goal, np.stack([hand + 0.1, hand + 0.2]), "goal_can")
    assert info.value.reason == "invalid_request"
