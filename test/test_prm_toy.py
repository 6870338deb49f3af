# SPDX-License-Identifier: BSD-3-Clause
"""The generic PRM, A* and smoothing on a 2-D toy: no hands involved."""
import numpy as np
import pytest

from hand_arm_planning.planning.graph import UnionFind, astar
from hand_arm_planning.planning.functions import PlannerFunctions
from hand_arm_planning.planning.prm import PrmOptions, build_prm, smooth_path


class Seg:
    def __init__(self, cost):
        self.cost = cost


def toy_problem(seed):
    """Unit square with a wall at x = 0.5 that has a gap at y in [0.8, 0.9]."""
    rng = np.random.default_rng(seed)

    def free(p):
        return not (0.45 < p[0] < 0.55 and not (0.8 < p[1] < 0.9))

    def connect(a, b):
        n = int(np.ceil(np.linalg.norm(b - a) / 0.005)) + 1
        pts = a + np.linspace(0, 1, n)[:, None] * (b - a)
        return Seg(float(np.linalg.norm(b - a))) if all(free(p) for p in pts) else None

    def sample():
        p = rng.uniform(0, 1, 2)
        return [p] if free(p) else []

    def dist(keys, k): return np.linalg.norm(keys - k, axis=1)
    return rng, free, connect, sample, dist


def test_prm_finds_a_path_through_the_gap_and_smoothing_shortens_it():
    rng, free, connect, sample, dist = toy_problem(0)
    start, goal = np.array([0.1, 0.1]), np.array([0.9, 0.1])
    out = build_prm(start, goal, PlannerFunctions(distance=dist, sample=sample, connect=connect), rng,
                    PrmOptions(k_neighbors=8))
    assert out.success
    nodes = [out.roadmap.nodes[i] for i in out.path]
    assert np.array_equal(nodes[0], start) and np.array_equal(nodes[-1], goal)
    for a, b in zip(out.path, out.path[1:]):
        assert connect(out.roadmap.nodes[a], out.roadmap.nodes[b]) is not None
    # The path must pass through the gap.
    assert any(n[1] > 0.75 for n in nodes)
    def length(p): return sum(out.roadmap.edge(a, b).cost for a, b in zip(p, p[1:]))
    smoothed, added = smooth_path(out.roadmap, out.path, PlannerFunctions(distance=dist, connect=connect))
    assert smoothed[0] == out.path[0] and smoothed[-1] == out.path[-1]
    assert length(smoothed) <= length(out.path) + 1e-12
    for a, b in zip(smoothed, smoothed[1:]):  # every edge of the smoothed path is valid
        assert connect(out.roadmap.nodes[a], out.roadmap.nodes[b]) is not None


def test_smoothing_takes_shortcuts():
    """Over a few seeds the PRM's path has detours that smoothing removes."""
    shorter = 0
    for seed in range(5):
        rng, free, connect, sample, dist = toy_problem(seed)
        fns = PlannerFunctions(distance=dist, sample=sample, connect=connect)
        out = build_prm(np.array([0.1, 0.1]), np.array([0.9, 0.1]), fns, rng, PrmOptions(k_neighbors=8))

        def length(p): return sum(out.roadmap.edge(a, b).cost for a, b in zip(p, p[1:]))
        smoothed, added = smooth_path(out.roadmap, out.path, PlannerFunctions(distance=dist, connect=connect))
        assert smoothed[1] == out.path[1]  # the start's edge is kept (the paper's exception)
        if added and length(smoothed) < length(out.path) - 1e-9:
            shorter += 1
            assert len(smoothed) < len(out.path)
    assert shorter >= 1


def test_prm_stops_when_told():
    rng, free, connect, sample, dist = toy_problem(1)
    calls = []
    out = build_prm(np.array([0.1, 0.1]), np.array([0.9, 0.1]),
                    PlannerFunctions(distance=dist, sample=lambda: [], connect=connect,
                                     should_stop=lambda: calls.append(1) or len(calls) > 5), rng)
    assert not out.success and out.path is None and len(calls) == 6


def test_union_find_and_astar():
    uf = UnionFind()
    for _ in range(4):
        uf.add()
    uf.union(0, 1)
    uf.union(2, 3)
    assert uf.same(0, 1) and not uf.same(1, 2)
    uf.union(1, 3)
    assert uf.same(0, 2)
    adj = {0: {1: 1.0, 2: 5.0}, 1: {0: 1.0, 2: 1.0}, 2: {0: 5.0, 1: 1.0, 3: 1.0}, 3: {2: 1.0}, 4: {}}
    assert astar(adj, 0, 3, lambda n: 0.0) == [0, 1, 2, 3]
    assert astar(adj, 0, 4, lambda n: 0.0) is None


