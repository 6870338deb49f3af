# SPDX-License-Identifier: BSD-3-Clause
"""The pocket test and the escape tree (method/pocket.py, issue 17) on real scenes: the test
tells the tight goals from the open ones from the problem alone, the escape tree's moves are
finger-only or palm-only and certified, and a plan through an escape verifies."""
from pathlib import Path

import numpy as np
import pytest

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.pocket import escape_pocket, in_pocket
from hand_arm_planning.method.problem import make_problem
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
    plain = planner.plan(start, goal, max_time=20.0, seed=1, pocket_threshold=0.0)
    tested = planner.plan(start, goal, max_time=20.0, seed=1)
    assert plain.success and tested.success
    assert "pocket" not in tested.goal_info and "pocket" not in plain.goal_info  # reported for pockets only
    np.testing.assert_array_equal(plain.path, tested.path)


def test_escape_tree_moves_are_finger_only_or_palm_only_certified_and_lead_out():
    planner = _planner("can_under_can")
    problem = _problem(planner, pocket_time_share=1.0, seed=5, max_time=120.0)
    escape, info = escape_pocket(problem)
    assert info["in_pocket"] and escape is not None, info
    system, kin = problem.system, problem.system.kinematics
    np.testing.assert_array_equal(escape.nodes[-1].q, problem.goal)
    assert len(escape.edges) == len(escape.nodes) - 1
    for a, b, edge in zip(escape.nodes, escape.nodes[1:], escape.edges):
        assert edge.status == "valid" and edge.constrained
        palm_moved = not np.allclose(a.palm, b.palm, atol=1e-12)
        fingers_moved = not np.allclose(a.q[kin.hand_index], b.q[kin.hand_index], atol=1e-12)
        assert palm_moved != fingers_moved  # one kind of move per edge
        points = edge.points
        assert problem.constraint.pointing_error(kin.sight_pose(points)).max() <= 1e-9
        assert np.all(problem.local.configurations_clear(points))
        assert np.all(system.model.within_limits(points))
    assert info["exit_distance"] >= problem.config.pocket_radius * 0.999
    assert info["exit_kind"] in ("box posture", "open neighbourhood")
    if info["exit_kind"] == "box posture":  # its hand is on the PMD subspace, reached by a finger-only edge
        _, residual = planner._pmd(problem.config.pmd_file).project(escape.exit.q[kin.hand_index])
        assert np.max(np.abs(residual)) <= 1e-6


def test_a_plan_through_an_escape_verifies_and_ends_at_the_goal():
    # Every goal passes for a pocket at threshold 1 (no test share reaches 1): the two-can goal's
    # escape tree, the roadmap to its exit, the branch into the goal appended.
    planner = _planner("two_cans")
    system = planner.system
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    result = planner.plan(start, goal, max_time=30.0, seed=2, pocket_threshold=1.0)
    assert result.success, result.message
    pocket = result.goal_info["pocket"]
    assert pocket["in_pocket"] and pocket["exit"] == "found"
    assert result.stats["pocket_escape_nodes"] == pocket["chain_nodes"] >= 2
    assert verify_plan(system, result, start, goal) == []
    np.testing.assert_allclose(result.path[-1], goal, atol=1e-12)
    assert result.phases == [{"name": "reach", "start": 0, "end": len(result.path) - 1}]


def test_low_shelf_is_planned_through_its_pocket_and_the_path_verifies():
    # A real pocket (the board 8 mm above the goal hand): at this seed the tree finds its exit in
    # well under a second (loaded machine), the roadmap reaches the exit; the time is generous.
    planner = _planner("low_shelf")
    system = planner.system
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    result = planner.plan(start, goal, max_time=120.0, seed=2)
    assert result.success, result.message
    pocket = result.goal_info["pocket"]
    assert pocket["in_pocket"] and pocket["goal_share"] < planner.config.pocket_threshold
    assert pocket["exit"] == "found" and pocket["exit_distance"] >= planner.config.pocket_radius * 0.999
    assert result.stats["pocket_escape_nodes"] == pocket["chain_nodes"] >= 2
    assert verify_plan(system, result, start, goal) == []
    np.testing.assert_allclose(result.path[-1], goal, atol=1e-12)
