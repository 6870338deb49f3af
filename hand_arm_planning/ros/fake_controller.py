# SPDX-License-Identifier: BSD-3-Clause
"""`fake_controller`: a stand-in for the robot (like ros2_control's mock hardware with a
joint_trajectory_controller). It publishes `joint_states` at `rate` Hz and follows each
trajectory_msgs/JointTrajectory received on `trajectory_topic`: a new trajectory replaces the
one being followed (starting from the current state if its first point is later than t=0),
positions are interpolated between points (cubic Hermite when velocities are given, else
linear), and at the end the last point is held exactly.

    ros2 run hand_arm_planning fake_controller --ros-args -p trajectory_topic:=hand_arm_planner/trajectory
"""
from __future__ import annotations

import signal
import threading
import time

import numpy as np
import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from hand_arm_planning.resources import DEFAULT_SCENE, data_path
from hand_arm_planning.robot.scene import load_scene, scene_robot_file
from hand_arm_planning.robot.system import load_robot
from hand_arm_planning.ros.conversions import duration_to_seconds

NODE_NAME = "fake_controller"


class Segmented:
    """A trajectory as arrays: t (M,), q (M, dof), v (M, dof) or None, for the model's joints."""

    def __init__(self, t, q, v, start_q, t0):
        if t[0] > 0:  # as joint_trajectory_controller: move from the current state to point 0
            t = np.concatenate(([0.0], t))
            q = np.vstack([start_q, q])
            if v is not None:
                v = np.vstack([np.zeros_like(start_q), v])
        self.t, self.q, self.v, self.t0 = t, q, v, t0

    @property
    def duration(self):
        return float(self.t[-1])

    def sample(self, now):
        """(position, velocity, finished) at wall time `now`."""
        s = now - self.t0
        if s >= self.t[-1]:
            return self.q[-1].copy(), np.zeros(self.q.shape[1]), True
        if s <= 0:
            return self.q[0].copy(), np.zeros(self.q.shape[1]), False
        i = int(np.searchsorted(self.t, s, side="right") - 1)
        h = self.t[i + 1] - self.t[i]
        u = (s - self.t[i]) / h
        q0, q1 = self.q[i], self.q[i + 1]
        if self.v is None:
            return q0 + u * (q1 - q0), (q1 - q0) / h, False
        v0, v1 = self.v[i] * h, self.v[i + 1] * h
        h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
        d00, d10, d01, d11 = 6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1, -6 * u**2 + 6 * u, 3 * u**2 - 2 * u
        q = h00 * q0 + h10 * v0 + h01 * q1 + h11 * v1
        qd = (d00 * q0 + d10 * v0 + d01 * q1 + d11 * v1) / h
        return q, qd, False