def test_roadmap_key_matrix_labels_and_heuristic_follow_the_nodes():
    from hand_arm_planning.planning.prm import Roadmap, _neighbour_distances

    def dist(keys, k): return np.linalg.norm(keys - k, axis=1)
    rm = Roadmap()
    rng = np.random.default_rng(0)
    keys = rng.uniform(0, 1, (150, 2))  # past the first buffer (64 rows): it grows
    labels = [None if i % 7 == 0 else i % 3 for i in range(150)]
    calls = []

    def label(node):
        calls.append(node)
        return labels[node]
    for i, k in enumerate(keys[:100]):
        rm.add_node(i, k)
    assert np.array_equal(rm.key_matrix(), keys[:100])
    d = _neighbour_distances(rm, 5, dist, label)
    for i, k in enumerate(keys[100:], 100):
        rm.add_node(i, k)
    assert np.array_equal(rm.key_matrix(), keys)
    d = _neighbour_distances(rm, 5, dist, label)
    assert len(calls) == 150  # each node's label once
    want = dist(keys, keys[5])
    want[5] = np.inf
    want[[j for j in range(150) if labels[j] is not None and labels[j] != labels[5]]] = np.inf
    assert np.array_equal(d, want)
    # A node labelled None is compatible with every node.
    d0 = _neighbour_distances(rm, 7, dist, label)
    assert np.isfinite(np.delete(d0, 7)).all()
    h = rm.heuristic_to(3, dist)
    rm.add_node(150, [2.0, 2.0])
    assert h(10) == pytest.approx(float(np.linalg.norm(keys[10] - keys[3])))
    assert h(150) == pytest.approx(float(np.linalg.norm(np.array([2.0, 2.0]) - keys[3])))


def test_rebuild_components_matches_unions_of_the_edges():
    from hand_arm_planning.planning.prm import Roadmap

    rng = np.random.default_rng(1)
    for _ in range(20):
        rm = Roadmap()
        n = int(rng.integers(1, 60))
        for i in range(n):
            rm.add_node(i, [float(i)])
        for _ in range(int(rng.integers(0, 2 * n))):
            a, b = (int(x) for x in rng.integers(0, n, 2))
            if a != b:
                rm.add_edge(a, b, type("E", (), {"cost": 1.0})())
        ref = UnionFind()
        for _ in range(n):
            ref.add()
        for a, b in rm.edges:
            ref.union(a, b)
        rm.rebuild_components()
        for a in range(n):
            for b in range(n):
                assert rm.components.same(a, b) == ref.same(a, b) == rm.connected(a, b)
        i = rm.add_node(n, [float(n)])  # the rebuilt union-find grows as before
        assert i == n and not rm.components.same(0, n) if n else True


def test_lazy_probe_refutes_before_interpolating():
    """A probe that refutes a Pending edge removes it without interpolating it; a probe that
    passes leaves the edge to interpolation and validation as before."""
    from hand_arm_planning.planning.prm import LazyEdges, Pending, Roadmap

    rm = Roadmap()
    pts = [np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([2.0, 0.0])]
    for p in pts:
        rm.add_node(p, p)
    rm.add_edge(0, 1, Pending(1.0))
    rm.add_edge(1, 2, Pending(1.0))
    interpolated, probed = [], []

    class E:
        def __init__(self, a, b):
            self.cost, self.a, self.b = float(np.linalg.norm(a - b)), a, b

    def interpolate(a, b):
        interpolated.append((a[0], b[0]))
        return E(a, b)

    def probe(pairs):
        probed.extend((a[0], b[0]) for a, b in pairs)
        return [not (min(a[0], b[0]) == 1.0) for a, b in pairs]  # the edge 1-2 "crosses an obstacle"

    lazy = LazyEdges(rm, PlannerFunctions(interpolate=interpolate, validate=lambda e: True, probe_many=probe))
    assert lazy.check_path([0, 1, 2]) is False
    assert (1, 2) not in rm.edges and (0, 1) in rm.edges
    assert interpolated == [] and sorted(probed) == [(0.0, 1.0), (1.0, 2.0)]
    assert lazy.refuted == 1 and lazy.probe_refuted == 1
    # Probed once: the surviving edge is interpolated and certified without a second probe.
    rm.add_edge(1, 2, Pending(1.0))
    lazy.probe_many = lambda pairs: [True] * len(pairs)
    assert lazy.check_path([0, 1, 2]) is True
    assert sorted(interpolated) == [(0.0, 1.0), (1.0, 2.0)]
    assert lazy.certified == {(0, 1), (1, 2)}


def test_the_planners_know_nothing_about_hands():
    """planning/ is written against the local-planner protocol (planning/functions.py) only:
    no module of it imports the robot, the hand or the method."""
    import ast
    from pathlib import Path

    import hand_arm_planning.planning as planning

    imported = {}
    for f in sorted(Path(planning.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                imported.setdefault(f.name, []).append(node.module)
            elif isinstance(node, ast.Import):
                imported.setdefault(f.name, []).extend(a.name for a in node.names)
    assert "prm.py" in imported and "rrt_connect.py" in imported
    own = {m for mods in imported.values() for m in mods if m.startswith("hand_arm_planning")}
    assert own and all(m.startswith("hand_arm_planning.planning.") for m in own), own
