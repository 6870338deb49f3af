# SPDX-License-Identifier: BSD-3-Clause
"""The parts of the planner node outside planner_node.py, in this process with real rclpy (an
rclpy Context of their own, no other process): parameters declared and checked from the one
schema (ros/node_parameters.py), the ~/result texts (ros/results.py), the live world
(ros/live_world.py) and signals / shutdown / guarded callbacks (ros/node_runtime.py). The
node itself, over DDS, is tested in test_ros_*.py."""
import os
import re
import signal
import threading
import time

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("diagnostic_msgs.msg")  # common_interfaces

import ros_helpers as rh  # noqa: E402  (test/ is on sys.path under pytest)

rh.isolate_dds()

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter as RosParameter  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from hand_arm_planning.method.parameters import NODE_PARAMETERS, PLANNER_PARAMETERS, PlannerConfig  # noqa: E402
from hand_arm_planning.ros import conversions as conv, results  # noqa: E402
from hand_arm_planning.ros.live_world import LiveWorld  # noqa: E402
from hand_arm_planning.ros.node_parameters import SCHEMA, NodeParameters, integers_as_doubles  # noqa: E402
from hand_arm_planning.ros.node_runtime import Inflight, Outbox, StartupError, guarded, run  # noqa: E402


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _node(context, overrides=(), checks=None):
    node = rclpy.create_node("params_" + rh.fresh_namespace()[6:], context=context,
                             parameter_overrides=list(overrides))
    params = NodeParameters(node, PlannerConfig.from_yaml(), checks)
    node.add_on_set_parameters_callback(params.on_set)
    return node, params


# --------------------------------------------------------------------------- node_parameters
def test_integers_for_floating_point_keys_become_doubles():
    """The pre-set callback: 5 for max_time is 5.0, [1, 2] for a list of floats is [1.0, 2.0];
    integers for integer keys, other types and unknown names pass unchanged."""
    T = RosParameter.Type
    given = [RosParameter("max_time", T.INTEGER, 5), RosParameter("rho_x", T.INTEGER_ARRAY, [1, 2]),
             RosParameter("k_neighbors", T.INTEGER, 7), RosParameter("constrained", T.DOUBLE, 1.0),
             RosParameter("max_time", T.STRING, "5"), RosParameter("no_such_key", T.INTEGER, 3)]
    out = integers_as_doubles(given)
    assert [(p.name, p.type_, p.value) for p in out[:2]] == [("max_time", T.DOUBLE, 5.0),
                                                             ("rho_x", T.DOUBLE_ARRAY, [1.0, 2.0])]
    assert all(isinstance(v, float) for v in out[1].value)
    assert out[2:] == given[2:]
    assert SCHEMA["max_time"].type == "float" and SCHEMA["rho_x"].type == "float_list"


def test_every_schema_parameter_is_declared_with_its_default_range_and_description(context):
    node, params = _node(context)
    try:
        declared = {name for name in node._parameters if name in SCHEMA}
        assert declared == {p.name for p in PLANNER_PARAMETERS + NODE_PARAMETERS}
        ros_type = {"bool": ParameterType.PARAMETER_BOOL, "int": ParameterType.PARAMETER_INTEGER,
                    "float": ParameterType.PARAMETER_DOUBLE, "str": ParameterType.PARAMETER_STRING,
                    "float_list": ParameterType.PARAMETER_DOUBLE_ARRAY}
        for p in PLANNER_PARAMETERS + NODE_PARAMETERS:
            d = node.describe_parameter(p.name)
            assert d.type == ros_type[p.type] and d.read_only == p.read_only, p.name
            assert d.description.startswith(p.description), p.name
            if p.default is None:  # target_point: declared, not set; the planner gets None
                assert params.planner_values()[p.name] is None
                continue
            value = node.get_parameter(p.name).value
            assert (list(value) == pytest.approx(list(p.default)) if p.type == "float_list"
                    else value == p.default and type(value) is type(p.default)), p.name
            ranges = d.integer_range if p.type == "int" else d.floating_point_range
            if p.type in ("int", "float") and p.low is not None and p.high is not None:
                assert (ranges[0].from_value, ranges[0].to_value) == (p.low, p.high), p.name
                assert p.range_text() in d.description, p.name
            else:
                assert not d.integer_range and not d.floating_point_range, p.name
        assert params.planner_config() == PlannerConfig.from_yaml()
    finally:
        node.destroy_node()


