# SPDX-License-Identifier: BSD-3-Clause
"""The roadmap's graph as arrays, searched by compiled kernels: A*, components, reachability,
the choice of a new node's neighbours and its joining to them (planning/prm.py's Roadmap keeps
one).

A lazy build runs tens of searches a plan, each after a few edges were refuted, and joins every
new node to its K nearest; in Python over dicts those were a tenth to a fifth of a plan. Here
each undirected edge is two entries, u -> v and v -> u, in per-node singly linked lists over
flat arrays: `head[u]` is u's newest entry, `nxt` the next one, `to` and `cost` the entry's
node and cost. A removed edge's entries are unlinked. The union-find of the components keeps
its parents in an array too (`ArrayUnionFind`), so that the joining kernel can test and merge
components.

The results are those of the dict versions (planning/graph.py's `astar`, the Roadmap's former
loops): A* pops its heap in the total order of (f, g, node), so neither the order of a node's
neighbours nor the heap's layout changes the path; the components and reachability do not
depend on the order either. Nothing here knows about hands.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from hand_arm_planning.planning.graph import UnionFind

# The options of the package's other kernels (robot/kernels/jit.py: compiled code cached on disk,
# no GIL, numpy's division semantics), written here: planning/ imports nothing of the robot.
JIT_OPTIONS = dict(cache=True, nogil=True, error_model="numpy")

__all__ = ["Adjacency", "ArrayUnionFind", "nearest_candidates", "warm_up"]


# ------------------------------------------------------------------------------ union-find
@njit(inline="always", **JIT_OPTIONS)
def _find(parent, i):
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@njit(inline="always", **JIT_OPTIONS)
def _union(parent, a, b):
    ra = _find(parent, a)
    rb = _find(parent, b)
    if ra != rb:
        if ra < rb:
            parent[rb] = ra
        else:
            parent[ra] = rb


class ArrayUnionFind(UnionFind):
    """planning/graph.py's UnionFind (its find, union and same) with the parents in a numpy
    array grown by doubling (`parent`: room beyond the `n` nodes), which the joining kernel
    updates in place."""

    def __init__(self, parent=None):
        parent = np.zeros(0, np.int64) if parent is None else np.asarray(parent, np.int64)
        self.n = len(parent)
        self.parent = np.empty(max(64, 2 * self.n), np.int64)
        self.parent[:self.n] = parent

    def add(self) -> int:
        if self.n == len(self.parent):
            grown = np.empty(2 * self.n, np.int64)
            grown[:self.n] = self.parent[:self.n]
            self.parent = grown
        self.parent[self.n] = self.n
        self.n += 1
        return self.n - 1


# ------------------------------------------------------------------------------ kernels
@njit(**JIT_OPTIONS)
def _link(head, nxt, to, cost, count, u, v, c):
    k = count[0]
    to[k], cost[k], nxt[k] = v, c, head[u]
    head[u] = k
    count[0] = k + 1


@njit(**JIT_OPTIONS)
def _entry(head, nxt, to, u, v):
    """u's entry for v, or -1."""
    k = head[u]
    while k >= 0:
        if to[k] == v:
            return k
        k = nxt[k]
    return -1


@njit(**JIT_OPTIONS)
def _unlink(head, nxt, to, u, v):
    prev, k = -1, head[u]
    while k >= 0:
        if to[k] == v:
            if prev < 0:
                head[u] = nxt[k]
            else:
                nxt[prev] = nxt[k]
            return
        prev, k = k, nxt[k]


@njit(**JIT_OPTIONS)
def set_edge(head, nxt, to, cost, count, i, j, c):
    """The edge i - j with cost c: its entries' cost replaced, or two entries added (room for
    them is the caller's). Returns True when it was new."""
    k = _entry(head, nxt, to, i, j)
    if k >= 0:
        cost[k] = c
        cost[_entry(head, nxt, to, j, i)] = c
        return False
    _link(head, nxt, to, cost, count, i, j, c)
    _link(head, nxt, to, cost, count, j, i, c)
    return True


@njit(**JIT_OPTIONS)
def set_edges(head, nxt, to, cost, count, parent, ii, jj, cc):
    """set_edge of each (ii[k], jj[k], cc[k]) in order, the new ones' ends merged in `parent`."""
    for k in range(len(ii)):
        if set_edge(head, nxt, to, cost, count, ii[k], jj[k], cc[k]):
            _union(parent, ii[k], jj[k])


@njit(**JIT_OPTIONS)
def remove_edge(head, nxt, to, i, j):
    _unlink(head, nxt, to, i, j)
    _unlink(head, nxt, to, j, i)


