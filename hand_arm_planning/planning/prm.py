# SPDX-License-Identifier: BSD-3-Clause
"""A PRM over injected callables (the paper's Algorithms 3 and 4, plus A* and smoothing).

Nothing here knows about hands or arms. The caller provides the local-planner protocol
(`planning.functions.PlannerFunctions`): `sample()` (a list of new valid nodes: any objects;
one palm sample with its cloud of finger samples, in the paper), `key(node)` and
`distance(keys, key)` for nearest-neighbours, `connect(a, b)` (eager) or `interpolate(a, b)`
with `validate(edge)` (lazy; `validate_many`, `probe_many` optional), `label(node)`
(optional) and `should_stop()`. The eager builder asks should_stop before each iteration,
between the nodes of one sample and between the neighbours tried for one node; the lazy
builder before each iteration and between the edges of a candidate path it validates (its
neighbour links are not interpolated, so they are cheap), and smoothing between its
shortcuts. The algorithms' settings are `PrmOptions`.

Two ways to evaluate edges:
- eager (`build_prm`, the paper's Algorithms 3-4 as in Table II): every neighbour is tried
  with `connect(a, b)` (interpolation and collision check) when a node is added;
- lazy (`build_lazy_prm`, after Bohlin and Kavraki's LazyPRM): neighbours are joined with
  `interpolate(a, b)` only (an edge object with `.cost`, no collision check, or None when the
  interpolation itself fails), A* searches the unchecked roadmap, and only the edges of the
  candidate path are checked with `validate(edge) -> bool`, the most likely to fail first
  (`edge_priority`); a refuted edge is removed and the search repeats, a certified edge is
  remembered. Most edges of the roadmap are never checked.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from hand_arm_planning.planning.adjacency import Adjacency, ArrayUnionFind, nearest_candidates
from hand_arm_planning.planning.functions import PlannerFunctions
from hand_arm_planning.planning.graph import astar


def _with_room(rows, filled: int, n: int, tail: tuple, dtype) -> np.ndarray:
    """`rows` (None or an array whose first `filled` rows hold values) with room for n rows:
    itself when it has it, else a copy grown by doubling (at least 64 rows)."""
    if rows is not None and len(rows) >= n:
        return rows
    grown = np.empty((max(64, 2 * n), *tail), dtype)
    if rows is not None:
        grown[:filled] = rows[:filled]
    return grown


@dataclass
class Roadmap:
    """Nodes, their keys, the edge objects ((i, j) with i < j -> edge) and, for the searches,
    the same edges' costs as arrays (`graph`, planning/adjacency.py: compiled A*, components,
    reachability and joining) with the components' union-find (`components`)."""

    nodes: list = field(default_factory=list)
    keys: list = field(default_factory=list)
    edges: dict = field(default_factory=dict)  # (i, j) with i < j -> edge
    graph: Adjacency = field(default_factory=Adjacency, repr=False)
    components: ArrayUnionFind = field(default_factory=ArrayUnionFind)
    # Row i: keys[i], grown by doubling (neighbour queries read all keys at every new node).
    _key_rows: np.ndarray | None = field(default=None, repr=False)
    _key_filled: int = field(default=0, repr=False)
    # (label function, codes (an array grown by doubling), how many filled, code of label),
    # reset when another label function asks.
    _labels: tuple = field(default_factory=lambda: (None, np.zeros(0, np.int64), 0, {}), repr=False)
    # (goal, distance function, array, nodes filled): A*'s heuristic, kept while the goal and
    # the function are the same (keys never change once added; a build searches tens of times).
    _heuristic_rows: tuple = field(default=(None, None, None, 0), repr=False)

    def add_node(self, node, key) -> int:
        self.nodes.append(node)
        self.keys.append(np.asarray(key, float))
        self.graph.add_node()
        return self.components.add()

    @property
    def adjacency(self) -> dict:
        """{i: {j: cost}} of the current edges (a copy built from `graph`, for reading)."""
        return {i: self.graph.neighbours(i) for i in range(len(self.nodes))}

    def key_matrix(self) -> np.ndarray:
        """(N, d) all keys, in node order (a view: do not modify)."""
        n = len(self.keys)
        filled = self._key_filled
        self._key_rows = rows = _with_room(self._key_rows, filled, n, (len(self.keys[0]),), float)
        if filled < n:
            rows[filled:n] = self.keys[filled:n]
            self._key_filled = n
        return rows[:n]

    def label_codes(self, label: Callable) -> np.ndarray:
        """(N,) an integer per node for label(node) (equal labels, equal codes; -1 for None),
        each node's label computed once (a view: do not modify)."""
        fn, codes, filled, code_of = self._labels
        if fn is not label:
            fn, codes, filled, code_of = label, np.zeros(0, np.int64), 0, {}
        n = len(self.nodes)
        if filled < n:
            codes = _with_room(codes, filled, n, (), np.int64)
            for i in range(filled, n):
                value = label(self.nodes[i])
                codes[i] = -1 if value is None else code_of.setdefault(value, len(code_of))
            filled = n
        self._labels = (fn, codes, filled, code_of)
        return codes[:n]

    def heuristic_to(self, goal: int, distance: Callable) -> Callable[[int], float]:
        """node -> distance(key, goal's key), for the dict A* (smoothing's graph): the values of
        `heuristic_rows`, nodes added later computed when first asked."""
        return lambda n: float(self.heuristic_rows(goal, distance)[n])

    def heuristic_rows(self, goal: int, distance: Callable) -> np.ndarray:
        """distance(key, goal's key) of every current node as an array (room beyond them), for
        the compiled A*: kept for the next search to the same goal with the same function, the
        nodes added since computed in one batched call (a row's value is the same in any batch)."""
        kept_goal, kept_fn, h, filled = self._heuristic_rows
        n = len(self.keys)
        if h is None or kept_goal != goal or kept_fn is not distance:
            h, filled = np.empty(max(64, 2 * n)), 0
        elif len(h) < n:
            h = _with_room(h, filled, n, (), float)
        if filled < n:
            h[filled:n] = distance(self.key_matrix()[filled:n], self.keys[goal])
        self._heuristic_rows = (goal, distance, h, n)
        return h

    def shortest_path(self, start: int, goal: int, distance: Callable) -> list[int] | None:
        """A* from start to goal over the current edges (compiled; the heuristic: `distance` to
        the goal's key); None when the goal is unreachable."""
        return self.graph.shortest_path(start, goal, self.heuristic_rows(goal, distance))

    def add_edge(self, i: int, j: int, edge) -> None:
        a, b = (i, j) if i < j else (j, i)
        self.edges[(a, b)] = edge
        if self.graph.set(i, j, edge.cost):
            self.components.union(i, j)

    def add_edges(self, edges) -> None:
        """add_edge of each (i, j, edge) in order, the costs in one compiled call (a kept
        roadmap's edges)."""
        edges = list(edges)
        for i, j, edge in edges:
            self.edges[(i, j) if i < j else (j, i)] = edge
        if edges:
            ii, jj, cc = zip(*((i, j, edge.cost) for i, j, edge in edges))
            self.graph.set_many(ii, jj, cc, self.components.parent)

    def join_pending(self, index: int, candidates, d, skip_same_component: bool) -> None:
        """connect_node_lazy's deferred joining (compiled): each candidate j in order, unless
        in index's component (skip_same_component) or joined already, gets a Pending edge of
        cost d[j]; the components merge as they are joined."""
        for j in self.graph.join(self.components.parent, index, candidates, d, skip_same_component).tolist():
            self.edges[(j, index) if j < index else (index, j)] = Pending(d[j])

    def edge(self, i: int, j: int):
        return self.edges[(i, j) if i < j else (j, i)]

    def remove_edge(self, i: int, j: int) -> None:
        """Drop an edge; components are then stale until `rebuild_components`."""
        a, b = (i, j) if i < j else (j, i)
        del self.edges[(a, b)]
        self.graph.remove(i, j)

    def connected(self, a: int, b: int) -> bool:
        """Whether b is reachable from a over the current edges (breadth-first, stops at b)."""
        return self.graph.reachable(a, b)

    def rebuild_components(self) -> None:
        """The union-find from the current edges (after removals): each node's parent is the
        smallest node of its component (one compiled depth-first labelling)."""
        self.components = ArrayUnionFind(self.graph.component_labels())


