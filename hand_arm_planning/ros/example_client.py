# SPDX-License-Identifier: BSD-3-Clause
"""A short rclpy client of the `hand_arm_planner` node: what `ros2 topic pub` and
`ros2 service call` do, for setups without the ros2 CLI.

    example_client                      # publish the scene's 'goal' as a grasp goal, print the result
    example_client --goal start         # another named configuration of the scene
    example_client --no-goal --plan     # call ~/plan (plan to the latest goal again)
    example_client --cancel             # call ~/cancel
    example_client --pose               # the palm pose of the scene's 'goal' on ~/grasp_pose
    example_client --pose -0.37 0.95 0.61 0 0 0 1 --frame world   # a palm pose x y z qx qy qz qw
    example_client --obstacle -0.27 0.63 0.62 0.05   # a 5 cm cube on ~/obstacles (ns example_client, id 0)
    example_client --obstacle-delete 0  # remove it again (DELETE of ns example_client, id 0)
    example_client --ns /robot1         # the node runs in namespace /robot1

Exit code 0 when the plan succeeded (the cancel was accepted, the obstacles applied), 1 otherwise.
"""
from __future__ import annotations

import argparse
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

# deep response queue: with Fast DDS every client sees every caller's response (docs/ros.md)
SERVICE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def _parse(argv):
    ap = argparse.ArgumentParser(prog="example_client", description=__doc__.split("\n\n")[0])
    ap.add_argument("--ns", default="", help="namespace of the planner node (default: none)")
    ap.add_argument("--node", default="hand_arm_planner", help="name of the planner node")
    ap.add_argument("--goal", default="goal", help="scene configuration to send as the goal")
    ap.add_argument("--scene", default=None, help="scene file (default: the installed two-can scene)")
    ap.add_argument("--no-goal", action="store_true", help="do not publish a goal")
    ap.add_argument("--plan", action="store_true", help="call ~/plan and print its answer")
    ap.add_argument("--cancel", action="store_true", help="call ~/cancel and exit")
    ap.add_argument("--pose", nargs="*", type=float, metavar="V",
                    help="send a palm pose on ~/grasp_pose instead of a configuration: x y z qx qy qz qw, or "
                         "nothing for the palm pose of the --goal configuration")
    ap.add_argument("--frame", default="world", help="frame of --pose (the world frame or the robot's base frame)")
    ap.add_argument("--obstacle", nargs=4, type=float, metavar=("X", "Y", "Z", "SIZE"),
                    help="add (or move) a cube obstacle of side SIZE m at X Y Z (world frame) on ~/obstacles")
    ap.add_argument("--obstacle-delete", type=int, metavar="ID", help="delete the obstacle marker ID")
    ap.add_argument("--id", type=int, default=0, help="marker id of --obstacle (default 0)")
    ap.add_argument("--timeout", type=float, default=60.0, help="s to wait for the node / result")
    opts = ap.parse_args(argv)
    if opts.pose is not None and len(opts.pose) not in (0, 7):
        ap.error(f"--pose takes 7 numbers (x y z qx qy qz qw) or none, got {len(opts.pose)}")
    return opts


class _Session:
    """The client node in the planner's namespace, spun by an executor thread: ~/result and
    ~/trajectory collected, the goal, pose and obstacle publishers, ~/plan and ~/cancel calls."""

    def __init__(self, opts):
        self.opts, self.base = opts, opts.node
        self.node = rclpy.create_node("hand_arm_planner_example_client", namespace=opts.ns or "/")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.spinner = threading.Thread(target=self.executor.spin, daemon=True)
        self.spinner.start()
        self.results, self.trajectories = [], []
        self.node.create_subscription(DiagnosticStatus, f"{self.base}/result", self.results.append, 100)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(JointTrajectory, f"{self.base}/trajectory", self.trajectories.append, latched)
        self.goal_pub = self.node.create_publisher(JointState, f"{self.base}/grasp_goal", 10)
        self.pose_pub = self.node.create_publisher(PoseStamped, f"{self.base}/grasp_pose", 10)
        self.obstacles_pub = self.node.create_publisher(MarkerArray, f"{self.base}/obstacles", 10)
        self.log = self.node.get_logger()

    def call(self, name, attempts=2):
        """Call ~/<name>; a call left unanswered (e.g. sent just after the node restarted,
        before discovery settled) is retried once on a fresh client (docs/ros.md)."""
        timeout = self.opts.timeout
        for attempt in range(1, attempts + 1):
            cli = self.node.create_client(Trigger, f"{self.base}/{name}", qos_profile=SERVICE_QOS)
            try:
                if not cli.wait_for_service(timeout_sec=timeout):
                    raise TimeoutError(f"service {cli.srv_name} not available within {timeout:g} s")
                future = cli.call_async(Trigger.Request())
                done = threading.Event()
                future.add_done_callback(lambda f: done.set())
                # ~/plan answers when the plan ends: allow for max_time on top of the timeout
                if done.wait(timeout * (10 if name == "plan" else 1)) and future.result() is not None:
                    return future.result()
                cli.remove_pending_request(future)
                self.log.warning(f"no answer from {cli.srv_name} (attempt {attempt} of {attempts})")
            finally:
                self.node.destroy_client(cli)
        raise TimeoutError(f"no answer from {self.base}/{name} after {attempts} attempts")

    def matched(self, pub):
        """Wait until the planner subscribes to `pub` and publishes ~/result."""
        if not _wait(lambda: pub.get_subscription_count() > 0, self.opts.timeout):
            raise TimeoutError(f"nobody subscribes to {pub.topic_name}: is the planner node running?")
        _wait(lambda: self.node.count_publishers(self.node.resolve_topic_name(f"{self.base}/result")) > 0,
              self.opts.timeout)
        time.sleep(0.2)  # let the result subscription match too

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.spinner.join(2.0)
        self.node.destroy_node()


