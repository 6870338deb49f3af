# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan check-trajectory` (issue 19): a planned two-can trajectory passes; each kind of
failure gives exit 1 and a one-line reason; a bad file gives exit 2 and names what is wrong."""
import json

import numpy as np
import pytest
import yaml

from hand_arm_planning.cli.main import main
from hand_arm_planning.execution.trajectory import default_acceleration_limits, pointwise_time_parameterize
from hand_arm_planning.resources import data_path


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    out = tmp_path_factory.mktemp("check") / "plan.json"
    assert main(["plan", "--seed", "0", "--out", str(out)]) == 0
    return out, json.loads(out.read_text())


def run(capsys, *words):
    code = main(["check-trajectory", *map(str, words)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def write(tmp_path, data, name="t.json"):
    f = tmp_path / name
    f.write_text(json.dumps(data))
    return f


def test_planned_trajectory_passes(planned, capsys):
    code, out, err = run(capsys, planned[0])
    assert code == 0, out + err
    assert "OK: every check passed" in out
    assert "quintic: max velocity/limit" in out and "segments outside the tube" in out
    assert "pointing constraint: 1 constrained edges" in out


def test_limits_broken_between_the_points(planned, tmp_path, capsys, system):
    data = dict(planned[1])
    m = system.model
    old = pointwise_time_parameterize(np.array(data["path"]), m.velocity_limits, default_acceleration_limits(m),
                                      names=m.joint_names)
    data["points"] = old.to_json_dict()["points"]  # within the limits at every point, not between them
    code, out, err = run(capsys, write(tmp_path, data))
    assert code == 1
    reason = err.strip().splitlines()[-1]
    assert reason.startswith("check-trajectory: acceleration limit broken under cubic interpolation: joint_")
    assert "\n" not in reason and "limit 5" in reason


def test_jerk_and_goal_and_margin(planned, capsys):
    code, _, err = run(capsys, planned[0], "--max-jerk", "1")
    assert code == 1 and "jerk limit broken under cubic interpolation" in err
    code, _, err = run(capsys, planned[0], "--goal", "start")
    assert code == 1 and "last point is not the goal: joint_" in err
    code, _, err = run(capsys, planned[0], "--padding", "0.05")
    assert code == 1 and "safety margin broken under cubic interpolation" in err and "padding 50 mm" in err


def test_collision_at_sub_steps(planned, tmp_path, capsys, system):
    data = planned[1]
    mid = np.array(data["points"][len(data["points"]) // 3]["positions"])
    palm = system.sight_pose(mid)[:3, 3]
    scene = yaml.safe_load(open(data_path("config/scenes/two_cans.yaml")).read())
    scene["obstacles"].append({"name": "intruder", "type": "sphere", "radius": 0.03, "xyz": [float(x) for x in palm]})
    f = tmp_path / "two_cans_intruder.yaml"
    f.write_text(yaml.safe_dump(scene))
    code, _, err = run(capsys, planned[0], "--scene", f)
    assert code == 1 and "collision under cubic interpolation between points" in err and "intruder" in err


@pytest.mark.parametrize("mutate, needle", [
    (lambda d: d.update(points=[]), "'points' must be a non-empty list"),
    (lambda d: d["points"][0].pop("velocities"), "points[0] has no 'velocities'"),
    (lambda d: d["points"][2].update(time_from_start=0.0), "time_from_start must start at 0 and increase"),
    (lambda d: d["points"][1].update(positions=[0.0] * 3), "points[1].positions: expected a list of 19"),
    (lambda d: d.update(joint_names=d["joint_names"][:-1]), "missing ['sah_ring_medium']"),
    (lambda d: d.update(joint_names=d["joint_names"][:-1] + ["joint_1"]), "once each"),
    (lambda d: d["points"][3]["velocities"].__setitem__(2, float("nan")), "points[3].velocities"),
    (lambda d: d["points"][1].update(velocities="fast"), "points[1].velocities"),
    (lambda d: d["points"][1].update(time_from_start=[1]), "points[1].time_from_start"),
    (lambda d: d["points"][1].pop("accelerations"), "points have accelerations (all or none)"),
    (lambda d: d["points"].__setitem__(0, 7), "points[0] must be an object"),
    (lambda d: d.update(target_point=[1, 2]), "target_point"),
    (lambda d: d.update(config={"padding": "thick"}), "padding"),
    (lambda d: d.update(waypoint_index=["a", "b", "c"]), "waypoint_index"),
])
def test_bad_files(planned, tmp_path, capsys, mutate, needle):
    data = json.loads(json.dumps(planned[1]))
    mutate(data)
    code, _, err = run(capsys, write(tmp_path, data))
    assert code == 2 and err.startswith("error: trajectory") and needle in err, err
    assert len(err.strip().splitlines()) == 1
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    code, _, err = run(capsys, bad)
    assert code == 2 and err.startswith("error: trajectory") and "bad.json" in err
