# SPDX-License-Identifier: BSD-3-Clause
"""A whole pick over real DDS (issue 18): the installed planner_node with close and
lift_distance publishes one JointTrajectory (reach, approach, close, lift, at rest at every
phase boundary), ~/result gives the phases' times and the contacts, ~/markers the carried can;
the installed fake_controller executes it to the lifted configuration."""
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("visualization_msgs.msg")

import ros_helpers as rh  # noqa: E402

rh.isolate_dds()

SEED, WAIT = rh.SEED, rh.WAIT
ros_node = rh.ros_node
LIFT = 0.08


def test_pick_over_dds_is_executed_by_the_fake_controller(ros_node, system):
    m = system.model
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    controller, _ = ros_node("fake_controller", {"rate": 50.0}, client=False)
    proc, client = ros_node(params={"seed": SEED, "approach_distance": 0.06, "close": True, "lift_distance": LIFT})
    rh.ready(proc, client)
    assert client.wait_for(lambda: client.joint_states, WAIT), controller.output
    assert rh.wait_until(lambda: client.node.count_subscribers(
        f"{ros_node.namespace}/hand_arm_planner/trajectory") >= 2, WAIT), controller.output
    assert client.wait_for(lambda: "first joint_states received" in proc.output, WAIT), proc.output
    time.sleep(0.5)
    # hostile picks first (issue 18): each refused on ~/result naming its field, no trajectory
    assert all(r.successful for r in client.set_parameters("hand_arm_planner", {"target_object": "no_such_can"}))
    client.publish_goal(rh.goal_msg(m.joint_names, goal))
    status = rh.expect_result(client, 0, False, "no_such_can", "target_object")
    assert rh.values(status)["failure_reason"] == "invalid_request"
    res = client.set_parameters("hand_arm_planner", {"target_object": "", "lift_distance": 5.0})
    assert not res[-1].successful and "lift_distance" in res[-1].reason  # outside the parameter's range
    assert all(r.successful for r in client.set_parameters("hand_arm_planner", {"lift_distance": 1.0}))
    client.publish_goal(rh.goal_msg(m.joint_names, goal))
    status = rh.expect_result(client, 1, False, "lift_distance")  # a metre up leaves the workspace
    assert rh.values(status)["failure_reason"] == "invalid_request" and proc.alive() and not client.trajectories
    assert all(r.successful for r in client.set_parameters("hand_arm_planner", {"lift_distance": LIFT}))
    client.publish_goal(rh.goal_msg(m.joint_names, goal))
    status = rh.expect_result(client, 2, True, "ok")
    kv = rh.values(status)
    traj = client.wait_for(lambda: client.trajectories, WAIT)[0]
    t, q, v = rh.traj_arrays(traj)
    np.testing.assert_allclose(q[0], start, atol=1e-12)
    # the phases' start times, in order, each at rest; the close starts at the grasp
    names = ("reach", "approach", "close", "lift")
    starts = [float(kv[f"phase_{n}_start_s"]) for n in names]
    assert starts == sorted(starts) and float(kv["phase_lift_end_s"]) == pytest.approx(t[-1], abs=1e-6)
    for s in starts[1:]:
        k = int(np.argmin(np.abs(t - s)))
        assert abs(t[k] - s) <= 1e-6 and np.abs(v[k]).max() <= 1e-9
    k_close = int(np.argmin(np.abs(t - starts[2])))
    np.testing.assert_allclose(q[k_close], goal, atol=1e-9)
    # the contacts: thumb and another finger, each within the tolerance
    assert kv["attached_object"] == "goal_can" and int(kv["contact_count"]) >= 2
    assert "thumb" in kv["contact_fingers"].split(",")
    for i in range(int(kv["contact_count"])):
        assert 0 < float(kv[f"contact_{i}_distance"]) <= 0.001
    # the lift: the palm 8 cm straight up, orientation held
    palms = system.palm_pose(q[int(np.argmin(np.abs(t - starts[3]))):])
    assert palms[-1, 2, 3] - palms[0, 2, 3] == pytest.approx(LIFT, abs=0.002)
    assert np.abs(palms[:, :3, :3] - palms[0, :3, :3]).max() <= 1e-6
    # ~/markers: the can drawn along the lift, last at the lifted palm times the grasp transform
    carried = client.wait_for(lambda: [mk for arr in client.markers for mk in arr.markers
                                       if mk.ns == "attached_object"], WAIT)
    can = next(o for o in system.scene.obstacles if o.name == "goal_can")
    expected = palms[-1] @ np.linalg.inv(palms[0]) @ can.pose
    last = carried[-1].pose.position
    np.testing.assert_allclose([last.x, last.y, last.z], expected[:3, 3], atol=1e-6)
    # the fake controller executes the whole pick: joint_states settle at the lifted configuration

    def settled():
        js = client.joint_states[-1]
        got = dict(zip(js.name, js.position))
        return all(abs(got[n] - q[-1][i]) <= 1e-9 for i, n in enumerate(m.joint_names))
    assert client.wait_for(settled, WAIT), controller.output
    assert rh.wait_until(lambda: "trajectory finished" in controller.output, WAIT), controller.output
    # a bad lift is refused by the parameter's range; the node keeps running
    res = client.set_parameters("hand_arm_planner", {"lift_distance": -0.1})
    assert not res[0].successful and "lift_distance" in res[0].reason
    assert proc.alive()


