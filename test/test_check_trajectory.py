# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan check-trajectory` (issue 19): a planned two-can trajectory passes; each kind of
failure gives exit 1 and a one-line reason; a bad file gives exit 2 and names what is wrong."""
import json
import re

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
    assert re.search(r"pointing constraint: [1-9][0-9]* constrained edges", out)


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
    (lambda d: d.update(waypoint_index=["a"] * len(d["waypoint_index"])), "waypoint_index must hold point indices"),
    (lambda d: d.update(edge_constrained=[True]), "edge_constrained one shorter"),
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


# ---------------------------------------------------------------------------- issue 31, item 5: picks and places
PLACE = [-0.55, 1.0, 0.5603, 0.0, 0.0, 0.0, 1.0]  # on the table, as test_place.py
INTRUDER = [-0.5026, 1.1189, 0.66]  # 8 mm sphere the lifted can's side meets, 17 mm from the robot throughout


@pytest.fixture(scope="module")
def pick(tmp_path_factory):
    out = tmp_path_factory.mktemp("pick") / "pick.json"
    assert main(["plan", "--approach", "0.06", "--close", "--lift", "0.10", "--seed", "0", "--out", str(out)]) == 0
    return out, json.loads(out.read_text())


@pytest.fixture(scope="module")
def place(tmp_path_factory):
    out = tmp_path_factory.mktemp("place") / "place.json"
    assert main(["plan", "--approach", "0.06", "--place", *map(str, PLACE), "--seed", "0", "--out", str(out)]) == 0
    return out, json.loads(out.read_text())


def fails(out):
    return [line[6:] for line in out.splitlines() if line.startswith("FAIL: ")]


def phase(data, name):
    return next(p for p in data["phases"] if p["name"] == name)


def tampered(tmp_path, data, change):
    data = json.loads(json.dumps(data))
    change(data)
    return write(tmp_path, data)


def shift(data, points, joint, delta):
    j = data["joint_names"].index(joint)
    for i in points:
        data["points"][i]["positions"][j] += delta


def test_a_pick_passes_phase_by_phase(pick, capsys):
    code, out, err = run(capsys, pick[0])
    assert code == 0, out + err
    assert "OK: every check passed" in out and not fails(out)
    assert "phases: reach 0-" in out and "'goal_can' held from point" in out
    assert "target 'goal_can' 0 mm for the hand" in out and "can_high' 0 mm" not in out  # the planner's target
    assert "close: 3 contacts at point" in out or "close: 2 contacts at point" in out
    lift = next(line for line in out.splitlines() if line.startswith("lift: cubic"))
    assert "table, what the held object stands on" in lift


def test_a_pick_and_place_passes_phase_by_phase(place, capsys):
    code, out, err = run(capsys, place[0])
    assert code == 0, out + err
    assert "OK: every check passed" in out
    for name in ("carry", "place", "release", "retreat"):
        assert any(line.startswith(f"{name}: cubic") for line in out.splitlines()), name


def test_an_approach_point_off_the_line_of_sight_is_refused(pick, tmp_path, capsys):
    a = phase(pick[1], "approach")
    i = (a["start_point"] + a["end_point"]) // 2
    code, out, _ = run(capsys, tampered(tmp_path, pick[1], lambda d: shift(d, [i], "joint_1", 0.001)))
    assert code == 1
    assert any(f.startswith(f"approach: point {i}: the palm is ") and "mm off the grasp's line of sight" in f
               for f in fails(out)), out


def test_a_reach_point_inside_the_margin_of_the_target_is_refused(tmp_path, capsys):
    config = tmp_path / "target_padding.yaml"
    config.write_text("/**/hand_arm_planner:\n  ros__parameters:\n    target_padding: 0.01\n")
    f = tmp_path / "pick_tp.json"
    assert main(["plan", "--config", str(config), "--approach", "0.06", "--close", "--lift", "0.10", "--seed", "0",
                 "--out", str(f)]) == 0
    data = json.loads(f.read_text())
    code, out, err = run(capsys, f)
    assert code == 0, out + err
    k = phase(data, "reach")["end_point"] - 5
    closed = data["points"][phase(data, "close")["end_point"]]["positions"]  # the fingers on the can
    code, out, _ = run(capsys, tampered(tmp_path, data, lambda d: d["points"][k].update(positions=list(closed))))
    assert code == 1
    assert any(f.startswith(f"reach: point {k} inside the safety margin (padding 5 mm, target 'goal_can' 10 mm")
               and "from goal_can (margin" in f for f in fails(out)), out


def test_a_lift_where_the_carried_can_hits_an_obstacle_is_refused(pick, tmp_path, capsys):
    scene = yaml.safe_load(open(data_path("config/scenes/two_cans.yaml")).read())
    scene["obstacles"].append({"name": "intruder", "type": "sphere", "radius": 0.008, "xyz": INTRUDER})
    f = tmp_path / "two_cans_intruder.yaml"
    f.write_text(yaml.safe_dump(scene))
    code, out, err = run(capsys, pick[0], "--scene", f)
    assert code == 1
    lift = phase(pick[1], "lift")
    found = fails(out)
    assert all(x.startswith("lift: ") for x in found), found  # the robot itself keeps its margins
    assert any(x.startswith("lift: collision under cubic interpolation between points ")
               and x.endswith("attached:goal_can <-> intruder") for x in found), found
    inside = [x for x in found if x.startswith("lift: point ")]
    assert len(inside) == 1 and "attached:goal_can is" in inside[0] and "from intruder" in inside[0], found
    k = int(inside[0].split()[2])
    assert lift["start_point"] < k <= lift["end_point"]


@pytest.mark.parametrize("case", ["no_thumb", "one_contact", "open_hand"])
def test_a_close_without_its_contacts_is_refused(pick, tmp_path, capsys, case):
    data = pick[1]
    c = phase(data, "close")
    if case == "no_thumb":
        change = lambda d: d.update(contacts=[x for x in d["contacts"] if x["finger"] != "thumb"])  # noqa: E731
    elif case == "one_contact":
        change = lambda d: d.update(contacts=d["contacts"][:1])  # noqa: E731
    else:  # the hand of the close's last point (and the lift's) back where the close started
        def change(d):
            for joint in d["joint_names"]:
                if joint.startswith("sah_"):
                    j = d["joint_names"].index(joint)
                    for i in range(c["end_point"], len(d["points"])):
                        d["points"][i]["positions"][j] = d["points"][c["start_point"]]["positions"][j]
    code, out, _ = run(capsys, tampered(tmp_path, data, change))
    assert code == 1
    found = fails(out)
    assert any(x.startswith(f"close: point {c['end_point']}: ") and "a grasp needs the thumb and an opposing finger"
               in x for x in found), found
    if case == "open_hand":
        assert any(x.startswith(f"close: point {c['end_point']}: the middle finger's contact ")
                   and "mm from 'goal_can' (a contact is within contact_tolerance 1 mm" in x for x in found), found


def test_a_close_whose_contact_penetrates_is_refused(pick, tmp_path, capsys):
    c = phase(pick[1], "close")
    change = lambda d: shift(d, range(c["end_point"], len(d["points"])), "sah_ring_proximal", 0.05)  # noqa: E731
    code, out, _ = run(capsys, tampered(tmp_path, pick[1], change))
    assert code == 1
    found = fails(out)
    assert any(x.startswith(f"close: point {c['end_point']}: the ring finger's contact ")
               and "touches or penetrates 'goal_can'" in x for x in found), found
    assert any(x.startswith("close: collision under cubic interpolation between points ")
               and "<-> goal_can" in x for x in found), found


def test_a_moved_attachment_is_refused(pick, tmp_path, capsys):
    code, out, _ = run(capsys, tampered(tmp_path, pick[1],
                                        lambda d: d["attachment"]["palm_to_object"][0].__setitem__(3, 0.5)))
    assert code == 1
    assert any(x.startswith(f"close: point {phase(pick[1], 'close')['end_point']}: attachment.palm_to_object is not")
               for x in fails(out)), out


@pytest.mark.parametrize("which, rule", [("pick", "lift: point {n}: the palm is "),
                                         ("place", "retreat: point {n}: the palm is ")])
def test_a_moved_last_point_is_refused(pick, place, tmp_path, capsys, which, rule):
    data = (pick if which == "pick" else place)[1]
    n = len(data["points"]) - 1
    code, out, _ = run(capsys, tampered(tmp_path, data, lambda d: shift(d, [n], "joint_2", 0.001)))
    assert code == 1
    assert any(x.startswith(rule.format(n=n)) and "mm off the" in x for x in fails(out)), out


def test_a_put_down_off_the_place_pose_is_refused(place, tmp_path, capsys):
    p = phase(place[1], "place")
    points = range(p["end_point"] - 3, p["end_point"] + 1)  # the last points of the put-down, and the release's
    change = lambda d: shift(d, list(points) + list(range(p["end_point"] + 1, len(d["points"]))),  # noqa: E731
                             "joint_1", 0.002)
    code, out, _ = run(capsys, tampered(tmp_path, place[1], change))
    assert code == 1
    found = fails(out)
    assert any(x.startswith(f"place: point {p['end_point'] - 3}: the palm is ")
               and "off the line onto the place pose" in x for x in found), found
    assert f"place: point {p['end_point']}: attachment.place_pose is not where the palm puts 'goal_can'" in found


def test_phases_that_do_not_cover_the_points_are_a_bad_file(pick, tmp_path, capsys):
    def gap(d):
        d["phases"][1]["end_point"] += 2
    code, _, err = run(capsys, tampered(tmp_path, pick[1], gap))
    assert code == 2 and "phases must cover points 0 to" in err and "approach ends at point" in err
    code, _, err = run(capsys, tampered(tmp_path, pick[1], lambda d: d["phases"].pop(1) and None))
    code2, _, err2 = run(capsys, tampered(tmp_path, pick[1], lambda d: d["phases"].reverse()))
    assert code == 2 and code2 == 2 and "are not a plan's" in err2


def test_an_older_file_gets_the_old_checks_and_says_what_was_skipped(pick, planned, tmp_path, capsys):
    def older(d):
        for p in d["phases"]:
            p.pop("start_point")
            p.pop("end_point")
        d.pop("path_point_index")
    code, out, _ = run(capsys, tampered(tmp_path, planned[1], older))  # a reach: the old checks pass
    assert code == 0 and "phases: not checked phase by phase (its phases give no trajectory points" in out
    code, out, _ = run(capsys, tampered(tmp_path, pick[1], older))  # a pick: they fail as they did
    assert code == 1 and "skipped: the approach's line of sight, the close's contacts" in out
    assert "last point is not the goal" in out
    code, out, _ = run(capsys, tampered(tmp_path, pick[1], lambda d: d.pop("attachment")))
    assert code == 1 and "its pick has no ['attachment']" in out
