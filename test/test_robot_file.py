# SPDX-License-Identifier: BSD-3-Clause
"""Robot files (robot/robot_file.py): the default one is today's robot, a second one (the iiwa)
loads, and every kind of bad file is refused with one error naming the file, the key and the
value."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from hand_arm_planning.resources import data_path
from hand_arm_planning.robot.robot_file import load_robot_file
from hand_arm_planning.robot.scene import Scene
from hand_arm_planning.robot.system import load_robot, load_system

TX90 = data_path("config/robots/tx90_sah.yaml")
IIWA = data_path("config/robots/iiwa14_sah.yaml")


def _write(tmp_path, data, name="robot.yaml") -> Path:
    """A robot file in tmp_path whose paths point at the installed files."""
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _tx90_data() -> dict:
    data = yaml.safe_load(TX90.read_text())
    for key, rel in (("urdf", "urdf/tx90_sah.urdf"), ("pmd_file", "config/pmd_sah_paper.yaml"),
                     ("allowed_pairs", "config/collision.yaml")):
        data[key] = str(data_path(rel))
    return data


def test_the_default_robot_is_the_tx90_file():
    default, explicit = load_system(), load_system(robot=TX90)
    assert default.robot == explicit.robot and default.robot.name == "tx90_sah"
    assert default.model.joint_names == explicit.model.joint_names
    kin = default.kinematics
    assert kin.arm_joint_names == [f"joint_{i}" for i in range(1, 7)] and len(kin.hand_joint_names) == 13
    assert (kin.palm_link, kin.sight_link, kin.flange_link) == ("sah_palm", "sah_sight", "link_6")
    assert kin.n_branches == 8 and type(kin.solver).__name__ == "TX90Solver"
    assert kin.default_preshape == default.robot.default_preshape
    # The checker's hand: the palm and everything below it (what the 'sah_' prefix gave before).
    assert default.checker.hand_links == {n for n in default.model.link_names if n.startswith("sah_")}


def test_the_iiwa_file_loads_with_seven_arm_joints_and_the_numeric_ik():
    system = load_system(scene=data_path("config/scenes/iiwa_two_cans.yaml"))  # the scene names its robot
    kin = system.kinematics
    assert system.robot.name == "iiwa14_sah" and system.model.dof == 20
    assert kin.arm_joint_names == [f"iiwa_joint_{i}" for i in range(1, 8)] and len(kin.hand_joint_names) == 13
    assert kin.n_branches == 1 and type(kin.solver).__name__ == "NumericSolver"
    assert kin.flange_link == "iiwa_link_7"
    # The controller's limits come from the file.
    acc = system.model.acceleration_limits
    assert np.all(acc[kin.arm_index] == 5.0) and np.all(acc[kin.hand_index] == 10.0)


def test_a_robot_file_given_to_the_wrong_scene_names_the_joints():
    with pytest.raises(ValueError, match="joint_1"):
        load_system(robot=IIWA, scene=data_path("config/scenes/two_cans.yaml"))


BAD = [
    ("missing key", lambda d: d.pop("hand"), r"missing key\(s\) hand"),
    ("unknown key", lambda d: d.update(grippers=1), r"unknown key\(s\) \['grippers'\]"),
    ("unknown arm joint", lambda d: d["arm"]["joints"].__setitem__(2, "elbow"),
     r"arm\.joints: joint 'elbow' is not in the URDF"),
    ("unknown hand joint", lambda d: d["hand"]["joints"].__setitem__(0, "sah_pinky_base"),
     r"hand\.joints: joint 'sah_pinky_base' is not in the URDF"),
    ("mimic hand joint", lambda d: d["hand"]["joints"].append("sah_index_distal"),
     r"hand\.joints: joint 'sah_index_distal' of the URDF .* is a mimic joint"),
    ("joint in neither", lambda d: d["hand"]["joints"].remove("sah_ring_medium"),
     r"sah_ring_medium.*in\s+neither arm\.joints nor hand\.joints"),
    ("arm chain short of the palm", lambda d: d["hand"].update(palm_link="link_4"),
     r"arm\.joints: .*not on the chain from base_link to the palm link_4"),
    ("arm joints out of order", lambda d: d["arm"].update(joints=[f"joint_{i}" for i in (2, 1, 3, 4, 5, 6)]),
     r"must be the moving joints from base_link to the palm sah_palm in that order"),
    ("sight frame off the palm", lambda d: d["hand"].update(sight_frame="sah_index_proximal_link"),
     r"hand\.sight_frame: sah_index_proximal_link is not fixed to the palm sah_palm"),
    ("sight frame unknown", lambda d: d["hand"].update(sight_frame="camera"), r"hand\.sight_frame: link 'camera'"),
    ("thumb not a hand joint", lambda d: d["hand"].update(thumb="joint_3"), r"hand\.thumb: 'joint_3' is not one"),
    ("unknown ik", lambda d: d["arm"].update(ik="analytic"), r"arm\.ik: 'analytic' is not one of tx90, numeric"),
    ("numeric option on tx90", lambda d: d["arm"].update(seeds=4), r"options of ik: numeric"),
    ("seeds not a number", lambda d: d["arm"].update(ik="numeric", seeds="many"), r"arm\.seeds"),
    ("preshape out of limits", lambda d: d["hand"]["default_preshape"].update(sah_thumb_roll=3.0),
     r"default_preshape.*sah_thumb_roll=3 outside"),
    ("preshape missing a joint", lambda d: d["hand"]["default_preshape"].pop("sah_ring_base"),
     r"default_preshape: missing hand joint\(s\) \['sah_ring_base'\]"),
    ("urdf not found", lambda d: d.update(urdf="nowhere.urdf"), r"urdf: file not found: nowhere\.urdf"),
    ("pmd file not found", lambda d: d.update(pmd_file="pmd.yaml"), r"pmd_file: file not found: pmd\.yaml"),
    ("negative acceleration", lambda d: d.update(controller={"arm_acceleration": -1}),
     r"controller\.arm_acceleration"),
    ("wrong format", lambda d: d.update(format="robot-v0"), r"format: 'robot-v0' is not hand_arm_planning/robot-v1"),
    ("arm joints not a list", lambda d: d["arm"].update(joints="joint_1"), r"arm\.joints must be a list"),
    ("a joint twice", lambda d: d["arm"]["joints"].__setitem__(1, "joint_1"),
     r"arm\.joints: joint\(s\) \['joint_1'\] listed twice"),
]


@pytest.mark.parametrize("what, change, message", BAD, ids=[b[0] for b in BAD])
def test_a_bad_robot_file_is_refused_naming_the_file_the_key_and_the_value(tmp_path, what, change, message):
    data = _tx90_data()
    change(data)
    path = _write(tmp_path, data)
    with pytest.raises(ValueError) as info:
        load_system(robot=path)
    text = str(info.value)
    assert f"robot file {path}" in text, text
    assert re.search(message, text), text
    assert "\n" not in text


def test_a_urdf_link_without_collision_geometry_is_refused(tmp_path):
    urdf = data_path("urdf/tx90_sah.urdf").read_text()
    start = urdf.index('<link name="link_3">')
    end = urdf.index("</link>", start)
    body = urdf[start:end]
    stripped = re.sub(r"<collision>.*?</collision>", "", body, flags=re.S)
    (tmp_path / "bare.urdf").write_text(urdf[:start] + stripped + urdf[end:])
    data = _tx90_data()
    data["urdf"] = "bare.urdf"
    data["arm"]["ik"] = "numeric"  # the TX90 closed form checks the chain, not the geometry
    with pytest.raises(ValueError, match=r"arm\.joints: the URDF .*bare\.urdf's link link_3 \(moved by joint_3\) "
                                         r"has no collision geometry"):
        load_system(robot=_write(tmp_path, data))


def test_the_tx90_closed_form_refuses_another_arm(tmp_path):
    data = yaml.safe_load(IIWA.read_text())
    for key in ("urdf", "pmd_file", "allowed_pairs"):
        data[key] = str((IIWA.parent / data[key]).resolve())
    data["arm"] = {"joints": data["arm"]["joints"][:6], "ik": "tx90"}
    with pytest.raises(ValueError, match=r"\['iiwa_joint_7'\] are in neither arm\.joints nor hand\.joints"):
        load_system(robot=_write(tmp_path, data), scene=Scene(name="empty"))
    data["arm"] = {"joints": yaml.safe_load(IIWA.read_text())["arm"]["joints"], "ik": "tx90"}
    with pytest.raises(ValueError, match="tx90 is the closed form of a 6-joint arm; this arm has 7"):
        load_system(robot=_write(tmp_path, data), scene=Scene(name="empty"))


def test_files_written_next_may_be_missing_for_the_commands_that_write_them(tmp_path):
    data = _tx90_data()
    data["allowed_pairs"] = "pairs_to_come.yaml"
    path = _write(tmp_path, data)
    with pytest.raises(ValueError, match="allowed_pairs: file not found"):
        load_robot_file(path)
    spec, model = load_robot(path, missing_ok=("allowed_pairs",))
    assert spec.allowed_pairs_file == (tmp_path / "pairs_to_come.yaml").resolve() and model.dof == 19


def test_a_scene_naming_a_missing_robot_file_is_refused(tmp_path):
    scene = data_path("config/scenes/iiwa_two_cans.yaml").read_text().replace(
        "robot: ../robots/iiwa14_sah.yaml", "robot: ../robots/nothing.yaml")
    (tmp_path / "scene.yaml").write_text(scene)
    with pytest.raises(ValueError, match=r"scene .*scene\.yaml: robot: robot file not found: '?\.\./robots/nothing"):
        load_system(scene=tmp_path / "scene.yaml")


def test_a_collision_mesh_of_the_robot_becomes_a_capsule_that_holds_it(tmp_path):
    """URDF collision meshes are replaced by enclosing capsules (robot/mesh_approximation.py):
    every vertex inside, the error bound stated, the kernels check it like any capsule."""
    import trimesh

    from hand_arm_planning.robot.model import RobotModel

    box = trimesh.creation.box((0.08, 0.1, 0.3))
    box.apply_translation([0.0, 0.02, 0.15])
    box.export(tmp_path / "forearm.stl")
    urdf = data_path("urdf/tx90_sah.urdf").read_text()
    start = urdf.index('<link name="link_4">')
    end = urdf.index("</link>", start)
    body = re.sub(r"<collision>.*?</collision>",
                  '<collision><geometry><mesh filename="forearm.stl" scale="1 1 1"/></geometry></collision>',
                  urdf[start:end], flags=re.S)
    (tmp_path / "meshy.urdf").write_text(urdf[:start] + body + urdf[end:])
    model = RobotModel.from_urdf(tmp_path / "meshy.urdf")
    (g,) = [g for g in model.geometries if g.link == "link_4"]
    assert g.type == "capsule" and "forearm.stl" in g.approximation
    radius, length = g.size
    # Every vertex within the capsule (its axis the frame's z, through its origin).
    local = (box.vertices - g.origin[:3, 3]) @ g.origin[:3, :3]
    z = np.clip(local[:, 2], -length / 2, length / 2)
    assert np.linalg.norm(local - np.column_stack([0 * z, 0 * z, z]), axis=1).max() <= radius + 1e-9
    # The error bound: positive, and no more than the capsule's own size beyond the box.
    assert 0 < g.approximation_error <= radius + 1e-9
    # python-fcl gets the convex hull (in the capsule's frame: its points inside the capsule).
    points, triangles = g.hull
    z = np.clip(points[:, 2], -length / 2, length / 2)
    assert len(triangles) == 12 and np.linalg.norm(points - np.column_stack([0 * z, 0 * z, z]), axis=1).max() <= radius
    from hand_arm_planning.robot.collision import CollisionChecker

    import fcl

    checker = CollisionChecker(model, allowed_pairs=[])
    bvh = fcl.BVHModel()
    bvh.beginModel(3, 1)
    bvh.addSubModel(np.eye(3), np.array([[0, 1, 2]]))
    bvh.endModel()
    kind = fcl.CollisionObject(bvh).getObjectType()  # a mesh model, not a geometric primitive
    assert checker._geom_fcl[model.geometries.index(g)].getObjectType() == kind
    assert fcl.CollisionObject(fcl.Capsule(radius, length)).getObjectType() != kind
    missing = (tmp_path / "meshy.urdf").read_text().replace("forearm.stl", "nowhere.stl")
    (tmp_path / "missing.urdf").write_text(missing)
    with pytest.raises(ValueError, match=r"link link_4: collision mesh 'nowhere\.stl' not found"):
        RobotModel.from_urdf(tmp_path / "missing.urdf")


def test_robot_check_and_pairs_on_the_command_line(tmp_path, capsys):
    """`robot check` prints what the planner takes from a robot file; `robot pairs` writes the
    allowed pairs of a robot file whose pairs file does not exist yet, which the checker then
    reads; a bad robot file is one error line and exit 2."""
    from hand_arm_planning.cli.main import main
    from hand_arm_planning.robot.collision import load_allowed_pairs

    assert main(["robot", "check", "--robot", str(IIWA)]) == 0
    out = capsys.readouterr().out
    assert "arm: 7 joints iiwa_joint_1" in out and "IK numeric" in out and "redundancy swept over iiwa_joint_3" in out
    assert re.search(r"IK: \d+ of 200 random palm poses solved", out)
    data = yaml.safe_load(IIWA.read_text())
    for key in ("urdf", "pmd_file"):
        data[key] = str((IIWA.parent / data[key]).resolve())
    data["allowed_pairs"] = "pairs.yaml"  # written next
    robot = _write(tmp_path, data)
    assert main(["robot", "pairs", "--robot", str(robot), "--out", str(tmp_path / "pairs.yaml"),
                 "--samples", "2000"]) == 0
    out = capsys.readouterr().out
    assert "2000 random configurations" in out and "allowed pairs" in out
    pairs = load_allowed_pairs(tmp_path / "pairs.yaml")
    assert pairs and all(a.startswith(("iiwa_", "sah_")) and b.startswith(("iiwa_", "sah_")) for a, b in pairs)
    system = load_system(robot=robot, scene=Scene(name="empty"))  # the file now exists and is used
    assert system.robot.allowed_pairs_file == (tmp_path / "pairs.yaml").resolve()
    assert main(["robot", "check", "--robot", str(tmp_path / "nothing.yaml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: robot file") and "nothing.yaml: file not found" in err and err.count("\n") == 1


def test_the_commands_that_write_a_robots_files_take_it_before_they_exist(tmp_path, capsys):
    """A new robot file names its PMD and pairs files before they are written: `pmd default` and
    `robot pairs` run on it (docs/robots.md steps 3 and 4), then the robot loads."""
    from hand_arm_planning.cli.main import main

    data = _tx90_data()
    data["pmd_file"], data["allowed_pairs"] = "my_pmd.yaml", "my_pairs.yaml"
    robot = _write(tmp_path, data)
    with pytest.raises(ValueError, match="pmd_file: file not found: my_pmd.yaml"):
        load_system(robot=robot)
    assert main(["pmd", "default", "--robot", str(robot), "--out", str(tmp_path / "my_pmd.yaml")]) == 0
    assert main(["robot", "pairs", "--robot", str(robot), "--out", str(tmp_path / "my_pairs.yaml"),
                 "--samples", "500"]) == 0
    capsys.readouterr()
    system = load_system(robot=robot)
    assert system.robot.pmd_file == (tmp_path / "my_pmd.yaml").resolve()
