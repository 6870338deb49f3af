"""Messages <-> plain values: JointState -> configuration, TimedTrajectory -> JointTrajectory,
plan -> DiagnosticStatus and MarkerArray. Every conversion error is a ValueError whose message
names the field or joint at fault."""
from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose
from std_msgs.msg import ColorRGBA
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray


# --------------------------------------------------------------------------- bounds
# What one message may hold; more is refused with an error naming the limit. Far above any
# real use (the robot has 19 joints; a whole-robot joint_states of a big system has ~100),
# small enough that checking and reporting a message stays cheap (every check is linear).
MAX_JOINTS = 1000        # names / positions in a sensor_msgs/JointState
MAX_MARKERS = 1000       # markers in a visualization_msgs/MarkerArray on ~/obstacles
MAX_POSES = 100          # poses in a geometry_msgs/PoseArray on ~/grasp_poses
MAX_NAME_LENGTH = 256    # characters of a joint name, frame_id, marker ns or mesh path
SHOWN = 5                # offending names shown in an error message (then the count)


def short(text, limit: int = 40) -> str:
    """repr of a name cut to `limit` characters: an error never echoes a huge value."""
    text = str(text)
    return repr(text) if len(text) <= limit else repr(text[:limit]) + f"...({len(text)} chars)"


def few(names, limit: int = SHOWN) -> str:
    """At most `limit` names (each cut short) and how many there are in all."""
    names = list(names)
    shown = "[" + ", ".join(short(n) for n in names[:limit]) + "]"
    return shown if len(names) <= limit else f"{shown} and {len(names) - limit} more ({len(names)} in all)"


def check_count(what: str, field: str, n: int, limit: int):
    if n > limit:
        raise ValueError(f"{what}: {field} has {n} entries, more than the limit of {limit} per message")


def duplicates(names) -> list:
    """Names appearing more than once, in first-appearance order (linear)."""
    seen, dup = set(), {}
    for n in names:
        if n in seen:
            dup[n] = None
        seen.add(n)
    return list(dup)


# --------------------------------------------------------------------------- JointState
def joint_state_to_dict(msg, what: str = "goal") -> dict:
    """{name: position} of a sensor_msgs/JointState; ValueError for a malformed message
    (more than MAX_JOINTS names or positions, lengths that differ, duplicates, names longer
    than MAX_NAME_LENGTH)."""
    check_count(what, "name", len(msg.name), MAX_JOINTS)
    check_count(what, "position", len(msg.position), MAX_JOINTS)
    names, positions = list(msg.name), list(msg.position)
    if not names:
        raise ValueError(f"{what}: the JointState has no joint names")
    if len(names) != len(positions):
        raise ValueError(f"{what}: the JointState has {len(names)} names but {len(positions)} positions "
                         "(name and position must have the same length)")
    long_names = [n for n in names if len(n) > MAX_NAME_LENGTH]
    if long_names:
        raise ValueError(f"{what}: joint name(s) {few(long_names)} longer than {MAX_NAME_LENGTH} characters")
    dup = duplicates(names)
    if dup:
        raise ValueError(f"{what}: joint(s) {few(dup)} appear more than once in the JointState")
    return dict(zip(names, (float(p) for p in positions)))


def nonfinite_joints(values: dict) -> list:
    return [f"{k}={v}" for k, v in values.items() if not math.isfinite(v)]


def joint_state_to_configuration(msg, model, what: str = "goal") -> np.ndarray:
    """The model's configuration vector from a JointState naming every actuated joint once
    (any order). ValueError names length mismatches, duplicates, unknown or missing joints
    and NaN/inf values (at most SHOWN of them, and the count)."""
    values = joint_state_to_dict(msg, what)
    known = set(model.joint_names)
    unknown = [k for k in values if k not in known]
    if unknown:
        raise ValueError(f"{what}: unknown joint(s) {few(unknown)}; the planner's joints are "
                         f"{list(model.joint_names)}")
    missing = [n for n in model.joint_names if n not in values]
    if missing:
        raise ValueError(f"{what}: missing joint(s) {missing} (a goal needs all {model.dof} joints)")
    bad = nonfinite_joints(values)
    if bad:
        raise ValueError(f"{what}: non-finite position(s) {', '.join(bad)}")
    return model.configuration_from_dict(values, what)


