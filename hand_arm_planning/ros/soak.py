# SPDX-License-Identifier: BSD-3-Clause
"""Soak test of the planner node: N plans with hostile input between them, printing the node's
resident memory, thread and file-descriptor counts as it goes.

    planner_soak --plans 200                 # starts the installed planner_node itself
    planner_soak --plans 50 --ns /robot1 --pid 12345   # a node already running (Linux /proc)
    planner_soak --plans 1000 --mix --large-every 50   # picks, world changes, pipeline input

Between two plans it publishes, each paced until the node has answered it: a goal of 60,000
names (over the per-message limit), a goal of 1,000 unknown names, a goal with NaN, one with
duplicate names, one in collision, and malformed joint_states (which the node must ignore;
the start stays the scene's). Then the valid goal (the scene's `goal`), whose plan must
succeed. Exit code 0 when every plan succeeded and every hostile goal got its ERROR.
With `--joint-states-hz HZ` valid joint_states (the scene's start) arrive at HZ the whole time, as
from a robot's driver. The figures: resident memory, threads and file descriptors of the node, its
CPU share since the previous row (100 % = one core) and the median time from publishing the valid
goal to its result. Discovery is kept on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)
when the node is started here, on a random ROS_DOMAIN_ID unless one is set.

`--mix` (issue 31) makes each round a mix: every other plan a pick (approach 6 cm, close, lift
8 cm: the parameters approach_distance, close and lift_distance, set on the node), the others
reaches; a world change on ~/obstacles (a box far from the robot added, moved, or deleted, in
turn) whose OK it waits for; and hostile pipeline input, each answered by its ERROR: a malformed
~/grasp_pose and a refused ~/obstacles marker. `--large-every N` adds, every N rounds, a
message of 10 MB (a mesh_resource on ~/obstacles) and a mesh file claiming 0xffffffff triangles.
The node's RSS is read every round: the summary gives it at the start, after the first
`--warmup` rounds, its maximum (and the round) and at the end.
"""
from __future__ import annotations

import argparse
import math
import os
import random
import shutil
import statistics
import subprocess
import sys
import threading
import time
import uuid
import tempfile
from pathlib import Path

import numpy as np

from hand_arm_planning.execution.memory import rss_mb
from hand_arm_planning.resources import DEFAULT_SCENE, DEFAULT_URDF, data_path
from hand_arm_planning.robot.model import RobotModel
from hand_arm_planning.robot.scene import load_scene


def proc_stats(pid: int) -> dict:
    """RSS (MB), threads, open fds and CPU time (s, user + system) of a process, from /proc."""
    status = Path(f"/proc/{pid}/status").read_text().splitlines()
    fields = dict(line.split(":", 1) for line in status if ":" in line)
    stat = Path(f"/proc/{pid}/stat").read_text()
    ticks = stat[stat.rindex(")") + 2:].split()  # after the command name, which may hold spaces
    return {"rss_mb": int(fields["VmRSS"].split()[0]) / 1024.0, "threads": int(fields["Threads"]),
            "fds": len(os.listdir(f"/proc/{pid}/fd")),
            "cpu_s": (int(ticks[11]) + int(ticks[12])) / os.sysconf("SC_CLK_TCK"), "at": time.monotonic()}


def _parse(argv):
    ap = argparse.ArgumentParser(prog="planner_soak", description=__doc__.split("\n\n")[0])
    ap.add_argument("--plans", type=int, default=200, help="number of plans (default 200)")
    ap.add_argument("--every", type=int, default=20, help="print the figures every N plans (default 20)")
    ap.add_argument("--ns", default=None, help="namespace of a running node (with --pid); default: start one")
    ap.add_argument("--pid", type=int, default=None, help="process id of the running node (for /proc)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the hostile input and the planner (default 0)")
    ap.add_argument("--timeout", type=float, default=120.0, help="s to wait for any one answer")
    ap.add_argument("--joint-states-hz", type=float, default=0.0, metavar="HZ",
                    help="also publish valid joint_states (the scene's start) at HZ throughout (default 0: none)")
    ap.add_argument("--mix", action="store_true",
                    help="each round also a world change and hostile pipeline input; every other plan a pick")
    ap.add_argument("--large-every", type=int, default=0, metavar="N",
                    help="with --mix: every N rounds a 10 MB message and a mesh of 0xffffffff triangles (0: none)")
    ap.add_argument("--warmup", type=int, default=1, metavar="N",
                    help="rounds before the 'after warm-up' RSS of the summary (default 1)")
    opts = ap.parse_args(argv)
    if not (math.isfinite(opts.joint_states_hz) and 0 <= opts.joint_states_hz <= 2000):
        ap.error("--joint-states-hz must be in [0, 2000]")
    if (opts.ns is None) != (opts.pid is None):
        ap.error("--ns and --pid go together")
    if opts.plans < 1 or opts.every < 1:
        ap.error("--plans and --every must be >= 1")
    if opts.large_every < 0 or opts.warmup < 0:
        ap.error("--large-every and --warmup must be >= 0")
    if opts.large_every and not opts.mix:
        ap.error("--large-every goes with --mix")
    return opts


