# SPDX-License-Identifier: BSD-3-Clause
"""The `hand_arm_planner` node: grasp goals in, a JointTrajectory for the robot's joints out.

    ros2 run hand_arm_planning planner_node --ros-args --params-file config/planner.yaml

Goals on ~/grasp_goal, ~/grasp_pose, ~/grasp_poses (with ~/hand_preshape), the live world on ~/obstacles, the start
from joint_states; out on ~/trajectory, ~/result and ~/markers; services ~/plan and ~/cancel (docs/ros.md lists
every interface and parameter). A thin shell, as rclpy's examples: messages <-> values in conversions.py, ~/result's
texts in results.py, parameters from the one schema in node_parameters.py, ~/obstacles -> the planning scene in
live_world.py, QoS in qos.py, signals, memory and shutdown in node_runtime.py, a pick's display in pick_display.py.
The job queue (execution/jobs.py, requests.py) plans and times in its worker thread, and publishes a trajectory (and
applies a place's world after it) only while its plan is current. A new input: a subscription in __init__ (in
`inputs` when it changes what is planned) and a `@guarded` callback.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.task import Future
from geometry_msgs.msg import PoseArray, PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from hand_arm_planning.execution.jobs import Closed, JobQueue
from hand_arm_planning.execution.requests import Goal, LatestGoal, Request, freeze_request, same_request
from hand_arm_planning.execution.joint_state_monitor import JointStateMonitor
from hand_arm_planning.method.parameters import PlannerConfig
from hand_arm_planning.method.goals import GraspGoal, check_goal_configuration, check_grasp_goal
from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.roadmap_file import PlannerRoadmapFile
from hand_arm_planning.method.timed_plan import plan_and_time
from hand_arm_planning.resources import DEFAULT_PLANNER_CONFIG, data_path
from hand_arm_planning.robot.system import load_system
from hand_arm_planning.ros import conversions as conv, results
from hand_arm_planning.ros.live_world import LiveWorld
from hand_arm_planning.ros.node_parameters import NODE_SCHEMA, NodeParameters, integers_as_doubles
from hand_arm_planning.ros.node_runtime import (Inflight, Outbox, StartupError, guarded, releasing, run, startup_check,
                                                wait_out_predecessor)
from hand_arm_planning.ros.pick_display import PLACE_POSE, attached_markers, pick_values, set_place_pose
from hand_arm_planning.ros.qos import GOALS, LATCHED, RESULTS, SERVICES
from hand_arm_planning.viewer.live import start_live_viewer

NODE_NAME = "hand_arm_planner"
MAX_WAITING_PLAN_CALLS = 4  # ~/plan calls waiting at once; more are answered at once


class PlannerNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.inflight = Inflight()  # callbacks running now (shutdown waits for them to return)
        self.outbox = Outbox(self.get_logger().error)  # closed: nothing is published any more
        self._accepting = True

        # Every schema key as a ROS parameter; start_configuration is checked once the scene is loaded.
        self.params = NodeParameters(self, PlannerConfig.from_yaml(data_path(DEFAULT_PLANNER_CONFIG)),
                                     {"start_configuration": lambda name: self.system.scene.configuration(name)})
        startup_check(self.params.planner_config)
        startup_check(lambda: self.params.check_current(n for n in NODE_SCHEMA if n != "start_configuration"))
        files = tuple(self._param(n) or None for n in ("urdf", "scene", "collision_config", "robot_file"))
        try:
            system = load_system(*files)
        except (ValueError, OSError) as exc:
            raise StartupError(f"cannot load the robot/scene: {exc}") from None
        self.model = system.model
        self.planner = HandArmPlanner(system, self.params.base_config)  # holds the live world
        self.roadmap_file = PlannerRoadmapFile(self._param("roadmap_file"), self.planner, self.get_logger())
        self.world = LiveWorld(self.planner)  # ~/obstacles -> the planning scene (update_obstacles)
        self._preshape: dict | None = None  # the latest ~/hand_preshape (None: the robot's default_preshape)
        startup_check(lambda: self.params.check_current(("start_configuration", "pmd_file")))
        self.joint_states = JointStateMonitor(self.model.joint_names, self._fallback_start)
        for line in results.loaded(self.system, self.params.planner_config(), self.resolve_topic_name("joint_states"),
                                   self._param("start_configuration"), self._param("plan_on_goal")):
            self.get_logger().info(line)  # what was loaded, where plans start from
        # The 3-D page of the live state (viewer/live.py); it never waits on planning nor planning on it.
        self.viewer = startup_check(lambda: start_live_viewer(files, self._param("viewer_host"), self._param(
            "viewer_port"), self.get_logger().warning, self._param("viewer_lighting")))
        if self.viewer is not None:
            self.get_logger().info(f"viewer: the live state at {self.viewer.url}")
        self.add_pre_set_parameters_callback(integers_as_doubles)  # `max_time 5` means 5.0
        self.add_on_set_parameters_callback(self.params.on_set)

        wait_out_predecessor(self.get_fully_qualified_name(), self.get_logger().info)  # docs/ros.md, "Restarts"
        self.traj_pub = self.create_publisher(JointTrajectory, "~/trajectory", LATCHED)
        self.result_pub = self.create_publisher(DiagnosticStatus, "~/result", RESULTS)
        self.marker_pub = self.create_publisher(MarkerArray, "~/markers", LATCHED)
        self.description_pub = (self.create_publisher(String, "robot_description", LATCHED)
                                if self._param("publish_robot_description") else None)
        # The job queue: one worker; preemption, cancel, waiting callers, shutdown; memory given back after plans.
        self.jobs = JobQueue(releasing(self._run), self._report, MAX_WAITING_PLAN_CALLS, name="hand_arm_planner_worker",
                             log=self.get_logger().error, label=results.job_label)
        # The latest goal and the plans asked for it, one lock for both (requests.LatestGoal).
        self.goals = LatestGoal(self.jobs, self._freeze, same_request)
        # One executor thread (node_runtime.run); ~/plan awaits its plan (its callers wait in parallel),
        # the inputs that change what is planned go one at a time should more threads spin the node.
        self._input_group = MutuallyExclusiveCallbackGroup()
        inputs = dict(qos_profile=GOALS, callback_group=self._input_group)
        self.create_subscription(JointState, "~/grasp_goal", self._on_goal, **inputs)
        self.create_subscription(PoseStamped, "~/grasp_pose", self._on_grasp_pose, **inputs)
        self.create_subscription(PoseArray, "~/grasp_poses", self._on_grasp_poses, **inputs)
        self.create_subscription(JointState, "~/hand_preshape", self._on_hand_preshape, **inputs)
        self.create_subscription(MarkerArray, "~/obstacles", self._on_obstacles, **inputs)
        self.create_subscription(PoseStamped, "~/place_pose", self._on_place_pose, **inputs)  # a pick's place
        self.create_subscription(String, "~/pick_object", self._on_pick_object, **inputs)  # grasps generated
        self.create_subscription(JointState, "joint_states", self._on_joint_states, qos_profile_sensor_data,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        self.create_service(Trigger, "~/plan", self._on_plan, qos_profile=SERVICES,
                            callback_group=ReentrantCallbackGroup())
        self.create_service(Trigger, "~/cancel", self._on_cancel, qos_profile=SERVICES,
                            callback_group=MutuallyExclusiveCallbackGroup())

        if self._param("publish_robot_description"):  # false when robot_state_publisher publishes it
            self.outbox.publish(self.description_pub, String(data=Path(self.model.urdf_path).read_text()))
        self._publish_markers(None)
        self.get_logger().info(
            f"ready: goals on {self.resolve_topic_name('~/grasp_goal')}, services "
            f"{self.resolve_service_name('~/plan')} and {self.resolve_service_name('~/cancel')}, "
            f"trajectories on {self.resolve_topic_name('~/trajectory')}")

    def _param(self, name):
        return self.params.value(name)

    @property
    def system(self):
        """The current world (the planner's; ~/obstacles replaces it, a running plan keeps its own)."""
        return self.planner.system

    # ------------------------------------------------------------------ publishing
    def publish_result(self, ok: bool, message: str, values: dict, topic: str = results.PLAN):
        self.outbox.publish(self.result_pub, results.diagnostic_status(
            ok, message, values, f"{self.get_name()}/{topic}", self.model.name))

    def _publish_markers(self, result, roadmap: bool = False):
        """~/markers of the world and of a plan's result (with its roadmap's palm positions)."""
        if self._param("publish_markers"):
            palm = conv.roadmap_palm_positions(self.system, result) if roadmap else None
            markers = conv.plan_markers(self.system, result, self._param("frame_id"), roadmap_palm=palm)
            markers.markers += attached_markers(self.system, result, self._param("frame_id"))  # a pick's object
            self.outbox.publish(self.marker_pub, markers)

    # ------------------------------------------------------------------ inputs
    @guarded()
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

    def _reject_goal(self, seq: int, error: str, field_name: str = "goal"):
        """A bad goal: the latest goal (so ~/plan says why), running plans preempted, an ERROR."""
        self.goals.accept(Goal(seq, None, error), False, f"preempted by goal #{seq}")
        self.get_logger().error(f"goal #{seq} rejected: {error}")
        self.publish_result(False, *results.goal_rejected(seq, error, field_name))

    def _freeze(self, goal: Goal) -> Request:
        """The request of a plan to `goal`, as things are now (see Request); ~/pick_object's picks."""
        values = {**self.params.planner_values(), **({"close": True} if goal.kind == "object" else {})}
        return freeze_request(goal, self.joint_states, self._param, values)

    def _accept_goal(self, goal: Goal):
        if self.viewer is not None:
            self.viewer.show_request(goal.q)
        # The latest goal and its plan in one step (requests.LatestGoal): a ~/plan call cannot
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

    def _take_goal(self, field_name: str, kind: str, make):
        """A goal message: make() -> what to plan to (ValueError: rejected, naming the field)."""
        if not self._accepting:
            return
        seq = self.goals.next_seq()
        try:
            q = make()
        except ValueError as exc:
            self._reject_goal(seq, str(exc), field_name)
            return
        self._accept_goal(Goal(seq, q, kind=kind))

    @guarded()
    def _on_goal(self, msg: JointState):
        def configuration():
            return check_goal_configuration(self.system, conv.joint_state_to_configuration(msg, self.model, "goal"))
        self._take_goal("goal", "configuration", configuration)

    def frames(self) -> dict:
        """The frames of a pose: the world (`frame_id`), the robot's base (the URDF root; no tf2)."""
        return {self._param("frame_id"): np.eye(4), self.model.root: np.array(self.system.scene.robot_base)}

    def _grasp_goal(self, palm_pose, where: str) -> GraspGoal:
        goal = GraspGoal(palm_pose, None if self._preshape is None else dict(self._preshape))
        check_grasp_goal(goal, self.system.kinematics, where)  # ValueError naming the field
        return goal

    @guarded()
    def _on_grasp_pose(self, msg: PoseStamped):
        self._take_goal("grasp_pose", "pose", lambda: self._grasp_goal(
            conv.pose_stamped_to_world(msg, self.frames(), "grasp_pose"), "grasp_pose"))

    @guarded()
    def _on_pick_object(self, msg: String):  # a pick (close: true) of an obstacle of the live world
        self._take_goal("pick_object", "object", lambda: conv.object_goal(msg, self.system.checker.obstacle_names))

    @guarded()
    def _on_grasp_poses(self, msg: PoseArray):
        self._take_goal("grasp_poses", "candidates", lambda: [
            self._grasp_goal(T, f"grasp_poses.poses[{i}]")
            for i, T in enumerate(conv.pose_array_to_world(msg, self.frames(), "grasp_poses"))])

    def _setting(self, topic: str, what: str, apply):
        """A setting (~/hand_preshape, ~/place_pose): apply() -> the log line; a ValueError refuses it."""
        try:
            line = apply()
        except ValueError as exc:
            self.get_logger().error(f"{what} rejected (the previous one stays): {exc}")
            self.publish_result(False, f"{topic} rejected: {exc}", results.refused(str(exc), topic), topic)
            return
        self.get_logger().info(line)

    @guarded(results.HAND_PRESHAPE)
    def _on_hand_preshape(self, msg: JointState):
        def apply():
            self._preshape = conv.hand_preshape(msg, self.model, self.system.hand_joint_names, "hand_preshape")
            return "hand preshape set: the next ~/grasp_pose and ~/grasp_poses use it"
        self._setting(results.HAND_PRESHAPE, "hand preshape", apply)

    @guarded(PLACE_POSE)
    def _on_place_pose(self, msg: PoseStamped):
        """~/place_pose -> the place_pose parameter (the next picks put the object there)."""
        self._setting(PLACE_POSE, "place pose", lambda: set_place_pose(self, msg))

    @guarded(results.OBSTACLES)
    def _on_obstacles(self, msg: MarkerArray):
        """Markers -> the live world (live_world.py): a running plan keeps the world it started
        with; the next plan uses the new one."""
        if not self._accepting:
            return
        update = self.world.apply(msg, self._param("frame_id"))
        if update.changed:
            if self.viewer is not None:
                self.viewer.show_world(update.obstacles)
            self.get_logger().info(results.world_changed(update))
            self._publish_markers(None)
        ok, text, values = results.world_report(update)
        if not ok:
            self.get_logger().error(text)
        self.publish_result(ok, text, values, results.OBSTACLES)

    # ------------------------------------------------------------------ jobs
    def _report(self, job):
        """Every finished job: one result on ~/result (the job queue calls this once per job)."""
        self.publish_result(job.success, job.message, results.job_report(job))

    def _run(self, job):
        """Plan and time one job (in the worker thread): (success, message, values)."""
        log = self.get_logger()
        req: Request = job.payload  # frozen when the plan was asked for
        if req.start is None:
            return self._failed(job, "start_invalid", req.start_error)
        log.info(f"plan {job.id}: goal #{req.seq} ({job.trigger}), start from {req.start_source}, "
                 f"seed {req.values['seed']}, max_time {req.values['max_time']} s")
        timed = plan_and_time(self.planner, req.start, req.goal.q, velocity_scaling=req.velocity_scaling,
                              acceleration_scaling=req.acceleration_scaling, cancel=job.cancel,
                              max_jerk=req.max_jerk, **req.values)
        result = timed.result
        base, stats = results.plan_values(req, result)
        if not result.success:
            reason, error = results.failure_of(job, result)
            failed = self._failed(job, reason, error, base, stats, warn=reason in ("preempted", "cancelled"))
            self._publish_markers(result)
            return failed
        if timed.trajectory is None:
            return self._failed(job, "trajectory_failed", timed.trajectory_error, base, label="trajectory")
        traj_msg = conv.trajectory_to_msg(timed.trajectory)

        if not self.jobs.publish_unless_cancelled(job, lambda: self.outbox.publish(self.traj_pub, traj_msg)):
            return self._failed(job, job.cancel_kind, f"{job.cancel_reason} (while timing the trajectory)", base,
                                warn=True)  # cancelled while timing: stale, and the world stays as it was
        # A place's object moves in the world only with its published trajectory, before this
        # worker's next plan takes its snapshot (the world's rebuild is not under the queue's lock).
        self.planner.scene.apply(result)
        if self.viewer is not None:
            self.viewer.show_result(result, timed.trajectory, timed.phases)
            if result.attachment.get("until_index") is not None:  # a place moved the object: the new world
                self.viewer.show_world(self.system.obstacles)
        self._publish_markers(result, roadmap=True)
        waypoints = conv.waypoint_points(timed.trajectory, result.waypoints)  # their indices in the trajectory
        done = results.plan_succeeded(job, timed, base, stats, waypoints)
        done[2].update(pick_values(result))  # a pick's attached object and contacts (ros/pick_display.py)
        log.info(done[1])
        self.roadmap_file.save()  # after the result is composed: the trajectory is out already
        return done

    def _failed(self, job, reason, error, before=None, after=None, label=None, warn=False):
        failed = results.plan_failed(job, reason, error, before, after, label)
        # One call site per severity: rclpy ties a logging call site to the severity of its
        # first call and raises on another one.
        if warn:
            self.get_logger().warning(failed[1])
        else:
            self.get_logger().error(failed[1])
        return failed

    # ------------------------------------------------------------------ services
    def _refuse(self, response, text):
        response.success, response.message = False, text
        self.get_logger().error(f"~/plan refused: {text}")
        self.publish_result(False, text, results.refused(text))
        return response

    @guarded()
    async def _on_plan(self, request, response):
        if not self._accepting or self.jobs.closed:
            return self._refuse(response, "cancelled: the node is shutting down")
        goal, job, attached, refusal = self.goals.request(  # one step: see LatestGoal
            "service", lambda g: results.not_plannable(g, self.resolve_topic_name("~/grasp_goal")))
        if refusal:
            return self._refuse(response, refusal)
        self.get_logger().info(f"~/plan: waiting for plan {job.id} (goal #{goal.seq}"
                               + (", already under way)" if attached else ")"))
        try:
            await self._finished(job)
        finally:
            self.jobs.release(job)
        response.success, response.message = job.success, job.message
        return response

    def _finished(self, job) -> Future:
        """A future the executor awaits (the thread goes on with other callbacks meanwhile),
        done when `job` is; the executor is woken from the thread that finishes the job."""
        future, executor = Future(), self.executor

        def done(job):
            future.set_result(job)
            if executor is not None:
                executor.wake()
        job.on_done(done)
        return future

    @guarded()
    def _on_cancel(self, request, response):
        cancelled = self.jobs.cancel("cancelled by ~/cancel")
        response.success = bool(cancelled)
        response.message = ("cancelled plan(s) " + ", ".join(str(j.id) for j in cancelled) if cancelled
                            else "nothing to cancel: no plan is running")
        self.get_logger().info(f"~/cancel: {response.message}")
        return response

    # ------------------------------------------------------------------ shutdown (node_runtime.run)
    def shutdown(self, timeout: float = 10.0) -> bool:
        """Stop accepting, cancel the running plan, answer every waiting ~/plan caller
        (cancelled: the node is shutting down), join the worker and wait until every callback
        has returned. The executor and the publishers are still alive while this runs."""
        self._accepting = False
        stopped = self.jobs.shutdown("cancelled: the node is shutting down", timeout)
        if not stopped:
            self.get_logger().warning(f"the planner did not stop within {timeout:g} s of the cancel")
        self.inflight.wait_idle(5.0)
        return stopped

    def close(self):
        """After the executor stopped: no publication from now on, then destroy the node."""
        self.outbox.close()
        if self.viewer is not None:
            self.viewer.close()
        self.destroy_node()


def main(args=None) -> int:
    """Start the node; SIGINT / SIGTERM shut it down in order (PlannerNode.shutdown, then
    close), exit code 0; a start-up error is logged as FATAL with exit code 2 (node_runtime.run)."""
    return run(PlannerNode, NODE_NAME, args=args, dds_memory=True)  # DDS buffers freed once taken


if __name__ == "__main__":
    raise SystemExit(main())
