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


def main(args=None) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    # deep response queue: with Fast DDS every client sees every caller's response (docs/ros.md)
    SERVICE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory
    from geometry_msgs.msg import PoseStamped
    from visualization_msgs.msg import Marker, MarkerArray

    argv = rclpy.utilities.remove_ros_args(sys.argv if args is None else ["example_client", *args])[1:]
    opts = _parse(argv)
    rclpy.init(args=args)
    node = rclpy.create_node("hand_arm_planner_example_client", namespace=opts.ns or "/")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    base = f"{opts.node}"
    results, trajectories = [], []
    node.create_subscription(DiagnosticStatus, f"{base}/result", results.append, 100)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(JointTrajectory, f"{base}/trajectory", trajectories.append, latched)
    goal_pub = node.create_publisher(JointState, f"{base}/grasp_goal", 10)
    pose_pub = node.create_publisher(PoseStamped, f"{base}/grasp_pose", 10)
    obstacles_pub = node.create_publisher(MarkerArray, f"{base}/obstacles", 10)
    log = node.get_logger()

    def call(name, attempts=2):
        """Call ~/<name>; a call left unanswered (e.g. sent just after the node restarted,
        before discovery settled) is retried once on a fresh client (docs/ros.md)."""
        for attempt in range(1, attempts + 1):
            cli = node.create_client(Trigger, f"{base}/{name}", qos_profile=SERVICE_QOS)
            try:
                if not cli.wait_for_service(timeout_sec=opts.timeout):
                    raise TimeoutError(f"service {cli.srv_name} not available within {opts.timeout:g} s")
                future = cli.call_async(Trigger.Request())
                done = threading.Event()
                future.add_done_callback(lambda f: done.set())
                # ~/plan answers when the plan ends: allow for max_time on top of the timeout
                if done.wait(opts.timeout * (10 if name == "plan" else 1)) and future.result() is not None:
                    return future.result()
                cli.remove_pending_request(future)
                log.warning(f"no answer from {cli.srv_name} (attempt {attempt} of {attempts})")
            finally:
                node.destroy_client(cli)
        raise TimeoutError(f"no answer from {base}/{name} after {attempts} attempts")

    def wait(pred, timeout):
        end = time.monotonic() + timeout
        while not pred() and time.monotonic() < end:
            time.sleep(0.02)
        return pred()

    code = 1
    try:
        if opts.cancel:
            r = call("cancel")
            print(f"cancel: success={r.success}: {r.message}")
            return 0 if r.success else 1

        def matched(pub):
            if not wait(lambda: pub.get_subscription_count() > 0, opts.timeout):
                raise TimeoutError(f"nobody subscribes to {pub.topic_name}: is the planner node running?")
            wait(lambda: node.count_publishers(node.resolve_topic_name(f"{base}/result")) > 0, opts.timeout)
            time.sleep(0.2)  # let the result subscription match too

        def print_result(s):
            ok = s.level == DiagnosticStatus.OK
            print(f"result: {'OK' if ok else 'ERROR'}: {s.message}")
            for kv in s.values:
                print(f"  {kv.key}: {kv.value}")
            return 0 if ok else 1

        if opts.obstacle is not None or opts.obstacle_delete is not None:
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
            matched(obstacles_pub)
            n0 = len(results)
            obstacles_pub.publish(MarkerArray(markers=[m]))
            if not wait(lambda: len(results) > n0, opts.timeout):
                print("no answer on ~/result", file=sys.stderr)
                return 1
            return print_result(results[n0])
        n0 = 0
        if opts.pose is not None:
            if len(opts.pose) == 7:
                xyz, quat = opts.pose[:3], opts.pose[3:]
            else:
                # Only on this branch (a pose from the scene): the planner stack costs seconds to import.
                from hand_arm_planning.robot.system import load_system
                from hand_arm_planning.ros.conversions import pose_msg

                system = load_system(None, opts.scene)
                p = pose_msg(system.palm_pose(system.scene.configuration(opts.goal)))
                xyz = [p.position.x, p.position.y, p.position.z]
                quat = [p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]
            msg = PoseStamped()
            msg.header.frame_id = opts.frame
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = xyz
            o = msg.pose.orientation
            o.x, o.y, o.z, o.w = quat
            matched(pose_pub)
            n0 = len(results)
            pose_pub.publish(msg)
            log.info(f"palm pose {xyz} {quat} ({opts.frame}) published on {pose_pub.topic_name}")
        elif not opts.no_goal:
            # The robot model (and its compiled FK) only when a goal is sent.
            from hand_arm_planning.resources import DEFAULT_SCENE, DEFAULT_URDF, data_path
            from hand_arm_planning.robot.model import RobotModel
            from hand_arm_planning.robot.scene import load_scene

            model = RobotModel.from_urdf(data_path(DEFAULT_URDF))
            q = load_scene(opts.scene or data_path(DEFAULT_SCENE), model).configuration(opts.goal)
            if not wait(lambda: goal_pub.get_subscription_count() > 0, opts.timeout):
                raise TimeoutError(f"nobody subscribes to {goal_pub.topic_name}: is the planner node running?")
            wait(lambda: node.count_publishers(node.resolve_topic_name(f"{base}/result")) > 0, opts.timeout)
            time.sleep(0.2)  # let the result subscription match too
            n0 = len(results)
            goal_pub.publish(JointState(name=list(model.joint_names), position=[float(v) for v in q]))
            log.info(f"goal '{opts.goal}' published on {goal_pub.topic_name}")
        if opts.plan:
            for _ in range(50):  # the goal may not have arrived yet
                r = call("plan")
                if "no goal yet" not in r.message or opts.no_goal:
                    break
                time.sleep(0.1)
            print(f"plan: success={r.success}: {r.message}")
            code = 0 if r.success else 1
        else:
            if not wait(lambda: len(results) > n0, opts.timeout):
                print("no result (is plan_on_goal false? then add --plan)")
                return 1
            code = print_result(results[n0])
        if code == 0 and wait(lambda: trajectories, 5.0):
            t = trajectories[-1]
            end = t.points[-1].time_from_start
            print(f"trajectory: {len(t.points)} points, {end.sec + end.nanosec * 1e-9:.3f} s, "
                  f"joints {', '.join(t.joint_names)}")
    except (TimeoutError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 1
    except KeyboardInterrupt:
        code = 1
    finally:
        executor.shutdown(timeout_sec=1.0)
        spinner.join(2.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
