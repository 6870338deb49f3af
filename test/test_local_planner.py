# SPDX-License-Identifier: BSD-3-Clause
"""The local planner (LOCALPLAN) on the two-can scene: interpolate, validate, connect."""
import numpy as np
import pytest

from hand_arm_planning.method.constraint import SIGHT_DISTANCE, PalmConstraint
from hand_arm_planning.method.local_planner import HandArmLocalPlanner
from hand_arm_planning.method.planner import HandArmPlanner, Node
from hand_arm_planning.robot.edges import bisection_order, densify


@pytest.fixture(scope="module")
def setup(system):
    """The planner's constraint for the two-can goal, the goal node and the start node."""
    scene = system.scene
    qs, qg = scene.configuration("start"), scene.configuration("goal")
    sight = system.sight_pose(qg)
    target = scene.target_point if scene.target_point is not None else \
        sight[:3, 3] + SIGHT_DISTANCE * sight[:3, 0]
    c = PalmConstraint(target, HandArmPlanner(system).palm_to_sight, sight)
    goal = Node(qg, c.coordinates(system.palm_pose(qg)), "goal")
    start = Node(qs, None, "start")
    return c, start, goal


def _node_at(system, c, palm, q_ref, which=0):
    """A node on the constraint at palm coordinates (x, y, z, alpha); the `which`-th IK solution
    (0: the one nearest to q_ref's arm)."""
    pose = c.palm_pose_on_constraint(palm[None, :3], palm[None, 3])[0]
    sols = system.arm_solutions(pose, q_ref)
    if len(sols) <= which:
        return None
    q = q_ref.copy()
    q[system.arm_index] = sols[which]
    return Node(q, np.asarray(palm, float), "sample")


def _local(system, c, **kw):
    return HandArmLocalPlanner(system, c, **kw)


def _nodes_around_goal(system, c, start, goal, seed=5, count=14):
    """start, goal and valid nodes on the constraint around the goal (fingers near the goal's)."""
    rng = np.random.default_rng(seed)
    m = system.model
    nodes = [start, goal]
    while len(nodes) < count:
        palm = goal.palm + np.concatenate([rng.uniform(-0.15, 0.15, 3), rng.uniform(-0.8, 0.8, 1)])
        n = _node_at(system, c, palm, goal.q)
        if n is None:
            continue
        n.q[system.hand_index] = np.clip(goal.q[system.hand_index] + rng.normal(0, 0.2, len(system.hand_index)),
                                         m.lower[system.hand_index], m.upper[system.hand_index])
        if system.checker.is_valid(n.q):
            nodes.append(n)
    return nodes


def test_constrained_edge_keeps_pointing_and_the_step_bound(system, setup):
    c, _, goal = setup
    lp = _local(system, c)
    other = _node_at(system, c, goal.palm + [0.05, 0.03, 0.03, 0.2], goal.q)
    assert other is not None
    edge = lp.space.interpolate(goal, other)
    assert edge is not None and edge.constrained and edge.status == "unchecked"
    assert np.array_equal(edge.points[0], goal.q) and np.array_equal(edge.points[-1], other.q)
    err = c.pointing_error(system.sight_pose(edge.points))
    assert err.max() < 1e-9
    # Densification: no primitive moves more than `resolution` between consecutive points,
    # and the edge is not padded with far more points than needed.
    steps = system.checker.displacement_bound(edge.points)
    assert steps.max() <= lp.resolution
    assert len(edge.points) > 5 and steps.mean() > 0.3 * lp.resolution
    finer = _local(system, c, resolution=0.001).space.interpolate(goal, other)
    assert system.checker.displacement_bound(finer.points).max() <= 0.001
    assert len(finer.points) > 3 * len(edge.points)
    # The fingers move linearly in joint space.
    h = system.hand_index
    t = np.linalg.norm(edge.points[:, h] - goal.q[h], axis=1) / np.linalg.norm(other.q[h] - goal.q[h]) \
        if np.any(other.q[h] != goal.q[h]) else None
    assert t is None or np.all(np.diff(t) >= 0)


def test_branch_change_is_rejected(system, setup):
    c, _, goal = setup
    lp = _local(system, c)
    palm = goal.palm + [0.03, 0.0, 0.02, 0.1]
    near = _node_at(system, c, palm, goal.q, 0)
    assert lp.space.interpolate(goal, near) is not None
    found = 0
    for which in range(1, 8):
        far = _node_at(system, c, palm, goal.q, which)
        if far is None:
            break
        if np.abs(far.q[system.arm_index] - near.q[system.arm_index]).max() < 1e-3:
            continue  # the same arm configuration (a duplicate solution)
        found += 1
        assert lp.space.interpolate(goal, far) is None, f"IK solution {which} reached across a branch change"
        assert lp.connect(goal, far) is None
    assert found >= 1


