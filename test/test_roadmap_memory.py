# SPDX-License-Identifier: BSD-3-Clause
"""The reach's roadmap kept between plans (method/roadmap_memory.py): reused for the same
constraint, margins and parameters, checked again in a changed world, built afresh otherwise,
bounded; every plan still verified."""
import dataclasses
import tempfile
from pathlib import Path

import numpy as np
import pytest

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.verify import verify_plan


@pytest.fixture()
def planner(system):
    return HandArmPlanner(system)


def _two_can(planner):
    scene = planner.system.scene
    return scene.configuration("start"), scene.configuration("goal")


def _new_grasp(planner, goal, roll_deg, back):
    """A grasp of the goal's can with the same line of sight (so the same P_W): the palm
    `back` m back along it, rolled `roll_deg` about it, the hand half way to the PMD box's open
    end (a wrapped hand moved back would drag its fingertips through the can)."""
    from hand_arm_planning.method.approach import open_end
    from hand_arm_planning.method.goals import GraspGoal
    from hand_arm_planning.robot.transforms import axis_angle_matrix

    kin, model = planner.system.kinematics, planner.system.model
    pmd = planner._pmd(planner.config.pmd_file)
    e, _ = pmd.project(goal[kin.hand_index])
    opened = np.clip(goal[kin.hand_index] + pmd.directions @ (0.5 * (open_end(pmd) - e)),
                     model.lower[kin.hand_index], model.upper[kin.hand_index])
    sight = kin.sight_pose(goal)
    turn = axis_angle_matrix(sight[:3, 0], np.radians(roll_deg))
    pose = kin.palm_pose(goal).copy()
    pose[:3, :3] = turn @ pose[:3, :3]
    pose[:3, 3] = sight[:3, 3] + turn @ (pose[:3, 3] - sight[:3, 3]) - back * sight[:3, 0]
    return GraspGoal(pose, dict(zip(kin.hand_joint_names, opened)))


def _move_can(planner, dx, dy, name="can_low"):
    """The world with obstacle `name` moved (dx, dy) m in the table's plane."""
    obstacles = list(planner.scene.obstacles)
    i = next(k for k, o in enumerate(obstacles) if o.name == name)
    pose = obstacles[i].pose.copy()
    pose[:2, 3] += (dx, dy)
    obstacles[i] = dataclasses.replace(obstacles[i], pose=pose)
    planner.scene.set_obstacles(obstacles)


def test_the_second_plan_starts_from_the_first_ones_roadmap(planner):
    start, goal = _two_can(planner)
    first = planner.plan(start, goal, seed=0)
    assert first.success and first.stats["roadmap"] == "built"
    kept_nodes = first.stats["roadmap_size_nodes"]
    kept = planner.roadmaps._kept[2]
    # The paths found are kept: the certified edges and their nodes, the query's start left out;
    # the goal is kept as an end only.
    assert kept_nodes <= first.stats["nodes"] - 1 and set(kept.edges) == kept.certified
    at_goal = [i for i, n in enumerate(kept.nodes) if np.array_equal(n.q, goal)]
    assert len(at_goal) == 1 and any(at_goal[0] in e for e in kept.certified) and kept.end_only == (at_goal[0],)
    assert not any(np.array_equal(n.q, start) for n in kept.nodes)
    moved = start.copy()
    moved[:6] += 0.03
    second = planner.plan(moved, goal, seed=1)
    assert second.success and second.stats["roadmap"] == "reused"
    assert second.stats["roadmap_kept_nodes"] == kept_nodes and not second.stats["roadmap_world_changed"]
    # The kept goal is the query's goal (node 1), not a second node at the same configuration.
    assert second.stats["nodes"] >= kept_nodes + 1
    again = planner.roadmaps._kept[2]
    assert sum(np.array_equal(n.q, goal) for n in again.nodes) == 1
    assert verify_plan(planner.system, second, moved, goal) == []


