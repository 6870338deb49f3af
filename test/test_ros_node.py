# SPDX-License-Identifier: BSD-3-Clause
"""The ROS 2 node over real DDS: the installed `planner_node` (what `ros2 run` runs) as a
process in a fresh namespace per test, a test client on its own rclpy Context.

Isolation (docs: ros2-from-pip.md): localhost-only discovery, a random ROS_DOMAIN_ID per run,
a fresh namespace per test. Waits are generous; nothing asserts on timing.
"""
import math
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("diagnostic_msgs.msg")  # common_interfaces

import ros_helpers as rh  # noqa: E402  (test/ is on sys.path under pytest)

rh.isolate_dds()

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from hand_arm_planning.resources import DEFAULT_PLANNER_CONFIG, data_path  # noqa: E402

SEED, WAIT = rh.SEED, rh.WAIT
values, goal_msg, traj_arrays, check_trajectory = rh.values, rh.goal_msg, rh.traj_arrays, rh.check_trajectory
ready, expect_result, ros_node = rh.ready, rh.expect_result, rh.ros_node


# --------------------------------------------------------------------------- the main path
def test_goal_plan_trajectory_over_dds(ros_node, system):
    # reuse_roadmap off, no restarts: ~/plan below plans again and must give the same trajectory.
    proc, client = ros_node(params={"seed": SEED, "reuse_roadmap": False, "restart_after": 0.0})
    ready(proc, client)
    assert "URDF" in proc.output and "scene" in proc.output  # start-up log says what was loaded
    names = system.model.joint_names
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    # robot_description is latched
    desc = client.wait_for(lambda: client.descriptions, WAIT)
    assert desc and "<robot" in desc[0].data

    # goal by name in a shuffled order: planned at once (plan_on_goal defaults to true)
    order = np.random.default_rng(3).permutation(len(names))
    client.publish_goal(goal_msg(names, goal, order))
    status = expect_result(client, 0, True, "ok")
    kv = values(status)
    assert kv["start_source"].startswith("scene configuration 'start'")
    assert int(kv["nodes"]) > 0 and float(kv["duration"]) > 0
    # issue 10: the path's minimum clearance and where it is (the default padding is 5 mm)
    assert float(kv["min_clearance"]) >= 0.005 - 1e-9 and kv["min_clearance_link"] and kv["min_clearance_obstacle"]
    assert "min clearance" in status.message
    traj = client.wait_for(lambda: client.trajectories, WAIT)[0]
    t, q, v = check_trajectory(system, traj, status, start, goal)

    # ~/plan: plans again from the start to the latest goal; same seed, same trajectory
    response = client.call(client.plan_client, WAIT)
    assert response.success, response.message
    assert "ok" in response.message and "nodes" in response.message and "points" in response.message
    status2 = expect_result(client, 1, True)
    assert status2.message == response.message
    traj2 = client.wait_for(lambda: client.trajectories[1:], WAIT)[0]
    t2, q2, _ = check_trajectory(system, traj2, status2, start, goal)
    np.testing.assert_array_equal(q2, q)

    # a late subscriber gets the last plan (transient local, depth 1)
    late = client.subscribe_latched_trajectory()
    assert client.wait_for(lambda: late, WAIT)
    assert len(late) == 1 and traj_arrays(late[0])[1].shape == q.shape

    # markers for RViz
    markers = client.wait_for(lambda: [m for m in client.markers if len(m.markers) > 6], WAIT)
    spaces = {mk.ns for mk in markers[-1].markers}
    assert {"obstacles", "target", "line_of_sight", "palm_path", "waypoints"} <= spaces
    assert len([mk for mk in markers[-1].markers if mk.ns == "obstacles"]) == len(system.scene.obstacles)
    assert "plan 1" in proc.output and "plan 2" in proc.output  # a log line per plan


