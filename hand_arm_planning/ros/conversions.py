# SPDX-License-Identifier: BSD-3-Clause
"""Messages <-> plain values: JointState -> configuration, TimedTrajectory -> JointTrajectory,
plan -> MarkerArray, markers -> obstacles (what ~/result says: results.py). Every conversion
error is a ValueError whose message names the field or joint at fault."""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point, Pose
from std_msgs.msg import ColorRGBA
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from hand_arm_planning.method.goals import ObjectGoal
from hand_arm_planning.resources import data_path
from hand_arm_planning.robot.scene import MAX_LENGTH, parse_obstacle
from hand_arm_planning.robot.transforms import matrix_rpy, quaternion_rotation
from hand_arm_planning.yamlio import duplicates, listing


# --------------------------------------------------------------------------- bounds
# What one message may hold; more is refused with an error naming the limit. Far above any
# real use (the robot has 19 joints; a whole-robot joint_states of a big system has ~100),
# small enough that checking and reporting a message stays cheap (every check is linear).
MAX_JOINTS = 1000        # names / positions in a sensor_msgs/JointState
MAX_MARKERS = 1000       # markers in a visualization_msgs/MarkerArray on ~/obstacles
MAX_POSES = 100          # poses in a geometry_msgs/PoseArray on ~/grasp_poses
MAX_NAME_LENGTH = 256    # characters of a joint name, frame_id, marker ns or mesh path
SHOWN = 5                # offending names shown in an error message (then the count)


def quoted_name(text, limit: int = 40) -> str:
    """repr of a name cut to `limit` characters: an error never echoes a huge value."""
    text = str(text)
    return repr(text) if len(text) <= limit else repr(text[:limit]) + f"...({len(text)} chars)"


def few(names, limit: int = SHOWN) -> str:
    """At most `limit` names (each cut short) and how many there are in all."""
    names = list(names)
    shown = "[" + ", ".join(quoted_name(n) for n in names[:limit]) + "]"
    return shown if len(names) <= limit else f"{shown} and {len(names) - limit} more ({len(names)} in all)"


def check_count(what: str, field: str, n: int, limit: int):
    if n > limit:
        raise ValueError(f"{what}: {field} has {n} entries, more than the limit of {limit} per message")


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


def joint_state_to_configuration(msg, model, what: str = "goal") -> np.ndarray:
    """The model's configuration vector from a JointState naming every actuated joint once
    (any order). ValueError names length mismatches and duplicates, then (the model's one
    joint-dict check, RobotModel.joint_values) unknown, missing and NaN/inf joints."""
    return model.configuration_from_dict(joint_state_to_dict(msg, what), what)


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


# --------------------------------------------------------------------------- poses
def pose_to_matrix(pose, where: str = "pose") -> np.ndarray:
    """geometry_msgs/Pose -> 4x4; ValueError naming the field for NaN/inf, a coordinate beyond
    MAX_LENGTH (10 km, as for obstacles: checked here, before any frame transform can overflow
    it) or a zero quaternion (transforms.quaternion_rotation: scaled, normalised, checked)."""
    p = np.array([pose.position.x, pose.position.y, pose.position.z], float)
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{where}.position has non-finite components {p.tolist()}")
    big = [f"{axis}={v:g}" for axis, v in zip("xyz", p) if abs(v) > MAX_LENGTH]
    if big:
        raise ValueError(f"{where}.position: {', '.join(big)} m is beyond the limit of {MAX_LENGTH:g} m")
    o = pose.orientation
    T = np.eye(4)
    T[:3, :3] = quaternion_rotation((o.x, o.y, o.z, o.w), f"{where}.orientation")
    T[:3, 3] = p
    return T


def frame_transform(frame_id: str, frames: dict, what: str) -> np.ndarray:
    """World pose of a frame the node knows ({name: 4x4}); ValueError naming the known frames."""
    if frame_id in frames:
        return frames[frame_id]
    raise ValueError(f"{what}: header.frame_id {quoted_name(frame_id)} is not a frame this node knows: "
                     f"{sorted(frames)} (there is no tf2 here: express poses in one of these)")