@dataclass
class PrmOutcome:
    success: bool
    roadmap: Roadmap
    path: list[int] | None  # node indices, start first
    iterations: int
    edges_created: int = 0  # interpolate (lazy) or connect (eager) calls
    edges_checked: int = 0  # collision-checked edges (validate or connect calls)
    refuted: int = 0  # lazy: candidate-path edges found in collision
    searches: int = 0  # lazy: A* runs on the unchecked roadmap
    certified: set = field(default_factory=set)  # lazy: (i, j) edges known valid
    probe_refuted: int = 0  # lazy: of `refuted`, those a probe refuted before interpolation
    probed: set = field(default_factory=set)  # lazy: (i, j) edges probed
    lazy: "LazyEdges | None" = None  # lazy: the edge checker the build used (smoothing goes on with it)


def longest_first(edge, key_a=None, key_b=None) -> float:
    """The default validation order of the lazy PRM: longest edge first. A longer edge sweeps
    more of the space, so it is more likely to collide; checked coarse to fine, a colliding
    edge costs a few checks whatever its length, so the likeliest failures are the cheapest
    refutations, while certifying an edge that another one then refutes is the waste."""
    return -float(edge.cost)


@dataclass(frozen=True)
class PrmOptions:
    """The PRM builders' settings.

    k_neighbors: K of ConnectSample; endpoint_probability: the chance that a new node also
    tries the start and the goal; goal_neighbors: K for the goal's own connection (None:
    k_neighbors; more makes the goal's region, usually the cluttered one, better connected).
    Lazy only: edge_priority(edge, key_a, key_b) orders a candidate path's checks (smallest
    first); skip_same_component: join only nodes of different components of the unchecked
    roadmap; defer_interpolation: join neighbours with Pending edges (cost: the key
    distance) and interpolate only the edges a candidate path needs."""

    k_neighbors: int = 10
    endpoint_probability: float = 0.5
    goal_neighbors: int | None = None
    edge_priority: Callable = longest_first
    skip_same_component: bool = True
    defer_interpolation: bool = False