def test_start_up_values_are_declared_and_read_back(context):
    overrides = [RosParameter("k_neighbors", value=5), RosParameter("target_point", value=[1.0, 2.0, 3.0])]
    node, params = _node(context, overrides)
    try:
        cfg = params.planner_config()
        assert cfg.k_neighbors == 5 and cfg.target_point == (1.0, 2.0, 3.0)
        assert params.planner_values({"target_point": []})["target_point"] is None  # [] unsets it
    finally:
        node.destroy_node()


@pytest.mark.parametrize("name, value, text", [
    ("cloudsize", 0, "cloudsize"),  # outside the descriptor's integer range
    ("max_time", 0.0, r"planner parameter max_time must be in \(0, 3600\]"),  # the open bound: the schema
    ("rho_x", [0.05], "planner parameter rho_x must be 2 numbers"),
    ("target_point", [1.0, 2.0], "planner parameter target_point must be 3 numbers"),
    ("velocity_scaling", 0.0, r"node parameter velocity_scaling must be in \(0, 1\]"),
    ("planner", "rrt", "planner parameter planner must be prm or rrt_connect"),
    ("pmd_file", "config/missing.yaml", "pmd_file 'config/missing.yaml': no such file"),
    ("frame_id", "", "node parameter frame_id must not be empty"),
    ("urdf", "/tmp/x.urdf", "urdf"),  # read-only
])
def test_a_refused_set_names_the_parameter_and_changes_nothing(context, name, value, text):
    node, params = _node(context)
    try:
        before = params.planner_values()
        (res,) = node.set_parameters([RosParameter(name, value=value)])
        assert not res.successful and res.reason
        assert re.search(text, res.reason), res.reason
        assert params.planner_values() == before
        # the whole set is refused when one value is: a good change with it is not applied
        res = node.set_parameters_atomically([RosParameter("seed", value=7), RosParameter(name, value=value)])
        assert not res.successful and params.value("seed") == 0
    finally:
        node.destroy_node()


def test_a_valid_set_applies_and_the_nodes_own_checks_run(context):
    seen = []

    def scene_configuration(name):
        seen.append(name)
        if name != "start":
            raise ValueError(f"start_configuration {name!r}: no such configuration (start, goal)")

    node, params = _node(context, checks={"start_configuration": scene_configuration})
    try:
        assert all(r.successful for r in node.set_parameters([RosParameter("seed", value=2 ** 63 - 1),
                                                              RosParameter("max_time", value=2.5)]))
        cfg = params.planner_config()
        assert cfg.seed == 2 ** 63 - 1 and cfg.max_time == 2.5
        (res,) = node.set_parameters([RosParameter("start_configuration", value="nowhere")])
        assert not res.successful and "'nowhere': no such configuration" in res.reason
        assert node.set_parameters([RosParameter("start_configuration", value="start")])[0].successful
        assert seen == ["nowhere", "start"]
        with pytest.raises(ValueError, match="urdf is read-only"):
            params.check_changes({"urdf": "/tmp/x.urdf"})
        params.check_changes({"use_sim_time": True})  # a ROS built-in: not ours to check
    finally:
        node.destroy_node()