def _wait(pred, timeout):
    end = time.monotonic() + timeout
    while not pred() and time.monotonic() < end:
        time.sleep(0.02)
    return pred()


def _print_result(s) -> int:
    ok = s.level == DiagnosticStatus.OK
    print(f"result: {'OK' if ok else 'ERROR'}: {s.message}")
    for kv in s.values:
        print(f"  {kv.key}: {kv.value}")
    return 0 if ok else 1


def _cancel(session) -> int:
    r = session.call("cancel")
    print(f"cancel: success={r.success}: {r.message}")
    return 0 if r.success else 1


def _obstacle_marker(opts):
    """--obstacle X Y Z SIZE: a cube ADD; --obstacle-delete ID: its DELETE (ns example_client)."""
    m = Marker()
    m.header.frame_id = opts.frame
    m.ns = "example_client"
    m.pose.orientation.w = 1.0
    if opts.obstacle is not None:
        x, y, z, size = opts.obstacle
        m.id, m.type, m.action = opts.id, Marker.CUBE, Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
        m.scale.x = m.scale.y = m.scale.z = size
    else:
        m.id, m.action = opts.obstacle_delete, Marker.DELETE
    return m


def _send_obstacle(session) -> int:
    """Publish the marker on ~/obstacles and print the node's answer."""
    m = _obstacle_marker(session.opts)
    session.matched(session.obstacles_pub)
    n0 = len(session.results)
    session.obstacles_pub.publish(MarkerArray(markers=[m]))
    if not _wait(lambda: len(session.results) > n0, session.opts.timeout):
        print("no answer on ~/result", file=sys.stderr)
        return 1
    return _print_result(session.results[n0])


def _palm_pose(opts):
    """(xyz, quaternion xyzw) of --pose: the 7 numbers given, or the palm pose of --goal."""
    if len(opts.pose) == 7:
        return opts.pose[:3], opts.pose[3:]
    # Only on this branch (a pose from the scene): the planner stack costs seconds to import.
    from hand_arm_planning.robot.system import load_system
    from hand_arm_planning.ros.conversions import pose_msg

    system = load_system(None, opts.scene)
    p = pose_msg(system.palm_pose(system.scene.configuration(opts.goal)))
    o = p.orientation
    return [p.position.x, p.position.y, p.position.z], [o.x, o.y, o.z, o.w]


def _send_pose(session) -> int:
    """Publish --pose on ~/grasp_pose; the index of its result in session.results."""
    opts = session.opts
    xyz, quat = _palm_pose(opts)
    msg = PoseStamped()
    msg.header.frame_id = opts.frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = xyz
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = quat
    session.matched(session.pose_pub)
    n0 = len(session.results)
    session.pose_pub.publish(msg)
    session.log.info(f"palm pose {xyz} {quat} ({opts.frame}) published on {session.pose_pub.topic_name}")
    return n0


def _send_goal(session) -> int:
    """Publish the scene configuration --goal on ~/grasp_goal; the index of its result."""
    # The robot model (and its compiled FK) only when a goal is sent.
    from hand_arm_planning.resources import DEFAULT_SCENE, data_path
    from hand_arm_planning.robot.scene import load_scene, scene_robot_file
    from hand_arm_planning.robot.system import load_robot

    opts = session.opts
    model = load_robot(scene_robot_file(opts.scene) if opts.scene else None)[1]
    q = load_scene(opts.scene or data_path(DEFAULT_SCENE), model).configuration(opts.goal)
    session.matched(session.goal_pub)
    n0 = len(session.results)
    session.goal_pub.publish(JointState(name=list(model.joint_names), position=[float(v) for v in q]))
    session.log.info(f"goal '{opts.goal}' published on {session.goal_pub.topic_name}")
    return n0


def _plan(session) -> int:
    """Call ~/plan (again while the goal has not arrived) and print its answer."""
    for _ in range(50):  # the goal may not have arrived yet
        r = session.call("plan")
        if "no goal yet" not in r.message or session.opts.no_goal:
            break
        time.sleep(0.1)
    print(f"plan: success={r.success}: {r.message}")
    return 0 if r.success else 1


def _await_result(session, n0) -> int:
    """Print the result of the goal sent (the n0-th on ~/result)."""
    if not _wait(lambda: len(session.results) > n0, session.opts.timeout):
        print("no result (is plan_on_goal false? then add --plan)")
        return 1
    return _print_result(session.results[n0])


def _print_trajectory(session):
    if _wait(lambda: session.trajectories, 5.0):
        t = session.trajectories[-1]
        end = t.points[-1].time_from_start
        print(f"trajectory: {len(t.points)} points, {end.sec + end.nanosec * 1e-9:.3f} s, "
              f"joints {', '.join(t.joint_names)}")


def _run(session) -> int:
    opts = session.opts
    if opts.cancel:
        return _cancel(session)
    if opts.obstacle is not None or opts.obstacle_delete is not None:
        return _send_obstacle(session)
    n0 = 0
    if opts.pose is not None:
        n0 = _send_pose(session)
    elif not opts.no_goal:
        n0 = _send_goal(session)
    code = _plan(session) if opts.plan else _await_result(session, n0)
    if code == 0:
        _print_trajectory(session)
    return code


def main(args=None) -> int:
    argv = rclpy.utilities.remove_ros_args(sys.argv if args is None else ["example_client", *args])[1:]
    opts = _parse(argv)
    rclpy.init(args=args)
    session = _Session(opts)
    try:
        return _run(session)
    except (TimeoutError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 1
    finally:
        session.close()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
