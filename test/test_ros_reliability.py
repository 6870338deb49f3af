# SPDX-License-Identifier: BSD-3-Clause
"""The node under many callers, hostile input and signals, over real DDS (issue 13): the
installed `planner_node` as a process, test clients on their own rclpy Context.

Bounded and seeded: a fixed number of messages from a seeded generator, generous waits.
"""
import math
import random
import signal
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("diagnostic_msgs.msg")

import ros_helpers as rh  # noqa: E402

rh.isolate_dds()

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from hand_arm_planning.ros.conversions import MAX_JOINTS  # noqa: E402

SEED, WAIT = rh.SEED, rh.WAIT
values, goal_msg, check_trajectory = rh.values, rh.goal_msg, rh.check_trajectory
ready, expect_result, ros_node = rh.ready, rh.expect_result, rh.ros_node

# A plan that never succeeds (no edge is ever valid) and ends at max_time: its own time.
SLOW = {"seed": SEED, "max_joint_step": 0.001}


def concurrent_calls(client, n):
    """n ~/plan calls at once, each from its own service client (as n separate callers);
    returns [(client, future, sent_time)] and a function giving (answer time, response)."""
    # Each client's response queue must hold as many responses as there are concurrent
    # callers: with Fast DDS every client of a service receives every response and keeps the
    # last `depth` (default 10) before its executor picks out its own (docs/ros.md, "Many
    # callers"); with the default depth 20-26 of 50 answers were lost here although the node
    # sent all 50.
    qos = QoSProfile(depth=2 * n)
    clients = [client.node.create_client(Trigger, "hand_arm_planner/plan", qos_profile=qos) for _ in range(n)]
    for c in clients:
        assert c.wait_for_service(timeout_sec=WAIT)
    answered = {}
    lock = threading.Lock()

    def done(i):
        def cb(future):
            with lock:
                answered[i] = (time.monotonic(), future.result())
        return cb

    sent = []
    for i, c in enumerate(clients):
        f = c.call_async(Trigger.Request())
        sent.append(time.monotonic())
        f.add_done_callback(done(i))
    return clients, sent, answered, lock


def test_fifty_concurrent_plan_callers_are_all_answered(ros_node, system):
    max_time = 4.0
    proc, client = ros_node(params={**SLOW, "max_time": max_time})
    ready(proc, client)
    names, goal = system.model.joint_names, system.scene.configuration("goal")
    client.publish_goal(goal_msg(names, goal))  # plan 1 runs for max_time
    assert rh.wait_until(lambda: "plan 1: goal #1" in proc.output, WAIT), proc.output
    n = 50
    clients, sent, answered, lock = concurrent_calls(client, n)
    assert rh.wait_until(lambda: len(answered) == n, WAIT), \
        (f"{n - len(answered)} of {n} ~/plan calls never answered; the node logged "
         f"{proc.output.count('refused: busy')} busy, {proc.output.count('waiting for plan')} waiting")
    plan1 = client.wait_for(lambda: [s for s in client.results if s.message.startswith("plan 1 ")], WAIT)
    own = float(values(plan1[0])["total_time"])  # the plan's own time, as the planner measured it
    kinds = {"busy": 0, "timeout": 0}
    for i, (t_answer, r) in sorted(answered.items()):
        assert not r.success
        kind = "busy" if r.message.startswith("busy") else "timeout" if "timeout" in r.message else r.message
        assert kind in kinds, r.message
        kinds[kind] += 1
        # none waits longer than the plan's own time plus 1 s
        assert t_answer - sent[i] <= own + 1.0, (i, t_answer - sent[i], own, r.message)
    assert kinds["timeout"] == 4 and kinds["busy"] == n - 4, kinds  # docs/ros.md: at most 4 wait
    # afterwards, the node answers a fresh caller and plans (the same goal, now solvable)
    assert client.set_parameters("hand_arm_planner", {"max_joint_step": 0.2, "max_time": 30.0})[0].successful
    response = client.call(client.plan_client, WAIT)
    assert response.success, response.message
    for c in clients:
        client.node.destroy_client(c)


