# SPDX-License-Identifier: BSD-3-Clause
"""RRT-Connect (Kuffner and LaValle, 2000) over injected callables.

Nothing here knows about hands or arms. The caller provides the local-planner protocol
(`planning.functions.PlannerFunctions`), of which RRT-Connect reads:
- `sample()`: a random target node (or None when none could be drawn); it need not be valid,
  only steered towards;
- `key(node)`: a 1-D numpy vector for nearest-neighbour search, `distance(keys, key)`;
- `steer(a, target)`: a node at most one step from a towards target (target itself when it is
  within a step), or None when the motion cannot be interpolated (e.g. an IK branch change);
- `valid(node)`: the node's own validity (limits, collisions);
- `interpolate(a, b)`: the edge object (with `.cost`) from a to b, no collision check, or None;
- `validate(edge)`: the edge's collision check;
- `should_stop()`: True when the time budget is spent.

Two trees grow from the start and the goal; each iteration extends one towards a sample and
then the other greedily towards the new node (CONNECT), and they swap roles. The path is
returned as a list of nodes with the edges between them.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.planning.functions import PlannerFunctions
TRAPPED, ADVANCED, REACHED = 0, 1, 2


@dataclass
class Tree:
    nodes: list = field(default_factory=list)
    keys: list = field(default_factory=list)
    parent: list = field(default_factory=list)  # index of the parent node (-1 for the root)
    edge: list = field(default_factory=list)  # the edge from the parent (None for the root)
    _stack: np.ndarray | None = None

    def add(self, node, key, parent: int, edge) -> int:
        self.nodes.append(node)
        self.keys.append(np.asarray(key, float))
        self.parent.append(parent)
        self.edge.append(edge)
        self._stack = None
        return len(self.nodes) - 1

    def nearest(self, key, distance) -> int:
        if self._stack is None:
            self._stack = np.stack(self.keys)
        return int(np.argmin(distance(self._stack, key)))

    def branch(self, i: int) -> list[int]:
        """Indices from the root to node i."""
        out = [i]
        while self.parent[out[-1]] >= 0:
            out.append(self.parent[out[-1]])
        return out[::-1]


@dataclass
class RrtOutcome:
    success: bool
    nodes: list | None  # the path's nodes, start first
    edges: list | None  # the edges between consecutive path nodes (each from the tree)
    reversed_edges: list | None  # per edge: True when it was built from the later node to the earlier
    iterations: int
    tree_sizes: tuple
    edges_created: int
    edges_checked: int


def rrt_connect(start, goal, fns: PlannerFunctions, max_iterations: int | None = None) -> RrtOutcome:
    """Grow a tree from each end until they meet; see the module docstring."""
    key, distance, sample, steer, valid = fns.key, fns.distance, fns.sample, fns.steer, fns.valid
    interpolate, validate, should_stop = fns.interpolate, fns.validate, fns.should_stop
    ta, tb = Tree(), Tree()
    ta.add(start, key(start), -1, None)
    tb.add(goal, key(goal), -1, None)
    counts = {"created": 0, "checked": 0}

    def extend(tree: Tree, target, target_key):
        near = tree.nearest(target_key, distance)
        new = steer(tree.nodes[near], target)
        if new is None or not valid(new):
            return TRAPPED, None
        target_key = np.asarray(target_key, float)
        before = float(distance(np.asarray(tree.keys[near], float)[None], target_key)[0])
        after = float(distance(np.asarray(key(new), float)[None], target_key)[0])
        if after > 1e-12 and after >= before * (1 - 1e-9):
            # No progress (a steer on the chart can land farther in the metric, e.g. another
            # turn of a joint): the same near node would be extended to the same node forever.
            return TRAPPED, None
        counts["created"] += 1
        edge = interpolate(tree.nodes[near], new)
        if edge is None:
            return TRAPPED, None
        counts["checked"] += 1
        if not validate(edge):
            return TRAPPED, None
        new_key = np.asarray(key(new), float)
        i = tree.add(new, new_key, near, edge)
        reached = float(distance(new_key[None], np.asarray(target_key, float))[0]) <= 1e-12
        return (REACHED if reached else ADVANCED), i

    iterations = 0
    a_is_start = True
    while not should_stop():
        if max_iterations is not None and iterations >= max_iterations:
            break
        iterations += 1
        target = sample()
        if target is None:
            continue
        status, i = extend(ta, target, key(target))
        if status != TRAPPED:
            new_key = ta.keys[i]
            # CONNECT: extend the other tree towards the new node until it is reached or stuck.
            while True:
                if should_stop():
                    break
                s2, j = extend(tb, ta.nodes[i], new_key)
                if s2 == REACHED:
                    return _result(ta, i, tb, j, a_is_start, iterations, counts)
                if s2 == TRAPPED:
                    break
        ta, tb = tb, ta
        a_is_start = not a_is_start
    sizes = (len(ta.nodes), len(tb.nodes)) if a_is_start else (len(tb.nodes), len(ta.nodes))
    return RrtOutcome(False, None, None, None, iterations, sizes, counts["created"], counts["checked"])


def _result(ta: Tree, i: int, tb: Tree, j: int, a_is_start: bool, iterations, counts) -> RrtOutcome:
    """Join the branch root(ta) -> i with the branch j -> root(tb); node j of tb equals node i of ta."""
    if not a_is_start:
        ta, i, tb, j = tb, j, ta, i
    first = ta.branch(i)  # start ... meeting node
    second = tb.branch(j)  # goal ... meeting node
    nodes = [ta.nodes[k] for k in first] + [tb.nodes[k] for k in reversed(second[:-1])]
    edges, rev = [], []
    for k in first[1:]:
        edges.append(ta.edge[k])  # built parent -> child, i.e. in the path's direction
        rev.append(False)
    # The meeting node's own tb edge joins it to its tb parent (the next path node).
    for k in reversed(second[1:]):
        edges.append(tb.edge[k])  # built from the tb parent (later on the path) to the child
        rev.append(True)
    return RrtOutcome(True, nodes, edges, rev, iterations, (len(ta.nodes), len(tb.nodes)),
                      counts["created"], counts["checked"])