def test_joint_space_edge_to_the_start(system, setup):
    c, start, goal = setup
    lp = _local(system, c)
    edge = lp.space.interpolate(start, goal)
    assert edge is not None and not edge.constrained
    d = edge.points - start.q
    direction = (goal.q - start.q) / np.linalg.norm(goal.q - start.q)
    assert np.abs(d - np.outer(d @ direction, direction)).max() < 1e-12  # on the segment
    assert system.checker.displacement_bound(edge.points).max() <= lp.resolution
    assert edge.oriented(goal.q)[0] is not None and np.array_equal(edge.oriented(goal.q)[0], goal.q)
    # Without a constraint every edge is a joint-space one.
    free = _local(system, None)
    e2 = free.space.interpolate(goal, _node_at(system, c, goal.palm + [0.02, 0, 0, 0], goal.q))
    assert e2 is not None and not e2.constrained


def test_validate_caches_its_answer(system, setup):
    c, start, goal = setup
    lp = _local(system, c)
    edge = lp.space.interpolate(start, goal)
    assert edge.link_poses is None  # not kept unless asked
    checks = lp.validator.collision_checks
    ok = lp.validator.validate(edge)
    assert edge.status == ("valid" if ok else "invalid")
    assert lp.validator.collision_checks > checks and lp.validator.validations == 1
    checks = lp.validator.collision_checks
    assert lp.validator.validate(edge) is ok and lp.validator.validate_many([edge, edge]) == [ok, ok]
    assert lp.validator.collision_checks == checks and lp.validator.validations == 1
    edge.status = "maybe"
    with pytest.raises(ValueError, match="edge status"):
        lp.validator.validate(edge)


def test_bisection_order_is_a_permutation():
    for n in (0, 1, 2, 7, 64, 100):
        o = bisection_order(n)
        assert sorted(o.tolist()) == list(range(n))
    assert bisection_order(7).tolist()[:3] == [3, 1, 5]


def test_validate_many_agrees_with_connect(system, setup):
    c, start, goal = setup
    # Nodes around the goal on the constraint, some of whose edges cross the cans.
    nodes = _nodes_around_goal(system, c, start, goal, seed=5, count=14)
    pairs = [(a, b) for i, a in enumerate(nodes) for b in nodes[i + 1:]]
    lp, ref = _local(system, c), _local(system, c)
    edges, expected = [], []
    for a, b in pairs:
        e = lp.space.interpolate(a, b)
        assert (e is None) == (ref.space.interpolate(a, b) is None)
        if e is not None:
            edges.append(e)
            expected.append(ref.connect(a, b) is not None)
    assert 3 <= sum(expected) <= len(expected) - 3  # both outcomes exercised
    got = lp.validator.validate_many(edges)
    assert got == expected
    assert [e.status for e in edges] == ["valid" if x else "invalid" for x in expected]
    # A valid edge's final points (bisection midpoints included) certify on their own.
    for e in edges:
        if e.status == "valid":
            assert lp.certifier.certify_path(e.points).ok
    # Batched and coarse-to-fine: fewer configurations checked than all inner points.
    assert lp.validator.collision_checks < sum(len(e.points) - 2 for e in edges)


def test_refine_ends_grades_the_corners_and_recertifies_only_them(system, setup):
    c, start, goal = setup
    lp = _local(system, c)
    rng = np.random.default_rng(8)
    edges, tiny = [], None
    for _ in range(200):  # valid edges between nodes above the cans, and one of a single segment
        palm = goal.palm + np.concatenate([rng.uniform(-0.1, 0.1, 3) + [0, 0, 0.15], rng.uniform(-0.5, 0.5, 1)])
        a = _node_at(system, c, palm, goal.q)
        b = _node_at(system, c, palm + np.concatenate([rng.uniform(-0.08, 0.08, 3), [0.1]]), goal.q)
        if a is None or b is None or not (system.checker.is_valid(a.q) and system.checker.is_valid(b.q)):
            continue
        e = lp.space.interpolate(a, b)
        if e is not None and lp.validator.validate(e) and len(edges) < 3:
            edges.append(e)
        if tiny is None:
            near = _node_at(system, c, palm + [0.0, 0.0, 0.001, 0.0], goal.q)
            t = lp.space.interpolate(a, near) if near is not None and system.checker.is_valid(near.q) else None
            if t is not None:  # its two ends only (interpolate gives at least 3 points)
                t = type(t)(t.points[[0, -1]], t.cost, True, params=np.array([0.0, 1.0]), refine=t.refine)
                tiny = t if lp.validator.validate(t) else None
        if len(edges) == 3 and tiny is not None:
            break
    assert len(edges) == 3 and tiny is not None
    edges.append(tiny)  # one segment: both gradings go into it
    before = [(e.points.copy(), e.params.copy()) for e in edges]
    unchecked = lp.space.interpolate(start, goal)
    checks = lp.validator.collision_checks
    assert lp.refine_ends(edges + [unchecked], levels=3) == [True, True, True, True, False]
    assert lp.validator.collision_checks - checks < sum(len(p) for p, _ in before)  # not every point again
    for e, (pts, params) in zip(edges, before):
        assert len(e.points) >= len(pts) + (5 if len(pts) == 2 else 6)  # one segment: 1/2 is shared
        assert len(e.params) == len(e.points)
        assert np.array_equal(e.points[0], pts[0]) and np.array_equal(e.points[-1], pts[-1])
        assert np.all(np.diff(e.params) > 0)
        # The first and last steps are an eighth of the old ones (levels=3; on the constraint
        # the joints are not linear in the parameter), the old points kept.
        assert e.params[1] - e.params[0] == pytest.approx((params[1] - params[0]) / 8, abs=1e-12)
        assert e.params[-1] - e.params[-2] == pytest.approx((params[-1] - params[-2]) / 8, abs=1e-12)
        assert np.abs(e.points[1] - e.points[0]).max() <= np.abs(pts[1] - pts[0]).max() / 4
        assert np.abs(e.points[-1] - e.points[-2]).max() <= np.abs(pts[-1] - pts[-2]).max() / 4
        assert all(np.abs(e.points - p).max(axis=1).min() < 1e-12 for p in pts)
        assert c.pointing_error(system.sight_pose(e.points)).max() < 1e-9
        # The whole refined edge certifies from scratch.
        fresh = type(e)(e.points.copy(), e.cost, e.constrained, params=e.params, refine=e.refine)
        assert lp.validator.validate(fresh)


