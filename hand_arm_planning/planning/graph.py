# SPDX-License-Identifier: BSD-3-Clause
"""Union-find and A* over an adjacency-dict graph."""
from __future__ import annotations

import heapq
from typing import Callable


class UnionFind:
    """Connected components of the roadmap (the paper's SAMECOMP / UPDATE)."""

    def __init__(self):
        self.parent: list[int] = []

    def add(self) -> int:
        self.parent.append(len(self.parent))
        return len(self.parent) - 1

    def find(self, i: int) -> int:
        root = i
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[i] != root:  # path compression
            self.parent[i], i = root, self.parent[i]
        return root

    def union(self, a: int, b: int) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[max(ra, rb)] = min(ra, rb)

    def same(self, a: int, b: int) -> bool:
        return self.find(a) == self.find(b)


def astar(adjacency: dict[int, dict[int, float]], start: int, goal: int,
          heuristic: Callable[[int], float]) -> list[int] | None:
    """Shortest path by A*; adjacency[u][v] is the edge cost. None if unreachable."""
    best = {start: 0.0}
    parent = {start: None}
    heap = [(heuristic(start), 0.0, start)]
    closed = set()
    push, pop, known, inf, empty = heapq.heappush, heapq.heappop, best.get, float("inf"), {}
    while heap:
        _, g, u = pop(heap)
        if u in closed:
            continue
        if u == goal:
            path = [u]
            while parent[path[-1]] is not None:
                path.append(parent[path[-1]])
            return path[::-1]
        closed.add(u)
        for v, cost in adjacency.get(u, empty).items():
            ng = g + cost
            if ng < known(v, inf):
                best[v] = ng
                parent[v] = u
                push(heap, (ng + heuristic(v), ng, v))
    return None
