# SPDX-License-Identifier: BSD-3-Clause
"""Hostile pipeline input at the conversion layer (issue 20, points 1, 4, 5 and 6).

ros/conversions.py turns messages into plain values; every bad message must be a ValueError
naming the field, short enough to log, and every accepted one must mean what it says. Fuzz
tests (hypothesis: bounded, derandomized, no deadline, as test_fuzz_files.py) cover the
categories of the issue: non-finite and huge values, long strings, wrong frames and
oversized messages; explicit cases pin each defect. The DDS side is in test_ros_pipeline.py.
"""
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

pytest.importorskip("rclpy")
pytest.importorskip("visualization_msgs.msg")

from geometry_msgs.msg import Pose, PoseArray, PoseStamped  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from hand_arm_planning.cli.main import _goal_pose, _preshape  # noqa: E402
from hand_arm_planning.method.goals import GraspGoal, check_grasp_goal  # noqa: E402
from hand_arm_planning.robot.model import LIMIT_TOLERANCE  # noqa: E402
from hand_arm_planning.robot.transforms import quaternion_rotation  # noqa: E402
from hand_arm_planning.ros import conversions as conv  # noqa: E402

FUZZ = settings(max_examples=int(os.environ.get("FUZZ_EXAMPLES", 60)), deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
MAX_ERROR_CHARS = 700  # an error quotes excerpts only
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
FRAMES = {"world": np.eye(4), "base_link": np.eye(4)}


def pose(xyz=(0.5, 0.0, 0.5), xyzw=(0.0, 0.0, 0.0, 1.0)) -> Pose:
    p = Pose()
    p.position.x, p.position.y, p.position.z = (float(v) for v in xyz)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(v) for v in xyzw)
    return p


def stamped(p: Pose, frame="world") -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose = p
    return msg


def sphere(mid=1, **kw) -> Marker:
    m = Marker()
    m.header.frame_id = "world"
    m.ns, m.id, m.type, m.action = "det", mid, Marker.SPHERE, Marker.ADD
    m.pose.position.x, m.pose.position.z = 1.5, 0.5
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 0.1
    for k, v in kw.items():
        setattr(m, k, v)
    return m


def reference_rotation(q) -> np.ndarray:
    """The oracle: scaled by an exact power of two to magnitude ~1 (a rotation does not change
    with the quaternion's length), then scipy's rotation."""
    q = np.asarray(q, float)
    _, e = np.frexp(np.abs(q).max())
    return Rotation.from_quat(np.ldexp(q, -int(e))).as_matrix()


# --------------------------------------------------------------------------- 1: quaternions
def test_huge_quaternion_is_the_rotation_it_names_not_the_identity():
    """(1e200, 1e200, 0, 0) is a half turn about (1, 1, 0): the norm used to overflow to inf, the
    quaternion became zero and then the identity. API (transforms), CLI and node agree."""
    want = reference_rotation([1.0, 1.0, 0.0, 0.0])
    assert np.allclose(want @ [1, 0, 0], [0, 1, 0])  # the half turn swaps x and y
    got_node = conv.pose_to_matrix(pose(xyzw=(1e200, 1e200, 0, 0)))[:3, :3]
    got_cli = _goal_pose(["0.5", "0", "0.5", "1e200", "1e200", "0", "0"])[:3, :3]
    got_api = quaternion_rotation([1e200, 1e200, 0.0, 0.0])
    for got in (got_node, got_cli, got_api):
        np.testing.assert_allclose(got, want, atol=1e-12)
    tiny = quaternion_rotation([0.0, 0.0, 5e-324, 5e-324])  # subnormal: a quarter turn about z
    np.testing.assert_allclose(tiny, reference_rotation([0, 0, 1, 1]), atol=1e-12)


def test_marker_with_a_huge_quaternion_is_added_rotated():
    """An obstacle with (1e200, 0, 0, 1e200) was added unrotated: it is a quarter turn about x."""
    box = sphere(5, type=Marker.CUBE)
    box.scale.x, box.scale.y, box.scale.z = 0.4, 0.1, 0.02
    o = box.pose.orientation
    o.x, o.y, o.z, o.w = 1e200, 0.0, 0.0, 1e200
    new, errors, _ = conv.apply_markers([], MarkerArray(markers=[box]), "world", [])
    assert not errors
    np.testing.assert_allclose(new[0].pose[:3, :3], reference_rotation([1, 0, 0, 1]), atol=1e-12)
    assert np.allclose(new[0].pose[:3, :3] @ [0, 1, 0], [0, 0, 1])


@pytest.mark.parametrize("xyzw, needle", [
    ((0, 0, 0, 0), "the quaternion is zero"),
    ((math.nan, 0, 0, 1), "non-finite"),
    ((0, math.inf, 0, 1), "non-finite"),
    ((1.7976931348623157e308, -1.7976931348623157e308, 1.7976931348623157e308, 0), None),
])
def test_quaternion_edge_cases(xyzw, needle):
    if needle is None:
        R = conv.pose_to_matrix(pose(xyzw=xyzw))[:3, :3]
        np.testing.assert_allclose(R, reference_rotation(xyzw), atol=1e-12)
        return
    with pytest.raises(ValueError, match="grasp_pose.pose.orientation: .*" + needle):
        conv.pose_stamped_to_world(stamped(pose(xyzw=xyzw)), FRAMES)


