# SPDX-License-Identifier: BSD-3-Clause
"""Picking an object by name (goals.ObjectGoal): the planner generates its grasps, tries the best
in order of quality, and says which one it used; the command line's `plan --object` and
`grasps`; bad objects refused naming them."""
import json
import re

import numpy as np
import pytest

from hand_arm_planning.cli.main import main
from hand_arm_planning.method.goals import ObjectGoal
from hand_arm_planning.method.grasps import OPPOSITION_MIN
from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.verify import verify_plan
from hand_arm_planning.robot.scene import parse_obstacle

PICK = {"approach_distance": 0.06, "close": True, "lift_distance": 0.1, "seed": 0, "max_time": 30}


@pytest.fixture(scope="module")
def picked(system):
    start = system.scene.configuration("start")
    return start, HandArmPlanner(system).plan(start, ObjectGoal("goal_can"), **PICK)


def test_an_object_is_picked_through_its_best_grasps(system, picked):
    start, r = picked
    assert r.success, r.message
    assert r.attached_object == "goal_can" and [p["name"] for p in r.phases] == ["reach", "approach", "close", "lift"]
    g = r.grasp
    assert g["object"] == "goal_can" and g["quality"] >= 0 and 0 <= g["rank"] < g["tried"] <= g["accepted"]
    ranks = [(c["quality"], c["opposition"]) for c in g["candidates"]]
    assert ranks == sorted(ranks, reverse=True) and (g["quality"], g["opposition"]) == ranks[g["rank"]]
    assert g["opposition"] >= OPPOSITION_MIN
    assert {c["finger"] for c in g["contacts"]} >= {"thumb"} and len({c["finger"] for c in g["contacts"]}) >= 2
    # The close follows the grasp's own closing motion: it touches with the fingers the grasp predicted.
    assert {c["finger"] for c in r.contacts} == {c["finger"] for c in g["contacts"]}
    grasp = r.path[r.phases[2]["start"]]  # the grasp configuration: where the close starts
    np.testing.assert_allclose(system.palm_pose(grasp), np.array(g["palm_pose"]), atol=1e-6)
    assert verify_plan(system, r, start, grasp) == []
    data = json.loads(json.dumps(r.to_json_dict()))
    assert data["grasp"]["object"] == "goal_can" and len(data["grasp"]["palm_pose"]) == 4


def test_bad_objects_are_refused_naming_them(system):
    start = system.scene.configuration("start")
    planner = HandArmPlanner(system)
    r = planner.plan(start, ObjectGoal("no_such_can"), **PICK)
    assert r.failure_reason == "invalid_request" and "unknown object 'no_such_can'" in r.message
    assert "goal_can" in r.message  # the world's obstacles are listed
    r = planner.plan(start, ObjectGoal("table"), **PICK)
    assert r.failure_reason == "invalid_request" and "no grasp: table is wider than the hand's span" in r.message
    far = parse_obstacle({"name": "far_can", "type": "cylinder", "radius": 0.0317, "length": 0.1206,
                          "xyz": [3.0, 3.0, 0.56]}, "test")
    r = HandArmPlanner(system.with_obstacles(system.obstacles + [far])).plan(start, ObjectGoal("far_can"), **PICK)
    assert r.failure_reason == "goal_unreachable" and "far_can is out of reach" in r.message, r.message


def test_the_command_line_plans_an_object_and_lists_its_grasps(system, tmp_path, capsys):
    out = tmp_path / "pick.json"
    assert main(["plan", "--object", "goal_can", "--approach", "0.06", "--close", "--lift", "0.1",
                 "--max-time", "30", "--out", str(out)]) == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "for 'goal_can' (quality" in printed and "picks 'goal_can'" in printed, printed
    data = json.loads(out.read_text())
    assert data["grasp"]["object"] == "goal_can" and data["attached_object"] == "goal_can"
    assert main(["check-trajectory", str(out)]) == 0, capsys.readouterr()
    capsys.readouterr()
    grasps = tmp_path / "grasps.json"
    assert main(["grasps", "--object", "goal_can", "--count", "5", "--out", str(grasps)]) == 0
    listed = json.loads(grasps.read_text())
    ranks = [(c["quality"], c["opposition"]) for c in listed["candidates"]]
    assert 1 <= len(ranks) <= 5 and ranks == sorted(ranks, reverse=True) and min(ranks)[0] >= 0
    assert all(len(c["preshape"]) == 13 for c in listed["candidates"]) and listed["rejected_counts"]
    assert main(["grasps", "--object", "table", "--out", str(grasps)]) == 2
    assert "wider than the hand's span" in capsys.readouterr().err


def test_an_object_no_grasp_passes_gives_the_counts_per_reason(system):
    """A can in a closed crate: every grasp is generated and rejected (the hand meets the crate);
    the plan fails with grasp_failed and the number rejected for each reason."""
    start = system.scene.configuration("start")
    x, y, z = -0.47, 1.10, 0.5
    sides = [([0.01, 0.12, 0.14], [x - 0.055, y, z + 0.07]), ([0.01, 0.12, 0.14], [x + 0.055, y, z + 0.07]),
             ([0.12, 0.01, 0.14], [x, y - 0.055, z + 0.07]), ([0.12, 0.01, 0.14], [x, y + 0.055, z + 0.07]),
             ([0.12, 0.12, 0.01], [x, y, z + 0.145])]
    walls = [parse_obstacle({"name": f"crate_{i}", "type": "box", "size": size, "xyz": xyz}, "test")
             for i, (size, xyz) in enumerate(sides)]
    keep = [o for o in system.obstacles if o.name != "goal_can"]
    can = parse_obstacle({"name": "crated_can", "type": "cylinder", "radius": 0.0317, "length": 0.1206,
                          "xyz": [x, y, z + 0.0604]}, "test")
    r = HandArmPlanner(system.with_obstacles(keep + walls + [can])).plan(start, ObjectGoal("crated_can"), **PICK)
    assert r.failure_reason == "grasp_failed", r.message
    assert r.message.startswith("no grasp of crated_can passes the filters: ")
    counts = dict((reason, int(n)) for n, reason in (part.split(" ", 1) for part in
                                                     r.message.split(": ", 1)[1].split("; ")[0].split(", ")))
    assert sum(counts.values()) > 100 and set(counts) <= {
        "unreachable", "preshape_blocked", "collision_preshape", "approach_unreachable", "approach_blocked",
        "no_thumb_contact", "too_few_contacts", "no_opposition", "closing_blocked", "collision_closed"}
    assert counts.get("collision_preshape", 0) > 0
    # One of them explained: the robot link and what it meets or comes too near.
    assert re.search(r"; what blocks a collision_preshape one: \S+ "
                     r"(<-> \S+ in contact|[\d.]+ mm from \S+ \(padding 5 mm\))$", r.message), r.message