# --------------------------------------------------------------------------- approach (issue 17)
def test_approach_trajectory_over_dds(ros_node, system):
    proc, client = ros_node(params={"seed": SEED, "approach_distance": 0.06})
    ready(proc, client)
    names = system.model.joint_names
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    client.publish_goal(goal_msg(names, goal))
    status = expect_result(client, 0, True, "ok")
    kv = values(status)
    traj = client.wait_for(lambda: client.trajectories, WAIT)[0]
    t, q, v = check_trajectory(system, traj, status, start, goal)
    # The phases as times: the reach ends where the approach starts, at rest at the pre-grasp.
    reach_end, approach_start = float(kv["phase_reach_end_s"]), float(kv["phase_approach_start_s"])
    assert float(kv["phase_reach_start_s"]) == 0.0 and reach_end == approach_start
    assert float(kv["phase_approach_end_s"]) == pytest.approx(t[-1], abs=1e-6)
    k = int(np.argmin(np.abs(t - reach_end)))
    assert abs(t[k] - reach_end) <= 1e-6 and np.abs(v[k]).max() <= 1e-9
    # The approach: the palm on the straight line of sight into the grasp, 6 cm long.
    sight, goal_sight = system.sight_pose(q[k:]), system.sight_pose(goal)
    rel = sight[:, :3, 3] - goal_sight[:3, 3]
    back = -(rel @ goal_sight[:3, 0])
    assert back[0] == pytest.approx(0.06, abs=1e-6) and np.all(np.diff(back) < 0)
    assert np.linalg.norm(rel + back[:, None] * goal_sight[:3, 0], axis=1).max() <= 1e-6
    # A bad distance is refused by the parameter's range; the node keeps running.
    res = client.set_parameters("hand_arm_planner", {"approach_distance": -0.01})
    assert not res[0].successful and "approach_distance" in res[0].reason
    assert proc.alive()


def test_published_trajectory_within_limits_between_the_points(ros_node, system):
    """Issue 19: the controller's cubic and quintic between the published points keep every
    joint within its velocity and acceleration limits (and, with max_jerk set, its jerk limit);
    the splines are computed here (spline_reference), from the message's fields."""
    from spline_reference import worst_ratios

    from hand_arm_planning.execution.trajectory import default_acceleration_limits

    m = system.model
    vlim, alim = m.velocity_limits, default_acceleration_limits(m)
    proc, client = ros_node(params={"seed": SEED})
    ready(proc, client)
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    client.publish_goal(goal_msg(m.joint_names, goal))
    status = expect_result(client, 0, True)
    free = client.wait_for(lambda: client.trajectories, WAIT)[0]
    # 1e-4: the message's times are rounded to nanoseconds (segments are >= ~0.1 ms)
    for jlim, msg in ((None, free), (60.0, None)):
        if msg is None:  # the same plan with a jerk limit: set it, plan again with ~/plan
            res = client.set_parameters("hand_arm_planner", {"max_jerk": jlim})
            assert res[0].successful, res[0].reason
            assert client.call(client.plan_client, WAIT).success
            status = expect_result(client, 1, True)
            msg = client.wait_for(lambda: client.trajectories[1:], WAIT)[0]
        t, q, v = check_trajectory(system, msg, status, start, goal)
        a = rh.traj_accelerations(msg)
        assert a.shape == q.shape
        ratios = worst_ratios(t, q, v, a, vlim, alim, None if jlim is None else np.full(m.dof, jlim), samples=25)
        for interp, (vr, ar, jr) in ratios.items():
            assert vr <= 1 + 1e-4 and ar <= 1 + 1e-4, (interp, jlim, vr, ar)
            assert jr is None or jr <= 1 + 1e-4, (interp, jlim, jr)
    t_free = rh.traj_arrays(free)[0][-1]
    assert t[-1] > t_free  # the jerk limit slowed it down


# --------------------------------------------------------------------------- closed loop
def test_closed_loop_with_fake_controller(ros_node, system):
    m = system.model
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    controller, _ = ros_node("fake_controller", {"rate": 50.0}, client=False)
    proc, client = ros_node(params={"seed": SEED})
    ready(proc, client)
    # the controller publishes the scene's start and listens to the planner's trajectory
    assert client.wait_for(lambda: client.joint_states, WAIT), controller.output
    assert rh.wait_until(lambda: client.node.count_subscribers(
        f"{ros_node.namespace}/hand_arm_planner/trajectory") >= 2, WAIT), controller.output

    def settled_at(q):
        def check():
            js = client.joint_states[-1]
            got = dict(zip(js.name, js.position))
            return all(abs(got[n] - q[i]) <= 1e-9 for i, n in enumerate(m.joint_names))
        return client.wait_for(check, WAIT)

    assert settled_at(start)
    assert client.wait_for(lambda: "first joint_states received" in proc.output, WAIT), proc.output
    n_results = 0
    for target, origin in ((goal, start), (start, goal)):  # plan, execute, plan again from there
        if origin is goal:
            # leaving the grasp: the hand starts at the can, inside the 5 mm safety padding of any
            # obstacle but the target object; name it (else P_W of the way back picks the table)
            res = client.set_parameters("hand_arm_planner", {"target_object": "goal_can"})
            assert res[0].successful, res[0].reason
        time.sleep(0.5)  # at rest: the planner has processed the joint states we saw
        client.publish_goal(goal_msg(m.joint_names, target))
        status = expect_result(client, n_results, True)
        n_results += 1
        assert values(status)["start_source"] == "joint_states"
        traj = client.wait_for(lambda: client.trajectories[n_results - 1:], WAIT)[0]
        check_trajectory(system, traj, status, origin, target)
        assert settled_at(target), f"joint_states did not reach the goal:\n{controller.output}"
    assert "trajectory finished" in controller.output