def test_every_call_is_answered_during_a_goal_storm(ros_node, system):
    """Issue 13's storm: goals at ~200/s (every other one a 1,000-name goal to refuse), a ~/plan
    call every 10 goals and a ~/cancel every 15: every call is answered."""
    proc, client = ros_node(params={**SLOW, "max_time": 5.0})
    ready(proc, client)
    names, goal = system.model.joint_names, system.scene.configuration("goal")
    big = JointState(name=[f"unknown_{i}" for i in range(MAX_JOINTS)], position=[0.0] * MAX_JOINTS)
    qos = QoSProfile(depth=200)  # the callers' response queues (see concurrent_calls)
    plan_cli = client.node.create_client(Trigger, "hand_arm_planner/plan", qos_profile=qos)
    cancel_cli = client.node.create_client(Trigger, "hand_arm_planner/cancel", qos_profile=qos)
    assert plan_cli.wait_for_service(timeout_sec=WAIT) and cancel_cli.wait_for_service(timeout_sec=WAIT)
    futures = []
    for i in range(400):
        client.publish_goal(big if i % 2 else goal_msg(names, goal))
        if i % 10 == 9:
            futures.append(("plan", plan_cli.call_async(Trigger.Request())))
        if i % 15 == 14:
            futures.append(("cancel", cancel_cli.call_async(Trigger.Request())))
        time.sleep(0.005)
    assert rh.wait_until(lambda: all(f.done() for _, f in futures), WAIT), \
        f"{sum(not f.done() for _, f in futures)} of {len(futures)} calls never answered"
    plans = [f.result() for k, f in futures if k == "plan"]
    cancels = [f.result() for k, f in futures if k == "cancel"]
    assert len(plans) == 40 and len(cancels) == 26
    assert all(r.message for r in plans + cancels)
    assert any(r.success and "cancelled plan(s)" in r.message for r in cancels), [r.message for r in cancels]
    assert proc.alive()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_mid_plan_answers_waiting_callers_and_exits_cleanly(ros_node, system, sig):
    proc, client = ros_node(params={**SLOW, "max_time": 120.0}, expect_exit=True)
    ready(proc, client)
    names, goal = system.model.joint_names, system.scene.configuration("goal")
    client.publish_goal(goal_msg(names, goal))
    assert rh.wait_until(lambda: "plan 1: goal #1" in proc.output, WAIT), proc.output
    n = 3
    clients, sent, answered, lock = concurrent_calls(client, n)
    assert rh.wait_until(lambda: proc.output.count("~/plan: waiting for plan 1") == n, WAIT), proc.output
    proc.proc.send_signal(sig)
    code = proc.wait(WAIT)
    assert code == 0, proc.output[-3000:]
    assert "Traceback" not in proc.output, proc.output[-5000:]
    assert "context is invalid" not in proc.output and "RCLError" not in proc.output, proc.output[-3000:]
    assert rh.wait_until(lambda: len(answered) == n, WAIT), f"{n - len(answered)} waiting caller(s) not answered"
    for _, r in answered.values():
        assert not r.success and "cancelled" in r.message and "shutting down" in r.message, r.message
    status = client.wait_for(lambda: [s for s in client.results if "plan 1" in s.message], WAIT)
    assert status and values(status[0])["failure_reason"] == "cancelled", [s.message for s in client.results]
    assert "shut down" in proc.output