# --------------------------------------------------------------------------- results
def test_diagnostic_status_formats_values():
    s = results.diagnostic_status(False, "m", {"b": True, "f": 1 / 3, "l": [1.0, 2], "none": None, "i": 3},
                                  "hand_arm_planner/obstacles", "tx90_sah")
    assert s.level == DiagnosticStatus.ERROR and s.name == "hand_arm_planner/obstacles" and s.hardware_id == "tx90_sah"
    assert {kv.key: kv.value for kv in s.values} == {"b": "true", "f": "0.333333333", "l": "1,2", "i": "3"}
    assert results.diagnostic_status(True, "m", {}).level == DiagnosticStatus.OK


def test_internal_error_quotes_excerpts_only():
    exc = ValueError("x" * 100_000)
    text, log, values = results.internal_error("_on_goal", exc, "T" * 10_000)
    assert text.startswith("_on_goal: internal error: ValueError: xxx") and len(text) < 400
    assert len(log) < 4500 and " ... " in log
    assert values == {"failure_reason": "internal_error", "error": text}


def test_world_report_names_the_refused_markers():
    class Update:  # a live_world.WorldUpdate's fields
        counts, size = {"added": 1, "replaced": 0, "removed": 2}, 6
        errors = [f"marker {i}: bad" for i in range(conv.SHOWN + 2)]

    ok, text, values = results.world_report(Update)
    assert not ok and text.startswith(f"obstacles: {conv.SHOWN + 2} marker(s) refused (1 added, 0 replaced, "
                                      "2 removed; the world has 6 obstacles)")
    assert text.endswith("; and 2 more") and values["failure_reason"] == "obstacle_invalid"
    assert values["obstacles"] == 6 and values["field"] == "obstacles"
    Update.errors = []
    assert results.world_report(Update) == (True, "obstacles: 1 added, 0 replaced, 2 removed; the world has 6 "
                                            "obstacles", {"obstacles": 6, "added": 1, "replaced": 0, "removed": 2})


def test_plan_refusals():
    class Goal:
        seq, q, error = 3, None, "goal is invalid: in collision"

    assert results.not_plannable(None, "/ns/hand_arm_planner/grasp_goal").startswith(
        "no goal yet: publish a goal on /ns/hand_arm_planner/grasp_goal")
    assert results.not_plannable(Goal, "") == "the latest goal (#3) was rejected: goal is invalid: in collision"
    Goal.q = [0.0]
    assert results.not_plannable(Goal, "") == ""
    assert results.goal_rejected(4, "bad", "grasp_pose") == (
        "goal #4 rejected: bad", {"goal": 4, "failure_reason": "goal_invalid", "error": "bad", "field": "grasp_pose"})


# --------------------------------------------------------------------------- live_world
def _cube(mid, x, ns="test", frame="world", action=Marker.ADD):
    m = Marker(ns=ns, id=mid, type=Marker.CUBE, action=action)
    m.header.frame_id = frame
    m.pose.position.x, m.pose.position.y, m.pose.position.z = x, 0.6, 0.3
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 0.05
    return m


@pytest.fixture(scope="module")
def planner(system):
    from hand_arm_planning.method.planner import HandArmPlanner

    return HandArmPlanner(system, PlannerConfig())


def test_live_world_applies_markers_through_the_planner(planner, system):
    world = LiveWorld(planner)
    scene = [o.name for o in system.scene.obstacles]
    assert world.scene_names == scene
    up = world.apply(MarkerArray(markers=[_cube(0, 0.5), _cube(1, 0.4, frame="camera")]), "world")
    assert up.changed and up.counts == {"added": 1, "replaced": 0, "removed": 0}
    assert len(up.errors) == 1 and "camera" in up.errors[0]  # the bad marker named, the good one applied
    assert [o.name for o in planner.scene.obstacles] == scene + ["test/0"] and up.size == len(scene) + 1
    assert planner.system.checker is not system.checker  # a new world; the old one is unchanged
    assert [o.name for o in system.obstacles] == scene
    up = world.apply(MarkerArray(markers=[_cube(7, 0.5, action=Marker.DELETE)]), "world")
    assert not up.changed and not up.errors and up.size == len(scene) + 1  # an unknown marker: nothing
    up = world.apply(MarkerArray(markers=[_cube(0, 0.5, action=Marker.DELETE)]), "world")
    assert up.changed and up.counts["removed"] == 1 and [o.name for o in planner.scene.obstacles] == scene


