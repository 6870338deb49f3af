"""A PRM over injected callables (the paper's Algorithms 3 and 4, plus A* and smoothing).

Nothing here knows about hands or arms. The caller provides:
- `sample()`: a list of new valid nodes (any objects; one palm sample with its cloud of
  finger samples, in the paper);
- `key(node)`: a 1-D numpy vector used for nearest-neighbour search;
- `distance(keys, key)`: distances from many keys (M, d) to one key (d,);
- `connect(a, b)`: the local planner: an edge object with a `.cost`, or None;
- `should_stop()`: True when the time budget is spent or the run is cancelled (e.g. a
  planning.stop.StopCondition); asked before each iteration, between the nodes of one
  sample and between the neighbours tried for one node.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from hand_arm_planning.planning.graph import UnionFind, astar


@dataclass
class Roadmap:
    nodes: list = field(default_factory=list)
    keys: list = field(default_factory=list)
    edges: dict = field(default_factory=dict)  # (i, j) with i < j -> edge
    adjacency: dict = field(default_factory=dict)  # i -> {j: cost}
    components: UnionFind = field(default_factory=UnionFind)

    def add_node(self, node, key) -> int:
        self.nodes.append(node)
        self.keys.append(np.asarray(key, float))
        self.adjacency[len(self.nodes) - 1] = {}
        return self.components.add()

    def add_edge(self, i: int, j: int, edge) -> None:
        a, b = (i, j) if i < j else (j, i)
        self.edges[(a, b)] = edge
        self.adjacency[i][j] = edge.cost
        self.adjacency[j][i] = edge.cost
        self.components.union(i, j)

    def edge(self, i: int, j: int):
        return self.edges[(i, j) if i < j else (j, i)]


@dataclass
class PrmOutcome:
    success: bool
    roadmap: Roadmap
    path: list[int] | None  # node indices, start first
    iterations: int


def connect_node(roadmap: Roadmap, index: int, k: int, distance: Callable, connect: Callable,
                 extra: tuple[int, ...] = (), should_stop: Callable[[], bool] | None = None) -> None:
    """ConnectSample (Algorithm 3): try the K nearest nodes in other components."""
    if len(roadmap.nodes) < 2:
        return
    keys = np.stack(roadmap.keys)
    d = distance(keys, roadmap.keys[index])
    d[index] = np.inf
    order = np.argsort(d, kind="stable")[:k]
    candidates = list(dict.fromkeys([int(i) for i in order if np.isfinite(d[i])] + list(extra)))
    for j in candidates:
        if j == index or roadmap.components.same(index, j):
            continue
        if should_stop is not None and should_stop():
            return
        edge = connect(roadmap.nodes[j], roadmap.nodes[index])
        if edge is not None:
            roadmap.add_edge(j, index, edge)


def build_prm(start, goal, *, key, sample, distance, connect, should_stop, k_neighbors=10,
              endpoint_probability=0.1, rng: np.random.Generator) -> PrmOutcome:
    """Algorithm 4: grow the roadmap until start and goal share a component."""
    rm = Roadmap()
    s = rm.add_node(start, key(start))
    g = rm.add_node(goal, key(goal))
    connect_node(rm, g, k_neighbors, distance, connect, should_stop=should_stop)
    iterations = 0
    while not rm.components.same(s, g):
        if should_stop():
            return PrmOutcome(False, rm, None, iterations)
        iterations += 1
        for node in sample():
            i = rm.add_node(node, key(node))
            # With a small probability the start and goal are tried as neighbours too.
            extra = tuple(e for e in (s, g) if rng.random() < endpoint_probability)
            connect_node(rm, i, k_neighbors, distance, connect, extra, should_stop)
            if rm.components.same(s, g) or should_stop():
                break
    path = astar(rm.adjacency, s, g, lambda n: float(distance(rm.keys[n][None], rm.keys[g])[0]))
    return PrmOutcome(path is not None, rm, path, iterations)


def smooth_path(roadmap: Roadmap, path: list[int], distance: Callable, connect: Callable,
                should_stop: Callable[[], bool] = lambda: False) -> tuple[list[int], int]:
    """The paper's smoothing: connect every pair of path nodes except the start, then A*
    again on the path's nodes with their edges, the new edges and the start's edge."""
    if len(path) <= 3:
        return path, 0
    adjacency = {n: {} for n in path}
    for a, b in zip(path, path[1:]):
        adjacency[a][b] = adjacency[b][a] = roadmap.edge(a, b).cost
    added = 0
    rest = path[1:]
    for i in range(len(rest)):
        for j in range(len(rest) - 1, i + 1, -1):  # far pairs first: they shorten most
            if should_stop():
                break
            a, b = rest[i], rest[j]
            if b in adjacency[a]:
                continue
            edge = connect(roadmap.nodes[a], roadmap.nodes[b])
            if edge is not None:
                roadmap.add_edge(a, b, edge)
                adjacency[a][b] = adjacency[b][a] = edge.cost
                added += 1
    goal = path[-1]
    new = astar(adjacency, path[0], goal,
                lambda n: float(distance(roadmap.keys[n][None], roadmap.keys[goal])[0]))
    return (new if new is not None else path), added
