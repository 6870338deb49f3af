# SPDX-License-Identifier: BSD-3-Clause
"""The reach's roadmap kept between plans (a PRM is a multi-query planner): `RoadmapMemory`.

What a plan's lazy roadmap (planning/prm.py) certified is kept: its certified edges (the paths
found and their shortcuts) and the nodes they join, the query's start left out (its edge
leaves the constraint). The goal stays as an end only (`KeptRoadmap.end_only`): a next query
to the same goal is that node, its certified edges, the costly ones a fraction of a
millimetre from the target, serving again; it is never a waypoint on the way to another goal
(its hand is the user's, often off the PMD subspace). A query to another goal carries the
earlier goals over (`with_earlier_ends`, at most MAX_ENDS). The nodes' (x, y, z, alpha) are read in
each query's own chart (`in_chart`: alpha = 0 is the goal's roll). (All of it was kept first:
the uncertified edges of a goal-biased lazy roadmap sent the next search through refutation
after refutation, slower than building afresh; `bench reuse`.) It serves the next plan of the
same planner whose roadmap means the same:

- the same robot, the same palm constraint (P_W and its minimum distance: every constrained
  node points its palm at P_W), the same margins (padding, target object and its padding)
  and the same parameters that shape nodes and edges (the chart, the samplers, the local
  planner's resolution and steps, the neighbours). Anything else builds afresh.
- The same world and margins: every certified edge stays certified. Another world (an obstacle
  moved, added or removed) or other margins (a goal's relaxation differs from another's): the
  nodes are checked again in one batch (those now invalid are dropped, with their edges); an
  edge stays certified unless the box its motion sweeps (every primitive's bounding sphere at
  its points, grown by the farthest a primitive moves between two of them) comes within the
  margin of an obstacle added or moved there, or of one whose margin grew; the rest are kept
  uncertified and the lazy search certifies what its candidate path uses, as it does a new
  edge. Every path is thus certified in the world it is planned in, whatever was kept. (The
  boxes are computed when a world change or a save first needs them, all missing ones in one
  batch: `fill_swept_boxes`.)
- At most `roadmap_max_nodes` nodes are kept (the newest; the oldest dropped first), so a
  node replanning all day does not grow without end.
- `save(path)` / `load(path, system)`: the kept roadmap in a file with a fingerprint of the
  robot, world, constraint, margins and parameters (method/roadmap_file.py), for a static cell.

Only the lazy PRM (the default) starts from a kept roadmap; the eager PRM and RRT-Connect
build afresh. No ROS here.
"""
from __future__ import annotations

import dataclasses
import threading
import weakref

import numpy as np

from hand_arm_planning.method.roadmap_file import (ROADMAP_KEYS, load_roadmap, obstacle_entry, query_fingerprint,
                                                   robot_fingerprint, save_roadmap, world_fingerprint)
from hand_arm_planning.planning.prm import KeptRoadmap

CERTIFIED_ONLY = True  # keep only the certified edges and their nodes (module docstring)


def world_record(problem) -> dict:
    """{obstacle name: (its entry as comparable values, its margins column)}: what the kept
    certifications were made against."""
    checker, matrix = problem.system.checker, np.asarray(problem.local.margins.matrix, float)
    column = {n: k for k, n in enumerate(checker.obstacle_names)}
    out = {}
    for o in problem.system.scene.obstacles:
        out[o.name] = (obstacle_entry(o), matrix[:, column[o.name]].copy())
    return out


def roadmap_signature(problem) -> tuple:
    """What a kept roadmap must share with a problem, the world aside."""
    cfg, m = problem.config, problem.local.margins
    return (id(problem.system.model), tuple(np.round(np.asarray(problem.target, float), 12)),
            float(cfg.min_target_distance), float(m.padding), float(m.target_padding), m.target,
            tuple((k, str(getattr(cfg, k))) for k in ROADMAP_KEYS))