def test_a_query_to_a_kept_goal_uses_its_certified_edges():
    """planning.prm._join_kept: a kept node at the query's goal is the goal (its certified edges
    serve), a kept node elsewhere is a node of its own."""
    from hand_arm_planning.planning.prm import KeptRoadmap, Roadmap, _join_kept

    class E:
        cost = 1.0

    rm = Roadmap()
    rm.add_node("start", np.zeros(2))
    rm.add_node("goal", np.ones(2))
    kept = KeptRoadmap(["a", "b"], [np.array([0.5, 0.5]), np.ones(2)], {(0, 1): E()}, {(0, 1)})
    index = _join_kept(rm, kept, (0, 1))
    assert index == [2, 1] and len(rm.nodes) == 3 and rm.nodes[2] == "a"
    # An end-only node (a goal planned to before) joins only a query that ends there.
    kept = KeptRoadmap(["a", "old goal"], [np.array([0.5, 0.5]), np.array([2.0, 2.0])], {(0, 1): E()}, {(0, 1)},
                       (1,))
    rm = Roadmap()
    rm.add_node("start", np.zeros(2))
    rm.add_node("goal", np.ones(2))
    assert _join_kept(rm, kept, (0, 1)) == [2, None] and len(rm.nodes) == 3


def test_a_goal_planned_to_before_is_never_a_waypoint_of_another_goals_path(planner):
    """A kept goal's hand is the user's (here half open, off the PMD subspace): it serves a
    next query to that goal, never as a node on the way to another (verify_plan requires the
    waypoints' fingers on the subspace). Goal A, goal B, then A again after a can moved: every
    plan verified."""
    system = planner.system
    start, goal = _two_can(planner)
    first = planner.plan(start, goal, seed=0)
    assert first.success
    target = first.target_point.tolist()
    plans = []
    for k, (roll, back) in enumerate([(4.0, 0.025), (-3.0, 0.02), (0.0, 0.03)]):
        r = planner.plan(start, _new_grasp(planner, goal, roll, back), seed=k + 1, target_point=target)
        assert r.success, r.message
        plans.append((r, r.path[-1]))
        kept = planner.roadmaps._kept[2]
        # The query's goal is the first end; earlier goals are carried over after it.
        assert kept.end_only[:1] == tuple(i for i, n in enumerate(kept.nodes) if np.array_equal(n.q, r.path[-1]))
    assert len(kept.end_only) >= 2  # an earlier goal carried over
    _move_can(planner, 0.0, 0.02)
    again = planner.plan(start, goal, seed=9, target_point=target)
    assert again.success, again.message
    plans.append((again, goal))
    for r, q_goal in plans[:-1]:
        assert verify_plan(system, r, start, q_goal) == []
    assert verify_plan(planner.system, again, start, goal) == []


def _starts(planner, start, count, seed=4):
    """Starts near `start` (the arm moved up to ~0.05 rad a joint) within the joint limits."""
    rng, m = np.random.default_rng(seed), planner.system.model
    out = []
    for _ in range(count):
        q = start.copy()
        q[:6] += rng.normal(0, 0.05, 6)
        out.append(np.clip(q, m.lower, m.upper))
    return out


def test_a_moved_can_reuses_the_roadmap_checked_again(planner):
    """One can moved 2 cm: the kept roadmap is reused, its nodes checked again in the new
    world, no edge certified beforehand; the plan is verified in the new world."""
    start, goal = _two_can(planner)
    for k, q in enumerate([start] + _starts(planner, start, 3)):
        assert planner.plan(q, goal, seed=k).success
    kept = planner.roadmaps.size[0]
    _move_can(planner, 0.02, 0.0)
    r = planner.plan(start, goal, seed=9)
    assert r.success, r.message
    assert r.stats["roadmap"] == "reused" and r.stats["roadmap_world_changed"]
    assert r.stats["roadmap_kept_nodes"] == kept - r.stats["roadmap_dropped_nodes"]
    assert verify_plan(planner.system, r, start, goal) == []