def _neighbour_distances(roadmap: Roadmap, index: int, distance: Callable, label: Callable | None):
    """Distances from node `index` to every node; inf for itself and, with `label`, for nodes
    whose label differs from its own (a label of None is compatible with every node)."""
    d = distance(roadmap.key_matrix(), roadmap.keys[index])
    d[index] = np.inf
    if label is not None:
        codes = roadmap.label_codes(label)
        if codes[index] >= 0:
            d[(codes >= 0) & (codes != codes[index])] = np.inf
    return d


def _neighbour_candidates(roadmap: Roadmap, index: int, k: int, distance: Callable, label: Callable | None,
                          extra: tuple[int, ...]):
    """(distances, node indices to try): the k nearest compatible nodes, then the compatible
    nodes of `extra`, once each (an incompatible node is never a neighbour: a deferred edge
    to it would join the components with a cost of inf that A* cannot cross)."""
    d = _neighbour_distances(roadmap, index, distance, label)
    out = np.empty(k + len(extra), np.int64)
    n = nearest_candidates(d, k, np.asarray(extra, np.int64), out)  # compiled: a stable argsort's k first
    return d, out[:n]


def connect_node(roadmap: Roadmap, index: int, k: int, fns: PlannerFunctions, extra: tuple[int, ...] = (),
                 counter: list | None = None) -> None:
    """ConnectSample (Algorithm 3): try the K nearest nodes in other components with
    fns.connect. fns.label: only nodes with the same label (or None) are neighbours; for a
    local planner that cannot join nodes of different labels (e.g. IK branches), this skips
    attempts that would fail anyway."""
    if len(roadmap.nodes) < 2:
        return
    _, candidates = _neighbour_candidates(roadmap, index, k, fns.distance, fns.label, extra)
    for j in candidates.tolist():
        if j == index or roadmap.components.same(index, j):
            continue
        if fns.should_stop():
            return
        if counter is not None:
            counter[0] += 1
        edge = fns.connect(roadmap.nodes[j], roadmap.nodes[index])
        if edge is not None:
            roadmap.add_edge(j, index, edge)


