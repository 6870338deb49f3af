# SPDX-License-Identifier: BSD-3-Clause
"""The URDF and the batched forward kinematics."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hand_arm_planning.robot.ik import tx90_fk
from hand_arm_planning.resources import data_path
from hand_arm_planning.robot.model import RobotModel

ROOT = Path(__file__).resolve().parents[1]
HAND = ["sah_thumb_roll", "sah_thumb_base", "sah_thumb_proximal", "sah_thumb_medium",
        "sah_index_base", "sah_index_proximal", "sah_index_medium", "sah_middle_base",
        "sah_middle_proximal", "sah_middle_medium", "sah_ring_base", "sah_ring_proximal",
        "sah_ring_medium"]


def test_committed_urdf_matches_generator(tmp_path):
    out = tmp_path / "gen.urdf"
    subprocess.run([sys.executable, str(ROOT / "tools" / "generate_urdf.py"), str(out)], check=True,
                   capture_output=True, timeout=120)
    assert out.read_text() == (ROOT / "urdf" / "tx90_sah.urdf").read_text()


def test_joint_names_order_and_mimics(model):
    assert model.joint_names == [f"joint_{i}" for i in range(1, 7)] + HAND
    mimics = {j.name: j.mimic for j in model.joints if j.mimic}
    assert mimics == {f"sah_{f}_distal": f"sah_{f}_medium" for f in ("thumb", "index", "middle", "ring")}
    assert {"sah_palm", "sah_sight"} <= set(model.link_names)


def test_limits_from_figures(model):
    deg = np.degrees
    assert deg(model.lower[:6]) == pytest.approx([-180, -130, -145, -270, -115, -270])
    assert deg(model.upper[:6]) == pytest.approx([180, 147.5, 145, 270, 140, 270])
    assert deg(model.velocity_limits[:6]) == pytest.approx([400, 400, 430, 540, 475, 760])
    i = model.joint_index
    assert deg(model.upper[i("sah_thumb_roll")]) == pytest.approx(90)
    assert deg(model.lower[i("sah_index_proximal")]) == pytest.approx(-4)
    assert deg(model.upper[i("sah_ring_medium")]) == pytest.approx(75)


def test_fk_matches_yourdfpy(model):
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(data_path("urdf/tx90_sah.urdf")), load_meshes=False)
    rng = np.random.default_rng(3)
    qs = rng.uniform(model.lower, model.upper, (25, model.dof))
    ours = model.fk(qs)
    worst = 0.0
    for q, poses in zip(qs, ours):
        urdf.update_cfg(dict(zip(model.joint_names, q)))
        for link in model.link_names:
            ref = urdf.get_transform(link, model.root)
            worst = max(worst, np.abs(poses[model.link_index[link]] - ref).max())
    assert worst < 1e-9


def test_fk_batch_equals_single_and_arm_closed_form(model):
    rng = np.random.default_rng(4)
    qs = rng.uniform(model.lower, model.upper, (50, model.dof))
    batch = model.fk(qs)
    assert np.allclose(batch[7], model.fk(qs[7]), atol=1e-14)
    link6 = batch[:, model.link_index["link_6"]]
    assert np.abs(link6 - tx90_fk(qs[:, :6])).max() < 1e-12


def test_palm_and_sight_frames(model):
    q = np.zeros(model.dof)
    poses = model.fk(q)
    palm, sight, flange = (poses[model.link_index[n]] for n in ("sah_palm", "sah_sight", "link_6"))
    assert np.allclose(palm, flange)
    x_p = np.linalg.inv(palm[:3, :3]) @ sight[:3, 0]
    assert np.allclose(x_p, [0.5, 0, np.sqrt(3) / 2])
    assert np.allclose(sight[:3, 3], palm[:3, 3])
    # Fingers close towards the palm normal (+x): flexing the index moves its tip that way.
    def tip(qq): return np.linalg.inv(palm) @ model.link_pose(qq, "sah_index_distal_link")[:, 3]
    flexed = q.copy()
    flexed[model.joint_index("sah_index_proximal")] = 1.0
    assert tip(flexed)[0] > tip(q)[0] + 0.05


def test_bad_configurations(model):
    with pytest.raises(ValueError, match="expected 19"):
        model.fk(np.zeros(18))
    bad = np.zeros(19)
    bad[3] = np.nan
    with pytest.raises(ValueError, match="joint_4"):
        model.fk(bad)
    with pytest.raises(ValueError, match="unknown joint 'elbow'"):
        model.joint_index("elbow")
    with pytest.raises(ValueError, match="missing joint"):
        model.configuration_from_dict({"joint_1": 0.0})
    with pytest.raises(ValueError, match="joint_2: expected a number, got .x."):
        model.configuration_from_dict({n: ("x" if n == "joint_2" else 0.0) for n in model.joint_names})
    with pytest.raises(ValueError, match="not found"):
        RobotModel.from_urdf("/nonexistent/robot.urdf")


def test_unparsable_urdf(tmp_path):
    f = tmp_path / "bad.urdf"
    f.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'>")
    with pytest.raises(ValueError, match="bad.urdf"):
        RobotModel.from_urdf(f)


def test_compiled_fk_matches_numpy_reference(model):
    rng = np.random.default_rng(5)
    qs = rng.uniform(model.lower, model.upper, (500, model.dof))
    base = np.eye(4)
    base[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    base[:3, 3] = (0.3, -0.2, 0.1)
    assert np.abs(model.fk(qs, base) - model.fk_reference(qs, base)).max() < 1e-12
    # Non-contiguous input and a single configuration give the same poses.
    wide = np.repeat(qs, 2, axis=1)[:, ::2]
    assert np.array_equal(model.fk(wide), model.fk(qs))
    assert np.array_equal(model.fk(qs[3]), model.fk(qs)[3])


GENERAL_URDF = """<robot name="general">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="e"/>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="a"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.1"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="tilt" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0 0.1 0" rpy="0.5 0.4 -0.3"/><axis xyz="1 2 3"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="spin" type="continuous"><parent link="b"/><child link="c"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="-1 0 0"/></joint>
  <joint name="follow" type="revolute"><parent link="c"/><child link="d"/>
    <origin xyz="0 0 0.1" rpy="1.0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
    <mimic joint="tilt" multiplier="-1.7" offset="0.25"/></joint>
  <joint name="branch" type="fixed"><parent link="a"/><child link="e"/>
    <origin xyz="0 0 0.5" rpy="0.1 0.2 0.3"/></joint>