def test_live_world_refuses_an_oversized_message_whole(planner, system):
    world = LiveWorld(planner)
    n = len(planner.scene.obstacles)
    up = world.apply(MarkerArray(markers=[_cube(i, 0.5) for i in range(conv.MAX_MARKERS + 1)]), "world")
    assert not up.changed and up.counts == {} and len(up.errors) == 1
    assert f"more than the limit of {conv.MAX_MARKERS}" in up.errors[0] and len(planner.scene.obstacles) == n


def test_live_world_and_a_place_at_the_same_moment_both_keep_their_change(system, monkeypatch):
    """A place applied to the planning scene (replace_obstacles, from the planning thread) while a
    MarkerArray is being applied waits for it and is not undone by it, and the markers act on
    the world as it is when they are applied."""
    import dataclasses

    from hand_arm_planning.method.planner import HandArmPlanner

    planner = HandArmPlanner(system, PlannerConfig())
    world = LiveWorld(planner)
    can = planner.scene.obstacles[-1]
    moved = dataclasses.replace(can, pose=can.pose.copy())
    moved.pose[0, 3] += 0.1
    applying, real = threading.Event(), conv.apply_markers

    def slow_apply(*args):
        applying.set()
        time.sleep(0.2)  # the place's write comes now
        return real(*args)
    monkeypatch.setattr(conv, "apply_markers", slow_apply)

    def place():
        applying.wait(5.0)
        planner.scene.replace_obstacles([moved])
    placer = threading.Thread(target=place)
    placer.start()
    up = world.apply(MarkerArray(markers=[_cube(0, 0.5), _cube(1, 0.5, action=99)]), "world")
    placer.join(5.0)
    assert up.changed and up.counts["added"] == 1
    assert len(up.errors) == 1 and "ns 'test', id 1" in up.errors[0]  # the bad marker named, skipped
    now = {o.name: o for o in planner.scene.obstacles}
    assert "test/0" in now and "test/1" not in now and now[can.name].pose[0, 3] == pytest.approx(can.pose[0, 3] + 0.1)
    monkeypatch.setattr(conv, "apply_markers", real)
    up = world.apply(MarkerArray(markers=[_cube(0, 0.5, action=Marker.DELETE)]), "world")
    assert up.changed and planner.scene.obstacles[-1] is moved  # applied to the world with the placed can


def test_live_world_keeps_the_world_when_it_cannot_be_built(system, monkeypatch):
    from hand_arm_planning.method.planner import HandArmPlanner
    from hand_arm_planning.robot.system import HandArmSystem

    planner = HandArmPlanner(system, PlannerConfig())
    world, before = LiveWorld(planner), planner.system

    def refuse(self, obstacles):
        raise RuntimeError("fcl says no")
    monkeypatch.setattr(HandArmSystem, "with_obstacles", refuse)
    up = world.apply(MarkerArray(markers=[_cube(0, 0.5)]), "world")
    assert not up.changed and up.size == len(before.obstacles) and planner.system is before
    assert up.errors == ["the new world could not be built: RuntimeError: fcl says no"]


# --------------------------------------------------------------------------- node_runtime
def test_inflight_waits_for_running_callbacks():
    inflight = Inflight()
    assert inflight.wait_idle(0.0)
    release = threading.Event()

    def callback():
        with inflight:
            release.wait(5.0)

    t = threading.Thread(target=callback)
    t.start()
    assert rh.wait_until(lambda: inflight.count == 1, 5.0)
    assert not inflight.wait_idle(0.1)
    release.set()
    assert inflight.wait_idle(5.0) and inflight.count == 0
    t.join(5.0)