class RoadmapMemory:
    """The kept roadmap of one planner (module docstring); thread-safe."""

    def __init__(self):
        self._lock = threading.Lock()
        self._kept = None  # (signature, world signature, KeptRoadmap, file fingerprint, chart or None)
        self._loaded = None  # a roadmap_file.LoadedRoadmap not yet asked for by a plan
        self._checker = None  # the checker of the last plan kept (the robot's geometry)
        self._last_records = None  # (weakref to a problem, its signature, its world record): `_records`

    def clear(self) -> None:
        with self._lock:
            self._kept = None
            self._loaded = None

    # ---------------------------------------------------------------- files
    def load(self, path, system):
        """Read a roadmap file (method/roadmap_file.py) for `system`; the next plan whose P_W,
        margins and parameters match starts from it (else builds afresh, saying why in its
        stats['roadmap_file']). RoadmapFileError naming the file and what differs otherwise."""
        loaded = load_roadmap(path, system)
        with self._lock:
            self._loaded, self._kept = loaded, None
        return loaded

    def save(self, path):
        """Write the kept roadmap to `path` (None and nothing written when none is kept)."""
        with self._lock:
            kept = self._kept
        if kept is None:
            return None
        if self._checker is not None:
            fill_swept_boxes(self._checker, [kept[2].edges[e] for e in kept[2].certified])
        return save_roadmap(path, kept[3], kept[2])

    @property
    def size(self) -> tuple[int, int]:
        """(nodes, edges) kept now."""
        with self._lock:
            kept = self._kept
        return (0, 0) if kept is None else (len(kept[2].nodes), len(kept[2].edges))

    def recall(self, problem) -> tuple[KeptRoadmap | None, dict]:
        """The kept roadmap for this problem (None: build afresh) and what was done, for the
        result's stats: roadmap 'reused' or 'built', and for a reuse the nodes and edges kept
        (of them certified), the nodes dropped as invalid and whether the world had changed."""
        with self._lock:
            kept, loaded = self._kept, self._loaded
            self._loaded = None
        file_info = {}
        if loaded is not None:
            refused = loaded.refused_for(problem)
            if refused:
                file_info = {"roadmap_file": f"refused: {loaded.path} was made for {refused}"}
            else:
                roadmap = loaded.adopt(problem)
                kept = (*self._records(problem), roadmap, loaded.fingerprint, None)
                file_info = {"roadmap_file": f"loaded {loaded.path}"}
        if kept is None or problem.config.planner != "prm" or not problem.config.lazy:
            return None, {"roadmap": "built", **file_info}
        signature, world, roadmap = kept[:3]
        now_signature, now = self._records(problem)
        if signature != now_signature:
            return None, {"roadmap": "built", **file_info}
        info = {"roadmap": "reused", "roadmap_world_changed": False, "roadmap_dropped_nodes": 0, **file_info}
        if not _same(world, now):
            roadmap = _revalidated(problem, roadmap, _changed_boxes(problem, world, now))
            info.update(roadmap_world_changed=True, roadmap_dropped_nodes=len(kept[2].nodes) - len(roadmap.nodes))
        chart = chart_of(problem)
        if not _same_chart(kept[4], chart):  # a file's: unknown
            roadmap = in_chart(problem, roadmap)
            if not info["roadmap_world_changed"]:
                with self._lock:  # the next query in this chart need not do it again
                    if self._kept is kept:
                        self._kept = (*kept[:2], roadmap, kept[3], chart)
        if not roadmap.nodes:
            return None, {"roadmap": "built", **file_info}
        info.update(roadmap_kept_nodes=len(roadmap.nodes), roadmap_kept_edges=len(roadmap.edges),
                    roadmap_kept_certified=len(roadmap.certified))
        return roadmap, info

    def keep(self, problem, roadmap, certified, started_from=None) -> None:
        """Keep a query's roadmap (planning.prm.Roadmap and its certified edges), its start (node
        0) left out, at most roadmap_max_nodes nodes, with the chart its nodes' coordinates are
        in (the certified edges' swept boxes are computed when first needed, all missing ones in
        one batch: a world change, a save). started_from: the kept roadmap the query started
        from (as recalled: in its world and chart), whose goals the query did not end at are
        carried over (`with_earlier_ends`)."""
        # The goal stays, as an end only (its hand is the user's, often off the PMD subspace:
        # not a roadmap node's): a next query to the same goal is joined to it and its certified
        # edges (the costly ones, a fraction of a millimetre from the target) serve again. The
        # start goes: its edge leaves the constraint.
        kept = KeptRoadmap.of(roadmap, certified, drop=(0,), certified_only=CERTIFIED_ONLY, end_only=(1,))
        if started_from is not None:
            kept = with_earlier_ends(kept, started_from)
        kept = kept.newest(int(problem.config.roadmap_max_nodes))
        self._checker = problem.system.checker  # the robot's geometry, for the swept boxes of a save
        fingerprint = {"robot": robot_fingerprint(problem.system), "world": world_fingerprint(problem.system),
                       "query": query_fingerprint(problem)}
        signature, world = self._records(problem)
        with self._lock:
            self._kept = (signature, world, kept, fingerprint, chart_of(problem))

    def _records(self, problem) -> tuple:
        """(roadmap_signature, world_record) of a problem: recall's, when keep asks for the same
        problem (one plan's)."""
        last = self._last_records
        if last is not None and last[0]() is problem:
            return last[1], last[2]
        signature, world = roadmap_signature(problem), world_record(problem)
        self._last_records = (weakref.ref(problem), signature, world)
        return signature, world