</robot>"""


def test_compiled_fk_general_joints_against_yourdfpy(tmp_path):
    """Prismatic, general-axis, negative-axis, mimic (multiplier, offset), fixed branch."""
    import yourdfpy

    f = tmp_path / "general.urdf"
    f.write_text(GENERAL_URDF)
    m = RobotModel.from_urdf(f)
    assert m.joint_names == ["slide", "tilt", "spin"]
    urdf = yourdfpy.URDF.load(str(f), load_meshes=False)
    rng = np.random.default_rng(6)
    qs = np.column_stack([rng.uniform(-0.5, 0.5, 40), rng.uniform(-3, 3, 40), rng.uniform(-20, 20, 40)])
    ours = m.fk(qs)
    assert np.abs(ours - m.fk_reference(qs)).max() < 1e-12
    worst = 0.0
    for q, poses in zip(qs, ours):
        urdf.update_cfg(dict(zip(m.joint_names, q)))
        for link in m.link_names:
            worst = max(worst, np.abs(poses[m.link_index[link]] - urdf.get_transform(link, m.root)).max())
    assert worst < 1e-9


MESH_URDF = """<robot name="shapes">
  <link name="base"><collision><geometry><box size="0.1 0.2 0.3"/></geometry></collision></link>
  <link name="a">
    <collision><origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/><geometry><cylinder radius="0.05" length="0.2"/></geometry>
    </collision>
    <collision><geometry><sphere radius="0.04"/></geometry></collision>
    <collision><geometry><mesh filename="package://x/m.stl" scale="0.001 0.002 0.003"/></geometry></collision>
    <collision><geometry><mesh filename="m2.stl"/></geometry></collision>
  </link>
  <joint name="j" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="2" velocity="3"/></joint>