@FUZZ
@given(st.lists(ANY_FLOAT, min_size=4, max_size=4))
def test_fuzz_quaternions_are_rotations_or_named_errors(q):
    try:
        R = conv.pose_to_matrix(pose(xyzw=q), "p")[:3, :3]
    except ValueError as exc:
        assert str(exc).startswith("p.orientation: ") and len(str(exc)) <= MAX_ERROR_CHARS
        assert not all(math.isfinite(v) for v in q) or not any(q)
        return
    assert all(math.isfinite(v) for v in q) and any(q)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R, reference_rotation(q), atol=1e-9)


# --------------------------------------------------------------------------- 5: positions
def test_max_float_position_is_refused_on_arrival_naming_the_field():
    """1.8e308 used to pass, then overflow in the frame transform and fail later as NaN/inf."""
    big = stamped(pose(xyz=(1.7976931348623157e308, 0, 0)), "base_link")
    with pytest.raises(ValueError, match=r"grasp_pose.pose.position: x=1.79769e\+308 m is beyond the limit of 10000 m"):
        conv.pose_stamped_to_world(big, {"world": np.eye(4), "base_link": np.diag([2.0, 2.0, 2.0, 1.0])})
    arr = PoseArray()
    arr.header.frame_id = "world"
    arr.poses = [pose(), pose(xyz=(0, -2e4, 0))]
    with pytest.raises(ValueError, match=r"grasp_poses.poses\[1\].position: y=-20000 m"):
        conv.pose_array_to_world(arr, FRAMES)
    with pytest.raises(ValueError, match="--goal-pose: Z=1e\\+300 m is beyond the limit"):
        _goal_pose(["0", "0", "1e300", "0", "0", "0", "1"])


def test_api_palm_pose_beyond_the_limit_is_named(system):
    T = np.eye(4)
    T[2, 3] = 1e12
    with pytest.raises(ValueError, match=r"goal.palm_pose: position z=1e\+12 m is beyond the limit of 10000 m"):
        check_grasp_goal(GraspGoal(T), system.kinematics)


@FUZZ
@given(st.lists(ANY_FLOAT, min_size=3, max_size=3), st.sampled_from(["world", "base_link"]))
def test_fuzz_positions_give_finite_world_poses_or_named_errors(xyz, frame):
    frames = {"world": np.eye(4), "base_link": np.array([[0, -1, 0, 1e3], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])}
    try:
        T = conv.pose_stamped_to_world(stamped(pose(xyz=xyz), frame), frames)
    except ValueError as exc:
        assert str(exc).startswith("grasp_pose.pose.position") and len(str(exc)) <= MAX_ERROR_CHARS
        assert not all(math.isfinite(v) and abs(v) <= 1e4 for v in xyz)
        return
    assert np.all(np.isfinite(T)) and all(abs(v) <= 1e4 for v in xyz)


# --------------------------------------------------------------------------- 4: long strings
def test_long_mesh_resource_is_refused_by_the_limit_with_an_excerpt(tmp_path):
    """5,000 characters: Path.is_file() raised OSError (File name too long), which
    apply_markers did not catch; 50 MB were echoed whole. Now refused by the 256 limit."""
    for n in (5000, 5_000_000):
        m = sphere(2, type=Marker.MESH_RESOURCE, mesh_resource="file:///" + "a" * n + ".stl")
        new, errors, counts = conv.apply_markers([], MarkerArray(markers=[m, sphere(3)]), "world", [])
        assert [o.name for o in new] == ["det/3"] and counts["added"] == 1
        assert len(errors) == 1 and "mesh_resource" in errors[0] and "limit of 256 characters" in errors[0]
        assert "(ns 'det', id 2)" in errors[0] and len(errors[0]) <= 300


def test_mesh_path_the_file_system_refuses_is_a_named_error():
    """check_mesh_file itself (as the scene loader): a name the file system refuses is named."""
    with pytest.raises(ValueError, match="mesh .*not a usable path"):
        conv.check_mesh_file("/" + "b" * 300 + ".stl", "marker")
    with pytest.raises(ValueError, match="not found"):  # a NUL byte: no such file
        conv.check_mesh_file("/tmp/x\x00y.stl", "marker")


@FUZZ
@given(st.text(max_size=600), st.text(max_size=300), st.integers(0, 3))
def test_fuzz_marker_strings_are_named_never_raised(text, frame, field):
    """Any ns, text, mesh_resource or frame_id: applied or refused with a short error, never an
    exception out of apply_markers."""
    m = sphere(4)
    if field == 0:
        m.ns = text
    elif field == 1:
        m.text = text
    elif field == 2:
        m.type, m.mesh_resource = Marker.MESH_RESOURCE, text
    else:
        m.header.frame_id = frame
    new, errors, counts = conv.apply_markers([], MarkerArray(markers=[m]), "world", [])
    assert len(errors) + counts["added"] == 1
    assert all(len(e) <= MAX_ERROR_CHARS for e in errors)