class FakeController(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)

        def d(text, **kw):
            return ParameterDescriptor(description=text, read_only=True, **kw)

        self.declare_parameter("trajectory_topic", "hand_arm_planner/trajectory",
                               d("JointTrajectory topic to follow"))
        self.declare_parameter("joint_states_topic", "joint_states", d("where joint states are published"))
        self.declare_parameter("rate", 50.0, d("Hz; joint_states publishing rate", floating_point_range=[
            FloatingPointRange(from_value=1.0, to_value=1000.0)]))
        self.declare_parameter("robot_file", "", d("robot file YAML ('' = the scene's robot, else the installed "
                                                   "config/robots/tx90_sah.yaml): the joints"))
        self.declare_parameter("urdf", "", d("robot URDF instead of the robot file's"))
        self.declare_parameter("scene", "", d(f"scene ('' = the installed {DEFAULT_SCENE}) holding "
                                              "initial_configuration"))
        self.declare_parameter("initial_configuration", "start", d("scene configuration the robot starts in"))
        self.declare_parameter("initial_positions", Parameter.Type.DOUBLE_ARRAY,
                               d("if given (one value per joint, URDF order), overrides initial_configuration"))

        def p(name):
            return self.get_parameter(name).value

        robot = p("robot_file") or (scene_robot_file(p("scene")) if p("scene") else None)
        self.model = load_robot(robot, p("urdf") or None)[1]
        names = self.model.joint_names
        try:
            init = list(p("initial_positions"))
        except ParameterUninitializedException:
            init = []
        if init:
            q = self.model.check_configuration(init, "initial_positions")
            where = "initial_positions"
        else:
            scene = load_scene(p("scene") or data_path(DEFAULT_SCENE), self.model)
            q = scene.configuration(p("initial_configuration"))
            where = f"scene {scene.name!r} configuration {p('initial_configuration')!r}"
        self._lock = threading.Lock()
        self._q = q
        self._qd = np.zeros(len(names))
        self._traj: Segmented | None = None
        self._index = {n: i for i, n in enumerate(names)}
        self.js_pub = self.create_publisher(JointState, p("joint_states_topic"), 10)
        self.status_pub = self.create_publisher(String, "~/status", 10)
        qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(JointTrajectory, p("trajectory_topic"), self._on_trajectory, qos)
        self.create_timer(1.0 / p("rate"), self._tick)
        self.get_logger().info(
            f"{len(names)} joints from {self.model.urdf_path}; starting at {where}; following "
            f"{self.resolve_topic_name(p('trajectory_topic'))}, publishing "
            f"{self.resolve_topic_name(p('joint_states_topic'))} at {p('rate'):g} Hz")

    def _reject(self, why):
        self.get_logger().error(f"trajectory rejected: {why}")
        self.status_pub.publish(String(data=f"rejected: {why}"))

    def _on_trajectory(self, msg: JointTrajectory):
        names = list(msg.joint_names)
        unknown = [n for n in names if n not in self._index]
        if unknown:
            return self._reject(f"unknown joint(s) {unknown}")
        if len(set(names)) != len(names):
            return self._reject("duplicate joint names")
        now = time.monotonic()
        with self._lock:
            current = self._q.copy()
        if not msg.points:
            with self._lock:
                self._traj = None
                self._qd[:] = 0.0
            self.get_logger().info("empty trajectory: stopping")
            self.status_pub.publish(String(data="stopped"))
            return
        cols = [self._index[n] for n in names]
        t = np.array([duration_to_seconds(pt.time_from_start) for pt in msg.points])
        if np.any(np.diff(t) <= 0) or t[0] < 0:
            return self._reject("time_from_start must be >= 0 and strictly increasing")
        if any(len(pt.positions) != len(names) for pt in msg.points):
            return self._reject("every point needs one position per joint name")
        q = np.tile(current, (len(t), 1))
        q[:, cols] = np.array([pt.positions for pt in msg.points], float)
        v = None
        if all(len(pt.velocities) == len(names) for pt in msg.points):
            v = np.zeros_like(q)
            v[:, cols] = np.array([pt.velocities for pt in msg.points], float)
        if not np.all(np.isfinite(q)) or (v is not None and not np.all(np.isfinite(v))):
            return self._reject("non-finite positions or velocities")
        seg = Segmented(t, q, v, current, now)
        with self._lock:
            self._traj = seg
        self.get_logger().info(f"following a trajectory of {len(t)} points, {seg.duration:.2f} s")
        self.status_pub.publish(String(data=f"executing {len(t)} points, {seg.duration:.3f} s"))

    def _tick(self):
        finished = False
        with self._lock:
            if self._traj is not None:
                self._q, self._qd, finished = self._traj.sample(time.monotonic())
                if finished:
                    self._traj = None
            q, qd = self._q.copy(), self._qd.copy()
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = list(self.model.joint_names)
        msg.position = q.tolist()
        msg.velocity = qd.tolist()
        self.js_pub.publish(msg)
        if finished:
            self.get_logger().info("trajectory finished")
            self.status_pub.publish(String(data="finished"))


def main(args=None) -> int:
    """Run until SIGINT / SIGTERM (exit code 0); a start-up error is logged as FATAL, exit code 2.

    rclpy's own signal handler shuts the context down under a spinning executor, which can
    then fail in its wait set instead of returning (seen under load); here the signal only
    sets an event and the loop ends between two spins, before the context goes away."""
    stop = threading.Event()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {s: signal.signal(s, lambda signum, frame: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    node, code = None, 0
    try:
        node = FakeController()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        rclpy.logging.get_logger(NODE_NAME).fatal(str(exc))
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