def test_outbox_drops_messages_once_closed(context):
    node = rclpy.create_node("outbox_" + rh.fresh_namespace()[6:], context=context)
    got, errors = [], []
    sub_node = rclpy.create_node("outbox_sub_" + rh.fresh_namespace()[6:], context=context)
    topic = "/outbox_" + rh.fresh_namespace()[6:]
    sub_node.create_subscription(String, topic, got.append, 10)
    pub = node.create_publisher(String, topic, 10)
    outbox = Outbox(errors.append)
    try:
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(sub_node)
        assert rh.wait_until(lambda: pub.get_subscription_count() == 1, 10.0)
        assert outbox.publish(pub, String(data="one"))
        deadline = time.monotonic() + 10.0
        while not got and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert [m.data for m in got] == ["one"]
        outbox.close()
        assert not outbox.publish(pub, String(data="two"))
        executor.spin_once(timeout_sec=0.3)
        assert [m.data for m in got] == ["one"] and not errors
        broken = Outbox(errors.append)
        pub2 = node.create_publisher(String, topic, 10)
        node.destroy_publisher(pub2)  # publishing now raises: logged, not raised
        assert not broken.publish(pub2, String(data="three"))
        assert errors == ["cannot publish on a destroyed publisher: InvalidHandle: cannot use Destroyable because "
                          "destruction was requested"]
    finally:
        executor.shutdown()
        sub_node.destroy_node()
        node.destroy_node()


class _GuardedNode(Node):
    """A real node with two guarded callbacks (one a service's shape) and its results recorded."""

    def __init__(self, context):
        super().__init__("guarded_" + rh.fresh_namespace()[6:], context=context)
        self.inflight = Inflight()
        self.results = []

    def publish_result(self, ok, text, values, topic):
        self.results.append((ok, text, values, topic))

    @guarded(results.OBSTACLES)
    def on_message(self, msg):
        raise KeyError("k" * 10_000)

    @guarded()
    def on_service(self, request, response):
        return [][1]

    @guarded()
    async def on_awaited_service(self, request, response):  # as ~/plan: a coroutine the executor awaits
        self.awaiting = self.inflight.count
        await self.ready
        return [][1]


def test_guarded_callbacks_report_instead_of_raising(context):
    from std_srvs.srv import Trigger

    node = _GuardedNode(context)
    try:
        assert node.on_message(String()) is None
        ok, text, values, topic = node.results[-1]
        assert not ok and topic == "obstacles" and text.startswith("on_message: internal error: KeyError")
        assert len(text) < 400 and values["failure_reason"] == "internal_error"
        response = node.on_service(Trigger.Request(), Trigger.Response())
        assert not response.success and response.message.startswith("on_service: internal error: IndexError")
        assert node.results[-1][3] == "plan" and node.inflight.count == 0
        # a coroutine callback: still counted in flight while it awaits, and its error answered too
        from rclpy.task import Future

        node.ready = Future()
        coroutine = node.on_awaited_service(Trigger.Request(), Trigger.Response())
        coroutine.send(None)  # runs up to the await, as the executor's task does
        assert node.awaiting == 1 and node.inflight.count == 1
        node.ready.set_result(None)
        with pytest.raises(StopIteration) as answer:
            coroutine.send(None)
        response = answer.value.value
        assert not response.success and response.message.startswith("on_awaited_service: internal error: IndexError")
        assert node.inflight.count == 0
    finally:
        node.destroy_node()