@FUZZ
@given(st.text(max_size=2000))
def test_fuzz_wrong_frames_are_named(frame):
    msg = stamped(pose(), frame)
    if frame in FRAMES:
        assert conv.pose_stamped_to_world(msg, FRAMES).shape == (4, 4)
        return
    with pytest.raises(ValueError) as info:
        conv.pose_stamped_to_world(msg, FRAMES)
    assert "header.frame_id" in str(info.value) and "base_link" in str(info.value)
    assert len(str(info.value)) <= MAX_ERROR_CHARS


@FUZZ
@given(st.integers(0, 3), st.integers(1, 3000))
def test_fuzz_oversized_messages_name_the_limit(kind, n):
    if kind == 0:
        msg, limit = PoseArray(), conv.MAX_POSES
        msg.header.frame_id = "world"
        msg.poses = [pose()] * n
        call = lambda: conv.pose_array_to_world(msg, FRAMES)  # noqa: E731
    elif kind == 1:
        msg, limit = MarkerArray(markers=[sphere(i) for i in range(n)]), conv.MAX_MARKERS
        call = lambda: conv.apply_markers([], msg, "world", [])  # noqa: E731
    else:
        msg, limit = JointState(name=[f"j{i}" for i in range(n)], position=[0.0] * n), conv.MAX_JOINTS
        call = lambda: conv.joint_state_to_dict(msg)  # noqa: E731
    if n <= limit:
        call()
        return
    with pytest.raises(ValueError, match=f"more than the limit of {limit}"):
        call()


# --------------------------------------------------------------------------- 6: one joint check
def test_scene_start_hand_is_a_valid_preshape_everywhere(system, tmp_path):
    """The scene's own start hand has sah_thumb_base 2e-10 rad below its limit: ~/hand_preshape
    refused it (no tolerance) while goals allowed 1e-9. One check, one tolerance, for all."""
    m, names = system.model, system.hand_joint_names
    start = system.scene.configuration("start")
    hand = {n: float(start[i]) for n, i in zip(names, system.hand_index)}
    lo = m.lower[m.joint_index("sah_thumb_base")]
    assert 0 < lo - hand["sah_thumb_base"] < LIMIT_TOLERANCE
    msg = JointState(name=list(hand), position=list(hand.values()))
    assert conv.hand_preshape(msg, m, names) == hand
    T = system.palm_pose(system.scene.configuration("goal"))
    check_grasp_goal(GraspGoal(T, hand), system.kinematics)
    assert _preshape(system, "start") == hand
    assert m.limit_violations(start) == []
    far = dict(hand, sah_thumb_base=lo - 2 * LIMIT_TOLERANCE)  # beyond the tolerance: refused by each
    outside = r"hand joint\(s\) outside their limits: sah_thumb_base=-0.2617993898 outside"
    for call in (lambda: conv.hand_preshape(JointState(name=list(far), position=list(far.values())), m, names),
                 lambda: check_grasp_goal(GraspGoal(T, far), system.kinematics),
                 lambda: _preshape(system, __import__("json").dumps(far))):
        with pytest.raises(ValueError, match=outside):
            call()


def test_a_binary_stl_whose_count_lies_is_refused_before_trimesh_is_imported(tmp_path):
    """The count in a binary STL's header against the file's size: a lie is refused naming both,
    without importing trimesh (a 34 MB import the node would keep); a true one and an ASCII STL
    are read by trimesh as before."""
    import struct
    import subprocess
    import sys

    liar, good, ascii_stl = tmp_path / "liar.stl", tmp_path / "good.stl", tmp_path / "ascii.stl"
    triangle = struct.pack("<12fH", 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0)
    liar.write_bytes(b"\0" * 80 + struct.pack("<I", 0xffffffff) + triangle)
    good.write_bytes(b"\0" * 80 + struct.pack("<I", 1) + triangle)
    ascii_stl.write_text("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n"
                         "endloop\nendfacet\nendsolid t\n")
    code = ("import sys\nfrom hand_arm_planning.ros.conversions import check_mesh_file\n"
            "try:\n    check_mesh_file(sys.argv[1], 'marker')\nexcept ValueError as exc:\n    print(exc)\n"
            "print('trimesh' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code, str(liar)], capture_output=True, text=True, timeout=120)
    lines = out.stdout.splitlines()
    assert lines[-1] == "False", out.stdout + out.stderr  # refused without the import
    assert "claims 4294967295 triangles" in lines[0] and "has 134 bytes" in lines[0], lines[0]
    conv.check_mesh_file(str(good), "marker")  # read by trimesh: no error
    conv.check_mesh_file(str(ascii_stl), "marker")
    assert conv.binary_stl_problem(good) == "" and conv.binary_stl_problem(ascii_stl) == ""
