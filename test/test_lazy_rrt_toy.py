# SPDX-License-Identifier: BSD-3-Clause
"""Lazy PRM and RRT-Connect on a 2-D toy (no hands): the same injected-callable style as
test_prm_toy.py. Every path found is checked against the obstacle independently."""
import numpy as np
import pytest

from hand_arm_planning.planning.functions import PlannerFunctions
from hand_arm_planning.planning.prm import (LazyEdges, PrmOptions, Roadmap, build_lazy_prm, build_prm, longest_first,
                                            smooth_path_lazy)
from hand_arm_planning.planning.rrt_connect import rrt_connect


class Seg:
    def __init__(self, a, b):
        self.a, self.b = np.asarray(a, float), np.asarray(b, float)
        self.cost = float(np.linalg.norm(self.b - self.a))
        self.status = "unchecked"


def free(p):
    """Unit square with a wall at x = 0.5 that has a gap at y in [0.8, 0.9]."""
    return 0.0 <= p[0] <= 1.0 and 0.0 <= p[1] <= 1.0 and not (0.45 < p[0] < 0.55 and not (0.8 < p[1] < 0.9))


def seg_free(a, b):
    n = int(np.ceil(np.linalg.norm(b - a) / 0.005)) + 1
    return all(free(a + t * (b - a)) for t in np.linspace(0, 1, n))


class Toy:
    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)
        self.validations = 0
        self.connects = 0

    def sample(self):
        p = self.rng.uniform(0, 1, 2)
        return [p] if free(p) else []

    def interpolate(self, a, b):
        return Seg(a, b)

    def validate(self, e):
        self.validations += 1
        e.status = "valid" if seg_free(e.a, e.b) else "invalid"
        return e.status == "valid"

    def connect(self, a, b):
        self.connects += 1
        return Seg(a, b) if seg_free(a, b) else None

    def lazy_fns(self, **changes) -> PlannerFunctions:
        """The lazy planners' local-planner protocol over this toy (changes: some replaced)."""
        return PlannerFunctions(distance=dist, sample=self.sample, interpolate=self.interpolate,
                                validate=self.validate).updated(**changes)

    def eager_fns(self, **changes) -> PlannerFunctions:
        """The eager PRM's local-planner protocol over this toy."""
        return PlannerFunctions(distance=dist, sample=self.sample, connect=self.connect).updated(**changes)


def dist(keys, k): return np.linalg.norm(keys - k, axis=1)


START, GOAL = np.array([0.1, 0.1]), np.array([0.9, 0.1])


@pytest.mark.parametrize("seed", range(5))
def test_lazy_prm_finds_a_valid_path_through_the_gap(seed):
    toy = Toy(seed)
    out = build_lazy_prm(START, GOAL, toy.lazy_fns(), toy.rng, PrmOptions(k_neighbors=8))
    assert out.success
    nodes = [out.roadmap.nodes[i] for i in out.path]
    assert np.array_equal(nodes[0], START) and np.array_equal(nodes[-1], GOAL)
    for a, b in zip(nodes, nodes[1:]):
        assert seg_free(a, b)  # independently: every path edge is free
    for a, b in zip(out.path, out.path[1:]):
        assert (min(a, b), max(a, b)) in out.certified
    assert any(n[1] > 0.75 for n in nodes)  # through the gap
    assert out.edges_checked == toy.validations and out.refuted >= 1  # the wall refutes straight paths
    # Every checked edge was either certified or refuted; the rest of the roadmap never was.
    assert out.edges_checked == len(out.certified) + out.refuted
    assert out.edges_checked < out.edges_created


def test_lazy_checks_fewer_edges_than_eager():
    lazy_checks, eager_checks = [], []
    for seed in range(5):
        toy = Toy(seed)
        out = build_lazy_prm(START, GOAL, toy.lazy_fns(), toy.rng, PrmOptions(k_neighbors=8))
        assert out.success
        lazy_checks.append(toy.validations)
        toy = Toy(seed)
        out = build_prm(START, GOAL, toy.eager_fns(), toy.rng, PrmOptions(k_neighbors=8))
        assert out.success
        eager_checks.append(toy.connects)
    assert np.median(lazy_checks) < np.median(eager_checks), (lazy_checks, eager_checks)


