# SPDX-License-Identifier: BSD-3-Clause
"""Perception-driven pipelines over real DDS (issue 9): palm-pose goals (~/grasp_pose with
~/hand_preshape), candidates (~/grasp_poses) and a live world (~/obstacles), against the
installed planner_node; checks by the project's independent verifier (verify_plan)."""
import math
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("visualization_msgs.msg")

import ros_helpers as rh  # noqa: E402

rh.isolate_dds()

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import Pose, PoseArray, PoseStamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from hand_arm_planning.method.planner import PlanResult  # noqa: E402
from hand_arm_planning.method.verify import verify_plan  # noqa: E402
from hand_arm_planning.robot.transforms import invert  # noqa: E402
from hand_arm_planning.ros import conversions as conv  # noqa: E402

SEED, WAIT = rh.SEED, rh.WAIT
values, goal_msg, traj_arrays = rh.values, rh.goal_msg, rh.traj_arrays
ready, ros_node = rh.ready, rh.ros_node
ACROSS_RADIUS = 0.025  # m, the sphere put across the path


def obstacle_across(system, path, start, goal):
    """A sphere centre near the palm along `path` (beside it, along a palm axis) that at least
    10 of the path's configurations collide with and neither start nor goal does."""
    from hand_arm_planning.robot.scene import parse_obstacle

    palm = system.palm_pose(path)
    for frac in (0.3, 0.5, 0.2, 0.4, 0.6):
        T = palm[int(frac * (len(palm) - 1))]
        for ax in range(3):
            for sgn in (1, -1):
                for off in (0.06, 0.12):
                    c = (T[:3, 3] + sgn * off * T[:3, ax]).tolist()
                    ob = parse_obstacle({"name": "perception/7", "type": "sphere", "radius": ACROSS_RADIUS,
                                         "xyz": c}, "test")
                    world = system.with_obstacles(list(system.obstacles) + [ob])
                    if world.checker.valid(np.stack([start, goal])).all() and (~world.checker.valid(path)).sum() >= 10:
                        return c, world
    pytest.fail("no obstacle position across the path found")


class Pipeline:
    """The client's extra publishers for the pipeline topics and result helpers."""

    def __init__(self, client):
        n, t = client.node, client.target
        q = client.latched.__class__(depth=100, reliability=client.latched.reliability)
        self.client = client
        self.pose_pub = n.create_publisher(PoseStamped, f"{t}/grasp_pose", q)
        self.poses_pub = n.create_publisher(PoseArray, f"{t}/grasp_poses", q)
        self.preshape_pub = n.create_publisher(JointState, f"{t}/hand_preshape", q)
        self.obstacles_pub = n.create_publisher(MarkerArray, f"{t}/obstacles", q)
        assert rh.wait_until(lambda: all(p.get_subscription_count() >= 1 for p in
                                         (self.pose_pub, self.poses_pub, self.preshape_pub, self.obstacles_pub)),
                             WAIT)

    def result(self, publish, name="plan"):
        """Publish, then the next result of `name` (…/plan, …/obstacles, …/hand_preshape)."""
        c = self.client
        n0 = len(c.results)
        publish()
        got = c.wait_for(lambda: [s for s in c.results[n0:] if s.name.endswith("/" + name)], WAIT)
        assert got, f"no {name} result; got {[s.message for s in c.results[n0:]]}"
        return got[0]


def pose_msg(T) -> Pose:
    return conv.pose_msg(T)


def stamped(T, frame="world") -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose = pose_msg(T)
    return msg


def marker(ns, mid, kind=Marker.SPHERE, xyz=(0, 0, 0), scale=(0.05, 0.05, 0.05), action=Marker.ADD,
           frame="world", **kw) -> Marker:
    m = Marker()
    m.header.frame_id = frame
    m.ns, m.id, m.type, m.action = ns, mid, kind, action
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in xyz)
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in scale)
    for k, v in kw.items():
        setattr(m, k, v)
    return m


def plan_result_from_ros(system, traj, status) -> PlanResult:
    """A PlanResult rebuilt from what the node published (trajectory + result key-values), for
    verify_plan: the trajectory's points are the planner's dense path."""
    kv = values(status)
    t, q, _ = traj_arrays(traj)
    wp_times = [float(x) for x in kv["waypoint_times"].split(",")]
    index = [int(np.argmin(np.abs(t - w))) for w in wp_times]
    return PlanResult(True, list(traj.joint_names), None, "ok", waypoints=q[index], path=q, waypoint_index=index,
                      edge_constrained=[x == "true" for x in kv["edge_constrained"].split(",")],
                      target_point=np.array([float(x) for x in kv["target_point"].split(",")]),
                      goal_on_subspace=kv["goal_on_subspace"] == "true",
                      config={"pmd_file": "config/pmd_sah_paper.yaml"})