# --------------------------------------------------------------------------- fuzzing
def _fuzz_goal(rng: random.Random, names, goal):
    """One malformed grasp goal (a seeded choice among the ways a goal can be wrong)."""
    kind = rng.randrange(10)
    q = [float(v) for v in goal]
    n = list(names)
    if kind == 0:  # lengths differ
        return JointState(name=n, position=q[: rng.randrange(len(q))]), "positions"
    if kind == 1:  # a duplicate
        j = rng.randrange(len(n))
        return JointState(name=n + [n[j]], position=q + [0.0]), "more than once"
    if kind == 2:  # unknown names
        extra = [f"bogus_{rng.randrange(10**6)}_{i}" for i in range(rng.randrange(1, 50))]
        return JointState(name=n + extra, position=q + [0.0] * len(extra)), "unknown joint"
    if kind == 3:  # missing joints
        k = rng.randrange(1, len(n))
        return JointState(name=n[k:], position=q[k:]), "missing joint"
    if kind == 4:  # NaN / inf / huge
        q[rng.randrange(len(q))] = rng.choice([math.nan, math.inf, -math.inf])
        return JointState(name=n, position=q), "non-finite"
    if kind == 5:  # out of limits
        q[rng.randrange(len(q))] = rng.choice([1e308, -1e308, 50.0])
        return JointState(name=n, position=q), "outside"
    if kind == 6:  # empty
        return JointState(), "no joint names"
    if kind == 7:  # too many entries
        k = MAX_JOINTS + 1 + rng.randrange(3000)
        return JointState(name=[f"x{i}" for i in range(k)], position=[0.0] * k), f"limit of {MAX_JOINTS}"
    if kind == 8:  # unicode / very long names
        bad = rng.choice(["gelenk_ü_☃", "x" * 5000, "joint_1 ", ""])
        return JointState(name=n[:-1] + [bad], position=q), "goal"
    q[1] += 0.2  # the arm into the table
    return JointState(name=n, position=q), "in collision"


def _fuzz_joint_state(rng: random.Random, names):
    """A malformed joint_states message (rejected by the conversion, never used as a start)."""
    kind = rng.randrange(4)
    n = list(names)
    if kind == 0:
        return JointState(name=n, position=[0.0] * rng.randrange(len(n)))
    if kind == 1:
        return JointState(name=n + n[:1], position=[0.0] * (len(n) + 1))
    if kind == 2:
        k = MAX_JOINTS + 1 + rng.randrange(2000)
        return JointState(name=[f"x{i}" for i in range(k)], position=[0.0] * k)
    return JointState()


def _fuzz_pose(rng: random.Random, T):
    """A malformed ~/grasp_pose: bad frame, zero / NaN quaternion, NaN / inf position."""
    from geometry_msgs.msg import PoseStamped

    from hand_arm_planning.ros.conversions import pose_msg

    msg = PoseStamped()
    msg.header.frame_id = "world"
    msg.pose = pose_msg(T)
    kind = rng.randrange(4)
    if kind == 0:
        msg.header.frame_id = rng.choice(["camera", "", "map", "x" * 300, "wörld"])
        return msg, "header.frame_id"
    if kind == 1:
        o = msg.pose.orientation
        o.x = o.y = o.z = o.w = 0.0
        return msg, "quaternion is zero"
    if kind == 2:
        msg.pose.orientation.z = rng.choice([math.nan, math.inf])
        return msg, "non-finite"
    setattr(msg.pose.position, rng.choice("xyz"), rng.choice([math.nan, -math.inf]))
    return msg, "non-finite"


def conv_pose(T):
    from hand_arm_planning.ros.conversions import pose_msg

    return pose_msg(T)


def _fuzz_markers(rng: random.Random):
    """A MarkerArray of malformed obstacles (each must be refused, naming the marker)."""
    from visualization_msgs.msg import Marker, MarkerArray

    out = []
    for i in range(rng.randrange(1, 6)):
        m = Marker()
        m.header.frame_id = "world"
        m.ns, m.id = rng.choice(["det", "perception", "ü", "n" * 40]), rng.randrange(-5, 10**6)
        m.type = rng.choice([Marker.CUBE, Marker.SPHERE, Marker.CYLINDER, Marker.MESH_RESOURCE])
        m.pose.orientation.w = 1.0
        m.pose.position.x, m.pose.position.y, m.pose.position.z = 2.0, -2.0, 0.5
        m.scale.x = m.scale.y = m.scale.z = 0.1
        kind = rng.randrange(6)
        if kind == 0:
            m.header.frame_id = rng.choice(["camera", "", "base_link"])
        elif kind == 1:
            setattr(m.scale, rng.choice("xyz"), rng.choice([0.0, -1.0, math.nan, math.inf]))
        elif kind == 2:
            m.type = rng.choice([Marker.ARROW, Marker.TEXT_VIEW_FACING, Marker.POINTS, 42])
        elif kind == 3:
            m.type = Marker.MESH_RESOURCE
            m.mesh_resource = rng.choice(["", "http://x/y.stl", "file:///nonexistent/m.stl", "package://nopkg/m.dae",
                                          "file://relative.obj"])
        elif kind == 4:
            m.pose.orientation.w = 0.0
        else:
            m.action = rng.choice([5, 7, 200])
        out.append(m)
    return MarkerArray(markers=out)