def hostile_goals(names: list, goal: list, rng: random.Random) -> list:
    """(JointState, text its ERROR must hold) of each hostile goal sent between two plans."""
    from sensor_msgs.msg import JointState

    bad_nan = list(goal)
    bad_nan[rng.randrange(len(goal))] = math.nan
    in_table = list(goal)
    in_table[1] += 0.2
    k = 60_000
    return [
        (JointState(name=[f"j{i}" for i in range(k)], position=[0.0] * k), "limit"),
        (JointState(name=[f"unknown_{i}" for i in range(1000)], position=[0.0] * 1000), "unknown joint"),
        (JointState(name=names, position=bad_nan), "non-finite"),
        (JointState(name=names + names[:3], position=goal + [0.0] * 3), "more than once"),
        (JointState(name=names, position=in_table), "collision"),
    ]


LARGE_BYTES = 10_000_000  # the large message of --large-every: a mesh_resource this long
FAR_BOX = (2.5, -2.5, 1.5)  # the world change's box: metres from the robot and the scene


def _marker(mid: int, kind: str = "box", xyz=FAR_BOX, action: int = 0):
    from visualization_msgs.msg import Marker

    m = Marker()
    m.header.frame_id, m.ns, m.id, m.action = "world", "soak", mid, action
    m.type = Marker.CUBE if kind == "box" else Marker.MESH_RESOURCE
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in xyz)
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 0.2
    return m


def world_change(i: int):
    """(MarkerArray, text its OK holds) of round i's world change: the far box added, moved, deleted."""
    from visualization_msgs.msg import MarkerArray

    step = (i - 1) % 3
    if step == 2:
        return MarkerArray(markers=[_marker(0, action=2)]), "1 removed"
    x, y, z = FAR_BOX
    return MarkerArray(markers=[_marker(0, xyz=(x + 0.1 * step, y, z))]), ("1 added" if step == 0 else "1 replaced")


def hostile_pipeline(T, rng: random.Random) -> list:
    """(topic, message, text its ERROR must hold) of the malformed ~/grasp_pose and ~/obstacles
    input of a --mix round (`T`: a valid palm pose, 4x4)."""
    from geometry_msgs.msg import PoseStamped
    from visualization_msgs.msg import MarkerArray

    from hand_arm_planning.ros.conversions import pose_msg

    pose = PoseStamped(pose=pose_msg(T))
    pose.header.frame_id = "world"
    kind = rng.randrange(3)
    if kind == 0:
        pose.header.frame_id, needle = rng.choice(["camera", "", "x" * 300]), "header.frame_id"
    elif kind == 1:
        o = pose.pose.orientation
        o.x = o.y = o.z = o.w = 0.0
        needle = "quaternion is zero"
    else:
        setattr(pose.pose.position, rng.choice("xyz"), rng.choice([math.nan, math.inf]))
        needle = "non-finite"
    bad = _marker(rng.randrange(1, 1000))
    bad.scale.x = rng.choice([0.0, -1.0, math.nan])
    return [("grasp_pose", pose, needle), ("obstacles", MarkerArray(markers=[bad]), "refused")]


def large_messages(mesh_file: str) -> list:
    """(topic, message, text its ERROR holds) of --large-every: a 10 MB mesh_resource and a
    binary STL (`mesh_file`) whose header claims 0xffffffff triangles."""
    from visualization_msgs.msg import MarkerArray

    huge = _marker(1001, "mesh")
    huge.mesh_resource = "file:///" + "m" * LARGE_BYTES
    claim = _marker(1002, "mesh")
    claim.mesh_resource = "file://" + mesh_file
    return [("obstacles", MarkerArray(markers=[m]), "refused") for m in (huge, claim)]