MAX_ENDS = 8  # goals planned to that a kept roadmap keeps as ends at most (the most recent)


def with_earlier_ends(kept: KeptRoadmap, earlier: KeptRoadmap, max_ends: int = MAX_ENDS) -> KeptRoadmap:
    """`kept` with the goals of `earlier` that it lacks (a query to another goal joins them to
    nothing) carried over, each with its certified edges to nodes `kept` still has: a cell that
    plans to a goal, then another, then the first again finds the first's certified edges (the
    costly ones, near the grasp). At most `max_ends` ends: the query's own, then the earlier
    ones, the most recent first."""
    where = {k.tobytes(): i for i, k in enumerate(kept.keys)}
    nodes, keys, edges, certified = list(kept.nodes), list(kept.keys), dict(kept.edges), set(kept.certified)
    ends = list(kept.end_only)
    for end in earlier.end_only:
        if len(ends) >= max_ends:
            break
        if earlier.keys[end].tobytes() in where:
            continue  # the query's own goal, or kept anyway
        links = [(a, b, b if a == end else a) for a, b in earlier.certified if end in (a, b)]
        links = [(a, b, other) for a, b, other in links if earlier.keys[other].tobytes() in where]
        if not links:
            continue
        i = len(nodes)
        nodes.append(earlier.nodes[end])
        keys.append(earlier.keys[end])
        ends.append(i)
        for a, b, other in links:
            j = where[earlier.keys[other].tobytes()]
            pair = (min(i, j), max(i, j))
            edges[pair] = earlier.edges[(a, b)]
            certified.add(pair)
    return KeptRoadmap(nodes, keys, edges, certified, tuple(ends))


def _same_chart(a, b) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))


def chart_of(problem) -> np.ndarray | None:
    """The chart's reference (the goal's sight rotation: alpha = 0), None off the constraint."""
    c = problem.local.constraint
    return None if c is None else np.array(c.reference)