# --------------------------------------------------------------------------- preempt, cancel
def test_preemption_and_cancel(ros_node, system):
    # max_joint_step tiny: no edge is ever valid, so a plan runs until max_time or cancel
    proc, client = ros_node(params={"seed": SEED, "max_joint_step": 0.001, "max_time": 120.0})
    ready(proc, client)
    names = system.model.joint_names
    goal = system.scene.configuration("goal")

    client.publish_goal(goal_msg(names, goal))  # plan 1
    time.sleep(1.0)  # let it run
    client.publish_goal(goal_msg(names, goal))  # plan 2 preempts plan 1
    s1 = expect_result(client, 0, False, "plan 1", "preempted by plan 2")
    assert values(s1)["failure_reason"] == "preempted"

    # ~/plan waits for the running plan to the latest goal; ~/cancel is answered meanwhile
    pending = client.call_async(client.plan_client)
    assert rh.wait_until(lambda: "waiting for plan 2 (goal #2, already under way)" in proc.output, WAIT), \
        proc.output
    cancel = client.call(client.cancel_client, WAIT)
    assert cancel.success and "2" in cancel.message, cancel.message
    s2 = expect_result(client, 1, False, "plan 2", "cancelled by ~/cancel")
    assert values(s2)["failure_reason"] == "cancelled"
    response = client._wait_future(pending, WAIT)
    assert not response.success and "cancelled" in response.message
    again = client.call(client.cancel_client, WAIT)
    assert not again.success and "nothing to cancel" in again.message

    # a valid parameter change takes effect for the next plan
    res = client.set_parameters("hand_arm_planner", {"max_joint_step": 0.2, "max_time": 30.0})
    assert all(r.successful for r in res), [r.reason for r in res]
    response = client.call(client.plan_client, WAIT)
    assert response.success, response.message
    status = expect_result(client, 2, True, "plan 3")
    traj = client.wait_for(lambda: client.trajectories, WAIT)[-1]
    check_trajectory(system, traj, status, system.scene.configuration("start"), goal)