def test_pick_and_place_over_dds_moves_the_can_in_the_world(ros_node, system):
    """~/place_pose (PoseStamped), then a goal: one trajectory through carry, place, release and
    retreat; ~/markers then shows the can at its place (the node's world changed); a place pose
    inside the can stack is refused on ~/result and the node lives on."""
    from geometry_msgs.msg import PoseStamped

    m = system.model
    goal = system.scene.configuration("goal")
    proc, client = ros_node(params={"seed": SEED, "approach_distance": 0.06, "close": True})
    rh.ready(proc, client)
    pub = client.node.create_publisher(PoseStamped, "hand_arm_planner/place_pose", client.latched)
    assert rh.wait_until(lambda: pub.get_subscription_count() >= 1, WAIT)

    def place(xyz, w=1.0):
        msg = PoseStamped()
        msg.header.frame_id = "world"
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(c) for c in xyz)
        msg.pose.orientation.w = w
        pub.publish(msg)

    place([-0.55, 1.0, 0.5603], w=0.0)  # a zero quaternion: refused at once on ~/result
    assert client.wait_for(lambda: [s for s in client.results if s.name.endswith("/place_pose")], WAIT)
    bad = [s for s in client.results if s.name.endswith("/place_pose")][0]
    assert bad.level == bad.ERROR and "place_pose" in bad.message and "zero" in bad.message
    place([-0.35, 1.18, 0.5603])  # into the can stack: the plan is refused naming the can
    assert rh.wait_until(lambda: proc.output.count("place pose set to") >= 1, WAIT), proc.output
    client.publish_goal(rh.goal_msg(m.joint_names, goal))
    status = rh.expect_result(client, 1, False, "inside")  # results: 0 the refused place pose
    assert rh.values(status)["failure_reason"] == "invalid_request" and "can_low" in status.message
    place([-0.55, 1.0, 0.5603])
    assert rh.wait_until(lambda: proc.output.count("place pose set to") >= 2, WAIT), proc.output
    client.publish_goal(rh.goal_msg(m.joint_names, goal))
    status = rh.expect_result(client, 2, True, "ok")
    kv = rh.values(status)
    names = ("reach", "approach", "close", "lift", "carry", "place", "release", "retreat")
    starts = [float(kv[f"phase_{n}_start_s"]) for n in names]
    assert starts == sorted(starts)
    traj = client.wait_for(lambda: client.trajectories, WAIT)[-1]
    t, q, v = rh.traj_arrays(traj)
    assert float(kv["phase_retreat_end_s"]) == pytest.approx(t[-1], abs=1e-6)
    for s in starts[1:]:
        k = int(np.argmin(np.abs(t - s)))
        assert np.abs(v[k]).max() <= 1e-9
    # the world after the place: the can drawn at its new pose among the obstacles

    def can_at_place():
        for arr in client.markers:
            for mk in arr.markers:
                if mk.ns == "obstacles" and mk.text == "goal_can":
                    p = mk.pose.position
                    if abs(p.x + 0.55) <= 1e-6 and abs(p.y - 1.0) <= 1e-6:
                        return True
        return False
    assert client.wait_for(can_at_place, WAIT)
    assert proc.alive()


def test_pick_object_by_name_over_dds(ros_node, system):
    """~/pick_object (std_msgs/String): an unknown name is refused listing the world's obstacles;
    goal_can is picked through its generated grasps (close, lift, the can attached), and ~/result
    says which grasp was used, its quality and how many were tried."""
    from hand_arm_planning.method.grasps import OPPOSITION_MIN
    from std_msgs.msg import String
    from rclpy.qos import QoSProfile

    proc, client = ros_node(params={"seed": SEED, "approach_distance": 0.06, "lift_distance": LIFT})
    rh.ready(proc, client)
    pub = client.node.create_publisher(String, "hand_arm_planner/pick_object", QoSProfile(depth=10))
    assert rh.wait_until(lambda: pub.get_subscription_count() >= 1, WAIT)
    pub.publish(String(data="no_such_can"))
    status = rh.expect_result(client, 0, False, "pick_object.data: unknown object 'no_such_can'", "goal_can")
    assert rh.values(status)["failure_reason"] == "goal_invalid" and not client.trajectories
    pub.publish(String(data="goal_can"))
    status = rh.expect_result(client, 1, True, "ok")
    kv = rh.values(status)
    assert kv["grasp_object"] == "goal_can" and kv["attached_object"] == "goal_can", kv
    assert float(kv["grasp_quality"]) >= 0 and float(kv["grasp_opposition"]) >= OPPOSITION_MIN
    assert 1 <= int(kv["grasp_tried"]) <= int(kv["grasp_accepted"])
    assert int(kv["grasp_rank"]) == int(kv["grasp_tried"]) - 1  # the ones before it failed, in rank order
    traj = client.wait_for(lambda: client.trajectories, WAIT)[0]
    assert list(traj.joint_names) == list(system.model.joint_names) and len(traj.points) > 2
