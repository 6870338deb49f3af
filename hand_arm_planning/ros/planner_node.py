# SPDX-License-Identifier: BSD-3-Clause
"""The `hand_arm_planner` node: grasp goals in, a JointTrajectory for the 19 joints out.

    ros2 run hand_arm_planning planner_node --ros-args --params-file config/planner.yaml

Topics (relative to the node, ~ = /<namespace>/hand_arm_planner):
  in:  ~/grasp_goal (sensor_msgs/JointState)    goal configuration by joint name
       ~/grasp_pose (geometry_msgs/PoseStamped) goal as a palm pose (world or base frame)
       ~/grasp_poses (geometry_msgs/PoseArray)  grasp candidates
       ~/hand_preshape (sensor_msgs/JointState) the hand of the next pose goals
       ~/obstacles (visualization_msgs/MarkerArray)  the live world
       ~/place_pose (geometry_msgs/PoseStamped)  a pick's place: sets the place_pose parameter
       joint_states (sensor_msgs/JointState)    current state, used as the start
  out: ~/trajectory (trajectory_msgs/JointTrajectory, transient local, depth 1)
       ~/result (diagnostic_msgs/DiagnosticStatus)     OK / ERROR per goal, plan, request, world change
       ~/markers (visualization_msgs/MarkerArray, transient local)
       robot_description (std_msgs/String, transient local; parameter publish_robot_description)
Services: ~/plan, ~/cancel (std_srvs/Trigger).

A thin shell: messages are converted to plain values (conversions.py); the job queue
(hand_arm_planning/execution/jobs.py: preemption, cancel, waiting callers, shutdown; the
latest goal and the requests frozen from it in execution/requests.py) runs
`plan_and_time` (method/timed_plan.py) in its worker thread, so the executor keeps answering
while a plan runs; the start comes from the JointStateMonitor (joint_state_monitor.py); the
parameters' descriptors are generated from method/parameters.py. See docs/ros.md.
"""
from __future__ import annotations

import functools
import signal
import threading
import time
import traceback
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from rclpy.signals import SignalHandlerOptions
from geometry_msgs.msg import PoseArray, PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from hand_arm_planning.execution.jobs import Closed, JobQueue
from hand_arm_planning.execution.requests import Goal, LatestGoal, Request, same_request
from hand_arm_planning.execution.joint_state_monitor import JointStateMonitor
from hand_arm_planning.method.parameters import NODE_PARAMETERS, PLANNER_PARAMETERS, PlannerConfig
from hand_arm_planning.method.goals import GraspGoal, check_grasp_goal
from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.timed_plan import plan_and_time
from hand_arm_planning.resources import DEFAULT_PLANNER_CONFIG, data_path
from hand_arm_planning.robot.system import load_system
from hand_arm_planning.ros.pick_display import attached_markers, pick_values, place_pose_parameter
from hand_arm_planning.ros import conversions as conv
from hand_arm_planning.yamlio import one_line
from hand_arm_planning.viewer.server import start_live_viewer

NODE_NAME = "hand_arm_planner"
MAX_WAITING_PLAN_CALLS = 4  # ~/plan calls waiting at once; more are answered at once

LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RESULTS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
GOALS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
# Service request queues: deep, so that a burst of callers is queued, not dropped by the
# middleware before a callback sees it (the default depth 10 lost requests); each queued
# ~/plan request is then answered, "busy" beyond MAX_WAITING_PLAN_CALLS.
SERVICE_QUEUE_DEPTH = 1000
SERVICES = QoSProfile(depth=SERVICE_QUEUE_DEPTH, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)

# Parameters: declared once in hand_arm_planning/method/parameters.py (name, type, default,
# range, description); the node's ROS descriptors are generated from that schema here.
PLANNER_KEYS = tuple(p.name for p in PLANNER_PARAMETERS)
NODE_SCHEMA = {p.name: p for p in NODE_PARAMETERS}
SCHEMA = {**{p.name: p for p in PLANNER_PARAMETERS}, **NODE_SCHEMA}


class StartupError(Exception):
    pass


# The ~/result status name (<node>/<topic>) of the inputs that do not report under /plan.
RESULT_TOPICS = {"_on_obstacles": "obstacles", "_on_hand_preshape": "hand_preshape"}