def build_prm(start, goal, fns: PlannerFunctions, rng: np.random.Generator,
              options: PrmOptions = PrmOptions()) -> PrmOutcome:
    """Algorithm 4: grow the roadmap until start and goal share a component (fns: sample,
    key, distance, connect, should_stop, label). A new node among the goal's
    options.goal_neighbors nearest (> k_neighbors) also tries the goal."""
    key, distance, connect, should_stop, label = fns.key, fns.distance, fns.connect, fns.should_stop, fns.label
    k_neighbors, goal_neighbors = options.k_neighbors, options.goal_neighbors
    rm = Roadmap()
    s = rm.add_node(start, key(start))
    g = rm.add_node(goal, key(goal))
    counter = [0]
    connect_node(rm, g, k_neighbors, fns, counter=counter)
    iterations = 0
    while not rm.components.same(s, g):
        if should_stop():
            return PrmOutcome(False, rm, None, iterations, counter[0], counter[0])
        iterations += 1
        for node in fns.sample():
            i = rm.add_node(node, key(node))
            # With a small probability the start and goal are tried as neighbours too.
            extra = tuple(e for e in (s, g) if rng.random() < options.endpoint_probability)
            connect_node(rm, i, k_neighbors, fns, extra, counter)
            if (goal_neighbors is not None and goal_neighbors > k_neighbors and not rm.components.same(i, g)
                    and compatible(label, rm.nodes[g], rm.nodes[i])
                    and among_nearest(rm, g, i, goal_neighbors, distance)):
                counter[0] += 1
                edge = connect(rm.nodes[g], rm.nodes[i])
                if edge is not None:
                    rm.add_edge(g, i, edge)
            if rm.components.same(s, g) or should_stop():
                break
    path = rm.shortest_path(s, g, distance)
    return PrmOutcome(path is not None, rm, path, iterations, counter[0], counter[0])


def compatible(label: Callable | None, a, b) -> bool:
    if label is None:
        return True
    la, lb = label(a), label(b)
    return la is None or lb is None or la == lb


def among_nearest(roadmap: Roadmap, center: int, index: int, k: int, distance: Callable) -> bool:
    """Is node `index` among the k nearest nodes of node `center` (itself excluded)?"""
    d = distance(roadmap.key_matrix(), roadmap.keys[center])
    d[center] = np.inf
    return int(np.sum(d < d[index])) < k


AGAIN = "again"  # LazyEdges.check_path: search again with the real costs


class Pending:
    """A roadmap edge not interpolated yet (deferred interpolation): its cost is the distance
    between its nodes' keys until `LazyEdges` interpolates it."""

    __slots__ = ("cost",)

    def __init__(self, cost: float):
        self.cost = float(cost)


class LazyEdges:
    """The lazy evaluation state over a roadmap: which edges are certified, checking a path.

    fns: validate (validate_many: one batched call per path instead, when given), should_stop,
    probe_many (optional), interpolate: needed for Pending edges (deferred interpolation):
    they are interpolated when a candidate path first needs them; a failed interpolation
    refutes the edge. edge_priority: the checks' order (PrmOptions)."""

    def __init__(self, roadmap: Roadmap, fns: PlannerFunctions, edge_priority: Callable = longest_first):
        self.rm = roadmap
        self.fns = fns
        self.interpolate = fns.interpolate
        self.interpolated = 0
        self.probe_many = fns.probe_many
        self.probed: set = set()
        self.probe_refuted = 0
        self.validate = fns.validate
        self.validate_many = fns.validate_many
        self.should_stop = fns.should_stop
        self.edge_priority = edge_priority
        self.certified: set = set()
        self.checked = 0
        self.refuted = 0
        self.removed: list = []  # refuted edges since the caller last looked (`components_changed`)

    def _refute(self, e) -> None:
        self.rm.remove_edge(*e)
        self.refuted += 1
        self.removed.append(e)

    def components_changed(self) -> bool:
        """After refutations: whether removing the refuted edges split a component (some
        refuted edge's ends are no longer connected). If not, the union-find is still right
        and need not be rebuilt (with cycles it mostly is: a rebuild is a union per edge)."""
        removed, self.removed = self.removed, []
        return any(not self.rm.connected(a, b) for a, b in removed)

    def check_path(self, path: list[int], adjacency: dict | None = None):
        """Validate the path's unchecked edges in priority order until one fails (Pending edges
        are first probed, when `probe_many` is given: pairs of nodes -> False where the edge is
        certainly invalid; every edge that fails is refuted). True: every
        edge is certified; False: an edge was refuted and removed; None: told to stop; AGAIN:
        interpolating its Pending edges made the path costlier than estimated, so search again
        (with the real costs, in the roadmap and in `adjacency` if given) before any check."""
        pending = [(a, b) if a < b else (b, a) for a, b in zip(path, path[1:])]
        pending = [e for e in pending if e not in self.certified]
        pending.sort(key=lambda e: self.edge_priority(self.rm.edges[e], self.rm.keys[e[0]], self.rm.keys[e[1]]))
        if self.probe_many is not None:
            # Pending edges are probed (one batch) before any is interpolated: most edges a
            # search proposes are refuted, and a probe costs a fraction of an interpolation.
            fresh = [e for e in pending if isinstance(self.rm.edges[e], Pending) and e not in self.probed]
            if fresh:
                if self.should_stop():
                    return None
                ok = self.probe_many([(self.rm.nodes[a], self.rm.nodes[b]) for a, b in fresh])
                self.probed.update(fresh)
                failed = [e for e, good in zip(fresh, ok) if not good]
                for e in failed:
                    self._refute(e)
                    self.probe_refuted += 1
                if failed:
                    return False
        if any(isinstance(self.rm.edges[e], Pending) for e in pending):
            estimate = sum(self.rm.edges[e].cost for e in pending)
            kept = []
            for e in pending:
                if isinstance(self.rm.edges[e], Pending):
                    if self.should_stop():
                        return None
                    self.interpolated += 1
                    real = self.interpolate(self.rm.nodes[e[0]], self.rm.nodes[e[1]])
                    if real is None:
                        self._refute(e)
                        return False
                    self.rm.add_edge(e[0], e[1], real)  # replaces the estimate, real cost
                    if adjacency is not None and e[1] in adjacency.get(e[0], {}):
                        adjacency[e[0]][e[1]] = adjacency[e[1]][e[0]] = real.cost
                kept.append(e)
            pending = kept
            if sum(self.rm.edges[e].cost for e in pending) > estimate * (1 + 1e-9) + 1e-12:
                return AGAIN
        if self.validate_many is not None and pending:
            # One batched call for the whole path (no early stop between edges).
            if self.should_stop():
                return None
            ok = self.validate_many([self.rm.edges[e] for e in pending])
            self.checked += len(pending)
            result = True
            for e, good in zip(pending, ok):
                if good:
                    self.certified.add(e)
                else:
                    self._refute(e)
                    result = False
            return result
        for e in pending:
            if self.should_stop():
                return None
            self.checked += 1
            if self.validate(self.rm.edges[e]):
                self.certified.add(e)
            else:
                self._refute(e)
                return False
        return True