def test_dds_fuzz_then_a_valid_goal_plans_correctly(ros_node, system):
    proc, client = ros_node(params={"seed": SEED})
    ready(proc, client)
    names, goal = system.model.joint_names, system.scene.configuration("goal")
    start = system.scene.configuration("start")
    rng = random.Random(20261214)
    n_goals, n_states = 120, 200  # 10 kinds of bad goal, each about 12 times
    assert rh.wait_until(lambda: client.node.count_subscribers(f"{ros_node.namespace}/joint_states") >= 1, WAIT)
    for i in range(n_goals):
        msg, needle = _fuzz_goal(rng, names, goal)
        client.publish_goal(msg)
        status = expect_result(client, i, False)  # paced: one result per goal before the next
        assert needle in status.message, (needle, status.message[:300])
        assert len(status.message) < 2000, f"error message of {len(status.message)} characters"
        assert values(status)["failure_reason"] == "goal_invalid"
        if i % 2 == 0:
            client.js_pub.publish(_fuzz_joint_state(rng, names))
    for _ in range(n_states // 2):
        client.js_pub.publish(_fuzz_joint_state(rng, names))
        time.sleep(0.002)
    # pose goals and obstacles (the pipeline topics), each paced by its ERROR result
    from geometry_msgs.msg import PoseStamped
    from visualization_msgs.msg import MarkerArray

    qos = QoSProfile(depth=100)
    pose_pub = client.node.create_publisher(PoseStamped, "hand_arm_planner/grasp_pose", qos)
    obstacles_pub = client.node.create_publisher(MarkerArray, "hand_arm_planner/obstacles", qos)
    assert rh.wait_until(lambda: pose_pub.get_subscription_count() and obstacles_pub.get_subscription_count(), WAIT)
    T = system.palm_pose(goal)
    n = len(client.results)
    from geometry_msgs.msg import PoseArray

    poses_pub = client.node.create_publisher(PoseArray, "hand_arm_planner/grasp_poses", qos)
    preshape_pub = client.node.create_publisher(JointState, "hand_arm_planner/hand_preshape", qos)
    assert rh.wait_until(lambda: poses_pub.get_subscription_count() and preshape_pub.get_subscription_count(), WAIT)
    hand = [nm for nm in names if nm.startswith("sah_")]
    for i in range(140):
        if i % 4 == 1:
            msg, needle = _fuzz_pose(rng, T)
            pose_pub.publish(msg)
        elif i % 4 == 3 and i < 100:
            msg, needle = _fuzz_markers(rng), "refused"
            obstacles_pub.publish(msg)
        elif i % 4 == 3:  # candidates: one bad pose among good ones, or too many
            good, (bad, needle) = conv_pose(T), _fuzz_pose(rng, T)
            arr = PoseArray(poses=[good] * rng.randrange(3) + [bad.pose])
            arr.header.frame_id = bad.header.frame_id
            if rng.random() < 0.3:
                arr.header.frame_id, arr.poses, needle = "world", [good] * 101, "limit of 100"
            poses_pub.publish(arr)
        else:  # preshapes: wrong joints, NaN, out of limits (a bad one leaves the preshape as it was)
            kind = rng.randrange(3)
            pos = [0.1] * len(hand)
            if kind == 0:
                msg, needle = JointState(name=hand[:-1] + ["sah_pinky"], position=pos), "unknown hand joint"
            elif kind == 1:
                pos[rng.randrange(len(pos))] = math.nan
                msg, needle = JointState(name=hand, position=pos), "non-finite"
            else:
                pos[rng.randrange(len(pos))] = 9.0
                msg, needle = JointState(name=hand, position=pos), "outside their limits"
            preshape_pub.publish(msg)
        status = expect_result(client, n, False)
        n += 1
        assert needle in status.message, (needle, status.message[:300])
        assert len(status.message) < 3000, f"error message of {len(status.message)} characters"
    n_goals = n
    assert proc.alive()
    world = [s for s in client.results if s.name.endswith("/obstacles")]
    assert world and all(f"the world has {len(system.scene.obstacles)} obstacles" in s.message for s in world)
    # the valid goal: planned from the scene's start (no bad joint state was used), correctly
    client.publish_goal(goal_msg(names, goal))
    status = client.wait_for(lambda: [s for s in client.results[n_goals:] if s.level == DiagnosticStatus.OK],
                             WAIT)
    assert status, [s.message for s in client.results[n_goals:]]
    assert values(status[0])["start_source"].startswith("scene configuration 'start'")
    traj = client.wait_for(lambda: client.trajectories, WAIT)[-1]
    check_trajectory(system, traj, status[0], start, goal)
    assert np.isfinite([p.positions for p in traj.points]).all()


# --------------------------------------------------------------------------- stale plans
def test_a_plan_gone_stale_while_timed_is_answered_preempted_after_an_error(ros_node, system):
    """A new goal while the finished plan is being timed: its trajectory is dropped and the
    plan is answered `preempted`, although the same place in the node logged an ERROR before
    (rclpy ties a logging call site to one severity: the warning used to raise there and the
    plan was answered internal_error). Goals are sent at a sweep of delays after the one
    before until one lands while its plan is timed."""
    proc, client = ros_node(params={**SLOW, "max_time": 0.5})
    ready(proc, client)

    def plan_result(k):
        found = client.wait_for(lambda: [s for s in client.results if s.message.startswith(f"plan {k} ")], WAIT)
        assert found, f"no result for plan {k}: {[s.message for s in client.results]}"
        return found[0]

    names, goal = system.model.joint_names, system.scene.configuration("goal")
    client.publish_goal(goal_msg(names, goal))  # no edge is valid: fails at max_time, an ERROR
    assert values(plan_result(1))["failure_reason"] == "timeout"
    assert client.set_parameters("hand_arm_planner", {"max_joint_step": 0.2, "max_time": 30.0})[0].successful
    # Two goals that differ by 1 mrad of the wrist, so each is a new request.
    other = goal.copy()
    other[names.index("joint_6")] += 1e-3
    goals = [goal_msg(names, goal), goal_msg(names, other)]
    client.publish_goal(goals[1])  # an undisturbed plan: how long a plan and its timing take
    t0 = time.monotonic()
    status = plan_result(2)
    whole = time.monotonic() - t0
    assert status.level == DiagnosticStatus.OK, status.message
    planning = float(values(status)["total_time"])
    rng = random.Random(SEED)
    stale, outcomes, k = None, [], 3
    for attempt in range(40):
        client.publish_goal(goals[attempt % 2])
        # past its planning, within its timing (DDS latency and load move both: swept)
        time.sleep(rng.uniform(0.5 * planning, whole))
        client.publish_goal(goals[(attempt + 1) % 2])
        t0 = time.monotonic()
        first, second = plan_result(k), plan_result(k + 1)
        k += 2
        assert second.level == DiagnosticStatus.OK, second.message
        # The next sweep from the latest plan: plans to goals planned to before get faster (the
        # kept roadmap), so the first plan's figures would put every goal after its timing.
        if "while timing the trajectory" not in first.message:
            planning, whole = float(values(second)["total_time"]), max(time.monotonic() - t0, 1e-3)
        outcomes.append(values(first)["failure_reason"] if first.level == DiagnosticStatus.ERROR else "ok")
        assert outcomes[-1] in ("ok", "preempted"), first.message  # ok: the second goal came after it
        if "while timing the trajectory" in first.message:
            stale = first
            break
    assert stale is not None, f"no goal landed while its plan was timed: {outcomes}"
    assert "preempted by plan" in stale.message
    assert "Logger severity" not in proc.output
    assert not rh.log_faults(proc), rh.log_faults(proc)
