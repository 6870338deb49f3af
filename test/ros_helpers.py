# SPDX-License-Identifier: BSD-3-Clause
"""Helpers for the DDS tests: isolation, finding the installed executables, running them as
processes, and an rclpy client with its own Context and executor thread."""
from __future__ import annotations

import atexit
import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

PACKAGE = "hand_arm_planning"


DOMAIN_IDS = range(1, 102)  # the ROS_DOMAIN_IDs the tests use (0 is everyone's default)
_domain_id = None  # this process's, once isolate_dds has set it


def random_domain_id() -> int:
    return random.SystemRandom().choice(DOMAIN_IDS)


def worker_domain_id(base: int, worker_index: int) -> int:
    """The domain of xdist worker `worker_index` in a run whose base domain is `base`: distinct
    for the run's workers (up to 101 of them)."""
    return DOMAIN_IDS[(DOMAIN_IDS.index(base) + worker_index) % len(DOMAIN_IDS)]


def isolate_dds(domain_id: int | None = None):
    """Localhost-only discovery on `domain_id` for this process and the processes it starts;
    call before any rclpy.init. conftest.py calls it with the worker's own domain before the
    test modules are imported; a call without a domain (the DDS modules' at import) keeps that
    one, or draws a random one outside such a run."""
    global _domain_id
    if domain_id is not None:
        _domain_id = int(domain_id)
    elif _domain_id is None:
        _domain_id = random_domain_id()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(_domain_id)


def fresh_namespace() -> str:
    return "/test_" + uuid.uuid4().hex[:8]


def find_executable(name: str) -> Path:
    """What `ros2 run hand_arm_planning NAME` runs: $HAND_ARM_PLANNING_NODE_DIR/NAME if that is
    set, else NAME on PATH, else next to this Python, else <prefix>/lib/hand_arm_planning/NAME
    for each AMENT_PREFIX_PATH entry."""
    env = os.environ.get("HAND_ARM_PLANNING_NODE_DIR")
    if env:
        p = Path(env) / name
        if not p.is_file():
            raise FileNotFoundError(f"HAND_ARM_PLANNING_NODE_DIR={env} has no {name}")
        return p
    which = shutil.which(name)
    if which:
        return Path(which)
    p = Path(sys.executable).parent / name
    if p.is_file():
        return p
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        p = Path(prefix) / "lib" / PACKAGE / name
        if p.is_file():
            return p
    raise FileNotFoundError(f"cannot find the {name} executable (install the package: "
                            f"pip install -e . or colcon build; or set HAND_ARM_PLANNING_NODE_DIR)")


def die_with_parent():
    """In a child before exec (Linux): SIGKILL it when the process that started it dies, even
    by SIGKILL (a test worker killed never runs its teardown); SIGINT's default restored (a
    shell's background job hands its children SIGINT ignored). Call only from the main thread:
    the death signal follows the thread that started the child."""
    import ctypes

    signal.signal(signal.SIGINT, signal.SIG_DFL)
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the teardown and atexit below still reap it
        pass


_started: list = []  # every NodeProcess's Popen: killed at exit if a teardown never ran


@atexit.register
def _kill_leftovers():
    for proc in _started:
        if proc.poll() is None:
            proc.kill()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                pass