def in_chart(problem, roadmap: KeptRoadmap) -> KeptRoadmap:
    """The kept roadmap in the problem's chart. A node's (x, y, z, alpha) are coordinates of
    its palm pose in the chart of the query that made it, whose alpha = 0 is that goal's roll
    (PalmConstraint.reference): another grasp with the same P_W has another. So every node's
    coordinates are computed again from its configuration, those at the chart's antipode
    (where the sampler draws none) dropped with their edges, and every edge's refinement bound
    to the new nodes (its certified points are the same motion)."""
    c, kin, space = problem.local.constraint, problem.system.kinematics, problem.local.space
    on = np.array([n.palm is not None for n in roadmap.nodes], bool)
    keep = np.ones(len(roadmap.nodes), bool)
    palms = np.full((len(on), 4), np.nan)
    if on.any() and c is not None:
        q = np.array([n.q for n in roadmap.nodes])[on]
        palms[on] = c.coordinates(kin.palm_pose(q))
        keep[on] = c.off_antipode(palms[on, :3])
    elif on.any():  # an unconstrained problem has no chart: its nodes are not on one
        keep[on] = False
    keep = np.flatnonzero(keep)
    out = roadmap.subset(keep, [dataclasses.replace(roadmap.nodes[i], palm=palms[i].copy() if on[i] else None)
                                for i in keep])
    for (a, b), edge in out.edges.items():
        first, second = (out.nodes[a], out.nodes[b]) if edge.runs_from(out.nodes[a].q) else (out.nodes[b], out.nodes[a])
        if getattr(edge, "refine", None) is not None:
            edge.refine = space.refiner(first, second, edge.constrained)
    return out


def fill_swept_boxes(checker, edges) -> None:
    """`swept_box` of each of `edges` that has none, as edge.swept_box, all in one batch
    (`swept_boxes`)."""
    todo = [e for e in edges if getattr(e, "swept_box", None) is None]
    for e, box in zip(todo, swept_boxes(checker, [e.points for e in todo])):
        e.swept_box = box