</robot>"""


@pytest.mark.parametrize("text", [GENERAL_URDF, MESH_URDF, None])
def test_the_urdf_reader_reads_what_yourdfpy_reads(tmp_path, text):
    """robot/urdf.py against yourdfpy (the package's URDF, general joints, every geometry):
    the same joints (type, links, origin, axis, limits, mimic) and collision primitives."""
    import yourdfpy

    from hand_arm_planning.resources import data_path
    from hand_arm_planning.robot.urdf import read_urdf

    f = data_path("urdf/tx90_sah.urdf") if text is None else tmp_path / "r.urdf"
    if text is not None:
        f.write_text(text)
    ours = read_urdf(f)
    theirs = yourdfpy.URDF.load(str(f), build_scene_graph=False, load_meshes=False,
                                build_collision_scene_graph=False, load_collision_meshes=False).robot
    assert ours.name == theirs.name and ours.link_names == [link.name for link in theirs.links]
    assert len(ours.joints) == len(theirs.joints)
    for a, b in zip(ours.joints, theirs.joints):
        assert (a.name, a.type, a.parent, a.child) == (b.name, b.type, b.parent, b.child)
        np.testing.assert_allclose(a.origin, np.eye(4) if b.origin is None else b.origin, atol=1e-15)
        np.testing.assert_allclose(a.axis, [1, 0, 0] if b.axis is None else b.axis)
        for field in ("lower", "upper", "velocity", "effort"):
            assert getattr(a, field) == (None if b.limit is None else getattr(b.limit, field)), (a.name, field)
        assert a.mimic == (None if b.mimic is None else b.mimic.joint)
        if b.mimic is not None:
            assert (a.multiplier, a.offset) == (b.mimic.multiplier, b.mimic.offset)
    expected = []
    for link in theirs.links:
        for c in link.collisions:
            g = c.geometry
            origin = np.eye(4) if c.origin is None else c.origin
            if g.box is not None:
                expected.append((link.name, "box", origin, tuple(g.box.size), None))
            elif g.cylinder is not None:
                expected.append((link.name, "cylinder", origin, (g.cylinder.radius, g.cylinder.length), None))
            elif g.sphere is not None:
                expected.append((link.name, "sphere", origin, (g.sphere.radius,), None))
            else:
                scale = (1.0, 1.0, 1.0) if g.mesh.scale is None else tuple(np.broadcast_to(g.mesh.scale, (3,)))
                expected.append((link.name, "mesh", origin, (), (g.mesh.filename, scale)))
    assert len(ours.collisions) == len(expected)
    for c, (link, kind, origin, size, mesh) in zip(ours.collisions, expected):
        assert (c.link, c.kind) == (link, kind) and np.allclose(c.size, size)
        np.testing.assert_allclose(c.origin, origin, atol=1e-15)
        if mesh is not None:
            assert (c.mesh_file, c.mesh_scale) == mesh


@pytest.mark.parametrize("body, needle", [
    ("<link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/><child link='c'/></joint>",
     "joint j: child link 'c' is not a link"),
    ("<link name='a'/><link name='b'/><joint name='j' type='hinge'><parent link='a'/><child link='b'/></joint>",
     "joint j: unknown type 'hinge'"),
    ("<link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
     "<origin xyz='0 0 x'/></joint>", "joint j origin: xyz='0 0 x' is not 3 finite number(s)"),
    ("<link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
     "<limit lower='nan' upper='1'/></joint>", "joint j limit: lower='nan' is not 1 finite number(s)"),
    ("<link name='a'><collision><geometry><cone radius='1'/></geometry></collision></link>",
     "link a collision 0: unknown geometry 'cone'"),
    ("<link name='a'><collision><geometry><box/></geometry></collision></link>", "link a collision 0: no box size"),
    ("<link name='a'><collision><origin xyz='0 0'/><geometry><sphere radius='1'/></geometry></collision></link>",
     "link a collision 0 origin: xyz='0 0' is not 3 finite number(s)"),
    ("<link name='a'/><link name='a'/>", "links named more than once: ['a']"),
    ("<link/>", "a link: no name"),
])
def test_a_bad_urdf_is_named_by_file_element_and_field(tmp_path, body, needle):
    f = tmp_path / "bad.urdf"
    f.write_text(f"<robot name='x'>{body}</robot>")
    with pytest.raises(ValueError) as info:
        RobotModel.from_urdf(f)
    assert str(info.value).startswith(f"URDF file {f}: ") and needle in str(info.value), str(info.value)


def test_a_capsule_collision_is_read_and_checked(tmp_path):
    """<capsule> (outside the URDF specification, in some robots' files) becomes a capsule
    primitive of the checker: its distance to a sphere obstacle is the closed form's."""
    from hand_arm_planning.robot.collision import CollisionChecker
    from hand_arm_planning.robot.scene import Scene, parse_obstacle

    f = tmp_path / "capsule.urdf"
    f.write_text("<robot name='c'><link name='base'/><link name='arm'><collision><origin xyz='0 0 0.5'/>"
                 "<geometry><capsule radius='0.05' length='0.4'/></geometry></collision></link>"
                 "<joint name='j' type='prismatic'><parent link='base'/><child link='arm'/><axis xyz='1 0 0'/>"
                 "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>")
    m = RobotModel.from_urdf(f)
    assert [(g.type, g.size) for g in m.geometries] == [("capsule", (0.05, 0.4))]
    ball = parse_obstacle({"name": "ball", "type": "sphere", "radius": 0.1, "xyz": [0.5, 0.0, 0.9]}, "test")
    checker = CollisionChecker(m, Scene(name="t", obstacles=[ball]), [])
    d = checker.geometry_clearance(np.array([[0.0]]), 0.0)[0][0, 0]
    # the capsule's axis runs from z 0.3 to 0.7 at x 0; the ball's centre is at (0.5, 0, 0.9)
    assert d == pytest.approx(np.hypot(0.5, 0.2) - 0.05 - 0.1, abs=1e-9)