class NodeProcess:
    """An installed executable run as a process in `namespace`, its output collected."""

    def __init__(self, name: str, namespace: str, params: dict | None = None, extra_args=()):
        args = [str(find_executable(name)), "--ros-args", "-r", f"__ns:={namespace}"]
        for k, v in (params or {}).items():
            args += ["-p", f"{k}:={_param_text(v)}"]
        args += list(extra_args)
        self.args = args
        self.lines: list[str] = []
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     stdin=subprocess.DEVNULL, env=dict(os.environ, PYTHONUNBUFFERED="1"),
                                     preexec_fn=die_with_parent)
        _started.append(self.proc)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait(self, timeout=60.0) -> int:
        code = self.proc.wait(timeout)
        self._reader.join(5.0)
        return code

    def interrupt(self, timeout=30.0) -> int:
        """Ctrl-C; the exit code (the process is killed if it does not stop in `timeout`)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.wait(10.0)
            return -9


def _param_text(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_param_text(x) for x in v) + "]"
    return str(v)


def wait_until(predicate, timeout=30.0, interval=0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return bool(predicate())


class Client:
    """A test node in `namespace` on its own Context, spun by a SingleThreadedExecutor thread
    (rclpy's MultiThreadedExecutor polled hot under the suite's message rates: 30 s of CPU in
    the DDS fuzz alone)."""

    def __init__(self, namespace: str, node_name: str = "hand_arm_planner"):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
        from diagnostic_msgs.msg import DiagnosticStatus
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from std_srvs.srv import Trigger
        from trajectory_msgs.msg import JointTrajectory
        from visualization_msgs.msg import MarkerArray

        self.rclpy = rclpy
        self.ns, self.target = namespace, node_name
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("test_client_" + uuid.uuid4().hex[:6], namespace=namespace,
                                      context=self.context)
        self.latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                                  durability=DurabilityPolicy.TRANSIENT_LOCAL)
        reliable = QoSProfile(depth=200, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        self._cv = threading.Condition()
        self.results, self.trajectories, self.markers, self.descriptions, self.joint_states = [], [], [], [], []
        n = self.node
        t = node_name
        n.create_subscription(DiagnosticStatus, f"{t}/result", lambda m: self._add(self.results, m), reliable)
        n.create_subscription(JointTrajectory, f"{t}/trajectory", lambda m: self._add(self.trajectories, m),
                              self.latched)
        n.create_subscription(MarkerArray, f"{t}/markers", lambda m: self._add(self.markers, m), self.latched)
        n.create_subscription(String, "robot_description", lambda m: self._add(self.descriptions, m), self.latched)
        n.create_subscription(JointState, "joint_states", lambda m: self._add(self.joint_states, m, keep=5), 10)
        self.goal_pub = n.create_publisher(JointState, f"{t}/grasp_goal", reliable)
        self.js_pub = n.create_publisher(JointState, "joint_states", 10)
        self.plan_client = n.create_client(Trigger, f"{t}/plan")
        self.cancel_client = n.create_client(Trigger, f"{t}/cancel")
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - shutdown of the context ends the spin
            pass

    def _add(self, store, msg, keep=None):
        with self._cv:
            store.append(msg)
            if keep and len(store) > keep:
                del store[:-keep]
            self._cv.notify_all()

    def wait_for(self, predicate, timeout=60.0):
        """Wait (under the lock) until predicate() is truthy; returns its value or None."""
        deadline = time.monotonic() + timeout
        with self._cv:
            while True:
                v = predicate()
                if v:
                    return v
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cv.wait(min(left, 0.1))

    def wait_ready(self, timeout=90.0) -> bool:
        """The node's services are up and our goal publisher / result subscriber are matched."""
        if not self.plan_client.wait_for_service(timeout_sec=timeout):
            return False
        if not self.cancel_client.wait_for_service(timeout_sec=timeout):
            return False
        return wait_until(lambda: self.goal_pub.get_subscription_count() >= 1
                          and self.node.count_publishers(f"{self.ns}/{self.target}/result") >= 1, timeout)

    def next_result(self, after: int, timeout=60.0):
        """The first result with index >= after (results are kept in arrival order)."""
        got = self.wait_for(lambda: len(self.results) > after, timeout)
        return self.results[after] if got else None

    def call(self, client, timeout=120.0):
        from std_srvs.srv import Trigger

        future = client.call_async(Trigger.Request())
        done = threading.Event()
        future.add_done_callback(lambda f: done.set())
        if not done.wait(timeout):
            raise TimeoutError(f"no answer from {client.srv_name} within {timeout} s")
        return future.result()

    def call_async(self, client):
        from std_srvs.srv import Trigger

        return client.call_async(Trigger.Request())

    def publish_goal(self, msg):
        self.goal_pub.publish(msg)

    def set_parameters(self, node_name: str, values: dict, timeout=30.0):
        """SetParameters on /<ns>/<node_name>; the list of SetParametersResult."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        cli = self.node.create_client(SetParameters, f"{node_name}/set_parameters")
        try:
            assert cli.wait_for_service(timeout_sec=timeout)
            req = SetParameters.Request()
            req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
            return self._wait_future(cli.call_async(req), timeout).results
        finally:
            self.node.destroy_client(cli)

    def get_parameters(self, node_name: str, names, timeout=30.0) -> dict:
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        cli = self.node.create_client(GetParameters, f"{node_name}/get_parameters")
        try:
            assert cli.wait_for_service(timeout_sec=timeout)
            req = GetParameters.Request(names=list(names))
            res = self._wait_future(cli.call_async(req), timeout)
            return {n: parameter_value_to_python(v) for n, v in zip(names, res.values)}
        finally:
            self.node.destroy_client(cli)

    def describe_parameters(self, node_name: str, names, timeout=30.0) -> dict:
        from rcl_interfaces.srv import DescribeParameters

        cli = self.node.create_client(DescribeParameters, f"{node_name}/describe_parameters")
        try:
            assert cli.wait_for_service(timeout_sec=timeout)
            res = self._wait_future(cli.call_async(DescribeParameters.Request(names=list(names))), timeout)
            return {d.name: d for d in res.descriptors}
        finally:
            self.node.destroy_client(cli)

    def _wait_future(self, future, timeout):
        done = threading.Event()
        future.add_done_callback(lambda f: done.set())
        if not done.wait(timeout):
            raise TimeoutError("service call timed out")
        return future.result()

    def subscribe_latched_trajectory(self):
        """A late subscriber to ~/trajectory: a list that receives what the node latched."""
        from trajectory_msgs.msg import JointTrajectory

        store = []
        self.node.create_subscription(JointTrajectory, f"{self.target}/trajectory",
                                      lambda m: self._add(store, m), self.latched)
        return store

    def close(self):
        try:
            self.executor.shutdown(timeout_sec=5.0)
        except Exception:  # noqa: BLE001
            pass
        self._thread.join(5.0)
        try:
            self.node.destroy_node()
        finally:
            self.rclpy.try_shutdown(context=self.context)


# --------------------------------------------------------------------------- shared by the DDS tests
SEED = 0  # solves the two-can task (start -> goal and goal -> start) in < 1 s here
WAIT = 90.0  # generous: node start-up, discovery, plans on a loaded 2-core machine


def values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def goal_msg(names, q, order=None):
    from sensor_msgs.msg import JointState

    msg = JointState()
    idx = list(range(len(names))) if order is None else list(order)
    msg.name = [names[i] for i in idx]
    msg.position = [float(q[i]) for i in idx]
    return msg


def traj_arrays(msg):
    t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in msg.points])
    q = np.array([p.positions for p in msg.points])
    v = np.array([p.velocities for p in msg.points])
    return t, q, v


def traj_accelerations(msg):
    return np.array([p.accelerations for p in msg.points])


def check_trajectory(system, msg, status, start, goal):
    """The spec's checks on a received JointTrajectory; returns the arrays."""
    from hand_arm_planning.method.constraint import PalmConstraint

    m = system.model
    assert list(msg.joint_names) == list(m.joint_names)
    t, q, v = traj_arrays(msg)
    assert len(t) >= 2
    assert t[0] == 0.0 and np.all(np.diff(t) > 0), "time_from_start must increase strictly"
    np.testing.assert_allclose(q[0], start, atol=1e-12)
    np.testing.assert_allclose(q[-1], goal, atol=1e-12)
    assert np.all(np.abs(v) <= m.velocity_limits * (1 + 1e-6)), "velocity limits exceeded"
    assert np.all(m.within_limits(q))
    valid = system.checker.valid(q)
    assert valid.all(), f"{(~valid).sum()} points in collision, first: {system.checker.describe(q[~valid][0])}"
    # P_W of the two-can scene: 0.14 m along the goal's line of sight
    sight_goal = system.sight_pose(goal)
    target = sight_goal[:3, 3] + 0.14 * sight_goal[:3, 0]
    kv = values(status)
    np.testing.assert_allclose([float(x) for x in kv["target_point"].split(",")], target, atol=1e-5)
    wp_times = [float(x) for x in kv["waypoint_times"].split(",")]
    assert wp_times[0] == 0.0 and wp_times[-1] == pytest.approx(t[-1], abs=1e-6)
    after_first_edge = t >= wp_times[1] - 1e-9
    err = PalmConstraint(target, np.eye(4), np.eye(4)).pointing_error(system.sight_pose(q[after_first_edge]))
    assert err.max() <= 1e-4, f"pointing error {err.max():.3g} rad after the start's edge"
    return t, q, v


