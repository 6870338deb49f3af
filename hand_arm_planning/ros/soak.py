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
Discovery is kept on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) when the node is
started here, on a random ROS_DOMAIN_ID unless one is set.
"""
from __future__ import annotations

import argparse
import math
import os
import random
import shutil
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
    """RSS (MB), threads and open fds of a process, from /proc."""
    status = Path(f"/proc/{pid}/status").read_text().splitlines()
    fields = dict(line.split(":", 1) for line in status if ":" in line)
    return {"rss_mb": int(fields["VmRSS"].split()[0]) / 1024.0, "threads": int(fields["Threads"]),
            "fds": len(os.listdir(f"/proc/{pid}/fd"))}


def _parse(argv):
    ap = argparse.ArgumentParser(prog="planner_soak", description=__doc__.split("\n\n")[0])
    ap.add_argument("--plans", type=int, default=200, help="number of plans (default 200)")
    ap.add_argument("--every", type=int, default=20, help="print the figures every N plans (default 20)")
    ap.add_argument("--ns", default=None, help="namespace of a running node (with --pid); default: start one")
    ap.add_argument("--pid", type=int, default=None, help="process id of the running node (for /proc)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the hostile input and the planner (default 0)")
    ap.add_argument("--timeout", type=float, default=120.0, help="s to wait for any one answer")
    opts = ap.parse_args(argv)
    if (opts.ns is None) != (opts.pid is None):
        ap.error("--ns and --pid go together")
    if opts.plans < 1 or opts.every < 1:
        ap.error("--plans and --every must be >= 1")
    return opts


def _start_node(ns: str, seed: int):
    exe = shutil.which("planner_node") or str(Path(sys.executable).parent / "planner_node")
    args = [exe, "--ros-args", "-r", f"__ns:={ns}", "-p", f"seed:={seed}"]
    return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def main(args=None) -> int:
    opts = _parse(sys.argv[1:] if args is None else args)
    own = opts.ns is None
    if own:
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 101)))
    # rclpy after the environment above (discovery range, domain id) is set.
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    model = RobotModel.from_urdf(data_path(DEFAULT_URDF))
    scene = load_scene(data_path(DEFAULT_SCENE), model)
    names = list(model.joint_names)
    goal = [float(v) for v in scene.configuration("goal")]
    ns = opts.ns or "/soak_" + uuid.uuid4().hex[:8]
    proc = _start_node(ns, opts.seed) if own else None
    pid = proc.pid if own else opts.pid
    stderr_tail = []

    def read_stderr():  # the node logs on stderr: keep the last lines for a failure report
        for line in proc.stderr:
            stderr_tail.append(line)
            del stderr_tail[:-200]

    if own:
        threading.Thread(target=read_stderr, daemon=True).start()

    rclpy.init()
    node = rclpy.create_node("planner_soak_" + uuid.uuid4().hex[:6], namespace=ns)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    cv = threading.Condition()
    results = []

    def on_result(msg):
        with cv:
            results.append(msg)
            cv.notify_all()

    reliable = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(DiagnosticStatus, "hand_arm_planner/result", on_result, reliable)
    goal_pub = node.create_publisher(JointState, "hand_arm_planner/grasp_goal", reliable)
    js_pub = node.create_publisher(JointState, "joint_states", 10)
    rng = random.Random(opts.seed)

    def next_result(n0):
        with cv:
            if not cv.wait_for(lambda: len(results) > n0, opts.timeout):
                raise TimeoutError(f"no result within {opts.timeout} s")
            return results[n0]

    def hostile():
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

    code, failures, rows = 0, [], []
    t0 = time.monotonic()
    try:
        deadline = time.monotonic() + opts.timeout
        while goal_pub.get_subscription_count() == 0 or node.count_publishers(
                node.resolve_topic_name("hand_arm_planner/result")) == 0:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no planner node in namespace {ns}")
            time.sleep(0.05)
        time.sleep(0.5)
        print(f"soak: {opts.plans} plans against {ns}/hand_arm_planner (pid {pid}), hostile input between them")
        print(f"{'plans':>6} {'RSS MB':>8} {'threads':>8} {'fds':>5} {'s':>7}")
        for i in range(1, opts.plans + 1):
            for msg, needle in hostile():
                n0 = len(results)
                goal_pub.publish(msg)
                r = next_result(n0)
                if r.level != DiagnosticStatus.ERROR or needle not in r.message:
                    failures.append(f"plan {i}: hostile goal ({needle}) answered {r.message[:200]!r}")
                if len(r.message) > 2000:
                    failures.append(f"plan {i}: an error message of {len(r.message)} characters")
            for _ in range(3):  # malformed joint states: ignored by the node
                js_pub.publish(JointState(name=names + names[:1], position=[0.0] * (len(names) + 1)))
            n0 = len(results)
            goal_pub.publish(JointState(name=names, position=goal))
            r = next_result(n0)
            if r.level != DiagnosticStatus.OK:
                failures.append(f"plan {i} failed: {r.message[:300]}")
            if i == 1 or i % opts.every == 0 or i == opts.plans:
                s = proc_stats(pid)
                rows.append((i, s))
                print(f"{i:>6} {s['rss_mb']:>8.1f} {s['threads']:>8} {s['fds']:>5} {time.monotonic() - t0:>7.1f}",
                      flush=True)
    except (TimeoutError, FileNotFoundError, ProcessLookupError) as exc:
        failures.append(f"{type(exc).__name__}: {exc}")
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
        if own:
            proc.send_signal(2)
            try:
                rc = proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
                rc = proc.wait(10)
            if rc != 0:
                failures.append(f"planner_node exited with {rc} after SIGINT: {''.join(stderr_tail[-20:])}")
    if len(rows) >= 2:
        (i0, a), (i1, b) = rows[0], rows[-1]
        print(f"after plan {i0} -> {i1}: RSS {a['rss_mb']:.1f} -> {b['rss_mb']:.1f} MB "
              f"({b['rss_mb'] - a['rss_mb']:+.1f}), threads {a['threads']} -> {b['threads']}, "
              f"fds {a['fds']} -> {b['fds']}; {time.monotonic() - t0:.0f} s in all")
    for f in failures[:20]:
        print("FAIL:", f, file=sys.stderr)
    if failures:
        code = 1
        print(f"{len(failures)} failure(s)", file=sys.stderr)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
