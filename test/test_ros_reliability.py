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
    kinds = {"busy": 0, "timeout": 0}
    for i, (t_answer, r) in sorted(answered.items()):
        assert not r.success
        kind = "busy" if r.message.startswith("busy") else "timeout" if "timeout" in r.message else r.message
        assert kind in kinds, r.message
        kinds[kind] += 1
        # none waits longer than the plan's own time plus 1 s
        assert t_answer - sent[i] <= max_time + 1.0, (i, t_answer - sent[i], r.message)
    assert kinds["timeout"] == 4 and kinds["busy"] == n - 4, kinds  # docs/ros.md: at most 4 wait
    # afterwards, the node answers a fresh caller and plans (the same goal, now solvable)
    assert client.set_parameters("hand_arm_planner", {"max_joint_step": 0.2, "max_time": 30.0})[0].successful
    response = client.call(client.plan_client, WAIT)
    assert response.success, response.message
    for c in clients:
        client.node.destroy_client(c)


def test_cancel_is_answered_during_a_goal_flood(ros_node, system):
    proc, client = ros_node(params={**SLOW, "max_time": 60.0})
    ready(proc, client)
    names, goal = system.model.joint_names, system.scene.configuration("goal")
    big = JointState(name=[f"unknown_{i}" for i in range(MAX_JOINTS)], position=[0.0] * MAX_JOINTS)
    answers = []
    stop = threading.Event()

    def flood():
        i = 0
        while not stop.is_set() and i < 400:
            client.publish_goal(big if i % 2 else goal_msg(names, goal))
            i += 1
            time.sleep(0.005)

    t = threading.Thread(target=flood)
    t.start()
    try:
        for _ in range(5):
            answers.append(client.call(client.cancel_client, WAIT))
            time.sleep(0.2)
    finally:
        stop.set()
        t.join(WAIT)
    assert len(answers) == 5 and all(isinstance(a.success, bool) and a.message for a in answers)
    assert any(a.success and "cancelled plan(s)" in a.message for a in answers), [a.message for a in answers]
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


def test_dds_fuzz_then_a_valid_goal_plans_correctly(ros_node, system):
    proc, client = ros_node(params={"seed": SEED})
    ready(proc, client)
    names, goal = system.model.joint_names, system.scene.configuration("goal")
    start = system.scene.configuration("start")
    rng = random.Random(20261214)
    n_goals, n_states = 200, 200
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
    assert proc.alive()
    # the valid goal: planned from the scene's start (no bad joint state was used), correctly
    client.publish_goal(goal_msg(names, goal))
    status = client.wait_for(lambda: [s for s in client.results[n_goals:] if s.level == DiagnosticStatus.OK],
                             WAIT)
    assert status, [s.message for s in client.results[n_goals:]]
    assert values(status[0])["start_source"].startswith("scene configuration 'start'")
    traj = client.wait_for(lambda: client.trajectories, WAIT)[-1]
    check_trajectory(system, traj, status[0], start, goal)
    assert np.isfinite([p.positions for p in traj.points]).all()
