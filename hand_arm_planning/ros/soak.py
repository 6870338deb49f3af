# SPDX-License-Identifier: BSD-3-Clause
"""Soak test of the planner node: N plans with hostile input between them, printing the node's
resident memory, thread and file-descriptor counts as it goes.

    planner_soak --plans 200                 # starts the installed planner_node itself
    planner_soak --plans 50 --ns /robot1 --pid 12345   # a node already running (Linux /proc)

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
from pathlib import Path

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
    opts = ap.parse_args(argv)
    if not (math.isfinite(opts.joint_states_hz) and 0 <= opts.joint_states_hz <= 2000):
        ap.error("--joint-states-hz must be in [0, 2000]")
    if (opts.ns is None) != (opts.pid is None):
        ap.error("--ns and --pid go together")
    if opts.plans < 1 or opts.every < 1:
        ap.error("--plans and --every must be >= 1")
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

    def answer(self, msg):
        """Publish a goal and wait for its result (the next one on ~/result)."""
        n0 = len(self.results)
        self.goal_pub.publish(msg)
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


def _one_round(i: int, client, names: list, goal: list, rng) -> tuple[list, float]:
    """The hostile goals, malformed joint states, then the valid goal: the failures seen and
    the valid goal's time from publishing to its result (s)."""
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
    return failures, answered


def _soak(opts, client, node, names, goal, start, t0) -> tuple[list, list]:
    """opts.plans rounds, the node's figures printed every opts.every: (rows, failures)."""
    rng = random.Random(opts.seed)
    rows, failures, answers = [], [], []
    try:
        client.wait_for_planner()
        streamed = f"; joint_states at {opts.joint_states_hz:g} Hz" if opts.joint_states_hz else ""
        print(f"soak: {opts.plans} plans against {client.ns}/hand_arm_planner (pid {node.pid}), hostile input "
              f"between them{streamed}")
        print(f"{'plans':>6} {'RSS MB':>8} {'threads':>8} {'fds':>5} {'CPU %':>6} {'plan s':>7} {'s':>7}")
        if opts.joint_states_hz:
            client.stream_joint_states(names, start, opts.joint_states_hz)
        last = proc_stats(node.pid)
        for i in range(1, opts.plans + 1):
            round_failures, answered = _one_round(i, client, names, goal, rng)
            failures += round_failures
            answers.append(answered)
            if i == 1 or i % opts.every == 0 or i == opts.plans:
                s = proc_stats(node.pid)
                s["cpu_share"] = 100.0 * (s["cpu_s"] - last["cpu_s"]) / max(s["at"] - last["at"], 1e-9)
                s["plan_s"] = statistics.median(answers)
                rows.append((i, s))
                last, answers = s, []
                print(f"{i:>6} {s['rss_mb']:>8.1f} {s['threads']:>8} {s['fds']:>5} {s['cpu_share']:>6.0f} "
                      f"{s['plan_s']:>7.3f} {time.monotonic() - t0:>7.1f}", flush=True)
    except (TimeoutError, FileNotFoundError, ProcessLookupError) as exc:
        failures.append(f"{type(exc).__name__}: {exc}")
    return rows, failures


def _summary(rows, failures, t0) -> int:
    """The first and last figures, the failures (at most 20 shown); the exit code."""
    if len(rows) >= 2:
        (i0, a), (i1, b) = rows[0], rows[-1]
        print(f"after plan {i0} -> {i1}: RSS {a['rss_mb']:.1f} -> {b['rss_mb']:.1f} MB "
              f"({b['rss_mb'] - a['rss_mb']:+.1f}), threads {a['threads']} -> {b['threads']}, "
              f"fds {a['fds']} -> {b['fds']}; {time.monotonic() - t0:.0f} s in all")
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
        rows, failures = _soak(opts, client, node, names, goal, start, t0)
    finally:
        client.close()
        stopped = node.stop()
    return _summary(rows, failures + ([stopped] if stopped else []), t0)


if __name__ == "__main__":
    raise SystemExit(main())
