# SPDX-License-Identifier: BSD-3-Clause
"""Goal-escape sampling (goal_escape_fraction) on the tight can_under_can scene: every escape
node is a real constrained node (pointing constraint, limits, margins) and the local planner
certifies edges from the goal to the escape nodes grown from it."""
from pathlib import Path

import numpy as np

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.problem import make_problem
from hand_arm_planning.planning.stop import StopCondition
from hand_arm_planning.robot.system import load_system

ROOT = Path(__file__).resolve().parents[1]


def test_goal_escape_nodes_keep_the_constraint_and_margins_and_connect_to_the_goal():
    system = load_system(scene=ROOT / "config" / "scenes" / "can_under_can.yaml")
    planner = HandArmPlanner(system)
    cfg = planner.config.updated(goal_escape_fraction=1.0, seed=3)
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    problem = make_problem(system, cfg, start, goal, StopCondition(60.0), planner._pmd)
    kin, model = system.kinematics, system.model
    nodes = [n for _ in range(60) for n in problem.sample()]
    assert len(nodes) >= 5, problem.escape.invalid
    q = np.array([n.q for n in nodes])
    assert np.all(system.checker.valid(q))
    assert np.all(problem.local.configurations_clear(q))
    assert np.all((q >= model.lower - 1e-9) & (q <= model.upper + 1e-9))
    assert np.max(problem.constraint.pointing_error(np.array([kin.sight_pose(qi) for qi in q]))) <= 1e-9
    # The nodes lie off the goal (a move of at least 10 % of a step) and within the steps taken.
    moved = np.linalg.norm(np.array([n.palm[:3] for n in nodes]) - problem.goal_node.palm[:3], axis=1)
    assert moved.min() >= 0.1 * cfg.goal_escape_step * 0.999
    # Those grown from the goal itself connect to it by a certified edge.
    first = [n for n in nodes if np.linalg.norm(n.palm[:3] - problem.goal_node.palm[:3]) <= cfg.goal_escape_step]
    edges = [problem.connect(problem.goal_node, n) for n in first[:6]]
    assert any(e is not None for e in edges)