@njit(**JIT_OPTIONS)
def join(head, nxt, to, cost, count, parent, index, candidates, dists, skip_same_component, added):
    """The lazy joining loop of a new node `index` (prm.connect_node_lazy, deferred): each
    candidate j in order, unless it is index itself, in index's component (with
    skip_same_component) or joined to it already, gets the edge of cost dists[j] and their
    components merge. Writes the candidates joined to `added`; returns how many."""
    n = 0
    for k in range(len(candidates)):
        j = candidates[k]
        if j == index:
            continue
        if skip_same_component and _find(parent, index) == _find(parent, j):
            continue
        if _entry(head, nxt, to, index, j) >= 0:
            continue
        _link(head, nxt, to, cost, count, j, index, dists[j])
        _link(head, nxt, to, cost, count, index, j, dists[j])
        _union(parent, j, index)
        added[n] = j
        n += 1
    return n


@njit(**JIT_OPTIONS)
def reachable(head, nxt, to, n, a, b):
    """Whether b is reachable from a (breadth-first, stops at b)."""
    if a == b:
        return True
    seen = np.zeros(n, np.bool_)
    queue = np.empty(n, np.int64)
    seen[a] = True
    queue[0] = a
    lo, hi = 0, 1
    while lo < hi:
        u = queue[lo]
        lo += 1
        k = head[u]
        while k >= 0:
            v = to[k]
            if v == b:
                return True
            if not seen[v]:
                seen[v] = True
                queue[hi] = v
                hi += 1
            k = nxt[k]
    return False


@njit(**JIT_OPTIONS)
def component_labels(head, nxt, to, n, out):
    """out[i] <- the smallest node of i's component (a depth-first labelling)."""
    out[:n] = -1
    stack = np.empty(n, np.int64)
    for i in range(n):
        if out[i] >= 0:
            continue
        out[i] = i
        stack[0] = i
        top = 1
        while top > 0:
            top -= 1
            k = head[stack[top]]
            while k >= 0:
                v = to[k]
                if out[v] < 0:
                    out[v] = i
                    stack[top] = v
                    top += 1
                k = nxt[k]


@njit(inline="always", **JIT_OPTIONS)
def _before(f1, g1, n1, f2, g2, n2):
    if f1 != f2:
        return f1 < f2
    if g1 != g2:
        return g1 < g2
    return n1 < n2


@njit(**JIT_OPTIONS)
def astar(head, nxt, to, cost, h, n, start, goal):
    """The shortest path start -> goal by A* (heuristic h[node]) as node indices, start first;
    empty when goal is unreachable. The heap pops (f, g, node) smallest first, as heapq does
    with those tuples, and a node is expanded once (planning/graph.py's astar)."""
    best = np.full(n, np.inf)
    parent = np.full(n, -1, np.int64)
    closed = np.zeros(n, np.bool_)
    cap = 64
    hf, hg, hn = np.empty(cap), np.empty(cap), np.empty(cap, np.int64)
    best[start] = 0.0
    hf[0], hg[0], hn[0] = h[start], 0.0, start
    size = 1
    while size > 0:
        g, u = hg[0], hn[0]
        size -= 1
        if size > 0:  # the last entry sifted down from the root
            lf, lg, ln = hf[size], hg[size], hn[size]
            i = 0
            while True:
                c = 2 * i + 1
                if c >= size:
                    break
                if c + 1 < size and _before(hf[c + 1], hg[c + 1], hn[c + 1], hf[c], hg[c], hn[c]):
                    c += 1
                if not _before(hf[c], hg[c], hn[c], lf, lg, ln):
                    break
                hf[i], hg[i], hn[i] = hf[c], hg[c], hn[c]
                i = c
            hf[i], hg[i], hn[i] = lf, lg, ln
        if closed[u]:
            continue
        if u == goal:
            m, p = 0, u
            while p >= 0:
                m += 1
                p = parent[p]
            path = np.empty(m, np.int64)
            p = u
            for k in range(m - 1, -1, -1):
                path[k] = p
                p = parent[p]
            return path
        closed[u] = True
        k = head[u]
        while k >= 0:
            v = to[k]
            ng = g + cost[k]
            if ng < best[v]:
                best[v] = ng
                parent[v] = u
                if size == cap:
                    cap *= 2
                    f2, g2, n2 = np.empty(cap), np.empty(cap), np.empty(cap, np.int64)
                    f2[:size], g2[:size], n2[:size] = hf[:size], hg[:size], hn[:size]
                    hf, hg, hn = f2, g2, n2
                nf = ng + h[v]
                i = size
                size += 1
                while i > 0:  # sifted up
                    p = (i - 1) // 2
                    if not _before(nf, ng, v, hf[p], hg[p], hn[p]):
                        break
                    hf[i], hg[i], hn[i] = hf[p], hg[p], hn[p]
                    i = p
                hf[i], hg[i], hn[i] = nf, ng, v
            k = nxt[k]
    return np.empty(0, np.int64)