# --------------------------------------------------------------------------- trajectories
def duration_to_seconds(d) -> float:
    return d.sec + d.nanosec * 1e-9


def trajectory_to_msg(traj, frame_id: str = "") -> JointTrajectory:
    """trajectory.TimedTrajectory -> trajectory_msgs/JointTrajectory (header stamp zero:
    'start on receipt', as ros2_control's joint_trajectory_controller reads it). Times are
    kept strictly increasing after rounding to nanoseconds."""
    msg = JointTrajectory()
    msg.header.frame_id = frame_id
    msg.joint_names = list(traj.joint_names)
    prev = -1
    points = []
    for i in range(len(traj.time_from_start)):
        ns = max(int(round(float(traj.time_from_start[i]) * 1e9)), prev + 1)
        prev = ns
        p = JointTrajectoryPoint()
        p.positions = [float(v) for v in traj.positions[i]]
        p.velocities = [float(v) for v in traj.velocities[i]]
        p.accelerations = [float(v) for v in traj.accelerations[i]]
        p.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        points.append(p)
    msg.points = points
    return msg


def waypoint_points(traj, waypoints) -> list:
    """Index in traj.positions of each waypoint (the trajectory points are the planner's
    dense configurations, so every waypoint is one of them exactly)."""
    out, start = [], 0
    pos = np.asarray(traj.positions)
    for w in np.asarray(waypoints):
        hits = np.nonzero(np.all(pos[start:] == w, axis=1))[0]
        if len(hits) == 0:  # not found exactly: the nearest point from here on
            hits = [int(np.argmin(np.linalg.norm(pos[start:] - w, axis=1)))]
        start += int(hits[0])
        out.append(start)
    return out


# --------------------------------------------------------------------------- results
def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.9g}"
    if isinstance(v, (list, tuple, np.ndarray)):
        return ",".join(_fmt(x) for x in v)
    return str(v)


def diagnostic_status(ok: bool, message: str, values: dict, name: str = "hand_arm_planner/plan",
                      hardware_id: str = "") -> DiagnosticStatus:
    """OK or ERROR status; values become key-value pairs (lists comma-separated)."""
    status = DiagnosticStatus()
    status.level = DiagnosticStatus.OK if ok else DiagnosticStatus.ERROR
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items() if v is not None]
    return status


# --------------------------------------------------------------------------- markers
def quaternion_xyzw(R) -> tuple:
    """Unit quaternion (x, y, z, w) of a rotation matrix."""
    R = np.asarray(R, float)[:3, :3]
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x, y, z = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x, y, z = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x, y, z = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s
    n = math.sqrt(x * x + y * y + z * z + w * w)
    return x / n, y / n, z / n, w / n


def pose_msg(T) -> Pose:
    T = np.asarray(T, float)
    p = Pose()
    p.position.x, p.position.y, p.position.z = (float(v) for v in T[:3, 3])
    q = quaternion_xyzw(T)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
    return p


def _point(xyz) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def _marker(ns, mid, kind, frame_id, rgba, stamp=None) -> Marker:
    m = Marker()
    m.header.frame_id = frame_id
    if stamp is not None:
        m.header.stamp = stamp
    m.ns, m.id, m.type, m.action = ns, mid, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.color = ColorRGBA(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))
    return m