class _RunNode(Node):
    """A node for run(): records shutdown/close and sends itself SIGINT once it is spinning."""

    calls = []

    def __init__(self):
        super().__init__("run_" + rh.fresh_namespace()[6:])
        self.create_timer(0.1, self._interrupt)
        self._sent = False

    def _interrupt(self):
        if not self._sent:
            self._sent = True
            os.kill(os.getpid(), signal.SIGINT)

    def shutdown(self):
        _RunNode.calls.append(("shutdown", rclpy.ok()))

    def close(self):
        _RunNode.calls.append(("close", rclpy.ok()))
        self.destroy_node()


def test_run_shuts_down_in_order_on_sigint_and_gives_exit_codes():
    previous = signal.getsignal(signal.SIGINT)
    assert run(_RunNode, "run_test") == 0
    assert _RunNode.calls == [("shutdown", True), ("close", True)]  # shutdown while the executor still ran
    assert signal.getsignal(signal.SIGINT) is previous and not rclpy.ok()

    def refused():
        raise StartupError("invalid parameter: node parameter velocity_scaling must be in (0, 1]")

    def broken():
        raise RuntimeError("a bug")

    assert run(refused, "run_test") == 2
    assert run(broken, "run_test") == 1
    assert signal.getsignal(signal.SIGINT) is previous


def test_a_node_waits_out_a_killed_predecessor_only(tmp_path, monkeypatch):
    """The live marker (node_runtime.wait_out_predecessor): a predecessor's marker whose process
    is gone (killed: no clean stop removed it) makes the node wait until the lease has run out;
    no marker, or one of a live process, waits nothing; a clean stop removes our own."""
    import subprocess
    import sys

    from hand_arm_planning.ros import node_runtime as rt

    monkeypatch.setattr(rt.tempfile, "gettempdir", lambda: str(tmp_path))
    name = "/test_ns/hand_arm_planner"
    marker = rt.live_marker(name, "7")
    monkeypatch.setenv("ROS_DOMAIN_ID", "7")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    for before, waits in ((None, False), (str(dead.pid), True), (str(os.getppid()), False)):
        if before is None:
            marker.unlink(missing_ok=True)
        else:
            marker.write_text(before + "\n")
        monkeypatch.setattr(rt, "_endpoints_after", [time.monotonic() + 0.3])
        slept = rt.wait_out_predecessor(name)
        assert (slept > 0.1) == waits, (before, slept)
        assert marker.read_text().split()[0] == str(os.getpid())  # ours now
    rt._remove_marker()
    assert not marker.exists()


BURST = """
import os, signal, sys, threading, time
import rclpy
from rclpy.node import Node
from hand_arm_planning.ros.node_runtime import run

class Burst(Node):
    def __init__(self):
        super().__init__("burst_" + str(os.getpid()))
        self.create_timer(0.1, self.fire)
        self.fired = False

    def fire(self):  # a thread of its own: Ctrl-C pressed again and again for a while
        if not self.fired:
            self.fired = True
            threading.Thread(target=self.press, daemon=True).start()

    @staticmethod
    def press():
        end = time.monotonic() + float(sys.argv[1])
        while time.monotonic() < end:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.0002)

    def shutdown(self):
        pass

    def close(self):
        self.destroy_node()

sys.exit(run(Burst, "burst"))
"""


def test_run_survives_a_burst_of_signals():
    """Signals that come one on top of another (Ctrl-C pressed again, a SIGTERM from a
    supervisor on top of it): the node still shuts down and exits 0, the later signals counted.
    The stop flag used to be a threading.Event set from the signal handler: a handler that
    interrupted another one inside Event.set waited for the lock that one held, and the node hung
    for good (seen once: a planner_node given SIGINT twice)."""
    import subprocess
    import sys

    for _ in range(5):
        out = subprocess.run([sys.executable, "-c", BURST, "1.5"], capture_output=True, text=True, timeout=60,
                             stdin=subprocess.DEVNULL)
        assert out.returncode == 0, out.stderr[-2000:]
        assert "more signal(s) while shutting down" in out.stderr and "Traceback" not in out.stderr, out.stderr[-2000:]