def connect_node_lazy(roadmap: Roadmap, index: int, k: int, fns: PlannerFunctions, defer: bool = False,
                      extra: tuple[int, ...] = (), counter: list | None = None,
                      skip_same_component: bool = True) -> None:
    """ConnectSample with unchecked edges: join the K nearest nodes (in other components of the
    unchecked roadmap, unless skip_same_component is False) whose interpolation
    (fns.interpolate) succeeds, or with Pending edges when `defer` (label: as in
    connect_node)."""
    if len(roadmap.nodes) < 2:
        return
    interpolate = None if defer else fns.interpolate
    d, candidates = _neighbour_candidates(roadmap, index, k, fns.distance, fns.label, extra)
    if interpolate is None:  # deferred: estimates now, interpolated when a path needs them (compiled)
        roadmap.join_pending(index, candidates, d, skip_same_component)
        return
    for j in candidates.tolist():
        if j == index or (skip_same_component and roadmap.components.same(index, j)):
            continue
        if (min(j, index), max(j, index)) in roadmap.edges:
            continue
        if counter is not None:
            counter[0] += 1
        edge = interpolate(roadmap.nodes[j], roadmap.nodes[index])
        if edge is not None:
            roadmap.add_edge(j, index, edge)


@dataclass
class KeptRoadmap:
    """A lazy roadmap kept from earlier queries (multi-query use): its nodes with their keys, its
    edges ((i, j) with i < j, indices into `nodes`: interpolated edges or Pending estimates),
    which of them are certified (valid in the world they were kept for) and which nodes serve
    only as a query's start or goal (`end_only`, the most recent first: goals planned to
    before, whose configurations need not be ones a roadmap node may have; `build_lazy_prm`
    joins such a node only to a query that ends there)."""

    nodes: list
    keys: list
    edges: dict
    certified: set
    end_only: tuple = ()

    @classmethod
    def of(cls, roadmap: Roadmap, certified: set, drop=(0, 1), certified_only: bool = False,
           end_only=()) -> "KeptRoadmap":
        """The roadmap without the nodes `drop` (a query's start and goal) and their edges;
        certified_only: only the certified edges and the nodes they join (the paths found);
        end_only: the roadmap's nodes to keep as ends only (a query's goal)."""
        gone = set(drop)
        if certified_only:
            used = {i for e in certified for i in e}
            gone |= set(range(len(roadmap.nodes))) - used
        keep = certified if certified_only else roadmap.edges
        whole = cls(list(roadmap.nodes), list(roadmap.keys), {e: roadmap.edges[e] for e in keep if e in roadmap.edges},
                    set(certified), tuple(end_only))
        return whole.subset([i for i in range(len(roadmap.nodes)) if i not in gone])

    def subset(self, keep, nodes=None) -> "KeptRoadmap":
        """The nodes `keep` (ascending indices) with the edges among them, renumbered; `nodes`:
        new objects for them (e.g. their coordinates in another chart)."""
        index = {int(i): k for k, i in enumerate(keep)}
        edges = {(index[a], index[b]): e for (a, b), e in self.edges.items() if a in index and b in index}
        return KeptRoadmap([self.nodes[i] for i in index] if nodes is None else list(nodes),
                           [self.keys[i] for i in index], edges,
                           {(index[a], index[b]) for a, b in self.certified if a in index and b in index},
                           tuple(index[i] for i in self.end_only if i in index))

    def newest(self, max_nodes: int) -> "KeptRoadmap":
        """At most `max_nodes` nodes: the newest (the oldest dropped first) and the edges among them."""
        if len(self.nodes) <= max_nodes:
            return self
        return self.subset(range(len(self.nodes) - int(max_nodes), len(self.nodes)))