def write_claiming_stl(path: Path) -> str:
    """A binary STL of 80 header bytes, a triangle count of 0xffffffff and one triangle."""
    path.write_bytes(b"\0" * 80 + (0xFFFFFFFF).to_bytes(4, "little") + b"\0" * 50)
    return str(path)


class _NodeUnderTest:
    """The installed planner_node started in `ns` (its last 200 stderr lines kept), or the
    process `pid` of a node already running."""

    def __init__(self, ns: str, seed: int, pid: int | None = None):
        self.own = pid is None
        self.proc, self.pid, self.stderr_tail = None, pid, []
        if self.own:
            exe = shutil.which("planner_node") or str(Path(sys.executable).parent / "planner_node")
            args = [exe, "--ros-args", "-r", f"__ns:={ns}", "-p", f"seed:={seed}"]
            self.proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            self.pid = self.proc.pid
            threading.Thread(target=self._read_stderr, daemon=True).start()

    def _read_stderr(self):  # the node logs on stderr: keep the last lines for a failure report
        for line in self.proc.stderr:
            self.stderr_tail.append(line)
            del self.stderr_tail[:-200]

    def stop(self) -> str:
        """SIGINT our node and wait for it; '' or what went wrong (a node not ours is left alone)."""
        if not self.own:
            return ""
        self.proc.send_signal(2)
        try:
            rc = self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait(10)
        return "" if rc == 0 else f"planner_node exited with {rc} after SIGINT: {''.join(self.stderr_tail[-20:])}"