def test_check_path_goes_longest_first_and_stops_at_the_first_refutation():
    rm = Roadmap()
    pts = [np.array(p) for p in ([0.1, 0.5], [0.3, 0.5], [0.7, 0.5], [0.75, 0.5])]
    for p in pts:
        rm.add_node(p, p)
    for i in range(3):
        rm.add_edge(i, i + 1, Seg(pts[i], pts[i + 1]))
    seen = []

    def validate(e):
        seen.append(round(e.cost, 3))
        return seg_free(e.a, e.b)

    lazy = LazyEdges(rm, PlannerFunctions(distance=dist, validate=validate), longest_first)
    assert lazy.check_path([0, 1, 2, 3]) is False
    assert seen == [0.4]  # the longest edge, through the wall: refuted first, nothing else checked
    assert (1, 2) not in rm.edges and (0, 1) in rm.edges
    rm.rebuild_components()
    assert not rm.components.same(0, 3) and rm.components.same(0, 1)
    assert lazy.check_path([0, 1]) is True and (0, 1) in lazy.certified
    assert lazy.check_path([0, 1]) is True and seen == [0.4, 0.2]  # certified edges are not checked again


def test_lazy_prm_stops_when_told():
    toy = Toy(1)
    calls = []
    fns = toy.lazy_fns(sample=lambda: [], should_stop=lambda: calls.append(1) or len(calls) > 5)
    out = build_lazy_prm(START, GOAL, fns, toy.rng)
    assert not out.success and out.path is None


def test_lazy_smoothing_keeps_a_valid_shorter_path():
    shorter = 0
    for seed in range(5):
        toy = Toy(seed)
        out = build_lazy_prm(START, GOAL, toy.lazy_fns(), toy.rng, PrmOptions(k_neighbors=8))
        lazy = LazyEdges(out.roadmap, toy.lazy_fns())
        lazy.certified = set(out.certified)
        def length(p): return sum(out.roadmap.edge(a, b).cost for a, b in zip(p, p[1:]))
        smoothed, added, checked = smooth_path_lazy(out.roadmap, out.path, lazy)
        assert smoothed[0] == out.path[0] and smoothed[-1] == out.path[-1] and smoothed[1] == out.path[1]
        assert length(smoothed) <= length(out.path) + 1e-12
        for a, b in zip(smoothed, smoothed[1:]):
            assert seg_free(out.roadmap.nodes[a], out.roadmap.nodes[b])
        shorter += length(smoothed) < length(out.path) - 1e-9
    assert shorter >= 1


def test_goal_neighbors_connects_the_goal_more():
    toy = Toy(3)
    out = build_lazy_prm(START, GOAL, toy.lazy_fns(), toy.rng, PrmOptions(k_neighbors=3, goal_neighbors=30))
    assert out.success
    toy = Toy(3)
    out = build_prm(START, GOAL, toy.eager_fns(), toy.rng, PrmOptions(k_neighbors=3, goal_neighbors=30))
    assert out.success


# ----------------------------------------------------------------------------- RRT-Connect
def rrt_toy(seed, step=0.05):
    rng = np.random.default_rng(seed)
    toy = Toy(seed)

    def steer(a, target):
        d = np.linalg.norm(target - a)
        return target.copy() if d <= step else a + (target - a) * (step / d)

    return toy, toy.lazy_fns(sample=lambda: rng.uniform(0, 1, 2), steer=steer, valid=free)