def _join_kept(rm: Roadmap, kept: KeptRoadmap, ends) -> list:
    """Add a kept roadmap's nodes to `rm`; a kept node at the very configuration of one of the
    query's `ends` (a goal planned to before) is that end, so its certified edges serve it; a
    kept end-only node elsewhere is left out. Returns each kept node's index in `rm` (None:
    left out)."""
    keys = np.asarray(kept.keys, float)
    alias = {}
    for end in ends:
        for j in np.flatnonzero(np.all(keys == rm.keys[end][None], axis=1)):
            alias.setdefault(int(j), end)
    return [alias[j] if j in alias else None if j in kept.end_only else rm.add_node(node, k)
            for j, (node, k) in enumerate(zip(kept.nodes, kept.keys))]


def build_lazy_prm(start, goal, fns: PlannerFunctions, rng: np.random.Generator,
                   options: PrmOptions = PrmOptions(), kept: KeptRoadmap | None = None) -> PrmOutcome:
    """Algorithm 4 with lazy edges: grow the unchecked roadmap until start and goal share a
    component, then search it with A* and certify the candidate path (LazyEdges.check_path);
    a refuted edge is removed (splitting the component) and the search repeats; when start and
    goal fall apart, sampling goes on. fns: sample, key, distance, interpolate, validate
    (validate_many, probe_many, label optional), should_stop; options: PrmOptions. kept: a
    roadmap of earlier queries to start from (its certified edges stay certified; start and
    goal are joined to it as any new node is)."""
    key, distance, interpolate, should_stop, label = fns.key, fns.distance, fns.interpolate, fns.should_stop, fns.label
    k_neighbors, defer, skip = options.k_neighbors, options.defer_interpolation, options.skip_same_component
    rm = Roadmap()
    s = rm.add_node(start, key(start))
    g = rm.add_node(goal, key(goal))
    created = [0]
    lazy = LazyEdges(rm, fns, options.edge_priority)
    if kept is not None and kept.nodes:
        index = _join_kept(rm, kept, (s, g))
        joined = {}  # pair -> (i, j, edge): the first kept edge of a pair wins
        for (a, b), edge in kept.edges.items():
            i, j = index[a], index[b]
            if i is None or j is None or i == j:
                continue
            pair = (min(i, j), max(i, j))
            if pair not in rm.edges:
                joined.setdefault(pair, (i, j, edge))
            if (a, b) in kept.certified:
                lazy.certified.add(pair)
        rm.add_edges(joined.values())
        connect_node_lazy(rm, s, k_neighbors, fns, defer, (), created, skip)
    gk = k_neighbors if options.goal_neighbors is None else options.goal_neighbors
    iterations = searches = 0
    connect_node_lazy(rm, g, k_neighbors, fns, defer, (), created, skip)

    def outcome(success, path):
        return PrmOutcome(success, rm, path, iterations, created[0] + lazy.interpolated, lazy.checked,
                          lazy.refuted, searches, lazy.certified, lazy.probe_refuted, lazy.probed, lazy)

    while True:
        while rm.components.same(s, g):
            path = rm.shortest_path(s, g, distance)
            searches += 1
            if path is None:  # cannot happen while the components agree; be safe
                rm.rebuild_components()
                break
            verdict = lazy.check_path(path)
            if verdict is None:
                return outcome(False, None)
            if verdict is AGAIN:
                continue
            if verdict is True:
                return outcome(True, path)
            if lazy.components_changed():
                rm.rebuild_components()
        if should_stop():
            return outcome(False, None)
        iterations += 1
        for node in fns.sample():
            i = rm.add_node(node, key(node))
            extra = tuple(e for e in (s, g) if rng.random() < options.endpoint_probability)
            connect_node_lazy(rm, i, k_neighbors, fns, defer, extra, created, skip)
            if (gk > k_neighbors and not rm.components.same(i, g) and compatible(label, rm.nodes[g], rm.nodes[i])
                    and among_nearest(rm, g, i, gk, distance)):
                if defer:
                    edge = Pending(distance(rm.keys[g][None], rm.keys[i])[0])
                else:
                    created[0] += 1
                    edge = interpolate(rm.nodes[g], rm.nodes[i])
                if edge is not None:
                    rm.add_edge(g, i, edge)
            if rm.components.same(s, g):
                break


