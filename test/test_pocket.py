# SPDX-License-Identifier: BSD-3-Clause
"""The pocket test and the slides out of a pocket (method/pocket.py, issue 17) on real scenes:
the test tells the tight goals from the open ones from the problem alone, the slides' chains
are certified, constrained and off the PMD subspace only by a share of the goal's own offset,
and plans through the pockets of can_under_can, stacks_and_stick and low_shelf verify."""
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from hand_arm_planning.method.planner import HandArmPlanner
import hand_arm_planning.method.pocket as pocket_module
from hand_arm_planning.method.pocket import SlideChart, escape_pocket, escape_problem, in_pocket
from hand_arm_planning.method.problem import Node, make_problem
from hand_arm_planning.method.verify import verify_plan
from hand_arm_planning.planning.stop import StopCondition
from hand_arm_planning.robot.system import load_system

ROOT = Path(__file__).resolve().parents[1]


def _planner(scene):
    return HandArmPlanner(load_system(scene=ROOT / "config" / "scenes" / f"{scene}.yaml"))


def _problem(planner, max_time=60.0, **overrides):
    system = planner.system
    cfg = planner.config.updated(**overrides)
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    return make_problem(system, cfg, start, goal, StopCondition(max_time), planner._pmd)


@pytest.mark.parametrize("scene, pocket", [("two_cans", False), ("window", False), ("can_under_can", True),
                                           ("low_shelf", True), ("stacks_and_stick", True)])
def test_the_pocket_test_tells_the_tight_goals_from_the_open_ones(scene, pocket):
    problem = _problem(_planner(scene), seed=0)
    found, share = in_pocket(problem)
    assert found == pocket, share
    threshold = problem.config.pocket_threshold
    assert (share < threshold) if pocket else (share >= 2 * threshold)


def test_an_open_goal_is_planned_as_without_the_pocket_test():
    # The test draws from its own random stream: an open goal's plan is the one without it.
    planner = _planner("two_cans")
    assert planner.config.pocket_threshold > 0  # on by default
    assert escape_pocket(_problem(planner, pocket_threshold=0.0)) == (None, {})
    start, goal = planner.system.scene.configuration("start"), planner.system.scene.configuration("goal")
    fixed = {"max_time": 20.0, "seed": 1, "reuse_roadmap": False, "restart_after": 0.0}
    plain = planner.plan(start, goal, pocket_threshold=0.0, **fixed)
    tested = planner.plan(start, goal, **fixed)
    assert plain.success and tested.success
    assert "pocket" not in tested.goal_info and "pocket" not in plain.goal_info  # reported for pockets only
    np.testing.assert_array_equal(plain.path, tested.path)


def test_the_slide_chart_starts_at_the_goal_hand_and_ends_on_the_subspace():
    planner = _planner("can_under_can")
    problem = _problem(planner, seed=0)
    kin, pmd = problem.system.kinematics, planner._pmd(problem.config.pmd_file)
    goal = Node(problem.goal, problem.goal_node.palm, "goal", ik_branch=kin.branch_of(problem.goal))
    chart = SlideChart(problem, goal)
    hand = problem.goal[kin.hand_index]
    assert pmd.project(hand)[1] > 0.1  # the thumb opened to clear the can above: off the subspace
    np.testing.assert_allclose(chart.hands(chart.x_goal[None])[0], hand, atol=1e-12)
    assert chart.x_goal[-1] == 1.0  # beta: the whole of the goal's offset
    box = pmd.postures_from_coordinates(np.array([0.5, -0.3, 0.2, 0.1, 0.0]))
    x = np.concatenate([chart.x_goal[:4], chart.box_coordinates(box)])
    assert x[-1] == 0.0
    np.testing.assert_allclose(chart.hands(x[None])[0], box, atol=1e-12)
    q, ok, clearance = chart.evaluate(chart.x_goal[None], problem.goal[kin.arm_index])
    np.testing.assert_allclose(q[0], problem.goal, atol=1e-9)  # the same arm, by IK on the goal's branch
    assert clearance.shape == (1, len(problem.system.checker.geometry_links) + len(problem.system.checker.self_pairs))