def test_a_changed_world_drops_the_nodes_it_invalidates_and_the_certifications_it_touches(planner):
    """The kept roadmap checked again: a node invalid in the problem's world is dropped with its
    edges, the others kept; an edge stays certified unless its swept box meets a changed box."""
    from hand_arm_planning.method.problem import Node, make_problem
    from hand_arm_planning.method.roadmap_memory import _revalidated
    from hand_arm_planning.planning.prm import KeptRoadmap, Pending
    from hand_arm_planning.planning.stop import StopCondition

    start, goal = _two_can(planner)
    for k, q in enumerate([start] + _starts(planner, start, 5, seed=11)):  # a roadmap of a few plans
        assert planner.plan(q, goal, seed=k).success
    kept = planner.roadmaps._kept[2]
    system = planner.system
    problem = make_problem(system, planner.config, start, goal, StopCondition(5.0), planner._pmd)
    # One more node, its arm down through the table, joined to the first kept node.
    bad_q = kept.nodes[0].q.copy()
    bad_q[1] = system.model.upper[1]
    assert not problem.local.validity.valid(bad_q[None])[0]
    n = len(kept.nodes)
    roadmap = KeptRoadmap(kept.nodes + [Node(bad_q, None, "sample")], kept.keys + [bad_q],
                          {**kept.edges, (0, n): Pending(1.0)}, set(kept.certified))
    assert kept.certified
    e0 = sorted(kept.certified)[0]
    mid = system.palm_pose(kept.edges[e0].points[len(kept.edges[e0].points) // 2])[:3, 3]
    changed = np.array([[mid - 0.01, mid + 0.01]])
    out = _revalidated(problem, roadmap, changed)
    valid = problem.local.validity.valid(np.array([x.q for x in kept.nodes]))
    alive = [i for i, ok in enumerate(valid) if ok]
    assert [id(x) for x in out.nodes] == [id(kept.nodes[i]) for i in alive]  # the bad node dropped
    assert len(out.edges) == sum(a in alive and b in alive for a, b in kept.edges)

    def meets(e):
        lo, hi = kept.edges[e].swept_box
        return bool(np.all(lo <= changed[0, 1]) and np.all(hi >= changed[0, 0]))

    assert meets(e0)  # the change on that edge's way: it is certified no more
    assert out.certified == {(alive.index(a), alive.index(b)) for a, b in kept.certified
                             if a in alive and b in alive and not meets((a, b))}
    assert all(0 <= a < b < len(out.nodes) for a, b in out.edges)
    # An edge certified no more is checked again when used: the validator's cached verdict (made
    # in the old world) is cleared.
    assert all(getattr(e, "status", "unchecked") != "valid" for k, e in out.edges.items() if k not in out.certified)


def test_replans_as_a_can_moves_about_are_each_verified(planner):
    """A can moved 2 cm again and again (in directions that leave the goal clear): the plans mostly
    start from the roadmap kept from the ones before, and every one is verified in its own world."""
    start, goal = _two_can(planner)
    rng = np.random.default_rng(12)
    base = list(planner.scene.obstacles)
    i = next(k for k, o in enumerate(base) if o.name == "can_low")
    planned = reused = 0
    for k in range(12):
        turn = rng.uniform(0, 2 * np.pi)
        pose = base[i].pose.copy()
        pose[:2, 3] += 0.02 * np.array([np.cos(turn), np.sin(turn)])
        obstacles = list(base)
        obstacles[i] = dataclasses.replace(base[i], pose=pose)
        planner.scene.set_obstacles(obstacles)
        r = planner.plan(start, goal, seed=k)
        if r.failure_reason == "goal_invalid":  # the can moved into the goal's margin
            continue
        assert r.success, r.message
        assert verify_plan(planner.system, r, start, goal) == []
        planned += 1
        reused += r.stats["roadmap"] == "reused"  # 'built' where nothing certified was kept, or after a restart
    assert planned >= 5 and reused >= planned // 2


def test_another_constraint_or_reuse_off_builds_afresh(planner, system):
    start, goal = _two_can(planner)
    assert planner.plan(start, goal, seed=0).success
    assert planner.plan(start, goal, seed=0, padding=0.006).stats["roadmap"] == "built"  # other margins
    assert planner.plan(start, goal, seed=0, k_neighbors=12).stats["roadmap"] == "built"  # other neighbours
    off = planner.plan(start, goal, seed=0, reuse_roadmap=False, restart_after=0.0)
    fresh = HandArmPlanner(system).plan(start, goal, seed=0, restart_after=0.0)
    assert off.stats["roadmap"] == "built" and np.array_equal(off.path, fresh.path)  # as a new planner's
    planner.clear_roadmap()
    assert planner.roadmaps.size == (0, 0) and planner.plan(start, goal, seed=0).stats["roadmap"] == "built"


def test_the_kept_roadmap_is_bounded(planner):
    start, goal = _two_can(planner)
    for k, q in enumerate(_starts(planner, start, 4)):
        r = planner.plan(q, goal, seed=k, roadmap_max_nodes=20)
        assert r.success, r.message
        assert r.stats["roadmap_size_nodes"] <= 20
        kept = planner.roadmaps._kept[2]
        assert all(0 <= a < b < len(kept.nodes) for a, b in kept.edges)
        assert kept.certified <= set(kept.edges)


def test_bench_reuse_prints_its_cases(capsys):
    """`bench reuse --runs 1 --json`: each case planned and verified, the reuses reported."""
    import json

    from hand_arm_planning.cli.main import main

    assert main(["bench", "reuse", "--runs", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["cases"]) == {"first", "another_start", "from_file", "another_grasp", "another_grasp_built",
                                    "goal_again", "can_moved"}
    for case, r in report["cases"].items():
        assert r["success"] == 1.0 and r["verified"] == 1, (case, r)
        assert r["reused"] == (0 if case in ("first", "another_grasp_built") else 1), (case, r)
        assert 0 < r["median_s"] <= r["max_s"]


def test_swept_boxes_are_made_when_needed_and_are_those_of_one_edge_at_a_time(planner):
    """keep() leaves the certified edges' swept boxes for later; a save (or a world change)
    computes every missing one in one batch, the very boxes swept_box gives edge by edge."""
    from hand_arm_planning.method.roadmap_memory import swept_box

    start, goal = _two_can(planner)
    assert planner.plan(start, goal, seed=3).success
    kept = planner.roadmaps._kept[2]
    edges = [kept.edges[e] for e in sorted(kept.certified)]
    assert edges and all(getattr(e, "swept_box", None) is None for e in edges)
    reference = [swept_box(planner.system.checker, e.points) for e in edges]
    with tempfile.TemporaryDirectory() as folder:
        planner.roadmaps.save(Path(folder) / "roadmap.npz")
    for e, (lo, hi) in zip(edges, reference):
        assert np.array_equal(e.swept_box[0], lo) and np.array_equal(e.swept_box[1], hi)
        assert np.all(lo < hi)


def test_the_swept_box_grid_finds_exactly_the_edges_a_box_meets():
    """The spatial index over the certified edges' swept boxes gives the same edges as testing
    every box: random boxes of every size, changes small and large."""
    from hand_arm_planning.method.roadmap_memory import SweptBoxIndex

    rng = np.random.default_rng(4)
    lo = rng.uniform(-1, 1, (300, 3))
    size = rng.choice([0.02, 0.2, 1.5], (300, 1)) * rng.uniform(0.5, 1, (300, 3))
    boxes = [(a, a + s) for a, s in zip(lo, size)] + [None]  # an edge without a box meets every change
    keys = [(i, i + 1) for i in range(len(boxes))]
    index = SweptBoxIndex(keys, boxes, cell=0.1)
    for trial in range(40):
        c = rng.uniform(-1.2, 1.2, 3)
        half = rng.choice([0.01, 0.1, 0.6, 3.0]) * rng.uniform(0.5, 1, 3)
        change = np.array([[c - half, c + half]])
        brute = {k for k, b in zip(keys, boxes)
                 if b is None or (np.all(b[0] <= c + half) and np.all(b[1] >= c - half))}
        assert index.meeting(change) == brute, trial
    assert index.meeting(np.zeros((0, 2, 3))) == set()


def test_a_grasp_with_another_roll_reads_the_kept_nodes_in_its_own_chart(planner):
    """alpha = 0 is the goal's roll (PalmConstraint.reference): a new grasp of the same P_W
    rolled about its line of sight has another chart. The kept nodes' coordinates are
    computed again in it (roadmap_memory.in_chart): each node's palm pose on the constraint
    is its configuration's, the kept edges still certified, and the plan verified."""
    from hand_arm_planning.method.constraint import PalmConstraint

    system = planner.system
    kin = system.kinematics
    start, goal = _two_can(planner)
    first = planner.plan(start, goal, seed=0)
    assert first.success
    target = first.target_point
    second = planner.plan(start, _new_grasp(planner, goal, 8.0, 0.025), seed=1, target_point=target.tolist())
    assert second.success and second.stats["roadmap"] == "reused", second.message
    assert verify_plan(system, second, start, second.path[-1]) == []
    kept = planner.roadmaps._kept[2]
    reference = planner.roadmaps._kept[4]  # the chart the kept nodes are in: the second goal's
    assert reference is not None and not np.allclose(reference, kin.sight_pose(goal)[:3, :3])
    frame = np.eye(4)
    frame[:3, :3] = reference
    chart = PalmConstraint(target, kin.palm_to_sight, frame)
    on = [n for n in kept.nodes if n.palm is not None]
    q = np.array([n.q for n in on])
    palms = np.array([n.palm for n in on])
    np.testing.assert_allclose(chart.palm_pose_on_constraint(palms[:, :3], palms[:, 3]), kin.palm_pose(q), atol=1e-9)


def test_a_reused_paths_clearance_and_corners_are_not_computed_again(planner):
    """The path's clearance from its edges' own (kept on them per world and target) is the
    whole path's exact one; a kept edge's ends are graded once (refine_ends leaves a graded
    edge as it is), and its clearance is not computed again in the same world."""
    from hand_arm_planning.method.problem import request_margins
    from hand_arm_planning.robot.edges import MotionValidator

    start, goal = _two_can(planner)
    first = planner.plan(start, goal, seed=0)
    assert first.success
    margins, _ = request_margins(planner.system, planner.config, goal)
    whole = MotionValidator(planner.system.checker, margins).path_clearance(first.path)
    assert first.stats["min_clearance"] == pytest.approx(whole["min_clearance"], abs=1e-12)
    assert first.stats["target_clearance"] == pytest.approx(whole["target_clearance"], abs=1e-12)
    assert first.stats["min_clearance_link"] == whole["min_clearance_link"]
    kept = planner.roadmaps._kept[2]
    points = {e: kept.edges[e].points for e in kept.certified}
    memos = {e: kept.edges[e].clearance_memo for e in kept.certified}
    assert any(m is not None for m in memos.values())  # the path's edges carry their clearance
    # the path's edges (those carrying a clearance) were graded; an edge certified during the
    # search that the smoothed path left out was not
    assert all(kept.edges[e].ends_refined > 0 for e in kept.certified if len(points[e]) > 2 and memos[e] is not None)
    moved = start.copy()
    moved[:6] += 0.02
    second = planner.plan(moved, goal, seed=1)
    assert second.success and second.stats["roadmap"] == "reused"
    reused = [e for e in kept.certified if kept.edges[e].clearance_memo is not memos[e]]
    assert all(kept.edges[e].points is points[e] for e in kept.certified)  # no corner graded twice
    assert not reused  # the same world: no kept edge's clearance computed again
    again = MotionValidator(planner.system.checker, margins).path_clearance(second.path)
    assert second.stats["min_clearance"] == pytest.approx(again["min_clearance"], abs=1e-12)


def test_earlier_goals_are_carried_over_as_ends_with_their_certified_edges():
    """with_earlier_ends: an earlier goal the query did not end at is carried over with its
    certified edges to the nodes still kept (a goal without such an edge, or one the query's
    roadmap has, is not); the query's own goal stays first; at most max_ends ends."""
    from hand_arm_planning.method.roadmap_memory import with_earlier_ends
    from hand_arm_planning.planning.prm import KeptRoadmap

    def key(v):
        return np.array([float(v), 0.0])

    kept = KeptRoadmap(["goal B", "n1", "n2"], [key(10), key(1), key(2)], {(0, 1): "e B1", (1, 2): "e 12"},
                       {(0, 1), (1, 2)}, (0,))
    earlier = KeptRoadmap(["n1", "goal A", "goal C", "n9", "goal B"], [key(1), key(20), key(30), key(9), key(10)],
                          {(0, 1): "e 1A", (2, 3): "e C9", (0, 4): "e 1B"}, {(0, 1), (2, 3), (0, 4)}, (4, 1, 2))
    out = with_earlier_ends(kept, earlier)
    assert out.end_only == (0, 3) and out.nodes[3] == "goal A"  # B first (the query's own), then A
    assert out.edges[(1, 3)] == "e 1A" and (1, 3) in out.certified  # A's edge to n1, which is kept
    assert "goal C" not in out.nodes  # its only edge goes to n9, which is not kept
    assert len(with_earlier_ends(kept, earlier, max_ends=1).end_only) == 1