def test_probe_refutes_only_invalid_edges(system, setup):
    """probe_many (before any interpolation) refutes only edges that certification refutes
    too, and catches most of those; valid edges always pass it."""
    c, start, goal = setup
    nodes = _nodes_around_goal(system, c, start, goal, seed=7, count=16)
    pairs = [(a, b) for i, a in enumerate(nodes) for b in nodes[i + 1:]]
    lp = _local(system, c)
    probe = lp.validator.probe_many(pairs)
    assert len(probe) == len(pairs) and lp.validator.probe_many([]) == []
    truth = [lp.connect(a, b) is not None for a, b in pairs]
    assert not any(t and not p for t, p in zip(truth, probe)), "a probe refuted a valid edge"
    invalid = [p for t, p in zip(truth, probe) if not t]
    assert sum(truth) >= 3 and len(invalid) >= 10
    assert sum(not p for p in invalid) >= 0.5 * len(invalid)  # most refutations found by the probe


def test_densify_subdivides_where_the_edge_moves_most(system, setup):
    """Densified constrained edges: parameters increasing from 0 to 1, each point on the
    constraint at its parameter (palm position linear in t), the step bound kept. Where the
    first pass is not fine enough, only the steps that move too far are subdivided: fewer
    points than redoing the whole edge uniformly."""
    c, start, goal = setup
    lp = _local(system, c)
    nodes = _nodes_around_goal(system, c, start, goal, seed=3, count=12)[2:]
    refined = 0
    for i, a in enumerate(nodes):
        for b in nodes[i + 1:]:
            edge = lp.space.interpolate(a, b)
            if edge is None:
                continue
            t = edge.params
            assert t[0] == 0.0 and t[-1] == 1.0 and np.all(np.diff(t) > 0) and len(t) == len(edge.points)
            xyz = system.palm_pose(edge.points)[:, :3, 3]
            assert np.abs(xyz - (a.palm[:3] + t[:, None] * (b.palm[:3] - a.palm[:3]))).max() < 1e-9
            assert system.checker.displacement_bound(edge.points).max() <= lp.resolution
            if np.ptp(np.diff(t)) < 1e-12:
                continue  # the first, uniform pass was fine enough
            refined += 1
            uniform = densify(system.checker, lambda n: lp.space.constrained_points(a, b, n), a.q, b.q,
                              lp.resolution, lp.max_points)  # no refine: redone uniformly
            assert np.allclose(np.diff(uniform.t), 1.0 / (len(uniform.t) - 1))
            assert system.checker.displacement_bound(uniform.q).max() <= lp.resolution
            assert len(edge.points) < len(uniform.q)
    assert refined >= 2


def test_multi_split_certification_agrees_with_bisection(system, setup, monkeypatch):
    """Splitting a failing step into many parts at once gives the verdicts of plain bisection
    (MAX_SPLIT = 2), and each valid edge's final points certify on their own."""
    import hand_arm_planning.robot.edges as motion_validator

    c, start, goal = setup
    nodes = _nodes_around_goal(system, c, start, goal, seed=11, count=12)
    pairs = [(a, b) for i, a in enumerate(nodes) for b in nodes[i + 1:]]
    verdicts = {}
    for split in (2, motion_validator.MAX_SPLIT):
        monkeypatch.setattr(motion_validator, "MAX_SPLIT", split)
        lp = _local(system, c)
        edges = [lp.space.interpolate(a, b) for a, b in pairs]
        ok = lp.validator.validate_many([e for e in edges if e is not None])
        verdicts[split] = ok
        for e in edges:
            if e is not None and e.status == "valid":
                assert lp.certifier.certify_path(e.points).ok
                assert np.all(np.diff(e.params) > 0)
    assert verdicts[2] == verdicts[motion_validator.MAX_SPLIT]
    assert 2 <= sum(verdicts[2]) < len(verdicts[2])