@pytest.mark.parametrize("scene, seed", [("can_under_can", 5), ("stacks_and_stick", 1)])
def test_the_slides_lead_out_of_the_pocket_on_certified_constrained_edges(scene, seed):
    planner = _planner(scene)
    problem = _problem(planner, pocket_time_share=1.0, seed=seed, max_time=120.0)
    escape, info = escape_pocket(problem)
    assert info["in_pocket"] and escape is not None and info["exit"] == "found", info
    system, kin = problem.system, problem.system.kinematics
    pmd = planner._pmd(problem.config.pmd_file)
    np.testing.assert_array_equal(escape.nodes[-1].q, problem.goal)
    assert len(escape.edges) == len(escape.nodes) - 1 == info["chain_nodes"] - 1
    goal_offset = pmd.offset(problem.goal[kin.hand_index])
    for a, b, edge in zip(escape.nodes, escape.nodes[1:], escape.edges):
        assert edge.status == "valid" and edge.constrained
        points = edge.points
        assert problem.constraint.pointing_error(kin.sight_pose(points)).max() <= 1e-9
        assert np.all(problem.local.validity.clear(points))
        assert np.all(system.model.within_limits(points))
    for node in escape.nodes:  # the fingers: on the subspace but for a share in [0, 1] of the goal's offset
        off = pmd.offset(node.q[kin.hand_index])
        share = off @ goal_offset / (goal_offset @ goal_offset)
        assert -1e-9 <= share <= 1 + 1e-9
        assert np.linalg.norm(off - share * goal_offset) <= 1e-9
    assert np.linalg.norm(pmd.offset(escape.exit.q[kin.hand_index])) <= 1e-9  # the exit: on the subspace
    assert info["exit_distance"] >= problem.config.pocket_radius * 0.999
    np.testing.assert_allclose(np.linalg.norm(escape.exit.palm[:3] - problem.goal_node.palm[:3]),
                               info["exit_distance"], atol=1e-12)


@pytest.mark.parametrize("scene, joins", [("can_under_can", True), ("stacks_and_stick", False)])
def test_a_can_under_a_can_is_planned_through_its_pocket_and_the_path_verifies(scene, joins):
    """Both ways of joining the escape: a roadmap node reaching into the pocket (joins: the
    first seed whose path joins the chain deeper than its exit) or the path joining at the exit."""
    planner = _planner(scene)
    system = planner.system
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    for seed in range(12):
        planner.clear_roadmap()
        result = planner.plan(start, goal, max_time=60.0, seed=seed)
        assert result.success, result.message
        pocket = result.goal_info["pocket"]
        assert pocket["in_pocket"] and pocket["exit"] == "found"
        j = pocket["joined_at"]  # the roadmap's path joins the chain this deep (0: at the exit)
        if (j > 0) == joins:
            break
    assert (j > 0) == joins, "no seed of 12 joined the escape that way"
    json.loads(json.dumps(result.to_json_dict()))  # what `plan` writes: plain JSON types only
    assert result.stats["pocket_escape_nodes"] == (pocket["chain_nodes"] - j + 1 if j else pocket["chain_nodes"]) >= 2
    assert verify_plan(system, result, start, goal) == []
    np.testing.assert_allclose(result.path[-1], goal, atol=1e-12)


