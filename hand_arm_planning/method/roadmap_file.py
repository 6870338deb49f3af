# SPDX-License-Identifier: BSD-3-Clause
"""A kept roadmap (method/roadmap_memory.py) saved to a file and loaded again: a static cell's
roadmap survives the process (`plan --roadmap FILE`, the node's `roadmap_file`).

The file (numpy's .npz: a zip of arrays, each with its CRC) holds the nodes (configurations,
palm coordinates, IK branches; which serve only as ends: a goal planned to), the certified
edges (their densified points, parameters, costs and swept boxes) and a fingerprint of what
they were certified for (the palm coordinates are the saving query's chart's: a query reads
them in its own, `roadmap_memory.in_chart`):

- the robot: the URDF's and the allowed pairs' SHA-256, the robot file's joints, palm, sight
  frame and IK;
- the world: every obstacle (type, size, pose, mesh);
- the query's constraint and margins: P_W, the minimum target distance, the padding, the
  target object and its padding;
- the parameters that shape nodes and edges (roadmap_memory.ROADMAP_KEYS).

`load_roadmap` checks the robot and the world against the system it is loaded for; the rest is
checked when a plan asks for the roadmap (its P_W and margins are known then). A file that does
not match, is truncated or corrupt is refused with a RoadmapFileError naming the file and what
differs; the planner then builds afresh. No ROS here.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hand_arm_planning.method.state_space import Edge
from hand_arm_planning.planning.prm import KeptRoadmap
from hand_arm_planning.yamlio import one_line, one_line_name

__all__ = ["ROADMAP_KEYS", "RoadmapFileError", "PlannerRoadmapFile",
           "LoadedRoadmap", "save_roadmap", "load_roadmap", "robot_fingerprint",
           "world_fingerprint", "query_fingerprint", "ROADMAP_FILE_FORMAT"]

ROADMAP_FILE_FORMAT = "hand_arm_planning/roadmap-v2"  # v2: the nodes that serve only as ends
# The parameters that shape the roadmap's nodes and edges: a change builds afresh.
ROADMAP_KEYS = ("constrained", "use_pmd", "pmd_file", "rho_x", "rho_alpha", "resolution", "max_joint_step",
                "hand_weight", "k_neighbors", "same_branch_neighbors", "goal_branch_only", "subspace_tolerance",
                "defer_interpolation", "lazy_cycles", "planner", "lazy")
MAX_BYTES = 512 * 1024 * 1024


class RoadmapFileError(ValueError):
    """A roadmap file that cannot serve: unreadable, truncated, corrupt, or made for another
    robot, world, constraint, margins or parameters (the message says which). `mismatch`: a
    roadmap file of this format made for something else (so writing a new roadmap over it
    loses nothing of another kind)."""

    def __init__(self, message: str, mismatch: bool = False):
        super().__init__(message)
        self.mismatch = mismatch


def _sha256(path) -> str:
    """The file's SHA-256, hashed again only when its size or modification time changed (every
    kept roadmap records the robot's: a plan should not read the URDF)."""
    path = Path(path)
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    digest = _DIGESTS.get(key)
    if digest is None:
        digest = _DIGESTS[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    return digest


_DIGESTS: dict = {}  # (path, size, mtime_ns) -> SHA-256 (_sha256)


def robot_fingerprint(system) -> dict:
    spec = system.robot
    return {"urdf_sha256": _sha256(system.model.urdf_path),
            "allowed_pairs_sha256": _sha256(spec.allowed_pairs_file) if spec.allowed_pairs_file else "",
            "arm_joints": list(spec.arm_joints), "hand_joints": list(spec.hand_joints),
            "palm_link": spec.palm_link, "sight_frame": spec.sight_frame, "ik": spec.ik,
            "robot_base": np.round(np.asarray(system.scene.robot_base, float), 9).tolist()}


def obstacle_entry(o) -> list:
    """An obstacle as comparable, JSON-able values: type, size, pose, mesh file and scale."""
    return [o.type, [round(float(v), 12) for v in o.size], np.round(np.asarray(o.pose, float), 12).tolist(),
            str(o.mesh_file or ""), [float(v) for v in (o.mesh_scale if o.mesh_scale is not None else ())]]


def world_fingerprint(system) -> dict:
    return {o.name: obstacle_entry(o) for o in system.scene.obstacles}


def query_fingerprint(problem) -> dict:
    cfg, m = problem.config, problem.local.margins
    return {"target_point": [round(float(v), 9) for v in problem.target],
            "min_target_distance": float(cfg.min_target_distance), "padding": float(m.padding),
            "target_padding": float(m.target_padding), "target_object": m.target,
            "parameters": {k: str(getattr(cfg, k)) for k in ROADMAP_KEYS}}


def differences(saved: dict, now: dict, prefix: str = "") -> list[str]:
    """The keys (dotted) whose values differ between two fingerprints, with both values short."""
    out = []
    for k in sorted(set(saved) | set(now)):
        a, b = saved.get(k, "<none>"), now.get(k, "<none>")
        if isinstance(a, dict) and isinstance(b, dict):
            out += differences(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(f"{prefix}{k}: the file's {one_line(json.dumps(a), 60)}, now {one_line(json.dumps(b), 60)}")
    return out


@dataclass
class LoadedRoadmap:
    """A roadmap read from a file: its fingerprint and the kept roadmap (edges without their
    refine functions, which the plan that adopts it gives them: `adopt`)."""

    path: Path
    fingerprint: dict
    roadmap: KeptRoadmap
    orientation: list  # per edge (a, b): True when its points run from node a to node b

    def refused_for(self, problem) -> str:
        """'' when the query may use it, else what differs (the constraint, margins, parameters;
        the world, which may have changed since the file was loaded)."""
        diff = differences(self.fingerprint["query"], query_fingerprint(problem)) + differences(
            self.fingerprint["world"], world_fingerprint(problem.system), "world.")
        return "; ".join(diff[:4]) + (f"; and {len(diff) - 4} more" if len(diff) > 4 else "")

    def adopt(self, problem) -> KeptRoadmap:
        """The roadmap with each edge's refine function from the problem's state space."""
        space = problem.local.space
        for ((a, b), edge), forward in zip(self.roadmap.edges.items(), self.orientation):
            first, second = (self.roadmap.nodes[a], self.roadmap.nodes[b]) if forward else \
                (self.roadmap.nodes[b], self.roadmap.nodes[a])
            edge.refine = space.refiner(first, second, edge.constrained)
        return self.roadmap


def save_roadmap(path, fingerprint: dict, roadmap: KeptRoadmap) -> Path:
    """Write a kept roadmap with its fingerprint ({robot, world, query}) to `path` (written to a
    temporary file and renamed: a reader sees the old file or the whole new one)."""
    path = Path(path)
    nodes = roadmap.nodes
    q = np.array([n.q for n in nodes], float).reshape(len(nodes), -1)
    palm = np.array([np.full(4, np.nan) if n.palm is None else np.asarray(n.palm, float) for n in nodes],
                    float).reshape(len(nodes), 4)
    branch = np.array([-1 if n.ik_branch is None else int(n.ik_branch) for n in nodes], np.int64)
    keys = np.array([np.asarray(k, float) for k in roadmap.keys], float).reshape(len(nodes), -1)
    pairs = list(roadmap.edges)
    edges = [roadmap.edges[e] for e in pairs]
    lengths = np.array([len(e.points) for e in edges], np.int64)
    points = np.concatenate([e.points for e in edges]) if edges else np.zeros((0, q.shape[1]))
    params = np.concatenate([np.asarray(e.params, float) if e.params is not None else
                             np.linspace(0, 1, len(e.points)) for e in edges]) if edges else np.zeros(0)
    forward = np.array([e.runs_from(q[a]) for (a, b), e in zip(pairs, edges)], bool)
    boxes = np.array([np.stack(getattr(e, "swept_box", None) or (np.full(3, np.nan), np.full(3, np.nan)))
                      for e in edges], float).reshape(len(edges), 2, 3)
    header = {"format": ROADMAP_FILE_FORMAT, "fingerprint": fingerprint, "nodes": len(nodes), "edges": len(edges)}
    arrays = dict(header=np.frombuffer(json.dumps(header).encode(), np.uint8), q=q, palm=palm, branch=branch,
                  keys=keys, pairs=np.array(pairs, np.int64).reshape(-1, 2), lengths=lengths, points=points,
                  params=params, costs=np.array([e.cost for e in edges], float),
                  constrained=np.array([e.constrained for e in edges], bool), forward=forward, boxes=boxes,
                  certified=np.array(sorted(roadmap.certified), np.int64).reshape(-1, 2),
                  end_only=np.array(list(roadmap.end_only), np.int64))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_roadmap(path, system) -> LoadedRoadmap:
    """Read a roadmap file for `system`: RoadmapFileError naming the file and what is wrong (not
    a file, too large, truncated or corrupt, another format, another robot or world)."""
    path = Path(path)
    where = f"roadmap file {one_line_name(path, 200)}"
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise RoadmapFileError(f"{where}: cannot be read: {one_line(exc, 200)}") from None
    if not path.is_file():
        raise RoadmapFileError(f"{where}: not a file")
    if size > MAX_BYTES:
        raise RoadmapFileError(f"{where}: {size} bytes, more than {MAX_BYTES}")
    raw = path.read_bytes()
    if not zipfile.is_zipfile(io.BytesIO(raw)):
        raise RoadmapFileError(f"{where}: not a roadmap file, or truncated (not a zip archive of arrays)")
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        header = json.loads(bytes(arrays["header"]).decode())
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError, UnicodeDecodeError) as exc:
        raise RoadmapFileError(f"{where}: truncated or corrupt ({one_line(exc, 120)})") from None
    if not isinstance(header, dict) or header.get("format") != ROADMAP_FILE_FORMAT:
        got = header.get("format") if isinstance(header, dict) else header
        older = isinstance(got, str) and got.startswith(ROADMAP_FILE_FORMAT.rsplit("-", 1)[0] + "-")
        # Another version's roadmap file is a roadmap for something else (replaced on save);
        # anything else is not ours (kept).
        raise RoadmapFileError(f"{where}: format {one_line(repr(got), 60)}, expected {ROADMAP_FILE_FORMAT}"
                               + (" (made by another version)" if older else ""), mismatch=older)
    fp = header.get("fingerprint")
    if not isinstance(fp, dict) or not all(isinstance(fp.get(k), dict) for k in ("robot", "world", "query")):
        raise RoadmapFileError(f"{where}: no fingerprint of the robot, world and query")
    for name, now in (("robot", robot_fingerprint(system)), ("world", world_fingerprint(system))):
        diff = differences(fp[name], now, f"{name}.")
        if diff:
            raise RoadmapFileError(f"{where}: made for another {name}: " + "; ".join(diff[:4])
                                   + (f"; and {len(diff) - 4} more" if len(diff) > 4 else ""), mismatch=True)
    try:
        roadmap, forward = _roadmap(arrays, system.model.dof)
    except (KeyError, ValueError, IndexError) as exc:
        raise RoadmapFileError(f"{where}: corrupt ({one_line(exc, 120)})") from None
    return LoadedRoadmap(path, fp, roadmap, forward)


def _roadmap(a: dict, dof: int) -> tuple[KeptRoadmap, list]:
    from hand_arm_planning.method.problem import Node

    q, palm, branch, keys = a["q"], a["palm"], a["branch"], a["keys"]
    n = len(q)
    if q.ndim != 2 or q.shape[1] != dof or palm.shape != (n, 4) or branch.shape != (n,) or len(keys) != n:
        raise ValueError(f"node arrays of the wrong shape (q {q.shape}, robot dof {dof})")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(keys))):
        raise ValueError("non-finite node values")
    nodes = [Node(q[i].copy(), None if np.isnan(palm[i]).any() else palm[i].copy(), "sample",
                  None if branch[i] < 0 else int(branch[i])) for i in range(n)]
    pairs, lengths, points, params = a["pairs"], a["lengths"], a["points"], a["params"]
    m = len(pairs)
    if lengths.shape != (m,) or lengths.sum() != len(points) or len(params) != len(points) or \
            points.shape[1:] != (dof,) or a["costs"].shape != (m,) or a["boxes"].shape != (m, 2, 3):
        raise ValueError("edge arrays of the wrong shape")
    if m and (pairs.min() < 0 or pairs.max() >= n or np.any(lengths < 2)):
        raise ValueError("edges naming nodes that are not there")
    if not np.all(np.isfinite(points)):
        raise ValueError("non-finite edge points")
    edges, start = {}, 0
    for (i, j), k, cost, constrained, box in zip(pairs, lengths, a["costs"], a["constrained"], a["boxes"]):
        e = Edge(points[start:start + k].copy(), float(cost), bool(constrained), status="valid",
                 params=params[start:start + k].copy())
        e.swept_box = None if np.isnan(box).any() else (box[0].copy(), box[1].copy())
        edges[(int(i), int(j))] = e
        start += k
    certified = {(int(i), int(j)) for i, j in a["certified"]}
    if not certified <= set(edges):
        raise ValueError("certified edges that are not edges")
    end_only = tuple(int(i) for i in a["end_only"])
    if any(not 0 <= i < n for i in end_only) or len(set(end_only)) != len(end_only):
        raise ValueError("end-only nodes that are not there, or named twice")
    return KeptRoadmap(nodes, [keys[i].copy() for i in range(n)], edges, certified, end_only), list(a["forward"])


