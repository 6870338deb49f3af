# SPDX-License-Identifier: BSD-3-Clause
"""Scene files: the paper's two-can scene and loading errors."""
import numpy as np
import pytest
import yaml

from hand_arm_planning.resources import data_path
from hand_arm_planning.robot.scene import load_scene


def test_two_cans_configurations(system):
    scene, checker, m = system.scene, system.checker, system.model
    assert scene.name == "two_cans"
    assert {o.name for o in scene.obstacles} == {"floor", "table", "goal_can", "can_low", "can_high"}
    for name in ("start", "goal"):
        q = scene.configuration(name)
        assert m.within_limits(q), name
        assert checker.colliding_pairs(q) == [], name
        assert checker.is_valid(q)
    # The goal puts point P (0.14 m along x_p) near the goal can's axis.
    sight = system.sight_pose(scene.configuration("goal"))
    p = sight[:3, 3] + 0.14 * sight[:3, 0]
    can = next(o for o in scene.obstacles if o.name == "goal_can")
    radial = np.linalg.norm(p[:2] - can.pose[:2, 3])
    assert radial < 0.06
    assert abs(p[2] - can.pose[2, 3]) < can.size[1] / 2
    # ... with the palm where the paper's figures put it.
    palm = system.palm_pose(scene.configuration("goal"))
    assert np.allclose(palm[:3, 3], [-0.367, 0.950, 0.606], atol=0.005)


def _write(tmp_path, data):
    f = tmp_path / "scene.yaml"
    f.write_text(yaml.safe_dump(data))
    return f


@pytest.fixture
def base_scene():
    return yaml.safe_load(data_path("config/scenes/two_cans.yaml").read_text())


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d["obstacles"][1].update(type="cone"), r"obstacles\[1\] \(table\): unknown obstacle type 'cone'"),
    (lambda d: d["obstacles"][1].pop("size"), r"obstacles\[1\] \(table\): missing field 'size'"),
    (lambda d: d["obstacles"][2].pop("length"), r"goal_can\): missing field 'length'"),
    (lambda d: d["obstacles"][2].update(radius="wide"), r"goal_can\)\.radius: expected a positive number"),
    (lambda d: d["configurations"]["start"].update(elbow=0.3),
     r"configurations\.start: unknown joint\(s\) \['elbow'\]"),
    (lambda d: d["configurations"]["goal"].pop("joint_3"), r"configurations\.goal: missing joint\(s\) \['joint_3'\]"),
    (lambda d: d["configurations"]["goal"].update(joint_2="abc"),
     r"configurations\.goal: joint joint_2: expected a number, got 'abc'"),
    (lambda d: d["robot_base"].update(xyz=[0, 0]), r"robot_base\.xyz: expected a list of 3 numbers"),
    (lambda d: d.update(target_point=[0, "x", 1]), r"target_point\[1\]: expected a number, got 'x'"),
    (lambda d: d.update(colour="red"), r"unknown field\(s\) \['colour'\]"),
    (lambda d: d.pop("name"), r"missing field 'name'"),
    (lambda d: d["configurations"].pop("start"), r"configurations must include start"),
])
def test_loading_errors_name_file_and_field(tmp_path, model, base_scene, mutate, message):
    mutate(base_scene)
    path = _write(tmp_path, base_scene)
    with pytest.raises(ValueError, match=message) as info:
        load_scene(path, model)
    assert str(path) in str(info.value)


def test_missing_and_invalid_files(tmp_path, model):
    with pytest.raises(ValueError, match="scene file not found"):
        load_scene(tmp_path / "nope.yaml", model)
    f = tmp_path / "broken.yaml"
    f.write_text("name: [unclosed")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_scene(f, model)


def test_unknown_configuration_name(system):
    with pytest.raises(ValueError, match="no configuration named 'home'"):
        system.scene.configuration("home")


@pytest.mark.parametrize("mutate, message", [
    # Finite but absurd sizes broke the collision culling: a 1e308 m table was "valid" around the robot.
    (lambda d: d["obstacles"][1].update(size=[1e308, 0.5, 0.5]),
     r"\(table\)\.size\[0\]: 1e\+308 m is beyond the limit"),
    (lambda d: d["obstacles"][2].update(radius=2e4), r"\(goal_can\)\.radius: 20000 m is beyond the limit of 10000 m"),
    (lambda d: d["robot_base"].update(xyz=[0, -1e300, 0]), r"robot_base\.xyz\[1\]: -1e\+300 m is beyond"),
    (lambda d: d.update(target_point=[0, 0, 1e5]), r"target_point\[2\]: 100000 m is beyond"),
    (lambda d: d["obstacles"][1].update(size=[True, 0.5, 0.5]), r"\(table\)\.size\[0\]: expected a number, got True"),
    (lambda d: d["configurations"]["goal"].update(joint_2=True),
     r"configurations\.goal: joint joint_2: expected a number, got True"),
    (lambda d: d["configurations"]["goal"].update(joint_2=10 ** 400), r"joint joint_2: number out of range"),
    (lambda d: d["obstacles"].append(dict(d["obstacles"][0])), r"duplicate obstacle name\(s\) \['floor'\]"),
    (lambda d: d["obstacles"][0].update(name=""), r"obstacles\[0\]\.name: expected a non-empty string"),
    (lambda d: d.update({1: 2}), r"unknown field\(s\) \['1'\]"),
])
def test_values_that_are_not_usable_numbers(tmp_path, model, base_scene, mutate, message):
    mutate(base_scene)
    path = _write(tmp_path, base_scene)
    with pytest.raises(ValueError, match=message):
        load_scene(path, model)


def test_rpy_may_be_any_finite_angle(tmp_path, model, base_scene):
    base_scene["obstacles"][1]["rpy"] = [0.0, 0.0, 2 * np.pi + 0.5]
    scene = load_scene(_write(tmp_path, base_scene), model)
    assert np.allclose(scene.obstacles[1].pose[:2, 0], [np.cos(0.5), np.sin(0.5)])


def test_target_object_must_name_an_obstacle(tmp_path, model, base_scene):
    base_scene["target_object"] = ["goal_can"]
    with pytest.raises(ValueError, match=r"target_object \['goal_can'\] is not one of the obstacles \['floor', "):
        load_scene(_write(tmp_path, base_scene), model)
    base_scene["target_object"] = "goal_can"
    assert load_scene(_write(tmp_path, base_scene), model).target_object == "goal_can"


def test_a_scene_without_a_goal_configuration_loads(tmp_path, model, base_scene):
    """A pose goal or an object to pick needs no goal configuration; asking for it names what
    the scene has."""
    base_scene["configurations"].pop("goal")
    scene = load_scene(_write(tmp_path, base_scene), model)
    assert sorted(scene.configurations) == ["start"]
    with pytest.raises(ValueError, match=r"no configuration named 'goal'; it has \['start'\]"):
        scene.configuration("goal")