def test_verify_refuses_fingers_off_the_subspace_by_more_than_a_share_of_the_goals_offset():
    planner = _planner("can_under_can")
    system = planner.system
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    result = planner.plan(start, goal, max_time=60.0, seed=0)
    assert result.success and verify_plan(system, result, start, goal) == []
    pmd, hand = planner._pmd(result.config["pmd_file"]), system.hand_index
    offset = pmd.offset(goal[hand])
    i = len(result.waypoints) - 2  # the chain's node next to the goal
    for bad in (1.5 * offset, offset + 0.05 * _orthogonal(pmd, offset)):
        wp = np.array(result.waypoints, float)
        base = goal[hand] - offset  # the goal hand's projection onto the subspace
        wp[i, hand] = base + bad
        tampered = dataclasses.replace(result, waypoints=wp)
        problems = verify_plan(system, tampered, start, goal)
        assert any(f"waypoint {i}: fingers" in p and "but for a share of the goal's offset" in p
                   for p in problems), problems


def _orthogonal(pmd, offset):
    """A unit hand direction off the subspace and orthogonal to `offset`."""
    rng = np.random.default_rng(0)
    v = pmd.offset(rng.normal(size=pmd.dim) + pmd.mean)
    v -= (v @ offset) / (offset @ offset) * offset
    return v / np.linalg.norm(v)


def test_a_plan_through_an_escape_verifies_and_ends_at_the_goal():
    # Every goal passes for a pocket at threshold 1 (no test share reaches 1): the two-can goal's
    # slides, the roadmap to their exit, the chain into the goal appended.
    planner = _planner("two_cans")
    system = planner.system
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    result = planner.plan(start, goal, max_time=30.0, seed=2, pocket_threshold=1.0)
    assert result.success, result.message
    pocket = result.goal_info["pocket"]
    assert pocket["in_pocket"] and pocket["exit"] == "found"
    j = pocket["joined_at"]
    assert result.stats["pocket_escape_nodes"] == (pocket["chain_nodes"] - j + 1 if j else pocket["chain_nodes"]) >= 2
    assert verify_plan(system, result, start, goal) == []
    np.testing.assert_allclose(result.path[-1], goal, atol=1e-12)
    assert result.phases == [{"name": "reach", "start": 0, "end": len(result.path) - 1}]


def test_low_shelf_is_planned_through_its_pocket_and_the_path_verifies():
    # A real pocket (the board 8 mm above the goal hand; the goal hand on the PMD subspace): the
    # slides find the exit in about a second at this seed, the roadmap reaches it; time is generous.
    planner = _planner("low_shelf")
    system = planner.system
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    result = planner.plan(start, goal, max_time=120.0, seed=2)
    assert result.success, result.message
    pocket = result.goal_info["pocket"]
    assert pocket["in_pocket"] and pocket["goal_share"] < planner.config.pocket_threshold
    assert pocket["exit"] == "found" and pocket["exit_distance"] >= planner.config.pocket_radius * 0.999
    j = pocket["joined_at"]
    assert result.stats["pocket_escape_nodes"] == (pocket["chain_nodes"] - j + 1 if j else pocket["chain_nodes"]) >= 2
    assert verify_plan(system, result, start, goal) == []
    np.testing.assert_allclose(result.path[-1], goal, atol=1e-12)


def test_without_an_exit_in_time_the_slides_states_go_to_the_roadmap_as_valid_nodes(monkeypatch):
    monkeypatch.setattr(pocket_module, "EXIT_SHARE", 1.01)  # no neighbourhood passes: never an exit
    planner = _planner("can_under_can")
    problem = _problem(planner, seed=1, max_time=1.0, pocket_time_share=0.5)
    escape, info = escape_pocket(problem)
    assert info["in_pocket"] and info["exit"] == "none found" and escape.nodes == [], info
    assert info["slides"] >= 1
    seeded, chain = escape_problem(problem, escape)
    assert chain is None and seeded.seeds == escape.tree
    assert escape.tree  # whatever the slides reached in their time: valid nodes on the constraint
    q = np.stack([n.q for n in escape.tree])
    kin = problem.system.kinematics
    assert np.all(problem.local.validity.clear(q)) and np.all(problem.system.model.within_limits(q))
    assert problem.constraint.pointing_error(kin.sight_pose(q)).max() <= 1e-9
    assert all(n.ik_branch == kin.branch_of(problem.goal) for n in escape.tree)