def pose_stamped_to_world(msg, frames: dict, what: str = "grasp_pose") -> np.ndarray:
    """geometry_msgs/PoseStamped -> the 4x4 pose in the world frame."""
    T = frame_transform(msg.header.frame_id, frames, what)
    return T @ pose_to_matrix(msg.pose, f"{what}.pose")


def pose_array_to_world(msg, frames: dict, what: str = "grasp_poses") -> list:
    """geometry_msgs/PoseArray -> a list of 4x4 world poses (at most MAX_POSES, at least one)."""
    check_count(what, "poses", len(msg.poses), MAX_POSES)
    if not msg.poses:
        raise ValueError(f"{what}: the PoseArray has no poses")
    T = frame_transform(msg.header.frame_id, frames, what)
    return [T @ pose_to_matrix(p, f"{what}.poses[{i}]") for i, p in enumerate(msg.poses)]


def hand_preshape(msg, model, hand_names, what: str = "hand_preshape") -> dict:
    """{hand joint: radians} from a JointState naming each of the hand joints once; ValueError
    names unknown, missing, non-finite or out-of-limit joints (RobotModel.joint_values, with
    the tolerance of every joint check, LIMIT_TOLERANCE)."""
    return model.joint_values(joint_state_to_dict(msg, what), what, hand_names, limits=True, kind="hand joint")


# --------------------------------------------------------------------------- obstacles from markers
SCENE_NS = "scene"  # markers in this namespace address the scene's own obstacles by `text` (their name)


def marker_label(m) -> str:
    return f"marker (ns {quoted_name(m.ns)}, id {m.id})"


def marker_obstacle_name(m) -> str:
    """The obstacle name of a marker: '<ns>/<id>', or the scene obstacle's name (ns 'scene')."""
    return m.text if m.ns == SCENE_NS else f"{m.ns}/{m.id}"


def resolve_mesh_resource(uri: str, where: str) -> str:
    """file:///abs/path or package://pkg/rel/path -> a local path; ValueError otherwise."""
    if uri.startswith("file://"):
        path = uri[len("file://"):]
        if not path.startswith("/"):
            raise ValueError(f"{where}: mesh_resource {quoted_name(uri, 120)}: a file:// URI needs an absolute path")
        return path
    if uri.startswith("package://"):
        rest = uri[len("package://"):]
        pkg, _, rel = rest.partition("/")
        if not pkg or not rel:
            raise ValueError(f"{where}: mesh_resource {quoted_name(uri, 120)}: expected package://<package>/<path>")
        try:
            from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        except ImportError:  # pragma: no cover - ament_index_python comes with rclpy
            raise ValueError(f"{where}: cannot resolve {quoted_name(uri, 120)}: "
                             "ament_index_python is missing") from None
        try:
            return str(Path(get_package_share_directory(pkg)) / rel)
        except (PackageNotFoundError, OSError, ValueError) as exc:  # OSError: AMENT_PREFIX_PATH unset
            if pkg == "hand_arm_planning":  # this package: its share directory without the ament index

                return str(data_path(rel))
            raise ValueError(f"{where}: mesh_resource {quoted_name(uri, 120)}: package {quoted_name(pkg)} not found "
                             f"({type(exc).__name__}: {quoted_name(exc, 120)})") from None
    raise ValueError(f"{where}: mesh_resource {quoted_name(uri, 120)}: only local file:// and package:// "
                     "meshes (STL, OBJ, DAE) are supported")


def object_goal(msg, obstacle_names, where: str = "pick_object"):
    """A std_msgs/String ~/pick_object -> goals.ObjectGoal of an obstacle of the world; a
    ValueError naming the field and listing the world's obstacles otherwise."""
    name = msg.data
    if len(name) > MAX_NAME_LENGTH:
        raise ValueError(f"{where}.data: {quoted_name(name)} is longer than the limit of {MAX_NAME_LENGTH} characters")
    if name not in obstacle_names:
        raise ValueError(f"{where}.data: unknown object {quoted_name(name, 120)}; the world's obstacles are "
                         f"{listing(list(obstacle_names), 30)}")
    return ObjectGoal(name)