@njit(**JIT_OPTIONS)
def nearest_candidates(d, k, extra, out):
    """A new node's neighbours to try (prm._neighbour_candidates): the k smallest finite
    distances d in the order of a stable argsort (equal distances: the lower index first),
    then the nodes of `extra` with a finite distance, each node once. Writes them to `out`
    (room for k + len(extra)); returns how many."""
    m = 0
    if k > 0:
        for j in range(len(d)):
            v = d[j]
            if not v < np.inf:  # inf (an incompatible node, the node itself) or nan
                continue
            if m == k:
                if not v < d[out[k - 1]]:  # a tie keeps the lower index
                    continue
                i = k - 1
            else:
                i = m
                m += 1
            while i > 0 and d[out[i - 1]] > v:
                out[i] = out[i - 1]
                i -= 1
            out[i] = j
    for e in extra:
        if not d[e] < np.inf:
            continue
        known = False
        for i in range(m):
            if out[i] == e:
                known = True
                break
        if not known:
            out[m] = e
            m += 1
    return m


# ------------------------------------------------------------------------------ the graph
class Adjacency:
    """The edges of a roadmap of `n` nodes as per-node linked lists (module docstring); the
    Roadmap keeps it beside its dict of edge objects and its ArrayUnionFind."""

    def __init__(self):
        self.n = 0
        self.head = np.full(64, -1, np.int64)
        self.nxt = np.empty(256, np.int64)
        self.to = np.empty(256, np.int64)
        self.cost = np.empty(256)
        self.count = np.zeros(1, np.int64)  # entries used (kernels append at count[0])

    def add_node(self) -> None:
        if self.n == len(self.head):
            grown = np.full(2 * self.n, -1, np.int64)
            grown[:self.n] = self.head
            self.head = grown
        self.n += 1

    def room(self, entries: int) -> None:
        """Room for `entries` more entries (two an edge)."""
        need = int(self.count[0]) + entries
        if need > len(self.to):
            size = max(2 * len(self.to), need)
            for name in ("nxt", "to", "cost"):
                old = getattr(self, name)
                grown = np.empty(size, old.dtype)
                grown[:len(old)] = old
                setattr(self, name, grown)

    def set(self, i: int, j: int, c: float) -> bool:
        """Edge i - j of cost c (replaced, or added): True when it is new."""
        self.room(2)
        return set_edge(self.head, self.nxt, self.to, self.cost, self.count, i, j, float(c))

    def set_many(self, ii, jj, cc, parent) -> None:
        """`set` of many edges in order, the new ones' ends merged in `parent` (an array)."""
        self.room(2 * len(ii))
        set_edges(self.head, self.nxt, self.to, self.cost, self.count, parent, np.asarray(ii, np.int64),
                  np.asarray(jj, np.int64), np.asarray(cc, float))

    def remove(self, i: int, j: int) -> None:
        remove_edge(self.head, self.nxt, self.to, i, j)

    def join(self, parent, index: int, candidates, dists, skip_same_component: bool) -> np.ndarray:
        """The `join` kernel: the candidates that got an edge, in order."""
        candidates = np.asarray(candidates, np.int64)
        self.room(2 * len(candidates))
        added = np.empty(len(candidates), np.int64)
        n = join(self.head, self.nxt, self.to, self.cost, self.count, parent, index, candidates,
                 np.asarray(dists, float), bool(skip_same_component), added)
        return added[:n]

    def reachable(self, a: int, b: int) -> bool:
        return bool(reachable(self.head, self.nxt, self.to, self.n, a, b))

    def component_labels(self) -> np.ndarray:
        out = np.empty(self.n, np.int64)
        component_labels(self.head, self.nxt, self.to, self.n, out)
        return out

    def shortest_path(self, start: int, goal: int, h: np.ndarray) -> list[int] | None:
        """A* with the heuristic h (n,); None when goal is unreachable."""
        path = astar(self.head, self.nxt, self.to, self.cost, h, self.n, start, goal)
        return path.tolist() if len(path) else None

    def neighbours(self, u: int) -> dict:
        """{v: cost} of node u (newest first)."""
        out, k = {}, int(self.head[u])
        while k >= 0:
            out[int(self.to[k])] = float(self.cost[k])
            k = int(self.nxt[k])
        return out


def warm_up() -> None:
    """Compile (or load from the disk cache) the kernels, with the types the Roadmap passes."""
    a, uf = Adjacency(), ArrayUnionFind()
    for _ in range(3):
        a.add_node()
        uf.add()
    a.set(0, 1, 1.0)
    a.set_many([1], [2], [1.0], uf.parent)
    a.join(uf.parent, 2, [0, 1], np.ones(3), True)
    a.shortest_path(0, 2, np.zeros(3))
    a.reachable(0, 2)
    a.component_labels()
    a.remove(0, 1)
    nearest_candidates(np.ones(3), 2, np.zeros(1, np.int64), np.empty(3, np.int64))