@pytest.mark.parametrize("seed", range(5))
def test_rrt_connect_finds_a_valid_path_through_the_gap(seed):
    toy, fns = rrt_toy(seed)
    out = rrt_connect(START, GOAL, fns, max_iterations=20000)
    assert out.success
    assert np.array_equal(out.nodes[0], START) and np.array_equal(out.nodes[-1], GOAL)
    assert len(out.edges) == len(out.nodes) - 1
    for (a, b), e, rev in zip(zip(out.nodes, out.nodes[1:]), out.edges, out.reversed_edges):
        assert seg_free(a, b)
        # Each edge joins exactly these two nodes, built in the direction it says.
        ea, eb = (e.b, e.a) if rev else (e.a, e.b)
        assert np.allclose(ea, a) and np.allclose(eb, b)
        assert np.linalg.norm(b - a) <= 0.05 + 1e-12
    assert any(n[1] > 0.75 for n in out.nodes)
    assert out.edges_checked == toy.validations


def test_rrt_connect_reports_failure_when_there_is_no_way():
    toy, fns = rrt_toy(0)
    def blocked(p): return free(p) and not (0.45 < p[0] < 0.55)  # the gap closed
    fns = fns.updated(valid=blocked,
                      validate=lambda e: all(blocked(e.a + t * (e.b - e.a)) for t in np.linspace(0, 1, 30)))
    out = rrt_connect(START, GOAL, fns, max_iterations=300)
    assert not out.success and out.nodes is None and out.iterations == 300
    assert out.tree_sizes[0] > 1 and out.tree_sizes[1] > 1


def test_deferred_interpolation_searches_again_when_an_edge_costs_more_than_estimated():
    from hand_arm_planning.planning.prm import AGAIN, Pending

    rm = Roadmap()
    pts = [np.array(p) for p in ([0.1, 0.1], [0.2, 0.3], [0.3, 0.1])]
    for p in pts:
        rm.add_node(p, p)
    rm.add_edge(0, 2, Pending(0.2))  # direct, estimated 0.2, really a detour of cost 1.0
    rm.add_edge(0, 1, Pending(0.23))
    rm.add_edge(1, 2, Pending(0.23))

    def interpolate(a, b):
        e = Seg(a, b)
        if {tuple(a), tuple(b)} == {tuple(pts[0]), tuple(pts[2])}:
            e.cost = 1.0
        return e

    checked = []
    lazy = LazyEdges(rm, PlannerFunctions(distance=dist, interpolate=interpolate,
                                          validate=lambda e: checked.append(e) or True))
    assert lazy.check_path([0, 2]) is AGAIN and checked == []  # nothing certified on the dearer path
    from hand_arm_planning.planning.graph import astar
    path = astar(rm.adjacency, 0, 2, lambda n: 0.0)
    assert path == [0, 1, 2]
    assert lazy.check_path(path) is AGAIN or lazy.check_path(path) is True
    assert lazy.check_path(path) is True and len(checked) == 2


@pytest.mark.parametrize("seed", range(3))
def test_lazy_prm_with_deferred_interpolation_and_cycles(seed):
    toy = Toy(seed)
    calls = []

    def interpolate(a, b):
        calls.append(1)
        return Seg(a, b)

    out = build_lazy_prm(START, GOAL, toy.lazy_fns(interpolate=interpolate), toy.rng,
                         PrmOptions(k_neighbors=8, skip_same_component=False, defer_interpolation=True))
    assert out.success
    nodes = [out.roadmap.nodes[i] for i in out.path]
    for a, b in zip(nodes, nodes[1:]):
        assert seg_free(a, b)
    from hand_arm_planning.planning.prm import Pending

    # Only edges some candidate path needed were interpolated: others stay estimates.
    assert len(calls) == out.edges_created
    assert any(isinstance(e, Pending) for e in out.roadmap.edges.values())
    for a, b in zip(out.path, out.path[1:]):
        assert not isinstance(out.roadmap.edge(a, b), Pending)


