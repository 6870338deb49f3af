# SPDX-License-Identifier: BSD-3-Clause
"""The roadmap's compiled graph (planning/adjacency.py) against the plain Python it replaced:
A* (planning/graph.py's, over dicts), the components, reachability, the joining loop and the
neighbour choice, on random graphs with ties, removals and growth past the first buffers."""
import numpy as np
import pytest

from hand_arm_planning.planning.adjacency import Adjacency, ArrayUnionFind, nearest_candidates
from hand_arm_planning.planning.graph import UnionFind, astar
from hand_arm_planning.planning.prm import Pending, Roadmap


def _random_graph(rng, n, m):
    """(Adjacency, the same edges as {i: {j: cost}}), integer costs so that paths tie."""
    a, adj = Adjacency(), {i: {} for i in range(n)}
    for _ in range(n):
        a.add_node()
    for _ in range(m):
        i, j = (int(v) for v in rng.integers(n, size=2))
        if i == j:
            continue
        c = float(rng.integers(1, 4))
        a.set(i, j, c)
        adj[i][j] = adj[j][i] = c
    return a, adj


def _labels(adj, n):
    parent = [-1] * n
    for i in range(n):
        if parent[i] < 0:
            parent[i], stack = i, [i]
            while stack:
                for v in adj[stack.pop()]:
                    if parent[v] < 0:
                        parent[v] = i
                        stack.append(v)
    return parent


@pytest.mark.parametrize("seed", range(6))
def test_astar_components_and_reachability_match_the_dict_versions(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 300))  # past the first buffers (64 nodes, 256 entries)
    a, adj = _random_graph(rng, n, int(rng.integers(n, 6 * n)))
    for _ in range(n // 3):  # removals unlink entries anywhere in a node's list
        i = int(rng.integers(n))
        if adj[i]:
            j = list(adj[i])[int(rng.integers(len(adj[i])))]
            a.remove(i, j)
            del adj[i][j], adj[j][i]
    for i in range(n):
        assert a.neighbours(i) == adj[i]
    h_zero, h_cost = np.zeros(n), rng.uniform(0, 0.5, n)  # 0.5 < any cost: consistent enough to tie
    for _ in range(30):
        s, g = (int(v) for v in rng.integers(n, size=2))
        for h in (h_zero, h_cost):
            assert a.shortest_path(s, g, h) == astar(adj, s, g, lambda v, h=h: float(h[v]))
        want = astar(adj, s, g, lambda v: 0.0) is not None
        assert a.reachable(s, g) == want
    assert a.component_labels().tolist() == _labels(adj, n)


def test_costs_are_replaced_not_duplicated():
    a = Adjacency()
    for _ in range(3):
        a.add_node()
    assert a.set(0, 1, 5.0) and a.set(1, 2, 1.0)
    assert not a.set(1, 0, 1.0)  # the same edge, a new cost: both directions
    assert a.neighbours(0) == {1: 1.0} and a.neighbours(1) == {0: 1.0, 2: 1.0}
    assert a.shortest_path(0, 2, np.zeros(3)) == [0, 1, 2]
    a.remove(2, 1)
    assert a.shortest_path(0, 2, np.zeros(3)) is None and not a.reachable(0, 2)


def test_the_union_find_in_an_array_is_the_list_one():
    rng = np.random.default_rng(3)
    uf, ref = ArrayUnionFind(), UnionFind()
    for _ in range(200):
        uf.add()
        ref.add()
    for _ in range(150):
        i, j = (int(v) for v in rng.integers(200, size=2))
        uf.union(i, j)
        ref.union(i, j)
        k, m = (int(v) for v in rng.integers(200, size=2))
        assert uf.same(k, m) == ref.same(k, m)
    assert [uf.find(i) for i in range(200)] == [ref.find(i) for i in range(200)]  # the smallest node: the root
    labels = ArrayUnionFind([0, 0, 2, 2, 0])
    assert labels.same(1, 4) and not labels.same(1, 2) and labels.add() == 5


@pytest.mark.parametrize("skip_same_component", [True, False])
def test_the_joining_kernel_is_the_python_loop(skip_same_component):
    rng = np.random.default_rng(5)
    fast, slow = Roadmap(), Roadmap()
    for i in range(120):
        for rm in (fast, slow):
            rm.add_node(i, [float(i)])
    for _ in range(60):  # some edges and components already there
        i, j = (int(v) for v in rng.integers(120, size=2))
        if i != j:
            for rm in (fast, slow):
                rm.add_edge(i, j, Pending(1.0))
    for index in rng.permutation(120)[:40].tolist():
        cands = rng.choice(120, size=12, replace=False)
        d = rng.uniform(0.1, 2.0, 120)
        fast.join_pending(index, cands, d, skip_same_component)
        for j in cands.tolist():  # the loop connect_node_lazy ran before
            if j == index or (skip_same_component and slow.components.same(index, j)):
                continue
            if (min(j, index), max(j, index)) in slow.edges:
                continue
            slow.add_edge(j, index, Pending(d[j]))
    assert {e: v.cost for e, v in fast.edges.items()} == {e: v.cost for e, v in slow.edges.items()}
    assert fast.adjacency == slow.adjacency
    assert all(fast.components.same(0, i) == slow.components.same(0, i) for i in range(120))
    fast.rebuild_components()
    assert [fast.components.find(i) for i in range(120)] == _labels(slow.adjacency, 120)


def test_nearest_candidates_are_a_stable_argsorts_first_k():
    rng = np.random.default_rng(7)
    for _ in range(300):
        n = int(rng.integers(1, 80))
        d = rng.integers(0, 6, n).astype(float)  # many ties
        d[rng.random(n) < 0.2] = np.inf
        k = int(rng.integers(0, 12))
        extra = rng.integers(n, size=int(rng.integers(0, 4)))
        order = np.argsort(d, kind="stable")[:k]
        want = order[np.isfinite(d[order])].tolist() + [int(e) for e in extra if np.isfinite(d[e])]
        want = list(dict.fromkeys(want))
        out = np.empty(k + len(extra), np.int64)
        got = nearest_candidates(d, k, extra.astype(np.int64), out)
        assert out[:got].tolist() == want


def test_a_roadmap_search_is_the_dict_astar_with_the_heuristic_table():
    rng = np.random.default_rng(11)
    rm = Roadmap()
    keys = rng.uniform(0, 1, (90, 3))
    for i, k in enumerate(keys):
        rm.add_node(i, k)
    for _ in range(400):
        i, j = (int(v) for v in rng.integers(90, size=2))
        if i != j:
            rm.add_edge(i, j, Pending(float(np.linalg.norm(keys[i] - keys[j]))))

    def dist(ks, k):
        return np.sqrt(((ks - k) ** 2).sum(axis=-1))
    for goal in (3, 40, 3):  # the table kept, rebuilt for another goal, and back
        for start in range(0, 90, 7):
            assert rm.shortest_path(start, goal, dist) == astar(rm.adjacency, start, goal, rm.heuristic_to(goal, dist))
    rm.add_node(90, [0.5, 0.5, 0.5])  # a node after the table: its value computed then
    rm.add_edge(90, 3, Pending(0.1))
    assert rm.shortest_path(90, 3, dist) == [90, 3]