MESH_SUFFIXES = (".stl", ".obj", ".dae")


def binary_stl_problem(path) -> str:
    """What is wrong with a binary STL file's size for the triangle count its header gives
    (80 bytes, a uint32 count, 50 bytes a triangle); '' for any other file (an ASCII STL starts
    with 'solid' and does not have the binary size), which trimesh then reads."""
    p = Path(path)
    if p.suffix.lower() != ".stl":
        return ""
    try:
        size = p.stat().st_size
        with p.open("rb") as f:
            head = f.read(84)
    except OSError as exc:
        return f"{type(exc).__name__}: {quoted_name(exc, 120)}"
    if len(head) < 84:
        return "" if head.lstrip().lower().startswith(b"solid") else f"{size} bytes: too short for an STL"
    count = int.from_bytes(head[80:84], "little")
    if size == 84 + 50 * count or head.lstrip().lower().startswith(b"solid"):
        return ""  # a binary STL of the size it claims, or an ASCII one
    return (f"a binary STL whose header claims {count} triangles ({84 + 50 * count} bytes) but the file "
            f"has {size} bytes")


def check_mesh_file(path: str, where: str):
    """The mesh must load as a non-empty triangle mesh (trimesh); ValueError naming it otherwise."""
    if not path.lower().endswith(MESH_SUFFIXES):
        raise ValueError(f"{where}: mesh {quoted_name(path, 120)}: not an STL, OBJ or DAE file")
    p = Path(path)
    try:
        found = p.is_file()
    except (OSError, ValueError) as exc:  # a name too long for the file system, a NUL byte
        raise ValueError(f"{where}: mesh {quoted_name(path, 120)}: not a usable path "
                         f"({quoted_name(getattr(exc, 'strerror', None) or exc, 120)})") from None
    if not found:
        raise ValueError(f"{where}: mesh file not found: {quoted_name(path, 120)}")
    problem = binary_stl_problem(p)  # before trimesh: a refused file costs no import (34 MB, once)
    if problem:
        raise ValueError(f"{where}: cannot read mesh {quoted_name(path, 120)}: {problem}")
    try:
        import trimesh

        mesh = trimesh.load(str(p), force="mesh")
        ok = len(getattr(mesh, "vertices", ())) >= 3 and len(getattr(mesh, "faces", ())) >= 1
    except Exception as exc:  # noqa: BLE001 - any loader error means: unreadable
        raise ValueError(f"{where}: cannot read mesh {quoted_name(path, 120)}: {type(exc).__name__}: "
                         f"{quoted_name(exc, 200)}") from None
    if not ok:
        raise ValueError(f"{where}: mesh {quoted_name(path, 120)} has no triangles")