# --------------------------------------------------------------------------- bad input
def test_bad_inputs_never_kill_the_node(ros_node, system):
    proc, client = ros_node(params={"seed": SEED, "joint_states_timeout": 0.5})
    ready(proc, client)
    m = system.model
    names = list(m.joint_names)
    goal = system.scene.configuration("goal")
    n = 0

    # a plan request before any goal
    response = client.call(client.plan_client, WAIT)
    assert not response.success and "no goal yet" in response.message
    expect_result(client, n, False, "no goal yet")
    n += 1

    def bad(msg, *needles):
        nonlocal n
        client.publish_goal(msg)
        status = expect_result(client, n, False, *needles)
        n += 1
        assert values(status)["failure_reason"] == "goal_invalid"
        response = client.call(client.plan_client, WAIT)
        assert not response.success
        for needle in needles:
            assert needle in response.message, response.message
        expect_result(client, n, False, *needles)  # the refused request is reported too
        n += 1

    mismatch = goal_msg(names, goal)
    mismatch.position = mismatch.position[:-1]
    bad(mismatch, "19 names but 18 positions")
    bad(goal_msg(names + ["foo_joint"], list(goal) + [0.0]), "unknown joint(s) ['foo_joint']")
    bad(goal_msg(names[:-1], goal[:-1]), "missing joint(s) ['sah_ring_medium']")
    dup = goal_msg(names, goal)
    dup.name = dup.name + ["joint_1"]
    dup.position = list(dup.position) + [0.0]
    bad(dup, "['joint_1'] appear more than once")
    bad(JointState(), "no joint names")
    q = goal.copy()
    q[2] = math.nan
    bad(goal_msg(names, q), "non-finite", "joint_3=nan")
    q = goal.copy()
    q[3] = -math.inf
    bad(goal_msg(names, q), "non-finite", "joint_4=-inf")
    q = goal.copy()
    q[1] += 0.2  # the arm into the table
    bad(goal_msg(names, q), "goal is invalid", "in collision", "table")
    q = goal.copy()
    q[0] = m.upper[0] + 0.5
    bad(goal_msg(names, q), "goal is invalid", "joint_1=", "outside")
    assert proc.alive()

    # a flood of goals (every 5th with a NaN): each preempts the previous plan; the bad ones
    # are rejected; the last one is planned
    flood = 40
    nan_goal = goal.copy()
    nan_goal[0] = math.nan
    for i in range(flood):
        client.publish_goal(goal_msg(names, nan_goal if i % 5 == 2 else goal))
    assert client.wait_for(lambda: [s for s in client.results[n:] if s.level == DiagnosticStatus.OK], WAIT), \
        f"no OK result after the flood:\n{proc.output[-3000:]}"
    count = -1
    while count != len(client.results):  # until no result arrives for a while
        count = len(client.results)
        time.sleep(1.5)
    after = client.results[n:]
    reasons = {values(s).get("failure_reason", "ok") for s in after}
    assert reasons <= {"ok", "preempted", "goal_invalid"}, reasons
    assert after[-1].level == DiagnosticStatus.OK and len(after) <= flood
    n += len(after)

    # max_time so small the plan fails: ERROR timeout, and ~/plan says so
    res = client.set_parameters("hand_arm_planner", {"max_time": 0.001})
    assert res[0].successful, res[0].reason
    response = client.call(client.plan_client, WAIT)
    assert not response.success and "timeout" in response.message
    status = expect_result(client, n, False, "timeout")
    n += 1
    assert values(status)["failure_reason"] == "timeout"
    assert client.set_parameters("hand_arm_planner", {"max_time": 30.0})[0].successful

    # joint states: partial, stale, non-finite -> reported, not used; fresh -> used
    start = system.scene.configuration("start")
    assert rh.wait_until(lambda: client.node.count_subscribers(f"{ros_node.namespace}/joint_states") >= 2, WAIT)
    deadline = time.monotonic() + WAIT
    while True:  # joint_states is best effort: repeat until the node has it
        client.js_pub.publish(goal_msg(names[:6], start[:6]))
        response = client.call(client.plan_client, WAIT)
        if "partial" in response.message or time.monotonic() > deadline:
            break
        n += 1
        time.sleep(0.1)
    assert not response.success and "joint_states is partial" in response.message
    assert "sah_thumb_roll" in response.message
    status = expect_result(client, n, False, "partial")
    n += 1
    assert values(status)["failure_reason"] == "start_invalid"

    full = goal_msg(names, start)
    deadline = time.monotonic() + WAIT
    while True:  # until a full message got through (best effort), then it goes stale
        for _ in range(5):
            client.js_pub.publish(full)
            time.sleep(0.05)
        time.sleep(1.0)  # > joint_states_timeout
        response = client.call(client.plan_client, WAIT)
        if "partial" not in response.message or time.monotonic() > deadline:
            break
        expect_result(client, n, False, "partial")
        n += 1
    assert not response.success and "joint_states is stale" in response.message, response.message
    expect_result(client, n, False, "stale")
    n += 1

    def plan_while_streaming(msg, done, earlier):
        """Call ~/plan while `msg` streams at 50 Hz, until `done(response)` or WAIT runs out.
        joint_states is best effort and a loaded machine can delay the stream by more than
        joint_states_timeout, so an early answer about the `earlier` states (stale, or still
        the previous stream) is retried, not taken as the result."""
        nonlocal n
        stop = threading.Event()

        def stream():  # a plain thread, so the stream does not wait on the client's executor
            while not stop.wait(0.02):
                client.js_pub.publish(msg)

        streamer = threading.Thread(target=stream, daemon=True)
        streamer.start()
        try:
            deadline = time.monotonic() + WAIT
            time.sleep(0.3)
            while True:
                response = client.call(client.plan_client, WAIT)
                if done(response) or time.monotonic() > deadline:
                    return response
                assert any(e in response.message for e in earlier), response.message
                expect_result(client, n, False)
                n += 1
                time.sleep(0.2)
        finally:
            stop.set()
            streamer.join(5.0)

    q = start.copy()
    q[5] = math.nan
    response = plan_while_streaming(goal_msg(names, q), lambda r: "non-finite" in r.message,
                                    ["joint_states is stale"])
    assert not response.success and "non-finite" in response.message and "joint_6" in response.message
    expect_result(client, n, False, "non-finite")
    n += 1

    response = plan_while_streaming(full, lambda r: r.success, ["joint_states is stale", "non-finite"])
    assert response.success, response.message
    status = expect_result(client, n, True)
    assert values(status)["start_source"] == "joint_states"
    assert proc.alive()