@pytest.mark.parametrize("defer", [False, True])
def test_labels_keep_incompatible_endpoints_apart_also_when_deferred(defer):
    """Nodes of two labels (left half 0, right half 1; the start unlabelled) that cannot be
    joined across labels: with the start and goal tried as extra neighbours of every node
    (endpoint_probability=1), no edge may join the goal to a node of the other label. A
    deferred edge there once joined the components with a cost of inf, so A* never found the
    path the components promised and the planner sampled until its time ran out."""
    toy = Toy(3)
    start, goal = np.array([0.2, 0.5]), np.array([0.8, 0.5])

    def label(p):
        return None if p is start else int(p[0] > 0.5)

    def sample():
        p = toy.rng.uniform(0, 1, 2)
        return [p] if abs(p[0] - 0.5) > 0.02 else []

    def interpolate(a, b):  # across labels the local planner fails (an IK branch change)
        if {id(a), id(b)} == {id(start), id(goal)}:
            return None  # no direct edge: the path goes through samples
        la, lb = label(a), label(b)
        return None if la is not None and lb is not None and la != lb else Seg(a, b)

    calls = [0]

    def stop():
        calls[0] += 1
        return calls[0] > 3000
    fns = PlannerFunctions(distance=dist, sample=sample, should_stop=stop, interpolate=interpolate,
                           validate=lambda e: True, label=label)
    out = build_lazy_prm(start, goal, fns,
                         toy.rng, PrmOptions(k_neighbors=5, endpoint_probability=1.0, defer_interpolation=defer))
    assert out.success
    for a, b in out.roadmap.edges:
        la, lb = label(out.roadmap.nodes[a]), label(out.roadmap.nodes[b])
        assert la is None or lb is None or la == lb
    assert all(np.isfinite(e.cost) for e in out.roadmap.edges.values())


def test_refutations_rebuild_the_components_only_when_they_split():
    """components_changed: False while a refuted edge's ends stay connected (a cycle), True
    once one is cut off; the union-find then agrees with reachability."""
    rm = Roadmap()
    for p in ([0, 0], [1, 0], [1, 1], [0, 1], [5, 5]):
        rm.add_node(np.array(p, float), np.array(p, float))
    for a, b in ((0, 1), (1, 2), (2, 3), (3, 0)):
        rm.add_edge(a, b, Seg(rm.nodes[a], rm.nodes[b]))
    lazy = LazyEdges(rm, PlannerFunctions(distance=dist, validate=lambda e: False))
    assert lazy.check_path([0, 1]) is False and (0, 1) not in rm.edges
    assert not lazy.components_changed() and rm.connected(0, 1)  # the way round: 0-3-2-1
    assert lazy.check_path([2, 3]) is False
    assert lazy.components_changed()  # {0, 3} and {1, 2} now
    rm.rebuild_components()
    assert rm.components.same(0, 3) and rm.components.same(1, 2) and not rm.components.same(0, 1)
    assert not rm.connected(0, 4) and lazy.removed == []


def test_rrt_connect_stops_extending_when_a_step_makes_no_progress():
    """A steer that lands farther from its target (on the hand-arm chart: another turn of a
    joint) is a trapped extension, not a new node: else the same near node is extended to the
    same place until the time runs out."""
    calls = [0]

    def should_stop():
        calls[0] += 1
        return calls[0] > 2000

    class Edge:
        cost = 1.0

    def distance(keys, key):
        return np.abs(np.atleast_2d(keys) - key).sum(axis=-1)

    samples = iter([np.array([5.0])] * 20)
    out = rrt_connect(np.array([0.0]), np.array([10.0]), PlannerFunctions(
        distance=distance, sample=lambda: next(samples, None), should_stop=should_stop, interpolate=lambda a, b: Edge(),
        validate=lambda e: True, steer=lambda a, t: a + np.sign(a - t), valid=lambda n: True),  # always away
        max_iterations=20)
    assert not out.success and out.tree_sizes == (1, 1) and out.edges_created == 0
    assert calls[0] < 100  # ended by max_iterations, not by the stop condition