def _guarded(callback):
    """A callback that logs (and, for a service, answers) instead of letting an unexpected
    exception end the executor's spin: the node never dies from a message."""
    @functools.wraps(callback)
    def wrapper(self, *args):
        with self._inflight_lock:
            self._inflight += 1
        try:
            return callback(self, *args)
        except Exception as exc:  # noqa: BLE001
            # An excerpt of the exception only: its text may quote a whole hostile message.
            text = f"{callback.__name__}: internal error: {type(exc).__name__}: {one_line(exc, 300)}"
            tb = traceback.format_exc()
            self.get_logger().error(f"{text}\n{tb if len(tb) <= 4000 else tb[:2000] + ' ... ' + tb[-2000:]}")
            self._publish_result(False, text, {"failure_reason": "internal_error", "error": text},
                                 RESULT_TOPICS.get(callback.__name__, "plan"))
            if len(args) == 2:  # a service: (request, response)
                args[1].success, args[1].message = False, text
                return args[1]
            return None
        finally:
            with self._inflight_lock:
                self._inflight -= 1
    return wrapper


_ROS_TYPES = {"bool": ParameterType.PARAMETER_BOOL, "int": ParameterType.PARAMETER_INTEGER,
              "float": ParameterType.PARAMETER_DOUBLE, "str": ParameterType.PARAMETER_STRING,
              "float_list": ParameterType.PARAMETER_DOUBLE_ARRAY}


def descriptor(p) -> ParameterDescriptor:
    """The ROS descriptor of a schema Parameter: type, description (with the range and whether
    the lower bound is open), read-only, and an integer or floating-point range for numbers.
    ROS ranges are closed: an open lower bound (max_time > 0) is checked by the schema."""
    text = p.description
    rng = p.range_text()
    if rng:
        text += f" (range {rng}" + (", each element" if p.type == "float_list" else "") + ")"
    if p.length:
        text += f"; {p.length} numbers"
    if p.optional:
        text += "; may be left unset"
    d = ParameterDescriptor(description=text, read_only=p.read_only, type=_ROS_TYPES[p.type])
    if p.type == "int" and p.low is not None and p.high is not None:
        d.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high), step=1)]
    elif p.type == "float" and p.low is not None and p.high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(p.low), to_value=float(p.high), step=0.0)]
    return d


def _ros_value(p, value):
    """A schema value as ROS declares it (lists for float_list, float for doubles)."""
    if value is None:
        return None
    if p.type == "float_list":
        return [float(v) for v in value]
    if p.type == "float":
        return float(value)
    return value


class PlannerNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._inflight_lock = threading.Lock()
        self._inflight = 0  # callbacks running now (shutdown waits for them to return)
        self._pub_lock = threading.Lock()
        self._closed = False  # publishers destroyed: nothing is published any more
        self._accepting = True

        self._base_config = PlannerConfig.from_yaml(data_path(DEFAULT_PLANNER_CONFIG))
        self._declare_parameters()
        try:
            self._planner_config(self._planner_values())
            for name in NODE_SCHEMA:
                if name not in ("start_configuration",):  # needs the scene: checked below
                    self._check_node_value(name, self.get_parameter(name).value)
        except ValueError as exc:
            raise StartupError(f"invalid parameter: {exc}") from None

        urdf, scene, coll = (self.get_parameter(n).value or None for n in ("urdf", "scene", "collision_config"))
        try:
            system = load_system(urdf, scene, coll)
        except (ValueError, OSError) as exc:
            raise StartupError(f"cannot load the robot/scene: {exc}") from None
        self.model = system.model
        self.planner = HandArmPlanner(system, self._base_config)  # holds the live world
        self._scene_names = [o.name for o in system.scene.obstacles]
        self._preshape: dict | None = None  # the latest ~/hand_preshape (None: DEFAULT_PRESHAPE)
        try:
            self._check_node_value("start_configuration", self.get_parameter("start_configuration").value)
            self._check_node_value("pmd_file", self.get_parameter("pmd_file").value)
        except ValueError as exc:
            raise StartupError(f"invalid parameter: {exc}") from None
        self.joint_states = JointStateMonitor(self.model.joint_names, self._fallback_start)
        self._log_loaded()
        try:  # the 3-D page of the live state (viewer/server.py); it never waits on planning nor planning on it
            self.viewer = start_live_viewer((urdf, scene, coll), self._param("viewer_host"),
                                            self._param("viewer_port"), self.get_logger().warning)
        except ValueError as exc:
            raise StartupError(f"invalid parameter: {exc}") from None
        if self.viewer is not None:
            self.get_logger().info(f"viewer: the live state at {self.viewer.url}")
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.traj_pub = self.create_publisher(JointTrajectory, "~/trajectory", LATCHED)
        self.result_pub = self.create_publisher(DiagnosticStatus, "~/result", RESULTS)
        self.marker_pub = self.create_publisher(MarkerArray, "~/markers", LATCHED)
        self.description_pub = (self.create_publisher(String, "robot_description", LATCHED)
                                if self._param("publish_robot_description") else None)
        # The job queue: one worker thread; preemption, cancel, waiting ~/plan callers, shutdown.
        self.jobs = JobQueue(self._run, self._report, MAX_WAITING_PLAN_CALLS, name="hand_arm_planner_worker",
                             log=self.get_logger().error, label=self._label)
        # The latest goal and the plans asked for it, one lock for both (jobs.LatestGoal).
        self.goals = LatestGoal(self.jobs, self._freeze, same_request)
        # Callback groups: goals (and other inputs that change what is planned) one at a time;
        # joint states on their own; ~/plan callers wait in parallel; ~/cancel never waits
        # behind any of them.
        self._input_group = MutuallyExclusiveCallbackGroup()
        self._cancel_group = MutuallyExclusiveCallbackGroup()
        self._plan_group = ReentrantCallbackGroup()
        self.create_subscription(JointState, "~/grasp_goal", self._on_goal, GOALS, callback_group=self._input_group)
        self.create_subscription(PoseStamped, "~/grasp_pose", self._on_grasp_pose, GOALS,
                                 callback_group=self._input_group)
        self.create_subscription(PoseArray, "~/grasp_poses", self._on_grasp_poses, GOALS,
                                 callback_group=self._input_group)
        self.create_subscription(JointState, "~/hand_preshape", self._on_hand_preshape, GOALS,
                                 callback_group=self._input_group)
        self.create_subscription(PoseStamped, "~/place_pose", self._on_place_pose, GOALS,  # a pick's place
                                 callback_group=self._input_group)
        self.create_subscription(MarkerArray, "~/obstacles", self._on_obstacles, GOALS,
                                 callback_group=self._input_group)
        self.create_subscription(JointState, "joint_states", self._on_joint_states, qos_profile_sensor_data,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        self.create_service(Trigger, "~/plan", self._on_plan, qos_profile=SERVICES,
                            callback_group=self._plan_group)
        self.create_service(Trigger, "~/cancel", self._on_cancel, qos_profile=SERVICES,
                            callback_group=self._cancel_group)

        if self._param("publish_robot_description"):  # false when robot_state_publisher publishes it
            self._publish(self.description_pub, String(data=Path(self.model.urdf_path).read_text()))
        if self._param("publish_markers"):
            self._publish(self.marker_pub, conv.plan_markers(self.system, None, self._param("frame_id")))
        self.get_logger().info(
            f"ready: goals on {self.resolve_topic_name('~/grasp_goal')}, services "
            f"{self.resolve_service_name('~/plan')} and {self.resolve_service_name('~/cancel')}, "
            f"trajectories on {self.resolve_topic_name('~/trajectory')}")

    # ------------------------------------------------------------------ parameters
    def _declare_parameters(self):
        """Every schema key as a ROS parameter: planner keys default to config/planner.yaml's
        values, node keys to the schema's defaults."""
        cfg = self._base_config
        for key, p in SCHEMA.items():
            value = _ros_value(p, getattr(cfg, key) if key in PLANNER_KEYS else p.default)
            if value is None:  # optional and not set (target_point)
                self.declare_parameter(key, Parameter.Type.DOUBLE_ARRAY, descriptor(p))
            else:
                self.declare_parameter(key, value, descriptor(p))

    def _planner_values(self, changes: dict | None = None) -> dict:
        values = {}
        for key in PLANNER_KEYS:
            try:
                values[key] = self.get_parameter(key).value
            except ParameterUninitializedException:  # target_point not set
                values[key] = None
        values.update(changes or {})
        for key, v in values.items():
            if SCHEMA[key].type == "float_list" and v is not None and not isinstance(v, str):
                values[key] = None if (SCHEMA[key].optional and len(v) == 0) else list(v)
        return values

    def _planner_config(self, values: dict) -> PlannerConfig:
        return self._base_config.updated(**values)  # the schema checks each value, naming the key

    def _check_node_value(self, name, value):
        """The schema's check of a node key, then what only the node can check (the scene's
        configurations, the PMD file on disk)."""
        if name in NODE_SCHEMA:
            NODE_SCHEMA[name].check(value, "node parameter")
        if name == "start_configuration":
            self.system.scene.configuration(value)  # ValueError names the scene's configurations
        elif name == "pmd_file":
            p = Path(value)
            if not (p.is_file() or (not p.is_absolute() and data_path(value).is_file())):
                raise ValueError(f"pmd_file {value!r}: no such file (relative paths are looked up in "
                                 f"{data_path('')})")

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {}
        try:
            for p in params:
                if p.name in PLANNER_KEYS:
                    changes[p.name] = p.value
                elif p.name in NODE_SCHEMA:
                    if NODE_SCHEMA[p.name].read_only:
                        raise ValueError(f"{p.name} is read-only (set it at start-up)")
                    self._check_node_value(p.name, p.value)
            if changes:
                self._planner_config(self._planner_values(changes))
                if "pmd_file" in changes:
                    self._check_node_value("pmd_file", changes["pmd_file"])
        except ValueError as exc:
            self.get_logger().warning(f"parameter change refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _param(self, name):
        return self.get_parameter(name).value

    # ------------------------------------------------------------------ logging
    def _log_loaded(self):
        s, m = self.system.scene, self.model
        arm, hand = len(self.system.arm_index), len(self.system.hand_index)
        target = ("P_W " + np.array2string(s.target_point, precision=3) if s.target_point is not None
                  else "P_W 0.14 m along each goal's line of sight")
        cfg = self._planner_config(self._planner_values())
        log = self.get_logger()
        log.info(f"URDF {m.urdf_path}: {m.dof} joints ({arm} arm + {hand} hand)")
        log.info(f"scene {s.path} '{s.name}': {len(s.obstacles)} obstacles "
                 f"({', '.join(o.name for o in s.obstacles)}); {target}")
        log.info(f"PMD file {cfg.pmd_file}; seed {cfg.seed}, max_time {cfg.max_time} s, "
                 f"constrained {cfg.constrained}, use_pmd {cfg.use_pmd}")
        log.info(f"start: {self.resolve_topic_name('joint_states')} when received, else scene "
                 f"configuration '{self._param('start_configuration')}'; plan_on_goal "
                 f"{self._param('plan_on_goal')}")

    @property
    def system(self):
        """The current world (the planner's; ~/obstacles replaces it, a running plan keeps its own)."""
        return self.planner.system

    # ------------------------------------------------------------------ publishing
    def _publish(self, pub, msg) -> bool:
        """Publish unless the node is closing (then the message is dropped: no traceback from a
        publisher whose context is gone)."""
        with self._pub_lock:
            if self._closed:
                return False
            try:
                pub.publish(msg)
                return True
            except Exception as exc:  # noqa: BLE001 - e.g. the context was shut down under us
                self.get_logger().error(f"cannot publish on {pub.topic_name}: {exc}")
                return False

    def _publish_result(self, ok: bool, message: str, values: dict, topic: str = "plan"):
        self._publish(self.result_pub, conv.diagnostic_status(ok, message, values, f"{self.get_name()}/{topic}",
                                                              self.model.name))

    # ------------------------------------------------------------------ inputs
    @_guarded
    def _on_joint_states(self, msg: JointState):
        try:
            values = conv.joint_state_to_dict(msg, "joint_states")
        except ValueError as exc:
            self.joint_states.reject(str(exc))
            self.get_logger().warning(f"{exc}: message ignored", throttle_duration_sec=5.0)
            return
        if self.joint_states.update(values):
            self.get_logger().info(f"first joint_states received ({self.joint_states.received} of our joints): "
                                   "plans start from the current state from now on")

    def _fallback_start(self):
        name = self._param("start_configuration")
        return self.system.scene.configuration(name), f"scene configuration '{name}'"

    def start_state(self):
        """(q, source) of the start; ValueError when the joint states cannot be used."""
        return self.joint_states.start(float(self._param("joint_states_timeout")))

    def _new_goal_seq(self) -> int:
        return self.goals.next_seq()

    def _reject_goal(self, seq: int, error: str, field_name: str = "goal"):
        """A bad goal: the latest goal (so ~/plan says why), running plans preempted, an ERROR."""
        self.goals.accept(Goal(seq, None, error), False, f"preempted by goal #{seq}")
        self.get_logger().error(f"goal #{seq} rejected: {error}")
        self._publish_result(False, f"goal #{seq} rejected: {error}",
                             {"goal": seq, "failure_reason": "goal_invalid", "error": error, "field": field_name})

    def _freeze(self, goal: Goal) -> Request:
        """The request of a plan to `goal`, as things are now (see Request)."""
        try:
            start, source = self.start_state()
            error = ""
        except ValueError as exc:
            start, source, error = None, "", str(exc)
        return Request(goal, start, source, error, self._planner_values(), self._param("velocity_scaling"),
                       self._param("acceleration_scaling"), self._param("max_jerk") or None)

    def _accept_goal(self, goal: Goal):
        if self.viewer is not None:
            self.viewer.show_request(goal.q)
        # The latest goal and its plan in one step (jobs.LatestGoal): a ~/plan call cannot
        # preempt it with an older goal.
        try:
            job, n = self.goals.accept(goal, self._param("plan_on_goal"), f"preempted by goal #{goal.seq}")
        except Closed:
            return
        if job is not None:
            self.get_logger().info(f"goal #{goal.seq} received: plan {job.id} queued")
        else:
            self.get_logger().info(f"goal #{goal.seq} received (plan_on_goal is false: call "
                                   f"{self.resolve_service_name('~/plan')})"
                                   + (f"; {n} plan(s) preempted" if n else ""))

    @_guarded
    def _on_goal(self, msg: JointState):
        if not self._accepting:
            return
        seq = self._new_goal_seq()
        try:
            q = conv.joint_state_to_configuration(msg, self.model, "goal")
            problem = self.system.checker.describe(q)
            if problem:
                raise ValueError(f"goal is invalid: {problem}")
        except ValueError as exc:
            self._reject_goal(seq, str(exc))
            return
        self._accept_goal(Goal(seq, q))

    def frames(self) -> dict:
        """The frames a pose may be given in: the world frame (`frame_id`) and the robot's base
        frame (the URDF root, at the scene's robot_base). There is no tf2 here."""
        return {self._param("frame_id"): np.eye(4), self.model.root: np.array(self.system.scene.robot_base)}

    def _grasp_goal(self, palm_pose, where: str) -> GraspGoal:
        goal = GraspGoal(palm_pose, None if self._preshape is None else dict(self._preshape))
        check_grasp_goal(goal, self.system.kinematics, where)  # ValueError naming the field
        return goal

    @_guarded
    def _on_grasp_pose(self, msg: PoseStamped):
        if not self._accepting:
            return
        seq = self._new_goal_seq()
        try:
            goal = self._grasp_goal(conv.pose_stamped_to_world(msg, self.frames(), "grasp_pose"), "grasp_pose")
        except ValueError as exc:
            self._reject_goal(seq, str(exc), "grasp_pose")
            return
        self._accept_goal(Goal(seq, goal, kind="pose"))

    @_guarded
    def _on_grasp_poses(self, msg: PoseArray):
        if not self._accepting:
            return
        seq = self._new_goal_seq()
        try:
            poses = conv.pose_array_to_world(msg, self.frames(), "grasp_poses")
            goals = [self._grasp_goal(T, f"grasp_poses.poses[{i}]") for i, T in enumerate(poses)]
        except ValueError as exc:
            self._reject_goal(seq, str(exc), "grasp_poses")
            return
        self._accept_goal(Goal(seq, goals, kind="candidates"))

    @_guarded
    def _on_hand_preshape(self, msg: JointState):
        try:
            pre = conv.hand_preshape(msg, self.model, self.system.hand_joint_names, "hand_preshape")
        except ValueError as exc:
            self.get_logger().error(f"hand preshape rejected (the previous one stays): {exc}")
            self._publish_result(False, f"hand_preshape rejected: {exc}",
                                 {"failure_reason": "invalid_request", "error": str(exc), "field": "hand_preshape"},
                                 "hand_preshape")
            return
        self._preshape = pre
        self.get_logger().info("hand preshape set: the next ~/grasp_pose and ~/grasp_poses use it")

    @_guarded
    def _on_place_pose(self, msg: PoseStamped):
        """~/place_pose -> the place_pose parameter (the next picks put the object there)."""
        try:
            value = place_pose_parameter(msg, self.frames())
            result = self.set_parameters([Parameter("place_pose", Parameter.Type.DOUBLE_ARRAY, value)])[0]
            if not result.successful:
                raise ValueError(result.reason)
        except ValueError as exc:
            self.get_logger().error(f"place pose rejected (the previous one stays): {exc}")
            self._publish_result(False, f"place_pose rejected: {exc}", {"failure_reason": "invalid_request",
                                                                        "error": str(exc), "field": "place_pose"},
                                 "place_pose")
            return
        self.get_logger().info(f"place pose set to {[round(v, 4) for v in value]}: the next picks put the object there")

    @_guarded
    def _on_obstacles(self, msg: MarkerArray):
        """Markers -> the live world (conversions.apply_markers): a running plan keeps the world
        it started with; the next plan uses the new one."""
        if not self._accepting:
            return
        frame = self._param("frame_id")
        try:
            new, errors, counts = conv.apply_markers(self.planner.obstacles, msg, frame, self._scene_names)
        except ValueError as exc:  # more markers than allowed: nothing applied
            new, errors, counts = None, [str(exc)], {}
        changed = bool(new is not None and any(counts.values()))
        if changed:
            t0 = time.perf_counter()
            try:  # the planner owns the live world: one locked swap, all or nothing
                self.planner.set_obstacles(new)
            except Exception as exc:  # noqa: BLE001 - e.g. a mesh fcl cannot use: the world stays as it was
                errors.append(f"the new world could not be built: {type(exc).__name__}: {one_line(exc, 300)}")
                changed = False
            else:
                if self.viewer is not None:
                    self.viewer.show_world(new)
                ms = (time.perf_counter() - t0) * 1e3
                self.get_logger().info(f"world: {len(new)} obstacles ({counts['added']} added, {counts['replaced']} "
                                       f"replaced, {counts['removed']} removed by ~/obstacles), rebuilt in {ms:.1f} ms")
                if self._param("publish_markers"):
                    self._publish(self.marker_pub, conv.plan_markers(self.system, None, frame))
        size = len(self.planner.obstacles)
        summary = (f"{counts.get('added', 0)} added, {counts.get('replaced', 0)} replaced, "
                   f"{counts.get('removed', 0)} removed; the world has {size} obstacles")
        values = {"obstacles": size, **{k: v for k, v in counts.items()}}
        if errors:
            more = len(errors) - conv.SHOWN
            shown = "; ".join(errors[:conv.SHOWN]) + (f"; and {more} more" if more > 0 else "")
            text = f"obstacles: {len(errors)} marker(s) refused ({summary}): {shown}"
            self.get_logger().error(text)
            self._publish_result(False, text, {**values, "failure_reason": "obstacle_invalid", "field": "obstacles",
                                               "error": shown}, "obstacles")
        else:
            self._publish_result(True, f"obstacles: {summary}", values, "obstacles")

    # ------------------------------------------------------------------ jobs
    @staticmethod
    def _label(job) -> str:
        return f"plan {job.id} (goal #{job.payload.seq}, {job.trigger})"

    def _report(self, job):
        """Every finished job: one result on ~/result (the job queue calls this once per job)."""
        values = {"plan": job.id, "goal": job.payload.seq, "trigger": job.trigger, **job.values}
        self._publish_result(job.success, job.message, values)

    def _run(self, job):
        """Plan and time one job (in the worker thread): (success, message, values)."""
        log = self.get_logger()
        req: Request = job.payload  # frozen when the plan was asked for
        if req.start is None:
            msg = f"plan {job.id} (goal #{req.seq}) failed: start_invalid: {req.start_error}"
            log.error(msg)
            return False, msg, {"failure_reason": "start_invalid", "error": req.start_error}
        source, values = req.start_source, req.values
        log.info(f"plan {job.id}: goal #{req.seq} ({job.trigger}), start from {source}, "
                 f"seed {values['seed']}, max_time {values['max_time']} s")
        timed = plan_and_time(self.planner, req.start, req.goal.q, velocity_scaling=req.velocity_scaling,
                              acceleration_scaling=req.acceleration_scaling, cancel=job.cancel,
                              max_jerk=req.max_jerk, **values)
        result = timed.result
        base = {"start_source": source, "goal_type": job.payload.kind, **conv.goal_values(result)}
        # Numbers, and the names of where the minimum clearance is (issue 10: ~/result says it).
        stats = {k: v for k, v in result.stats.items() if isinstance(v, (int, float, np.number, str))}
        if not result.success:
            reason, text = result.failure_reason, result.message
            if reason == "cancelled" and job.cancel_reason:
                reason, text = job.cancel_kind, f"{job.cancel_reason} ({result.message})"
            msg = f"plan {job.id} (goal #{job.payload.seq}) failed: {reason}: {text}"
            log.error(msg)
            if self._param("publish_markers"):
                self._publish(self.marker_pub, conv.plan_markers(self.system, result, self._param("frame_id")))
            return False, msg, {**base, "failure_reason": reason, "error": text, **stats}
        if timed.trajectory is None:
            msg = f"plan {job.id} (goal #{job.payload.seq}) failed: trajectory: {timed.trajectory_error}"
            log.error(msg)
            return False, msg, {**base, "failure_reason": "trajectory_failed", "error": timed.trajectory_error}
        traj = timed.trajectory
        traj_msg = conv.trajectory_to_msg(traj)
        # Check and publish under the lock that preemption takes, so a goal arriving now either
        # cancels this job before it publishes or comes after the publication.
        with self.jobs.lock:
            stale = job.cancel.is_set()
            if not stale:
                self._publish(self.traj_pub, traj_msg)
        if stale:  # cancelled while timing: do not publish a stale trajectory
            msg = f"plan {job.id} (goal #{job.payload.seq}) failed: {job.cancel_kind}: {job.cancel_reason}"
            log.warning(msg)
            return False, msg, {**base, "failure_reason": job.cancel_kind, "error": job.cancel_reason}
        wp_idx = conv.waypoint_points(traj, result.waypoints)
        if self.viewer is not None:
            self.viewer.show_result(result, traj, timed.phases)
            if result.attachment.get("until_index") is not None:  # a place moved the object: the new world
                self.viewer.show_world(self.system.obstacles)
        if self._param("publish_markers"):
            markers = conv.plan_markers(self.system, result, self._param("frame_id"),
                                        roadmap_palm=conv.roadmap_palm_positions(self.system, result))
            markers.markers += attached_markers(self.system, result, self._param("frame_id"))  # a pick's object
            self._publish(self.marker_pub, markers)
        summary = (f"{len(traj)} points, {traj.duration:.2f} s trajectory ({traj.method}); "
                   f"{stats.get('nodes', 0)} nodes, {stats.get('edges', 0)} edges, "
                   f"{stats.get('path_nodes', len(result.waypoints))} waypoints, planned in "
                   f"{stats.get('total_time', 0.0):.2f} s; max pointing error "
                   f"{stats.get('max_pointing_error', 0.0):.2g} rad")
        if stats.get("min_clearance") is not None:
            summary += (f"; min clearance {stats['min_clearance'] * 1000:.2f} mm "
                        f"({stats.get('min_clearance_link')} - {stats.get('min_clearance_obstacle')})")
        if result.candidates:  # which candidate, and why the others were skipped
            summary += f"; {result.message}"
        elif "ik_branch" in base and job.payload.kind == "pose":
            summary += f"; IK branch {base['ik_branch']}"
        msg = f"plan {job.id} (goal #{job.payload.seq}) ok: {summary}"
        log.info(msg)
        return True, msg, {
            **base, **stats, "points": len(traj), "duration": traj.duration,
            "time_parameterization": traj.method, "target_point": list(result.target_point),
            "waypoint_times": [float(traj.time_from_start[i]) for i in wp_idx],
            "edge_constrained": list(result.edge_constrained),
            "goal_on_subspace": bool(result.goal_on_subspace),
            # The phases' boundaries as trajectory times (reach, and approach with an approach)
            **{f"phase_{p['name']}_{end}_s": p[f"{end}_time"] for p in timed.phases for end in ("start", "end")},
            **pick_values(result)}  # a pick's attached object and contacts (ros/pick_display.py)

    # ------------------------------------------------------------------ services
    def _refuse(self, response, text):
        response.success, response.message = False, text
        self.get_logger().error(f"~/plan refused: {text}")
        self._publish_result(False, text, {"failure_reason": "invalid_request", "error": text})
        return response

    @_guarded
    def _on_plan(self, request, response):
        if not self._accepting or self.jobs.closed:
            return self._refuse(response, "cancelled: the node is shutting down")

        def why_not(goal) -> str:
            if goal is None:
                return (f"no goal yet: publish a goal on {self.resolve_topic_name('~/grasp_goal')}, ~/grasp_pose or "
                        "~/grasp_poses first")
            return f"the latest goal (#{goal.seq}) was rejected: {goal.error}" if goal.q is None else ""

        goal, job, attached, refusal = self.goals.request("service", why_not)  # one step: see jobs.LatestGoal
        if refusal:
            return self._refuse(response, refusal)
        self.get_logger().info(f"~/plan: waiting for plan {job.id} (goal #{goal.seq}"
                               + (", already under way)" if attached else ")"))
        self.jobs.wait(job)
        response.success, response.message = job.success, job.message
        return response

    @_guarded
    def _on_cancel(self, request, response):
        cancelled = self.jobs.cancel("cancelled by ~/cancel")
        if cancelled:
            response.success = True
            response.message = "cancelled plan(s) " + ", ".join(str(j.id) for j in cancelled)
        else:
            response.success = False
            response.message = "nothing to cancel: no plan is running"
        self.get_logger().info(f"~/cancel: {response.message}")
        return response

    # ------------------------------------------------------------------ shutdown
    def shutdown(self, timeout: float = 10.0) -> bool:
        """Stop accepting, cancel the running plan, answer every waiting ~/plan caller
        (cancelled: the node is shutting down), join the worker and wait until every callback
        has returned. The executor and the publishers are still alive while this runs."""
        self._accepting = False
        stopped = self.jobs.shutdown("cancelled: the node is shutting down", timeout)
        if not stopped:
            self.get_logger().warning(f"the planner did not stop within {timeout:g} s of the cancel")
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            with self._inflight_lock:
                if self._inflight == 0:
                    break
            time.sleep(0.05)
        return stopped

    def close(self):
        """After the executor stopped: no publication from now on, then destroy the node."""
        with self._pub_lock:
            self._closed = True
        if self.viewer is not None:
            self.viewer.close()
        self.destroy_node()


def main(args=None) -> int:
    """Start the node; SIGINT / SIGTERM shut it down in order (see PlannerNode.shutdown),
    exit code 0; a start-up error is logged as FATAL with exit code 2."""
    stop = threading.Event()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    logger = rclpy.logging.get_logger(NODE_NAME)

    def on_signal(signum, frame):
        if stop.is_set():
            logger.warning(f"{signal.Signals(signum).name} again: still shutting down")
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node, executor, spinner, code = None, None, None, 0
    try:
        node = PlannerNode()
        executor = MultiThreadedExecutor(num_threads=MAX_WAITING_PLAN_CALLS + 4)
        executor.add_node(node)
        spinner = threading.Thread(target=_spin, args=(executor, stop), name="executor", daemon=True)
        spinner.start()
        while not stop.wait(0.2):
            pass
        logger.info("shutting down: refusing new requests, cancelling the running plan")
    except StartupError as exc:
        logger.fatal(str(exc))
        code = 2
    except Exception as exc:  # noqa: BLE001 - e.g. a parameter refused at declaration
        if type(exc).__name__.startswith(("InvalidParameter", "ParameterException")):
            logger.fatal(f"invalid parameter: {exc}")
            code = 2
        else:
            logger.fatal(f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
            code = 1
    finally:
        if node is not None:
            node.shutdown()
            time.sleep(0.2)  # let the executor send the last service responses
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        if spinner is not None:
            spinner.join(5.0)
        if node is not None:
            node.close()
            logger.info("shut down")
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code


def _spin(executor, stop):
    try:
        executor.spin()
    except ExternalShutdownException:
        pass
    except Exception as exc:  # noqa: BLE001 - never expected: stop the node cleanly
        rclpy.logging.get_logger(NODE_NAME).error(f"executor stopped: {type(exc).__name__}: {exc}")
    finally:
        stop.set()


if __name__ == "__main__":
    raise SystemExit(main())