def palm_error(system, q, T):
    P = system.palm_pose(q)
    dp = np.linalg.norm(P[:3, 3] - T[:3, 3])
    R = P[:3, :3].T @ T[:3, :3]
    ang = math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2)))
    return dp, ang


# --------------------------------------------------------------------------- pose goals
def test_pose_goal_lands_on_the_pose_in_world_and_base_frames(ros_node, system):
    proc, client = ros_node(params={"seed": SEED})
    ready(proc, client)
    pipe = Pipeline(client)
    goal = system.scene.configuration("goal")
    T = system.palm_pose(goal)
    hand = {n: float(goal[i]) for i, n in enumerate(system.model.joint_names) if n.startswith("sah_")}
    pipe.preshape_pub.publish(JointState(name=list(hand), position=list(hand.values())))
    assert client.wait_for(lambda: "hand preshape set" in proc.output, WAIT), proc.output
    branch = system.kinematics.branch_of(goal)
    base = np.array(system.scene.robot_base)
    for frame, pose in (("world", T), (system.model.root, invert(base) @ T)):
        status = pipe.result(lambda: pipe.pose_pub.publish(stamped(pose, frame)))
        assert status.level == DiagnosticStatus.OK, status.message
        kv = values(status)
        assert kv["goal_type"] == "pose" and int(kv["ik_branch"]) == branch
        traj = client.wait_for(lambda: client.trajectories, WAIT)[-1]
        last = np.array(traj.points[-1].positions)
        dp, ang = palm_error(system, last, T)
        assert dp <= 1e-6 and ang <= 1e-6, (frame, dp, ang)
        assert system.kinematics.branch_of(last) == branch
        np.testing.assert_allclose(last[6:], goal[6:], atol=1e-12)  # the preshape given


def test_candidates_skipped_with_reasons(ros_node, system):
    proc, client = ros_node(params={"seed": SEED})
    ready(proc, client)
    pipe = Pipeline(client)
    goal = system.scene.configuration("goal")
    T = system.palm_pose(goal)
    far = T.copy()
    far[:3, 3] += [3.0, 0.0, 0.0]  # out of the arm's reach
    into_table = T.copy()
    into_table[:3, 3] = [-0.5, 1.15, 0.30]  # inside the table: every IK solution collides
    msg = PoseArray()
    msg.header.frame_id = "world"
    msg.poses = [pose_msg(far), pose_msg(into_table), pose_msg(T)]
    status = pipe.result(lambda: pipe.poses_pub.publish(msg))
    assert status.level == DiagnosticStatus.OK, status.message
    kv = values(status)
    assert kv["goal_type"] == "candidates" and kv["candidate_used"] == "2"
    assert kv["candidates"].split(";") == ["0:skipped:goal_unreachable", "1:skipped:goal_invalid", "2:used:"]
    assert "goal[0] skipped: goal_unreachable" in status.message and "goal[1] skipped: goal_invalid" in status.message
    last = np.array(client.wait_for(lambda: client.trajectories, WAIT)[-1].points[-1].positions)
    assert max(palm_error(system, last, T)) <= 1e-6
    # all unreachable: one ERROR listing each reason
    msg.poses = [pose_msg(far), pose_msg(into_table)]
    status = pipe.result(lambda: pipe.poses_pub.publish(msg))
    assert status.level == DiagnosticStatus.ERROR
    assert "none of the 2 grasp candidates" in status.message
    assert "goal[0] skipped: goal_unreachable" in status.message and "goal[1] skipped: goal_invalid" in status.message