def test_robot_description_can_be_left_to_robot_state_publisher(ros_node):
    proc, client = ros_node(params={"publish_robot_description": False})
    ready(proc, client)
    assert client.node.count_publishers(f"{ros_node.namespace}/robot_description") == 0
    assert not client.wait_for(lambda: client.descriptions, 2.0)


# --------------------------------------------------------------------------- parameters
def test_parameters(ros_node, system, tmp_path):
    # the installed params file, keyed for any namespace, plus node-only keys
    text = data_path(DEFAULT_PLANNER_CONFIG).read_text()
    assert "/**/hand_arm_planner:" in text
    params = tmp_path / "planner.yaml"
    params.write_text(text.replace("max_time: 10.0", "max_time: 7.5")
                      .replace("plan_on_goal: true", "plan_on_goal: false")
                      .replace("velocity_scaling: 1.0", "velocity_scaling: 0.5"))
    extra = tmp_path / "node.yaml"
    extra.write_text("/**:\n  ros__parameters:\n    seed: 3\n")
    proc, client = ros_node(extra_args=["--params-file", str(params), "--params-file", str(extra)])
    ready(proc, client)
    got = client.get_parameters("hand_arm_planner", ["plan_on_goal", "velocity_scaling", "seed", "max_time",
                                                     "rho_x", "urdf"])
    assert got["plan_on_goal"] is False and got["velocity_scaling"] == 0.5 and got["seed"] == 3
    assert got["max_time"] == 7.5 and list(got["rho_x"]) == [0.05, 0.2] and got["urdf"] == ""
    # descriptors come from the one schema (method/parameters.py)
    from hand_arm_planning.method.parameters import PARAMETERS, SEED_MAX

    keys = sorted(PARAMETERS)
    desc = client.describe_parameters("hand_arm_planner", keys)
    assert sorted(desc) == keys
    for key, d in desc.items():
        assert d.description.startswith(PARAMETERS[key].description), key
        assert d.read_only == PARAMETERS[key].read_only, key
    assert desc["max_time"].floating_point_range[0].to_value == 3600.0
    assert desc["seed"].integer_range[0].to_value == SEED_MAX == 2**63 - 1
    assert desc["urdf"].read_only and desc["publish_robot_description"].read_only
    res = client.set_parameters("hand_arm_planner", {"seed": SEED_MAX})[0]
    assert res.successful, res.reason
    assert client.get_parameters("hand_arm_planner", ["seed"])["seed"] == SEED_MAX

    refused = {"max_time": -1.0, "resolution": 0.0, "velocity_scaling": 1.5, "acceleration_scaling": 0.0,
               "k_neighbors": 0, "rho_x": [0.05], "seed": -1, "start_configuration": "nowhere",
               "pmd_file": "config/missing.yaml", "target_point": [1.0, 2.0], "urdf": "/tmp/x.urdf",
               "constrained": 1.0}
    for key, value in refused.items():
        res = client.set_parameters("hand_arm_planner", {key: value})[0]
        assert not res.successful, key
        assert res.reason, key
    assert client.get_parameters("hand_arm_planner", ["max_time"])["max_time"] == 7.5
    res = client.set_parameters("hand_arm_planner", {"start_configuration": "nowhere"})[0]
    assert "nowhere" in res.reason and "start" in res.reason
    res = client.set_parameters("hand_arm_planner", {"max_time": 0.0})[0]
    assert "max_time" in res.reason
    # an integer for a floating-point parameter is the double it means (`ros2 param set ... max_time 8`)
    assert client.set_parameters("hand_arm_planner", {"max_time": 8})[0].successful
    got = client.get_parameters("hand_arm_planner", ["max_time"])["max_time"]
    assert got == 8.0 and isinstance(got, float)
    res = client.set_parameters("hand_arm_planner", {"max_time": 0})[0]  # converted, then the schema's check
    assert not res.successful and "max_time" in res.reason

    # plan_on_goal false: a goal does not plan; ~/plan does
    client.publish_goal(goal_msg(system.model.joint_names, system.scene.configuration("goal")))
    assert client.wait_for(lambda: "goal #1 received" in proc.output, WAIT)
    assert not client.results
    client.set_parameters("hand_arm_planner", {"seed": SEED})
    response = client.call(client.plan_client, WAIT)
    assert response.success, response.message