def swept_box(checker, points) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (3,): a world box holding every primitive along a motion through `points`
    (M, dof): their bounding spheres at the points, grown by the farthest any primitive moves
    between two consecutive points (the certified motion between them stays that close)."""
    return swept_boxes(checker, [points])[0]


def swept_boxes(checker, motions) -> list:
    """`swept_box` of each motion (a list of (M_i, dof) point arrays): all their points in one
    forward kinematics and one displacement bound, the steps from one motion to the next left
    out."""
    if not motions:
        return []
    points = [np.atleast_2d(p) for p in motions]
    gp = checker.geometry_poses(np.concatenate(points))
    steps = checker.displacement_bound(geometry_poses=gp) if len(gp) > 1 else np.zeros(0)
    centres, radius = gp[..., :3, 3], checker.geometry_radius
    lo_at = (centres - radius[None, :, None]).min(axis=1)  # per point
    hi_at = (centres + radius[None, :, None]).max(axis=1)
    out, at = [], 0
    for p in points:
        n = len(p)
        step = float(steps[at:at + n - 1].max()) if n > 1 else 0.0
        out.append((lo_at[at:at + n].min(axis=0) - step, hi_at[at:at + n].max(axis=0) + step))
        at += n
    return out


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(a[k][0] == b[k][0] and np.array_equal(a[k][1], b[k][1]) for k in a)


def _changed_boxes(problem, before: dict, now: dict) -> np.ndarray:
    """(K, 2, 3): the boxes (each grown by its largest margin) of the obstacles that may break a
    kept certification: added, moved or resized, or whose margin grew for some primitive (a
    removed obstacle, or a smaller margin, breaks none)."""
    lo, hi = problem.system.checker.obstacle_boxes()
    names = problem.system.checker.obstacle_names
    out = []
    for k, name in enumerate(names):
        entry, column = now[name]
        old = before.get(name)
        if old is None or old[0] != entry or np.any(column > old[1] + 1e-12):
            grow = float(np.max(column[np.isfinite(column)], initial=0.0))
            out.append((lo[k] - grow, hi[k] + grow))
    return np.array(out, float).reshape(-1, 2, 3)


def _revalidated(problem, roadmap: KeptRoadmap, changed: np.ndarray) -> KeptRoadmap:
    """The kept roadmap in the problem's world: its nodes checked again (one batch, the
    problem's margins), the invalid ones dropped with their edges; an edge stays certified
    unless its swept box meets one of the `changed` boxes."""
    if not roadmap.nodes:
        return roadmap
    q = np.array([n.q for n in roadmap.nodes])
    valid = problem.local.validity.valid(q)
    # The certified edges a change may touch, from the grid over their swept boxes.
    touched = SweptBoxIndex.of(roadmap, problem.system.checker).meeting(changed)
    out = dataclasses.replace(roadmap, certified=roadmap.certified - touched).subset(np.flatnonzero(valid))
    for e, edge in out.edges.items():
        if e not in out.certified and getattr(edge, "status", None) == "valid":
            edge.status = "unchecked"  # the validator caches its verdict on the edge: made in the old world
    return out


class SweptBoxIndex:
    """A uniform grid over the certified edges' swept boxes (world, m): the edges a changed
    obstacle's box may meet are found from the cells it covers, not by testing every edge. An
    edge without a box (a file's that has none, with no checker to compute it) meets
    everything. Built once per kept roadmap (`of`)."""

    MAX_CELLS = 4096  # cells an edge's box may cover; a larger one is tested against every change

    def __init__(self, keys, boxes, cell: float):
        self.cell = float(cell)
        self.boxes = dict(zip(keys, boxes))
        self.cells: dict = {}
        self.unbounded = []  # no box, or one over more than MAX_CELLS cells: tested against each change
        for k, b in self.boxes.items():
            cells = None if b is None else self._cells(*b, self.MAX_CELLS)
            if cells is None:
                self.unbounded.append(k)
                continue
            for c in cells:
                self.cells.setdefault(c, []).append(k)

    @classmethod
    def of(cls, roadmap: KeptRoadmap, checker=None) -> "SweptBoxIndex":
        """The index of the roadmap's certified edges (cached on it); with `checker`, the boxes
        they lack computed first (`fill_swept_boxes`)."""
        cached = getattr(roadmap, "box_index", None)
        if cached is not None:
            return cached
        keys = sorted(roadmap.certified)
        if checker is not None:
            fill_swept_boxes(checker, [roadmap.edges[k] for k in keys])
        boxes = [getattr(roadmap.edges[k], "swept_box", None) for k in keys]
        sizes = [float(np.max(hi - lo)) for b in boxes if b is not None for lo, hi in [b]]
        cell = max(0.05, float(np.median(sizes)) if sizes else 0.1)  # about one cell an edge
        index = cls(keys, boxes, cell)
        roadmap.box_index = index
        return index

    def _cells(self, lo, hi, limit: int):
        """The cells the box covers, or None when more than `limit`."""
        a = np.floor(np.asarray(lo) / self.cell).astype(np.int64)
        b = np.floor(np.asarray(hi) / self.cell).astype(np.int64)
        if int(np.prod(b - a + 1)) > limit:
            return None
        return [(int(x), int(y), int(z)) for x in range(a[0], b[0] + 1) for y in range(a[1], b[1] + 1)
                for z in range(a[2], b[2] + 1)]

    def meeting(self, boxes: np.ndarray) -> set:
        """The keys of the edges whose swept box overlaps one of `boxes` (K, 2, 3)."""
        out = set()
        for lo, hi in np.asarray(boxes, float).reshape(-1, 2, 3):
            cells = self._cells(lo, hi, 8 * self.MAX_CELLS)
            if cells is None:  # a change over the whole grid: every edge is a candidate
                candidates = set(self.boxes)
            else:
                candidates = set(self.unbounded).union(*(self.cells.get(c, ()) for c in cells))
            for k in candidates:
                box = self.boxes[k]
                if box is None or (np.all(box[0] <= hi) and np.all(box[1] >= lo)):
                    out.add(k)
        return out