def obstacle_markers(scene, frame_id="world", stamp=None) -> list:
    out = []
    for i, ob in enumerate(scene.obstacles):
        if ob.type == "box":
            m = _marker("obstacles", i, Marker.CUBE, frame_id, (0.6, 0.6, 0.65, 0.8), stamp)
            m.scale.x, m.scale.y, m.scale.z = (float(v) for v in ob.size)
        elif ob.type == "cylinder":
            m = _marker("obstacles", i, Marker.CYLINDER, frame_id, (0.2, 0.5, 0.9, 0.9), stamp)
            m.scale.x = m.scale.y = 2.0 * float(ob.size[0])
            m.scale.z = float(ob.size[1])
        elif ob.type == "sphere":
            m = _marker("obstacles", i, Marker.SPHERE, frame_id, (0.2, 0.5, 0.9, 0.9), stamp)
            m.scale.x = m.scale.y = m.scale.z = 2.0 * float(ob.size[0])
        else:  # mesh
            m = _marker("obstacles", i, Marker.MESH_RESOURCE, frame_id, (0.6, 0.6, 0.65, 0.9), stamp)
            m.mesh_resource = "file://" + str(ob.mesh_file)
            m.scale.x, m.scale.y, m.scale.z = (float(v) for v in ob.mesh_scale)
        m.pose = pose_msg(ob.pose)
        m.text = ob.name
        out.append(m)
    return out


def plan_markers(system, result=None, frame_id="world", stamp=None, roadmap_palm=None) -> MarkerArray:
    """DELETEALL, then the obstacles and, for a plan: P_W, the goal's line of sight to P_W,
    the palm path, the palm positions of the waypoints and (if given) of the roadmap nodes."""
    clear = Marker()
    clear.header.frame_id = frame_id
    clear.action = Marker.DELETEALL
    markers = [clear] + obstacle_markers(system.scene, frame_id, stamp)
    target = None if result is None else result.target_point
    if target is not None:
        m = _marker("target", 0, Marker.SPHERE, frame_id, (1.0, 0.1, 0.1, 1.0), stamp)
        m.pose.position = _point(target)
        m.scale.x = m.scale.y = m.scale.z = 0.02
        m.text = "P_W"
        markers.append(m)
    if result is not None and result.success and result.path is not None:
        path = np.asarray(result.path)
        sight = system.sight_pose(path[-1])
        if target is not None:
            m = _marker("line_of_sight", 0, Marker.ARROW, frame_id, (1.0, 0.8, 0.0, 1.0), stamp)
            m.points = [_point(sight[:3, 3]), _point(target)]
            m.scale.x, m.scale.y, m.scale.z = 0.004, 0.01, 0.015  # shaft, head diameter, head length
            markers.append(m)
        palm = system.palm_pose(path)[:, :3, 3]
        m = _marker("palm_path", 0, Marker.LINE_STRIP, frame_id, (0.1, 0.8, 0.2, 1.0), stamp)
        m.points = [_point(p) for p in palm]
        m.scale.x = 0.004
        markers.append(m)
        wp = system.palm_pose(np.asarray(result.waypoints))[:, :3, 3]
        m = _marker("waypoints", 0, Marker.SPHERE_LIST, frame_id, (0.1, 0.4, 0.1, 1.0), stamp)
        m.points = [_point(p) for p in wp]
        m.scale.x = m.scale.y = m.scale.z = 0.015
        markers.append(m)
    if roadmap_palm is not None and len(roadmap_palm):
        m = _marker("roadmap", 0, Marker.SPHERE_LIST, frame_id, (0.5, 0.5, 0.5, 0.6), stamp)
        m.points = [_point(p) for p in np.asarray(roadmap_palm)]
        m.scale.x = m.scale.y = m.scale.z = 0.006
        markers.append(m)
    return MarkerArray(markers=markers)


def roadmap_palm_positions(system, result):
    """World palm positions (N, 3) of the roadmap's nodes, when the PlanResult carries them
    (`roadmap_palm_positions` (N, 3) or `roadmap_configurations` (N, dof)); else None."""
    pts = getattr(result, "roadmap_palm_positions", None)
    if pts is not None and len(pts):
        return np.asarray(pts, float).reshape(-1, 3)
    qs = getattr(result, "roadmap_configurations", None)
    if qs is not None and len(qs):
        return system.palm_pose(np.asarray(qs, float))[:, :3, 3]
    return None