def test_invalid_startup_parameter_exits_with_reason(ros_node):
    proc, _ = ros_node(params={"velocity_scaling": 2.0}, client=False, expect_exit=True)
    code = proc.wait(WAIT)
    assert code == 2 and "velocity_scaling" in proc.output, proc.output
    proc, _ = ros_node(params={"scene": "/nonexistent/scene.yaml"}, client=False, expect_exit=True)
    code = proc.wait(WAIT)
    assert code == 2 and "scene file not found" in proc.output, proc.output


# --------------------------------------------------------------------------- conversions (no DDS)
def test_conversions(system):
    from hand_arm_planning.ros import conversions as conv
    from hand_arm_planning.ros.fake_controller import Segmented
    from hand_arm_planning.execution.trajectory import TimedTrajectory
    from hand_arm_planning.robot.transforms import pose_matrix

    m = system.model
    goal = system.scene.configuration("goal")
    order = np.arange(m.dof)[::-1]
    q = conv.joint_state_to_configuration(goal_msg(m.joint_names, goal, order), m, "goal")
    np.testing.assert_array_equal(q, goal)
    with pytest.raises(ValueError, match="positions"):
        msg = goal_msg(m.joint_names, goal)
        msg.position = []
        conv.joint_state_to_configuration(msg, m)
    with pytest.raises(ValueError, match=r"missing joint\(s\) \['joint_1'\]"):
        conv.joint_state_to_configuration(goal_msg(m.joint_names[1:], goal[1:]), m)
    bad = goal.copy()
    bad[7] = math.inf
    with pytest.raises(ValueError, match="sah_thumb_base=inf"):
        conv.joint_state_to_configuration(goal_msg(m.joint_names, bad), m)

    # times rounded to ns stay strictly increasing
    t = np.array([0.0, 1e-10, 2e-10, 1.0])
    traj = TimedTrajectory(list(m.joint_names), t, np.tile(goal, (4, 1)), np.zeros((4, m.dof)),
                           np.zeros((4, m.dof)), "test")
    msg = conv.trajectory_to_msg(traj)
    ns = [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec for p in msg.points]
    assert ns == [0, 1, 2, 10**9]

    T = pose_matrix(np.array([0.1, -0.2, 0.3]), np.array([0.3, -1.2, 2.9]))
    x, y, z, w = conv.quaternion_xyzw(T)
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    np.testing.assert_allclose(R, T[:3, :3], atol=1e-12)

    # the fake controller's interpolation passes through the points and ends exactly
    q0, q1 = np.zeros(3), np.array([1.0, -2.0, 0.5])
    seg = Segmented(np.array([0.5, 1.5]), np.stack([q0 + 0.1, q1]), np.zeros((2, 3)), q0, t0=10.0)
    np.testing.assert_allclose(seg.sample(10.5)[0], q0 + 0.1)
    p, _, done = seg.sample(12.0)
    assert done and np.array_equal(p, q1)


# --------------------------------------------------------------------------- example_client
def test_example_client_reports_a_service_that_never_answers(ros_node):
    """Issue 12.6: a service that does not answer in time gives one error line and exit 1
    (it raised AttributeError on the missing response)."""
    import subprocess
    import sys

    from std_srvs.srv import Trigger

    client = rh.Client(ros_node.namespace)
    release, calls, answered = threading.Event(), [], threading.Semaphore(0)

    def never_in_time(request, response):  # a stand-in server that answers too late
        calls.append(1)
        release.wait(30.0)
        response.success, response.message = True, "too late"
        answered.release()
        return response

    srv = client.node.create_service(Trigger, "hand_arm_planner/cancel", never_in_time)
    try:
        out = subprocess.run([sys.executable, "-m", "hand_arm_planning.ros.example_client", "--ns",
                              ros_node.namespace, "--cancel", "--timeout", "5"],  # 3 s: discovery missed it under load
                             capture_output=True, text=True, timeout=WAIT)
    finally:
        release.set()
        for _ in calls:  # let the late answers go out before the service is destroyed
            answered.acquire(timeout=10.0)
        client.node.destroy_service(srv)
        client.close()
    assert calls  # the request reached the stand-in server
    assert out.returncode == 1, out.stdout + out.stderr
    assert "Traceback" not in out.stderr and "AttributeError" not in out.stderr, out.stderr
    assert "no answer from hand_arm_planner/cancel after 2 attempts" in out.stderr, out.stderr