class _SoakClient:
    """A node in `ns` that publishes goals and joint states and collects ~/result."""

    def __init__(self, ns: str, timeout: float):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticStatus
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        self.rclpy, self.ns, self.timeout = rclpy, ns, timeout
        rclpy.init()
        self.node = rclpy.create_node("planner_soak_" + uuid.uuid4().hex[:6], namespace=ns)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.spinner = threading.Thread(target=self.executor.spin, daemon=True)
        self.spinner.start()
        self.cv = threading.Condition()
        self.results = []
        reliable = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(DiagnosticStatus, "hand_arm_planner/result", self._on_result, reliable)
        self.goal_pub = self.node.create_publisher(JointState, "hand_arm_planner/grasp_goal", reliable)
        self.pubs = {"grasp_goal": self.goal_pub}
        self.js_pub = self.node.create_publisher(JointState, "joint_states", 10)
        self._stream_stop = threading.Event()
        self._streamer = None

    def stream_joint_states(self, names: list, q: list, hz: float):
        """Publish JointState(names, q) at hz in a thread of its own until close()."""
        from sensor_msgs.msg import JointState

        def stream():
            t0, k = time.monotonic(), 0
            while not self._stream_stop.wait(max(0.0, t0 + k / hz - time.monotonic())):
                msg = JointState(name=names, position=q)
                msg.header.stamp = self.node.get_clock().now().to_msg()
                self.js_pub.publish(msg)
                k += 1
        self._streamer = threading.Thread(target=stream, name="joint_states", daemon=True)
        self._streamer.start()

    def _on_result(self, msg):
        with self.cv:
            self.results.append(msg)
            self.cv.notify_all()

    def wait_for_planner(self):
        """Until the planner subscribes to our goals and publishes ~/result (TimeoutError)."""
        deadline = time.monotonic() + self.timeout
        while self.goal_pub.get_subscription_count() == 0 or self.node.count_publishers(
                self.node.resolve_topic_name("hand_arm_planner/result")) == 0:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no planner node in namespace {self.ns}")
            time.sleep(0.05)
        time.sleep(0.5)

    def add_pipeline(self):
        """Publishers on ~/grasp_pose and ~/obstacles (--mix), matched before this returns."""
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from visualization_msgs.msg import MarkerArray

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        for topic, kind in (("grasp_pose", PoseStamped), ("obstacles", MarkerArray)):
            self.pubs[topic] = self.node.create_publisher(kind, f"hand_arm_planner/{topic}", reliable)
        deadline = time.monotonic() + self.timeout
        while not all(p.get_subscription_count() for p in self.pubs.values()):
            if time.monotonic() > deadline:
                raise TimeoutError("the planner does not subscribe to ~/grasp_pose and ~/obstacles")
            time.sleep(0.05)

    def set_parameters(self, values: dict):
        """SetParameters on the planner; RuntimeError naming a refused one."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        if not hasattr(self, "_params"):
            self._params = self.node.create_client(SetParameters, "hand_arm_planner/set_parameters")
            if not self._params.wait_for_service(timeout_sec=self.timeout):
                raise TimeoutError("no hand_arm_planner/set_parameters service")
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        done = threading.Event()
        future = self._params.call_async(req)
        future.add_done_callback(lambda f: done.set())
        if not done.wait(self.timeout):
            raise TimeoutError("set_parameters timed out")
        for name, r in zip(values, future.result().results):
            if not r.successful:
                raise RuntimeError(f"parameter {name} refused: {r.reason}")

    def answer(self, msg, topic: str = "grasp_goal"):
        """Publish a message (a goal by default) and wait for its result (the next one on ~/result)."""
        n0 = len(self.results)
        self.pubs[topic].publish(msg)
        with self.cv:
            if not self.cv.wait_for(lambda: len(self.results) > n0, self.timeout):
                raise TimeoutError(f"no result within {self.timeout} s")
            return self.results[n0]

    def close(self):
        self._stream_stop.set()
        if self._streamer is not None:
            self._streamer.join(5.0)
        # the spin thread ends before the node and the context go: a thread still inside
        # rclpy's C++ at exit aborts the process ("terminate called without an active exception")
        self.executor.shutdown(timeout_sec=5.0)
        self.spinner.join(5.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown()


PICK = {"approach_distance": 0.06, "close": True, "lift_distance": 0.08}  # --mix: every other plan
REACH = {"approach_distance": 0.0, "close": False}


def _mix_input(i: int, client, rng, large: list) -> list:
    """A --mix round's pipeline input (hostile, then `large`, then the world change), each paced
    by its result: the failures seen."""
    from diagnostic_msgs.msg import DiagnosticStatus

    failures = []
    for topic, msg, needle in hostile_pipeline(np.eye(4), rng) + large:
        r = client.answer(msg, topic)
        if r.level != DiagnosticStatus.ERROR or needle not in r.message:
            failures.append(f"plan {i}: hostile ~/{topic} ({needle}) answered {r.message[:200]!r}")
        if len(r.message) > 3000:
            failures.append(f"plan {i}: an error message of {len(r.message)} characters")
    msg, needle = world_change(i)
    r = client.answer(msg, "obstacles")
    if r.level != DiagnosticStatus.OK or needle not in r.message:
        failures.append(f"plan {i}: world change ({needle}) answered {r.message[:200]!r}")
    return failures


def _one_round(i: int, client, names: list, goal: list, rng, pick: bool = False) -> tuple[list, float]:
    """The hostile goals, malformed joint states, then the valid goal (a pick when `pick`): the
    failures seen and the valid goal's time from publishing to its result (s)."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from sensor_msgs.msg import JointState

    failures = []
    for msg, needle in hostile_goals(names, goal, rng):
        r = client.answer(msg)
        if r.level != DiagnosticStatus.ERROR or needle not in r.message:
            failures.append(f"plan {i}: hostile goal ({needle}) answered {r.message[:200]!r}")
        if len(r.message) > 2000:
            failures.append(f"plan {i}: an error message of {len(r.message)} characters")
    for _ in range(3):  # malformed joint states: ignored by the node
        client.js_pub.publish(JointState(name=names + names[:1], position=[0.0] * (len(names) + 1)))
    t = time.monotonic()
    r = client.answer(JointState(name=names, position=goal))
    answered = time.monotonic() - t
    if r.level != DiagnosticStatus.OK:
        failures.append(f"plan {i} failed: {r.message[:300]}")
    elif pick and not any(kv.key == "attached_object" and kv.value for kv in r.values):
        failures.append(f"plan {i}: a pick without an attached object: {r.message[:300]}")
    return failures, answered