def smooth_path(roadmap: Roadmap, path: list[int], fns: PlannerFunctions) -> tuple[list[int], int]:
    """The paper's smoothing: connect every pair of path nodes except the start (fns.connect,
    fns.should_stop between them), then A* again on the path's nodes with their edges, the new
    edges and the start's edge (fns.distance)."""
    distance, connect, should_stop = fns.distance, fns.connect, fns.should_stop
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
    new = astar(adjacency, path[0], goal, roadmap.heuristic_to(goal, distance))
    return (new if new is not None else path), added


def smooth_path_lazy(roadmap: Roadmap, path: list[int], lazy: LazyEdges,
                     defer_interpolation: bool = False) -> tuple[list[int], int, int]:
    """The paper's smoothing with lazy edges: interpolate every pair of path nodes but the
    start (no check; with defer_interpolation not even interpolated), A* on that graph, certify
    the result's unchecked edges with `lazy` (its fns: interpolate, distance, should_stop;
    refuted ones are dropped and A* runs again; the original path is certified, so this ends).
    Returns the path, the shortcut edges added and the edges checked."""
    distance, interpolate, should_stop = lazy.fns.distance, lazy.fns.interpolate, lazy.fns.should_stop
    if len(path) <= 3:
        return path, 0, 0
    before = lazy.checked
    adjacency = {n: {} for n in path}
    for a, b in zip(path, path[1:]):
        adjacency[a][b] = adjacency[b][a] = roadmap.edge(a, b).cost
    added = 0
    rest = path[1:]
    for i in range(len(rest)):
        for j in range(len(rest) - 1, i + 1, -1):
            if should_stop():
                break
            a, b = rest[i], rest[j]
            if b in adjacency[a]:
                continue
            key_ab = (a, b) if a < b else (b, a)
            edge = roadmap.edges.get(key_ab)
            if edge is None:
                edge = (Pending(distance(roadmap.keys[a][None], roadmap.keys[b])[0]) if defer_interpolation
                        else interpolate(roadmap.nodes[a], roadmap.nodes[b]))
            if edge is not None:
                if key_ab not in roadmap.edges:
                    roadmap.add_edge(a, b, edge)
                adjacency[a][b] = adjacency[b][a] = edge.cost
                added += 1
    goal = path[-1]
    heuristic = roadmap.heuristic_to(goal, distance)
    while True:
        new = astar(adjacency, path[0], goal, heuristic)
        if new is None:
            return path, added, lazy.checked - before
        verdict = lazy.check_path(new, adjacency)
        if verdict is None:  # out of time: the certified original path
            return path, added, lazy.checked - before
        if verdict is AGAIN:
            continue
        if verdict is True:
            return new, added, lazy.checked - before
        for a in list(adjacency):  # drop the refuted edge(s) from the smoothing graph too
            for b in list(adjacency[a]):
                if (min(a, b), max(a, b)) not in roadmap.edges:
                    del adjacency[a][b]