class PlannerRoadmapFile:
    """A planner's roadmap file (`plan --roadmap FILE`, the node's `roadmap_file`): loaded into
    the planner's kept roadmap when it exists (refused: `warn` says what differs, the roadmap is
    built afresh), saved by `save()` after a plan. A file that is not a roadmap, or is truncated
    or corrupt, is never overwritten. log: has info(text) and warning(text) (an rclpy logger);
    `what` names the option in the messages; an empty path: no file (nothing loaded or saved)."""

    def __init__(self, path, planner, log, what: str = "roadmap_file"):
        self.path, self.planner = (Path(path) if path else None), planner
        self.info, self.warn = log.info, log.warning
        self.writable = self.path is not None
        if self.path is None or not self.path.exists():
            return
        try:
            loaded = planner.roadmaps.load(self.path, planner.system)
            self.info(f"{what} {self.path}: {len(loaded.roadmap.nodes)} nodes, "
                      f"{len(loaded.roadmap.certified)} certified edges loaded")
        except RoadmapFileError as exc:
            self.writable = exc.mismatch  # a roadmap for something else is replaced; another file is kept
            self.warn(f"{what}: {one_line(exc)}; the roadmap is built afresh"
                      + ("" if self.writable else f" and {self.path} is not overwritten"))

    def save(self) -> bool:
        """Write the planner's kept roadmap (True when written; a failure to write is warned)."""
        if not self.writable:
            return False
        try:
            return self.planner.roadmaps.save(self.path) is not None
        except OSError as exc:
            self.warn(f"{self.path}: cannot be written: {one_line(exc)}")
            return False