# --------------------------------------------------------------------------- a live world
def test_obstacle_across_the_path_is_avoided_and_delete_restores(ros_node, system):
    # Fresh roadmaps: the world alone decides the seeded path (reuse_roadmap: test_roadmap_memory.py).
    proc, client = ros_node(params={"seed": SEED, "max_time": 60.0, "reuse_roadmap": False, "restart_after": 0.0})
    ready(proc, client)
    pipe = Pipeline(client)
    names = system.model.joint_names
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    n_scene = len(system.scene.obstacles)

    first = pipe.result(lambda: client.publish_goal(goal_msg(names, goal)))
    assert first.level == DiagnosticStatus.OK, first.message
    traj0 = client.wait_for(lambda: client.trajectories, WAIT)[-1]
    q0 = traj_arrays(traj0)[1]

    across, world = obstacle_across(system, q0, start, goal)
    add = MarkerArray(markers=[marker("perception", 7, Marker.SPHERE, across, [2 * ACROSS_RADIUS] * 3)])
    status = pipe.result(lambda: pipe.obstacles_pub.publish(add), "obstacles")
    assert status.level == DiagnosticStatus.OK and values(status)["obstacles"] == str(n_scene + 1), status.message
    assert client.wait_for(lambda: f"world: {n_scene + 1} obstacles" in proc.output, WAIT)
    shown = client.wait_for(lambda: [m for m in client.markers
                                     if any(mk.text == "perception/7" for mk in m.markers)], WAIT)
    assert shown, "~/markers not republished with the new obstacle"
    assert (~world.checker.valid(q0)).sum() >= 10, "precondition: the obstacle is across the old path"

    second = pipe.result(lambda: client.publish_goal(goal_msg(names, goal)))
    assert second.level == DiagnosticStatus.OK, second.message
    traj1 = client.wait_for(lambda: client.trajectories[1:], WAIT)[-1]
    assert verify_plan(world, plan_result_from_ros(world, traj1, second), start, goal) == []

    delete = MarkerArray(markers=[marker("perception", 7, action=Marker.DELETE)])
    status = pipe.result(lambda: pipe.obstacles_pub.publish(delete), "obstacles")
    assert status.level == DiagnosticStatus.OK and values(status)["obstacles"] == str(n_scene)
    third = pipe.result(lambda: client.publish_goal(goal_msg(names, goal)))
    assert third.level == DiagnosticStatus.OK, third.message
    traj2 = client.wait_for(lambda: client.trajectories[2:], WAIT)[-1]
    np.testing.assert_array_equal(traj_arrays(traj2)[1], q0)  # the same seed's original path


def test_marker_actions_meshes_and_scene_obstacles(ros_node, system, tmp_path):
    import trimesh

    proc, client = ros_node(params={"seed": SEED})
    ready(proc, client)
    pipe = Pipeline(client)
    n_scene = len(system.scene.obstacles)
    stl = tmp_path / "block.stl"
    trimesh.creation.box(extents=[0.1, 0.1, 0.1]).export(str(stl))
    far = (1.5, -1.5, 0.5)  # away from the robot: nothing here changes the task
    arr = MarkerArray(markers=[
        marker("det", 0, Marker.CUBE, far, (0.1, 0.2, 0.3)),
        marker("det", 1, Marker.CYLINDER, far, (0.1, 0.1, 0.3)),
        marker("det", 2, Marker.MESH_RESOURCE, far, (1, 1, 1), mesh_resource="file://" + str(stl)),
        marker("other", 0, Marker.SPHERE, far, (0.1, 0.1, 0.1)),
    ])
    status = pipe.result(lambda: pipe.obstacles_pub.publish(arr), "obstacles")
    assert status.level == DiagnosticStatus.OK, status.message
    assert values(status)["obstacles"] == str(n_scene + 4) and values(status)["added"] == "4"
    # MODIFY = ADD of an existing (ns, id): replaced, not added
    status = pipe.result(lambda: pipe.obstacles_pub.publish(MarkerArray(markers=[
        marker("det", 0, Marker.CUBE, far, (0.2, 0.2, 0.2))])), "obstacles")
    assert values(status)["replaced"] == "1" and values(status)["obstacles"] == str(n_scene + 4)
    # DELETEALL with a ns: that ns only; without: every marker obstacle, never the scene's
    status = pipe.result(lambda: pipe.obstacles_pub.publish(MarkerArray(markers=[
        marker("det", 0, action=Marker.DELETEALL)])), "obstacles")
    assert values(status)["removed"] == "3" and values(status)["obstacles"] == str(n_scene + 1)
    status = pipe.result(lambda: pipe.obstacles_pub.publish(MarkerArray(markers=[
        marker("", 0, action=Marker.DELETEALL)])), "obstacles")
    assert values(status)["obstacles"] == str(n_scene)
    # a scene obstacle goes only by its name (ns 'scene', text = name)
    status = pipe.result(lambda: pipe.obstacles_pub.publish(MarkerArray(markers=[
        marker("scene", 0, action=Marker.DELETE, text="can_high")])), "obstacles")
    assert status.level == DiagnosticStatus.OK and values(status)["obstacles"] == str(n_scene - 1)
    shown = client.wait_for(lambda: client.markers and [mk.text for mk in client.markers[-1].markers], WAIT)
    assert "can_high" not in shown and "can_low" in shown
    # a goal that collides with the new world is refused with the colliding pair named
    goal = system.scene.configuration("goal")
    palm = system.palm_pose(goal)[:3, 3]
    status = pipe.result(lambda: pipe.obstacles_pub.publish(MarkerArray(markers=[
        marker("det", 9, Marker.SPHERE, palm, (0.03, 0.03, 0.03))])), "obstacles")
    assert status.level == DiagnosticStatus.OK, status.message
    status = pipe.result(lambda: client.publish_goal(goal_msg(system.model.joint_names, goal)))
    assert status.level == DiagnosticStatus.ERROR and "in collision" in status.message and "det/9" in status.message, \
        status.message