def marker_to_obstacle(m, world_frame: str):
    """A CUBE / SPHERE / CYLINDER / MESH_RESOURCE marker (ADD or MODIFY) -> scene.Obstacle,
    through the scene file's obstacle parser (one schema). ValueError names the marker."""
    where = marker_label(m)
    for name in ("ns", "text", "mesh_resource"):
        value = getattr(m, name)
        if len(value) > MAX_NAME_LENGTH:
            raise ValueError(f"{where}: {name} {quoted_name(value)} is longer than the limit of {MAX_NAME_LENGTH} "
                             "characters")
    if m.header.frame_id != world_frame:
        raise ValueError(f"{where}: header.frame_id {quoted_name(m.header.frame_id)} is not the world frame "
                         f"{world_frame!r} (obstacles are given in the world frame)")
    if m.ns == SCENE_NS and not m.text:
        raise ValueError(f"{where}: a marker in ns {SCENE_NS!r} names a scene obstacle in `text`")
    s = [m.scale.x, m.scale.y, m.scale.z]
    if not all(math.isfinite(v) and v > 0 for v in s):
        raise ValueError(f"{where}: scale must be positive and finite, got {s}")
    T = pose_to_matrix(m.pose, f"{where}: pose")
    entry = {"name": marker_obstacle_name(m), "xyz": T[:3, 3].tolist(), "rpy": matrix_rpy(T[:3, :3])}
    if m.type == Marker.CUBE:
        entry.update(type="box", size=s)
    elif m.type == Marker.SPHERE:
        if not (s[0] == s[1] == s[2]):
            raise ValueError(f"{where}: a SPHERE needs equal scale x, y, z (diameter), got {s} "
                             "(ellipsoids are not supported)")
        entry.update(type="sphere", radius=s[0] / 2.0)
    elif m.type == Marker.CYLINDER:
        if s[0] != s[1]:
            raise ValueError(f"{where}: a CYLINDER needs scale.x == scale.y (diameter), got {s} "
                             "(elliptic cylinders are not supported)")
        entry.update(type="cylinder", radius=s[0] / 2.0, length=s[2])
    elif m.type == Marker.MESH_RESOURCE:
        path = resolve_mesh_resource(m.mesh_resource, where)
        check_mesh_file(path, where)
        entry.update(type="mesh", file=path, scale=s)
    else:
        raise ValueError(f"{where}: unsupported marker type {m.type} (obstacles are CUBE={Marker.CUBE}, "
                         f"SPHERE={Marker.SPHERE}, CYLINDER={Marker.CYLINDER}, MESH_RESOURCE={Marker.MESH_RESOURCE})")
    try:
        ob = parse_obstacle(entry, where)
    except ValueError as exc:
        raise ValueError(str(exc)) from None
    return replace(ob, pose=T)  # exactly the marker's pose (the rpy round trip only validated it)


def apply_markers(current: list, msg, world_frame: str, scene_names) -> tuple:
    """Apply a MarkerArray to a list of obstacles as RViz applies markers, in order:
    ADD/MODIFY (0) adds or replaces the obstacle of (ns, id), DELETE (2) removes it, DELETEALL (3)
    removes every marker obstacle (those of `ns` only, when ns is set); the scene's obstacles
    (`scene_names`) stay unless a marker in ns 'scene' names one in `text` (DELETE removes it,
    ADD replaces it). Bad markers are skipped with an error each; the rest is applied.
    Returns (new list, errors, counts {'added', 'replaced', 'removed'})."""
    check_count("obstacles", "markers", len(msg.markers), MAX_MARKERS)
    world = {o.name: o for o in current}
    scene = set(scene_names)
    errors, counts = [], {"added": 0, "replaced": 0, "removed": 0}
    for m in msg.markers:
        try:
            if m.action in (Marker.ADD, 1):  # ADD == MODIFY == 0; 1 was MODIFY in ROS 1
                ob = marker_to_obstacle(m, world_frame)
                if m.ns == SCENE_NS and ob.name not in scene:
                    raise ValueError(f"{marker_label(m)}: text {quoted_name(m.text)} is not a scene obstacle "
                                     f"(scene obstacles: {few(sorted(scene))})")
                counts["replaced" if ob.name in world else "added"] += 1
                world[ob.name] = ob
            elif m.action == Marker.DELETE:
                name = marker_obstacle_name(m)
                if m.ns == SCENE_NS and name not in world:
                    raise ValueError(f"{marker_label(m)}: DELETE of {quoted_name(name)}: no such scene obstacle "
                                     f"(scene obstacles: {few(sorted(scene & set(world)))})")
                if world.pop(name, None) is not None:  # an unknown marker: ignored, as RViz does
                    counts["removed"] += 1
            elif m.action == Marker.DELETEALL:
                doomed = [n for n in world if n not in scene and (not m.ns or n.startswith(m.ns + "/"))]
                for n in doomed:
                    del world[n]
                counts["removed"] += len(doomed)
            else:
                raise ValueError(f"{marker_label(m)}: unknown action {m.action} (ADD/MODIFY=0, DELETE=2, "
                                 "DELETEALL=3)")
        except ValueError as exc:
            errors.append(str(exc))
    return list(world.values()), errors, counts
