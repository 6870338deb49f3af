# SPDX-License-Identifier: BSD-3-Clause
"""Restarts of planner_node over real DDS (issue 31): a client made before the restart (the
same rclpy node and service client) is answered by the restarted node, after a kill -9 and
after a clean SIGINT stop, in every cycle (docs/ros.md, "Restarts").

The client does what docs/ros.md asks of a client: wait_for_service, then call. Before the
fix, after a kill -9 wait_for_service was true at once (Fast DDS kept the dead node's endpoints
matched for its 20 s lease) and the request went to the dead node only: no answer, ever."""
import time

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("std_srvs.srv")

import ros_helpers as rh  # noqa: E402

rh.isolate_dds()

CYCLES = 3
ANSWER_WITHIN = 5.0  # s from the node being ready again (a functional bound: before the fix, never)


def _stop(proc, how):
    if how == "kill":
        proc.proc.kill()
        proc.wait(10.0)
    else:
        assert proc.interrupt() == 0, f"exit code after SIGINT:\n{proc.output[-3000:]}"


def _ready_again(proc, client):
    """The restarted node printed ready:, and the old client sees ~/plan and its goal publisher
    is matched (what a client checks before calling); the monotonic time it was."""
    assert rh.wait_until(lambda: "ready:" in proc.output or not proc.alive(), rh.WAIT), proc.output
    assert proc.alive(), f"the restarted node died:\n{proc.output[-3000:]}"
    assert client.plan_client.wait_for_service(timeout_sec=rh.WAIT), "~/plan not seen again"
    assert rh.wait_until(lambda: client.goal_pub.get_subscription_count() >= 1, rh.WAIT)
    return time.monotonic()


@pytest.mark.parametrize("how", ["kill", "sigint"])
def test_client_from_before_the_restart_is_answered(system, how):
    from std_srvs.srv import Trigger

    ns = rh.fresh_namespace()
    goal = system.scene.configuration("goal")
    names = system.model.joint_names
    procs, client = [], None
    try:
        procs.append(rh.NodeProcess("planner_node", ns))
        client = rh.Client(ns)
        rh.ready(procs[-1], client)
        assert client.call(client.plan_client, rh.WAIT).message.startswith("no goal yet")
        answers = []
        for cycle in range(CYCLES):
            _stop(procs[-1], how)
            procs.append(rh.NodeProcess("planner_node", ns))  # same namespace, same node name
            t_ready = _ready_again(procs[-1], client)
            # The goal, and its own plan's result (plan_on_goal): a topic and a service are not
            # ordered, so ~/plan called at once could reach the node before the goal.
            seen = len(client.results)
            client.publish_goal(rh.goal_msg(names, goal))
            assert client.wait_for(lambda: len(client.results) > seen, rh.WAIT), procs[-1].output[-3000:]
            future = client.plan_client.call_async(Trigger.Request())
            answered = client.wait_for(future.done, ANSWER_WITHIN)
            answers.append(round(time.monotonic() - t_ready, 2))
            if not answered:
                client.plan_client.remove_pending_request(future)
            assert answered, (f"cycle {cycle} ({how}): no answer to ~/plan within {ANSWER_WITHIN:g} s of "
                              f"the node being ready again; node output:\n{procs[-1].output[-3000:]}")
            response = future.result()
            assert response.success, f"cycle {cycle} ({how}): {response.message}"
        print(f"{how}: answered {answers} s after the node was ready again")
        assert procs[-1].interrupt() == 0, procs[-1].output[-3000:]
    finally:
        if client is not None:
            client.close()
        for p in procs:
            if p.alive():
                p.interrupt(10.0)  # kills it when it does not stop in time
            if p.alive():
                p.proc.kill()
            p.proc.wait(10.0)