def test_bad_pipeline_input_is_named_and_changes_nothing(ros_node, system, tmp_path):
    proc, client = ros_node(params={"seed": SEED})
    ready(proc, client)
    pipe = Pipeline(client)
    n_scene = len(system.scene.obstacles)
    T = system.palm_pose(system.scene.configuration("goal"))

    def bad_goal(publish, *needles):
        status = pipe.result(publish)
        assert status.level == DiagnosticStatus.ERROR, status.message
        for n in needles:
            assert n in status.message, (n, status.message)
        return status

    bad_goal(lambda: pipe.pose_pub.publish(stamped(T, "camera_link")),
             "header.frame_id 'camera_link'", "'world'", f"'{system.model.root}'")
    zero = stamped(T)
    zero.pose.orientation.x = zero.pose.orientation.y = zero.pose.orientation.z = zero.pose.orientation.w = 0.0
    bad_goal(lambda: pipe.pose_pub.publish(zero), "grasp_pose.pose.orientation", "zero")
    nan = stamped(T)
    nan.pose.position.y = math.nan
    bad_goal(lambda: pipe.pose_pub.publish(nan), "grasp_pose.pose.position", "non-finite")
    empty = PoseArray()
    empty.header.frame_id = "world"
    bad_goal(lambda: pipe.poses_pub.publish(empty), "grasp_poses", "no poses")
    many = PoseArray()
    many.header.frame_id = "world"
    many.poses = [pose_msg(T)] * (conv.MAX_POSES + 1)
    bad_goal(lambda: pipe.poses_pub.publish(many), f"limit of {conv.MAX_POSES}")
    st = pipe.result(lambda: pipe.preshape_pub.publish(JointState(name=["sah_pinky_base"], position=[0.1])),
                     "hand_preshape")
    assert st.level == DiagnosticStatus.ERROR and "unknown hand joint(s) ['sah_pinky_base']" in st.message

    good = marker("det", 1, Marker.SPHERE, (1.5, -1.5, 0.5), (0.1, 0.1, 0.1))
    bads = [
        (marker("det", 2, frame="camera_link"), "(ns 'det', id 2)", "header.frame_id 'camera_link'"),
        (marker("det", 3, scale=(0.1, -0.1, 0.1)), "(ns 'det', id 3)", "scale must be positive"),
        (marker("det", 4, scale=(0.1, math.nan, 0.1)), "(ns 'det', id 4)", "scale must be positive"),
        (marker("det", 5, Marker.TEXT_VIEW_FACING), "(ns 'det', id 5)", "unsupported marker type 9"),
        (marker("det", 6, Marker.MESH_RESOURCE, mesh_resource="file://" + str(tmp_path / "none.stl")),
         "(ns 'det', id 6)", "not found"),
        (marker("det", 7, Marker.MESH_RESOURCE, mesh_resource="http://example.invalid/x.stl"),
         "(ns 'det', id 7)", "only local file://"),
        (marker("scene", 0, action=Marker.DELETE, text="no_such_thing"), "no such scene obstacle"),
    ]
    garbage = tmp_path / "garbage.stl"
    garbage.write_bytes(b"\x00not a mesh\x00" * 3)
    bads.append((marker("det", 8, Marker.MESH_RESOURCE, mesh_resource="file://" + str(garbage)), "(ns 'det', id 8)",
                 "garbage.stl"))
    arr = MarkerArray(markers=[good] + [b[0] for b in bads])
    status = pipe.result(lambda: pipe.obstacles_pub.publish(arr), "obstacles")
    assert status.level == DiagnosticStatus.ERROR
    assert values(status)["obstacles"] == str(n_scene + 1)  # the good one applied, the rest refused
    assert f"{len(bads)} marker(s) refused" in status.message
    for _, *needles in bads[:conv.SHOWN]:
        for n in needles:
            assert n in status.message, (n, status.message)
    assert proc.alive()
    # nothing else changed: a plan still gives the same trajectory as without any of this
    names = system.model.joint_names
    goal = system.scene.configuration("goal")
    st = pipe.result(lambda: client.publish_goal(goal_msg(names, goal)))
    assert st.level == DiagnosticStatus.OK, st.message
    assert values(st)["start_source"].startswith("scene configuration 'start'")
    time.sleep(0.1)