def _soak(opts, client, node, names, goal, start, t0) -> tuple[list, list, dict]:
    """opts.plans rounds, the node's figures printed every opts.every: (rows, failures, the
    RSS figures: MB at the start, after the warm-up rounds, the maximum and its round, the end)."""
    rng = random.Random(opts.seed)
    rows, failures, answers, rss = [], [], [], {}
    tmp = tempfile.TemporaryDirectory(prefix="planner_soak_")  # the mesh file of --large-every
    try:
        client.wait_for_planner()
        streamed = f"; joint_states at {opts.joint_states_hz:g} Hz" if opts.joint_states_hz else ""
        mixed = ("; picks, world changes and hostile pipeline input" if opts.mix else "") + (
            f"; large messages every {opts.large_every}" if opts.large_every else "")
        print(f"soak: {opts.plans} plans against {client.ns}/hand_arm_planner (pid {node.pid}), hostile input "
              f"between them{streamed}{mixed}")
        print(f"{'plans':>6} {'RSS MB':>8} {'threads':>8} {'fds':>5} {'CPU %':>6} {'plan s':>7} {'s':>7}")
        if opts.joint_states_hz:
            client.stream_joint_states(names, start, opts.joint_states_hz)
        if opts.mix:
            client.add_pipeline()
        mesh = write_claiming_stl(Path(tmp.name) / "claims_4g_triangles.stl")
        last = proc_stats(node.pid)
        rss.update(start=last["rss_mb"], warmup=last["rss_mb"], warmup_at=0, max=last["rss_mb"], max_at=0,
                   end=last["rss_mb"])
        picking = False
        for i in range(1, opts.plans + 1):
            pick = opts.mix and i % 2 == 0
            if opts.mix:
                large = large_messages(mesh) if opts.large_every and i % opts.large_every == 0 else []
                failures += _mix_input(i, client, rng, large)
                if pick != picking:
                    client.set_parameters(PICK if pick else REACH)
                    picking = pick
            round_failures, answered = _one_round(i, client, names, goal, rng, pick)
            failures += round_failures
            answers.append(answered)
            now = rss_mb(node.pid)
            if now is None:
                raise ProcessLookupError(f"the node (pid {node.pid}) is gone")
            rss["end"] = now
            if i == opts.warmup:
                rss["warmup"], rss["warmup_at"] = now, i
            if now > rss["max"]:
                rss["max"], rss["max_at"] = now, i
            if i == 1 or i % opts.every == 0 or i == opts.plans:
                s = proc_stats(node.pid)
                s["cpu_share"] = 100.0 * (s["cpu_s"] - last["cpu_s"]) / max(s["at"] - last["at"], 1e-9)
                s["plan_s"] = statistics.median(answers)
                rows.append((i, s))
                last, answers = s, []
                print(f"{i:>6} {s['rss_mb']:>8.1f} {s['threads']:>8} {s['fds']:>5} {s['cpu_share']:>6.0f} "
                      f"{s['plan_s']:>7.3f} {time.monotonic() - t0:>7.1f}", flush=True)
    except (TimeoutError, FileNotFoundError, ProcessLookupError, RuntimeError) as exc:
        failures.append(f"{type(exc).__name__}: {exc}")
    finally:
        tmp.cleanup()
    return rows, failures, rss


def _summary(rows, failures, t0, rss=None) -> int:
    """The first and last figures, the RSS figures, the failures (at most 20 shown); the exit code."""
    if len(rows) >= 2:
        (i0, a), (i1, b) = rows[0], rows[-1]
        print(f"after plan {i0} -> {i1}: RSS {a['rss_mb']:.1f} -> {b['rss_mb']:.1f} MB "
              f"({b['rss_mb'] - a['rss_mb']:+.1f}), threads {a['threads']} -> {b['threads']}, "
              f"fds {a['fds']} -> {b['fds']}; {time.monotonic() - t0:.0f} s in all")
    if rss and rows:
        print(f"RSS MB: start {rss['start']:.1f}, after warm-up (plan {rss['warmup_at']}) "
              f"{rss['warmup']:.1f}, max {rss['max']:.1f} (plan {rss['max_at']}), end {rss['end']:.1f} "
              f"({rss['end'] - rss['warmup']:+.1f} over the warm-up)")
    for f in failures[:20]:
        print("FAIL:", f, file=sys.stderr)
    if failures:
        print(f"{len(failures)} failure(s)", file=sys.stderr)
        return 1
    return 0


def main(args=None) -> int:
    opts = _parse(sys.argv[1:] if args is None else args)
    if opts.ns is None:
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 101)))
    model = RobotModel.from_urdf(data_path(DEFAULT_URDF))
    names = list(model.joint_names)
    scene = load_scene(data_path(DEFAULT_SCENE), model)
    goal, start = ([float(v) for v in scene.configuration(name)] for name in ("goal", "start"))
    ns = opts.ns or "/soak_" + uuid.uuid4().hex[:8]
    node = _NodeUnderTest(ns, opts.seed, opts.pid)
    client = _SoakClient(ns, opts.timeout)  # rclpy after the environment above (discovery range, domain id)
    t0 = time.monotonic()
    try:
        rows, failures, rss = _soak(opts, client, node, names, goal, start, t0)
    finally:
        client.close()
        stopped = node.stop()
    return _summary(rows, failures + ([stopped] if stopped else []), t0, rss)


if __name__ == "__main__":
    raise SystemExit(main())