@pytest.fixture
def ros_node(request):
    """Factory: start installed executables in this test's namespace; Ctrl-C them at the end
    and check they exit with code 0."""
    ns = fresh_namespace()
    procs, clients = [], []

    def start(name="planner_node", params=None, extra_args=(), client=True, expect_exit=False):
        p = NodeProcess(name, ns, params, extra_args)
        p.expect_exit = expect_exit
        procs.append(p)
        if not client:
            return p, None
        c = Client(ns)
        clients.append(c)
        return p, c

    start.namespace = ns
    try:
        yield start
    finally:
        # Whatever happened: every client closed, every process stopped and reaped.
        for c in clients:
            try:
                c.close()
            except Exception:  # noqa: BLE001 - the processes below must be reaped regardless
                pass
        failures = []
        for p in procs:
            if p.expect_exit:
                p.interrupt()
                continue
            if not p.alive():
                failures.append(f"{p.args[0]} died during the test:\n{p.output[-3000:]}")
                continue
            code = p.interrupt()
            if code != 0:
                failures.append(f"{p.args[0]} exited with {code} after Ctrl-C:\n{p.output[-3000:]}")
        for p in procs:
            failures += log_faults(p)
    assert not failures, "\n".join(failures)


LOG_FAULTS = ("Traceback (most recent call last)", "internal_error")


def log_faults(proc) -> list:
    """A line per fault in a node process's log: a traceback or an internal_error (a node
    must answer every input with its own error, never by an unexpected exception)."""
    lines = proc.lines
    return [f"{proc.args[0]} logged {needle!r}:\n" + "\n".join(lines[max(0, i - 5):i + 20])
            for needle in LOG_FAULTS for i in [next((k for k, ln in enumerate(lines) if needle in ln), None)]
            if i is not None]


def ready(proc, client):
    assert client.wait_ready(WAIT), f"node not ready; its output:\n{proc.output}"
    assert wait_until(lambda: "ready:" in proc.output, WAIT), proc.output


def expect_result(client, index, ok, *needles):
    from diagnostic_msgs.msg import DiagnosticStatus

    status = client.next_result(index, WAIT)
    assert status is not None, f"no result #{index}"
    level = DiagnosticStatus.OK if ok else DiagnosticStatus.ERROR
    assert status.level == level, f"expected {'OK' if ok else 'ERROR'}, got: {status.message}"
    for n in needles:
        assert n in status.message, f"{n!r} not in {status.message!r}"
    return status