def test_example_client_pose_and_obstacle_modes(ros_node, system):
    import subprocess
    import sys

    proc, client = ros_node(params={"seed": SEED})
    ready(proc, client)
    n_scene = len(system.scene.obstacles)

    def run(*args):
        out = subprocess.run([sys.executable, "-m", "hand_arm_planning.ros.example_client", "--ns",
                              ros_node.namespace, *args], capture_output=True, text=True, timeout=WAIT * 2)
        assert "Traceback" not in out.stderr, out.stderr
        return out

    out = run("--obstacle", "1.5", "-1.5", "0.5", "0.1", "--id", "3")
    assert out.returncode == 0 and f"the world has {n_scene + 1} obstacles" in out.stdout, out.stdout + out.stderr
    out = run("--obstacle-delete", "3")
    assert out.returncode == 0 and f"the world has {n_scene} obstacles" in out.stdout, out.stdout + out.stderr
    out = run("--pose")
    assert out.returncode == 0 and "goal_type: pose" in out.stdout and "trajectory:" in out.stdout, \
        out.stdout + out.stderr
    out = run("--pose", "0", "0", "0", "0", "0", "0", "0")
    assert out.returncode == 1 and "quaternion is zero" in out.stdout, out.stdout + out.stderr
    out = run("--pose", "1", "2")
    assert out.returncode == 2 and "--pose takes 7 numbers" in out.stderr


def test_hostile_values_strings_and_tolerances_over_dds(ros_node, system):
    """Issue 20 points 1, 3, 4, 5, 6 on the running node: a quaternion of 1e200-sized components
    plans to the pose it names (it was the identity); a max-float position is refused on
    arrival naming the field; a 5,000-character mesh_resource is refused by the 256 limit under
    the obstacles status, quoted short; the scene's own start hand (2e-10 rad below a limit) is
    a valid preshape; ~/result says which object was taken as the grasped one."""
    proc, client = ros_node(params={"seed": SEED})
    ready(proc, client)
    pipe = Pipeline(client)
    goal = system.scene.configuration("goal")
    T = system.palm_pose(goal)
    hand = {n: float(goal[i]) for n, i in zip(system.hand_joint_names, system.hand_index)}
    pipe.preshape_pub.publish(JointState(name=list(hand), position=list(hand.values())))
    assert client.wait_for(lambda: "hand preshape set" in proc.output, WAIT), proc.output
    huge = stamped(T)
    o = huge.pose.orientation
    o.x, o.y, o.z, o.w = (v * 1e200 for v in (o.x, o.y, o.z, o.w))
    status = pipe.result(lambda: pipe.pose_pub.publish(huge))
    assert status.level == DiagnosticStatus.OK, status.message
    assert values(status)["target_object"] == "goal_can" and values(status)["target_object_from"] == "goal hand"
    last = np.array(client.wait_for(lambda: client.trajectories, WAIT)[-1].points[-1].positions)
    dp, ang = palm_error(system, last, T)
    assert dp <= 1e-6 and ang <= 1e-6, (dp, ang)

    far = stamped(T, system.model.root)
    far.pose.position.x = 1.7976931348623157e308
    status = pipe.result(lambda: pipe.pose_pub.publish(far))
    assert status.level == DiagnosticStatus.ERROR
    assert "grasp_pose.pose.position: x=1.79769e+308 m is beyond the limit of 10000 m" in status.message

    long_mesh = marker("det", 9, Marker.MESH_RESOURCE, mesh_resource="file:///" + "m" * 5000 + ".stl")
    status = pipe.result(lambda: pipe.obstacles_pub.publish(MarkerArray(markers=[long_mesh])), "obstacles")
    assert status.level == DiagnosticStatus.ERROR and values(status)["failure_reason"] == "obstacle_invalid"
    assert "mesh_resource" in status.message and "limit of 256 characters" in status.message
    assert len(status.message) < 1000 and all(len(kv.value) < 1000 for kv in status.values)

    start = system.scene.configuration("start")
    start_hand = {n: float(start[i]) for n, i in zip(system.hand_joint_names, system.hand_index)}
    n0 = len(client.results)
    pipe.preshape_pub.publish(JointState(name=list(start_hand), position=list(start_hand.values())))
    assert client.wait_for(lambda: proc.output.count("hand preshape set") >= 2, WAIT), proc.output
    assert not [s for s in client.results[n0:] if s.name.endswith("/hand_preshape")]
    assert proc.alive()
