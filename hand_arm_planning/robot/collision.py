# SPDX-License-Identifier: BSD-3-Clause
"""Collision checking and distances of the robot against a scene and against itself.

The primitives (box, cylinder, sphere, capsule) are checked by compiled kernels
(`robot/kernels/`, numba), per configuration in one call for a whole batch:
1. forward kinematics poses every collision primitive;
2. a bounding-sphere test and then a separating-axis test between the primitives' oriented
   boxes discard the pairs that cannot touch (the box test is exact for two boxes);
3. the rest is decided exactly: closed forms for sphere and capsule pairs, the cylinders'
   inscribed and circumscribed capsules, then GJK on the shapes' support functions.
The same kernels give distances (`clearance`, `geometry_clearance`, `self_clearance`): a
branch and bound over the pairs ordered by a cheap lower bound, exact (GJK to 1e-10 m) for the
pairs that decide, 0 in contact.
Meshes (obstacles or robot links) go through python-fcl, culled by their bounding boxes;
python-fcl is also the reference the kernels are tested against (test/test_collision.py).
Pairs of links that are adjacent in the kinematic tree (directly, or through links that
have no geometry) never collide; more allowed pairs can be listed in the config.
"""
from __future__ import annotations

import copy
import dataclasses
import threading
from dataclasses import dataclass
from pathlib import Path

import fcl
import numpy as np
from hand_arm_planning.robot.edges import MotionValidator
from hand_arm_planning.robot.kernels.fk import geometries_from_links, pose_geometries
from hand_arm_planning.robot.kernels.geometry import BOX, CAPSULE, CYLINDER, MESH, SPHERE
from hand_arm_planning.robot.kernels.grouped import group_clearance_batch
from hand_arm_planning.robot.mesh_approximation import fcl_mesh as _fcl_mesh, load_mesh as _load_mesh
from hand_arm_planning.robot.kernels.motion import step_displacements
from hand_arm_planning.robot.kernels.queries import (colliding_pair_mask, env_clearance_batch, in_collision_batch,
                                                     in_collision_posed, margins_kept_batch, min_distance_batch,
                                                     min_distance_over, pair_distance, self_distance_batch)
from hand_arm_planning.robot.kernels.warmup import warm_up
from hand_arm_planning.robot.motion_bound import MotionBound
from hand_arm_planning.robot.model import RobotModel
from hand_arm_planning.robot.scene import Scene
from hand_arm_planning.yamlio import excerpt, load_yaml, one_line_name

CATEGORIES = ("environment", "arm", "hand", "hand_arm")


def _kernel_params(kind, size, half):
    """The kernels' (type code, 3 parameters) of a primitive (see kernels/geometry.py)."""
    if kind == "box":
        return BOX, (size[0] / 2.0, size[1] / 2.0, size[2] / 2.0)
    if kind == "cylinder":
        return CYLINDER, (size[0], size[1] / 2.0, 0.0)
    if kind == "sphere":
        return SPHERE, (size[0], 0.0, 0.0)
    if kind == "capsule":
        return CAPSULE, (size[0], size[1] / 2.0, 0.0)
    return MESH, tuple(half)


@dataclass(frozen=True)
class ClearanceResult:
    """Per configuration: the minimum distance [m] between the robot and what was asked for
    (0 in contact; inf when nothing was checked), and the pair where it occurs (robot link,
    obstacle or link name; '' when nothing was checked)."""

    distance: np.ndarray  # (N,)
    link: list  # (N,) robot link names
    other: list  # (N,) obstacle names (environment) or link names (self-collision)


_PAIR_CODES = {"arm": 1, "hand": 2, "hand_arm": 3}
_WARMED_UP = []  # the kernels' cold start is paid once per process (see warm_up)


@dataclass(frozen=True)
class CollisionPair:
    """A pair found in collision: robot link against an obstacle or another link."""

    first: str
    second: str
    category: str

    def __str__(self):
        return f"{self.first} <-> {self.second}"


def _fcl_object(o):
    """A python-fcl object of scene obstacle `o` at its pose."""
    return fcl.CollisionObject(_fcl_geometry(o.type, o.size, o.mesh_file, o.mesh_scale),
                               fcl.Transform(o.pose[:3, :3], o.pose[:3, 3]))


def _fcl_geometry(kind, size, mesh_file=None, scale=(1, 1, 1)):
    if kind == "box":
        return fcl.Box(*size)
    if kind == "cylinder":
        return fcl.Cylinder(size[0], size[1])
    if kind == "sphere":
        return fcl.Sphere(size[0])
    if kind == "capsule":
        return fcl.Capsule(size[0], size[1])
    if kind == "mesh":
        return _fcl_mesh(*_load_mesh(mesh_file, scale))
    raise ValueError(f"unsupported geometry type {kind!r}")


def _half_extents(kind, size, mesh_file=None, scale=(1, 1, 1)):
    """Half extents and centre offset of a box that holds the primitive, in its own frame."""
    if kind == "box":
        return np.asarray(size, float) / 2.0, np.zeros(3)
    if kind == "cylinder":
        return np.array([size[0], size[0], size[1] / 2.0]), np.zeros(3)
    if kind == "sphere":
        return np.full(3, size[0]), np.zeros(3)
    if kind == "capsule":
        return np.array([size[0], size[0], size[1] / 2.0 + size[0]]), np.zeros(3)
    verts, _ = _load_mesh(mesh_file, scale)
    lo, hi = verts.min(0), verts.max(0)
    return (hi - lo) / 2.0, (hi + lo) / 2.0


def obb_overlap(ca, ra, ha, cb, rb, hb, eps=1e-9):
    """Separating-axis test of oriented boxes, batched over M pairs.

    c*: (M, 3) centres, r*: (M, 3, 3) rotations (columns = box axes), h*: (M, 3) half extents.
    Returns a bool (M,) that is False only where the boxes are certainly apart.
    """
    rot = np.einsum("mji,mjk->mik", ra, rb)  # B's axes in A's frame
    t = np.einsum("mji,mj->mi", ra, cb - ca)
    absr = np.abs(rot) + eps
    # A's face axes
    sep = np.any(np.abs(t) > ha + np.einsum("mij,mj->mi", absr, hb), axis=1)
    # B's face axes
    tb = np.einsum("mji,mj->mi", rot, t)
    sep |= np.any(np.abs(tb) > np.einsum("mji,mj->mi", absr, ha) + hb, axis=1)
    # Edge-edge axes a_i x b_j
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            proj = np.abs(t[:, i2] * rot[:, i1, j] - t[:, i1] * rot[:, i2, j])
            ra_ = ha[:, i1] * absr[:, i2, j] + ha[:, i2] * absr[:, i1, j]
            rb_ = hb[:, j1] * absr[:, i, j2] + hb[:, j2] * absr[:, i, j1]
            sep |= proj > ra_ + rb_
    return ~sep


def load_allowed_pairs(path) -> list[tuple[str, str]]:
    """`allowed_pairs: [[link_a, link_b], ...]` from a YAML file."""
    path = Path(path)
    data = load_yaml(path, "collision config")
    data = {} if data is None else data
    pairs = data.get("allowed_pairs", []) if isinstance(data, dict) else None
    if not isinstance(pairs, list):
        raise ValueError(f"collision config {path}: allowed_pairs must be a list of [link, link]")
    out = []
    for i, p in enumerate(pairs):
        if not (isinstance(p, list) and len(p) == 2 and all(isinstance(x, str) for x in p)):
            raise ValueError(f"collision config {path}: allowed_pairs[{i}] must be [link_a, link_b], got {excerpt(p)}")
        out.append((p[0], p[1]))
    return out


def _as_matrix(value, shape) -> np.ndarray:
    """A number or an array broadcast to `shape` as a C-contiguous float array (the array
    itself when it already is one: the per-point cutoffs of the hot paths)."""
    if type(value) is np.ndarray and value.shape == shape and value.dtype == np.float64 and value.flags.c_contiguous:
        return value
    if type(value) in (float, int):  # a number (the contact cutoff): one fill
        return np.full(shape, float(value))
    return np.ascontiguousarray(np.broadcast_to(np.asarray(value, float), shape))


def _is_static(model, link: str) -> bool:
    """Whether no joint moves `link` (every joint from it to the root is fixed)."""
    while link in model.parent_joint:
        joint = model.parent_joint[link]
        if joint.type != "fixed":
            return False
        link = joint.parent
    return True


class CollisionChecker:
    """Validity of configurations: collisions with the scene and self-collisions.

    `hand_links`: the links that belong to the hand (the robot file's palm and the links below
    it: robot/system.py passes them); they decide which self-collision category a pair falls
    in. Without it, the links whose names start with `hand_prefix` (the SAH's 'sah_': for
    tests that build a checker from a URDF alone).
    `padding` (in_collision, valid, is_valid): a distance (m) within which an obstacle counts
    as hit; `obstacle_padding` ({name: m}) overrides it per obstacle. Self-collision pairs
    never have padding.
    """

    categories = CATEGORIES

    def __init__(self, model: RobotModel, scene: Scene | None = None, allowed_pairs=(),
                 hand_prefix: str = "sah_", hand_links=None):
        self.model = model
        self.scene = scene or Scene(name="empty")
        self.base = np.ascontiguousarray(self.scene.robot_base, dtype=float)
        self._motion_bound_holder = []  # [MotionBound] once built; shared by with_obstacles' copies
        geoms = model.geometries
        if not geoms:
            raise ValueError(f"robot {model.name}: no collision geometry in the URDF")
        self._geom_link = np.array([model.link_index[g.link] for g in geoms], np.int64)
        self._geom_origin = np.stack([g.origin for g in geoms])
        self._geom_names = [g.link for g in geoms]
        half, off = zip(*(_half_extents(g.type, g.size, g.mesh_file, g.mesh_scale) for g in geoms))
        self._geom_half = np.array(half)
        # Box centre offset folded into the geometry origin (non-zero only for meshes).
        self._geom_box_origin = self._geom_origin.copy()
        self._geom_box_origin[:, :3, 3] += np.einsum("gij,gj->gi", self._geom_origin[:, :3, :3], np.array(off))
        self._geom_box_origin = np.ascontiguousarray(self._geom_box_origin)
        self._geom_radius = np.linalg.norm(self._geom_half, axis=1)
        # From the culling box back to the fcl object's frame (identity but for meshes, whose
        # vertices need not be centred on their box).
        self._box_to_fcl = np.tile(np.eye(4), (len(geoms), 1, 1))
        self._box_to_fcl[:, :3, 3] = -np.array(off)
        self._geom_fcl = [fcl.CollisionObject(_fcl_geometry(g.type, g.size, g.mesh_file, g.mesh_scale)
                                              if g.hull is None else _fcl_mesh(*g.hull)) for g in geoms]
        if hand_links is None:
            hand_links = {n for n in model.link_names if n.startswith(hand_prefix)}
        self.hand_links = frozenset(hand_links)
        self._geom_is_hand = np.array([g.link in self.hand_links for g in geoms])
        self._geom_is_static = np.array([_is_static(model, g.link) for g in geoms], bool)
        params = [_kernel_params(g.type, g.size, h) for g, h in zip(geoms, half)]
        self._geom_type = np.array([p[0] for p in params], np.int64)
        self._geom_par = np.array([p[1] for p in params], float).reshape(-1, 3)

        for a, b in allowed_pairs:
            for link in (a, b):
                if link not in model.link_index:
                    raise ValueError(f"allowed collision pair ({one_line_name(a)}, {one_line_name(b)}): unknown link "
                                     f"{excerpt(link)}")
        allowed = {frozenset(p) for p in allowed_pairs} | self._adjacent_pairs()
        self.allowed_pairs = allowed

        # Robot-robot pairs, with their category.
        si, sj, scat = [], [], []
        for i in range(len(geoms)):
            for j in range(i + 1, len(geoms)):
                li, lj = geoms[i].link, geoms[j].link
                if li == lj or frozenset((li, lj)) in allowed:
                    continue
                hi, hj = self._geom_is_hand[i], self._geom_is_hand[j]
                si.append(i)
                sj.append(j)
                scat.append("hand" if hi and hj else "arm" if not (hi or hj) else "hand_arm")
        self._self_i, self._self_j = np.array(si, np.int64), np.array(sj, np.int64)
        self._self_cat = np.array(scat)
        self._pairs = np.ascontiguousarray(np.stack([self._self_i, self._self_j], 1).reshape(-1, 2))
        self._pair_code = np.array([_PAIR_CODES[c] for c in scat], np.int64)
        self._mesh_self = [p for p in range(len(si)) if MESH in
                           (self._geom_type[si[p]], self._geom_type[sj[p]])]
        self._request = fcl.CollisionRequest()
        # The fcl objects are shared state (set pose, then collide): one thread at a time, so a
        # node can check a goal while its planning thread checks edges. Copies made by
        # `with_obstacles` share the robot's objects and so this lock.
        self._fcl_lock = threading.Lock()
        self._set_obstacles(self.scene.obstacles)
        if not _WARMED_UP:
            _WARMED_UP.append(warm_up())

    def _set_obstacles(self, obs):
        """The obstacle part: names, fcl objects, boxes and the kernels' arrays."""
        names = [o.name for o in obs]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"obstacle names must be unique; repeated: {dup}")
        self.obstacle_names = names
        self._obstacle_index = {n: i for i, n in enumerate(names)}
        self._obs_fcl, centres, rots, halves, types, pars, poses = [], [], [], [], [], [], []
        for o in obs:
            h, off = _half_extents(o.type, o.size, o.mesh_file, o.mesh_scale)
            geom = _fcl_geometry(o.type, o.size, o.mesh_file, o.mesh_scale)
            self._obs_fcl.append(fcl.CollisionObject(geom, fcl.Transform(o.pose[:3, :3], o.pose[:3, 3])))
            centre = o.pose[:3, 3] + o.pose[:3, :3] @ off
            centres.append(centre)
            rots.append(o.pose[:3, :3])
            halves.append(h)
            code, par = _kernel_params(o.type, o.size, h)
            types.append(code)
            pars.append(par)
            box_pose = np.array(o.pose, float)
            box_pose[:3, 3] = centre
            poses.append(box_pose)
        self._obs = list(obs)
        self._obs_centre = np.array(centres).reshape(-1, 3)
        self._obs_rot = np.array(rots).reshape(-1, 3, 3)
        self._obs_half = np.array(halves).reshape(-1, 3)
        self._obs_radius = np.linalg.norm(self._obs_half, axis=1)
        self._obs_type = np.array(types, np.int64)
        self._obs_par = np.array(pars, float).reshape(-1, 3)
        self._obs_pose = np.ascontiguousarray(np.array(poses, float).reshape(-1, 4, 4))
        self._mesh_env = [(g, o) for g in range(len(self._geom_type)) for o in range(len(obs))
                          if MESH in (self._geom_type[g], self._obs_type[o])]
        self._mask_cache = {}
        self._fixed = None  # `_fixed_distances`, computed when first asked

    def _fixed_distances(self) -> np.ndarray:
        """(G, O) max(distance, 0) of each fixed primitive (a base no joint moves) to each
        obstacle, the same in every configuration; -1 for the others (and meshes): the
        distance queries take these instead of computing them at every configuration (a base
        standing a few mm above the floor needed an exact distance at each)."""
        if self._fixed is None:
            fixed = np.full((len(self._geom_type), len(self.obstacle_names)), -1.0)
            static = np.flatnonzero(self._geom_is_static & (self._geom_type != MESH))
            if len(static):
                gp = self.geometry_poses(np.clip(np.zeros(self.model.dof), self.model.lower, self.model.upper)[None])[0]
                for g in static:
                    for o in np.flatnonzero(self._obs_type != MESH):
                        fixed[g, o] = max(pair_distance(self._geom_type[g], self._geom_par[g], gp[g], self._obs_type[o],
                                                        self._obs_par[o], self._obs_pose[o]), 0.0)
            self._fixed = np.ascontiguousarray(fixed)
        return self._fixed

    def with_obstacles(self, obstacles, scene: Scene | None = None) -> "CollisionChecker":
        """A checker for the same robot in a world with exactly these obstacles (a list of
        `scene.Obstacle`): the robot's geometry, allowed pairs, fcl objects and fcl lock are
        shared, only the obstacle arrays are built. `scene`: the scene the new checker
        reports (default: this one's with the new obstacles)."""
        obstacles = list(obstacles)
        new = copy.copy(self)
        new.scene = scene if scene is not None else dataclasses.replace(self.scene, obstacles=obstacles)
        new._set_obstacles(obstacles)
        return new

    @property
    def motion_bound(self):
        """The robot's `edges.MotionBound` (bounds of how far the primitives move along a
        joint-space step), built on first use. It depends on the robot only, so the checkers
        `with_obstacles` makes share it (a shallow copy shares the holder)."""
        holder = self._motion_bound_holder
        if not holder:
            holder.append(MotionBound(self))
        return holder[0]

    def _adjacent_pairs(self) -> set:
        """Links joined by a joint, or by a chain of links that carry no geometry."""
        with_geom = {g.link for g in self.model.geometries}
        parent_of = {j.child: j.parent for j in self.model.joints}
        pairs = set()
        for link in with_geom:
            p = parent_of.get(link)
            while p is not None:
                if p in with_geom:
                    pairs.add(frozenset((link, p)))
                    break
                p = parent_of.get(p)
        # Siblings through geometry-less links (e.g. two fingers on one knuckle) stay checked.
        return pairs

    # ------------------------------------------------------------------ internals
    @property
    def geometry_links(self) -> list[str]:
        """The link of each collision primitive (the G axis of `geometry_poses`, `geometry_clearance`)."""
        return list(self._geom_names)

    def geometry_poses(self, q) -> np.ndarray:
        """(N, G, 4, 4) world poses of the collision boxes (the primitives' frames; for a mesh
        the centre of its bounding box)."""
        q = np.ascontiguousarray(self.model.check_configuration(q, batch=True))
        out = np.empty((q.shape[0], len(self._geom_link), 4, 4))
        m = self.model
        pose_geometries(q, self.base, *m.fk_tables,
                        len(m.link_names), self._geom_link, self._geom_box_origin, out)
        return out

    def link_poses(self, q) -> np.ndarray:
        """(N, L, 4, 4) world poses of every link (the model's FK in the scene's base frame)."""
        return self.model.fk(np.atleast_2d(q), self.base)

    def geometry_poses_from_links(self, link_poses) -> np.ndarray:
        """geometry_poses from the (N, L, 4, 4) result of link_poses (saves a second FK)."""
        lp = np.ascontiguousarray(link_poses, dtype=float)
        if lp.ndim != 4 or lp.shape[1:] != (len(self.model.link_names), 4, 4):
            raise ValueError(f"link_poses must have shape (N, {len(self.model.link_names)}, 4, 4), got {lp.shape}")
        out = np.empty((lp.shape[0], len(self._geom_link), 4, 4))
        geometries_from_links(lp, self._geom_link, self._geom_box_origin, out)
        return out

    def _check_categories(self, categories):
        if isinstance(categories, str):
            categories = (categories,)
        categories = frozenset(categories)
        unknown = categories - set(CATEGORIES)
        if unknown:
            raise ValueError(f"unknown collision categories {sorted(unknown)}; known: {CATEGORIES}")
        return categories

    def _masks(self, categories):
        """(env_geoms (G,) bool, pair_on (P,) bool) for a set of categories (cached)."""
        cats = self._check_categories(categories)
        masks = self._mask_cache.get(cats)
        if masks is None:
            env = np.full(len(self._geom_type), "environment" in cats)
            codes = [_PAIR_CODES[c] for c in cats if c in _PAIR_CODES]
            pair_on = np.isin(self._pair_code, codes) if codes else np.zeros(len(self._pair_code), bool)
            masks = self._mask_cache[cats] = (env, np.ascontiguousarray(pair_on), cats)
        return masks

    def _margins(self, padding, obstacle_padding, exclude=()):
        """Per obstacle the margin of `in_collision` (negative: skipped)."""
        pad = float(padding)
        if not (np.isfinite(pad) and pad >= 0):
            raise ValueError(f"padding must be a finite distance >= 0 m, got {excerpt(padding)}")
        margin = np.full(len(self.obstacle_names), pad)
        for name, value in (obstacle_padding or {}).items():
            value = float(value)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"obstacle_padding[{name!r}] must be a finite distance >= 0 m, got {value!r}")
            margin[self._obstacle(name, "obstacle_padding")] = value
        for name in exclude:
            margin[self._obstacle(name, "exclude_obstacles")] = -1.0
        return margin

    def _obstacle(self, name, what):
        try:
            return self._obstacle_index[name]
        except KeyError:
            raise ValueError(f"{what}: unknown obstacle {name!r}; the scene has {self.obstacle_names}") from None

    def _pose_fcl(self, gp_k, g):
        pa = gp_k[g] @ self._box_to_fcl[g]
        obj = self._geom_fcl[g]
        obj.setTransform(fcl.Transform(pa[:3, :3], pa[:3, 3]))
        return obj

    def _mesh_pairs(self, gp_k, env_on, pair_on, margin):
        """The mesh pairs of one configuration (through fcl) that collide: list of
        (kind, a, b), kind 0 = primitive a vs obstacle b, 1 = self pair index a. env_on: a bool
        (every primitive against the obstacles, or none) or (G,) per primitive."""
        hits = []
        env_on = np.broadcast_to(np.asarray(env_on, bool), (len(self._geom_type),))
        with self._fcl_lock:
            for g, o in self._mesh_env:
                if not env_on[g] or margin[o] < 0:
                    continue
                d = np.linalg.norm(gp_k[g, :3, 3] - self._obs_centre[o])
                if d > self._geom_radius[g] + self._obs_radius[o] + margin[o]:
                    continue
                if not obb_overlap(gp_k[g, :3, 3][None], gp_k[g, :3, :3][None], self._geom_half[g][None] + margin[o],
                                   self._obs_centre[o][None], self._obs_rot[o][None], self._obs_half[o][None])[0]:
                    continue
                a, b = self._pose_fcl(gp_k, g), self._obs_fcl[o]
                if margin[o] > 0:
                    hit = fcl.distance(a, b, fcl.DistanceRequest(), fcl.DistanceResult()) <= margin[o]
                else:
                    hit = fcl.collide(a, b, self._request, fcl.CollisionResult()) > 0
                if hit:
                    hits.append((0, g, o))
            for p in self._mesh_self:
                if not pair_on[p]:
                    continue
                i, j = self._self_i[p], self._self_j[p]
                if np.linalg.norm(gp_k[i, :3, 3] - gp_k[j, :3, 3]) > self._geom_radius[i] + self._geom_radius[j]:
                    continue
                if fcl.collide(self._pose_fcl(gp_k, i), self._pose_fcl(gp_k, j), self._request,
                               fcl.CollisionResult()) > 0:
                    hits.append((1, p, p))
        return hits

    # ------------------------------------------------------------------ public API
    def in_collision(self, q, categories=CATEGORIES, geometry_poses=None, padding=0.0,
                     obstacle_padding=None, environment_geometries=None, exclude_obstacles=()) -> np.ndarray:
        """Bool (N,) for a batch q (N, dof): True where some pair collides (or an obstacle is
        closer than its padding).

        geometry_poses: the (N, G, 4, 4) result of `geometry_poses(q)` if the caller has it;
        environment_geometries: (G,) bool, the primitives checked against the obstacles (None:
        all; e.g. the arm alone, without the hand); exclude_obstacles: names not checked."""
        env, pair_on, cats = self._masks(categories)
        if environment_geometries is not None:
            env = np.ascontiguousarray(env & np.asarray(environment_geometries, bool))
        q = np.ascontiguousarray(self.model.check_configuration(q, batch=True))
        margin = self._margins(padding, obstacle_padding, exclude_obstacles) \
            if (padding or obstacle_padding or len(exclude_obstacles)) else self._zero_margin()
        out = np.empty(q.shape[0], bool)
        m = self.model
        if geometry_poses is None:
            if self._mesh_env or self._mesh_self:
                geometry_poses = self.geometry_poses(q)
            else:
                in_collision_batch(q, self.base, *m.fk_tables,
                                   len(m.link_names), self._geom_link, self._geom_box_origin,
                                   self._geom_type, self._geom_par, self._geom_radius,
                                   self._obs_type, self._obs_par, self._obs_pose, self._obs_radius,
                                   margin, env, self._pairs, pair_on, out)
                return out
        gp = np.ascontiguousarray(geometry_poses, dtype=float)
        if gp.shape != (q.shape[0], len(self._geom_link), 4, 4):
            raise ValueError(f"geometry_poses must have shape ({q.shape[0]}, {len(self._geom_link)}, 4, 4), "
                             f"got {gp.shape}")
        in_collision_posed(gp, self._geom_type, self._geom_par, self._geom_radius,
                           self._obs_type, self._obs_par, self._obs_pose, self._obs_radius,
                           margin, env, self._pairs, pair_on, out)
        if self._mesh_env or self._mesh_self:
            env_on = env if "environment" in cats else False
            for k in np.flatnonzero(~out):
                if self._mesh_pairs(gp[k], env_on, pair_on, margin):
                    out[k] = True
        return out

    def _zero_margin(self):
        z = self._mask_cache.get("zero_margin")
        if z is None:
            z = self._mask_cache["zero_margin"] = np.zeros(len(self.obstacle_names))
        return z

    def valid(self, q, categories=CATEGORIES, padding=0.0, obstacle_padding=None,
              environment_geometries=None, exclude_obstacles=()) -> np.ndarray:
        """Bool (N,): within joint limits and collision-free (in_collision's options)."""
        q = self.model.check_configuration(q, batch=True)
        ok = self.model.within_limits(q)
        opts = {"padding": padding, "obstacle_padding": obstacle_padding,
                "environment_geometries": environment_geometries, "exclude_obstacles": exclude_obstacles}
        if ok.all():
            return ~self.in_collision(q, categories, **opts)
        if np.any(ok):
            ok[ok] = ~self.in_collision(q[ok], categories, **opts)
        return ok

    def is_valid(self, q, categories=CATEGORIES, padding=0.0, obstacle_padding=None) -> bool:
        """One configuration (dof,): within limits and collision-free."""
        q = self.model.check_configuration(q)
        return bool(self.valid(q[None], categories, padding, obstacle_padding)[0])

    def colliding_pairs(self, q, categories=CATEGORIES, geometry_poses=None) -> list[CollisionPair]:
        """Every colliding pair of one configuration, by link and obstacle names
        (geometry_poses: its (G, 4, 4) primitives' poses, if the caller has them)."""
        env, pair_on, cats = self._masks(categories)
        q = self.model.check_configuration(q)
        gp = self.geometry_poses(q[None]) if geometry_poses is None else self._posed(None, geometry_poses[None])
        env_hit = np.zeros((len(self._geom_type), len(self.obstacle_names)), bool)
        self_hit = np.zeros(len(self._pair_code), bool)
        colliding_pair_mask(gp[0], self._geom_type, self._geom_par, self._geom_radius,
                            self._obs_type, self._obs_par, self._obs_pose, self._obs_radius,
                            self._zero_margin(), env, self._pairs, pair_on, env_hit, self_hit)
        for kind, a, b in self._mesh_pairs(gp[0], "environment" in cats, pair_on, self._zero_margin()):
            if kind == 0:
                env_hit[a, b] = True
            else:
                self_hit[a] = True
        pairs = []
        for g, o in zip(*np.nonzero(env_hit)):
            pair = CollisionPair(self._geom_names[g], self.obstacle_names[o], "environment")
            if pair not in pairs:
                pairs.append(pair)
        for p in np.flatnonzero(self_hit):
            pair = CollisionPair(self._geom_names[self._self_i[p]], self._geom_names[self._self_j[p]],
                                 str(self._self_cat[p]))
            if pair not in pairs:
                pairs.append(pair)
        return pairs

    # -------------------------------------------------- one-off python-fcl queries (picks, places)
    def nearest_obstacle_point(self, g: int, pose, obstacle: str) -> list | None:
        """The point of scene obstacle `obstacle` nearest to robot primitive g at world pose
        `pose` (4x4), by python-fcl; None for a mesh primitive."""
        geometry = self.model.geometries[g]
        if geometry.type == "mesh":
            return None
        o = next(o for o in self.scene.obstacles if o.name == obstacle)
        pose = np.asarray(pose, float)
        a = fcl.CollisionObject(_fcl_geometry(geometry.type, geometry.size), fcl.Transform(pose[:3, :3], pose[:3, 3]))
        result = fcl.DistanceResult()
        fcl.distance(a, _fcl_object(o), fcl.DistanceRequest(enable_nearest_points=True), result)
        return [float(v) for v in result.nearest_points[1]]

    @staticmethod
    def obstacles_touch(a, b) -> bool:
        """Whether two scene obstacles (scene.Obstacle) touch or overlap, by python-fcl."""
        return bool(fcl.collide(_fcl_object(a), _fcl_object(b), fcl.CollisionRequest(), fcl.CollisionResult()))

    def describe(self, q) -> str:
        """'' for a valid configuration, else what is wrong (limits, then colliding pairs)."""
        problems = self.model.limit_violations(q)
        pairs = self.colliding_pairs(q)
        if pairs:
            problems.append("in collision: " + ", ".join(str(p) for p in pairs))
        return "; ".join(problems)

    # ------------------------------------------------------------------ geometry and edges
    def obstacle_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (O, 3) each: the world axis-aligned boxes around the obstacles (their
        culling boxes: a mesh's too)."""
        reach = np.einsum("oij,oj->oi", np.abs(self._obs_rot), self._obs_half)
        return self._obs_centre - reach, self._obs_centre + reach

    @property
    def geometry_half_extents(self) -> np.ndarray:
        """(G, 3) half extents of each primitive's box (exact for boxes, bounding otherwise)."""
        return self._geom_half.copy()

    @property
    def geometry_radius(self) -> np.ndarray:
        """(G,) circumradius of each primitive's box: no point of the primitive is farther
        from the box centre (the position part of `geometry_poses`)."""
        return self._geom_radius.copy()

    @property
    def geometry_is_hand(self) -> np.ndarray:
        """(G,) True for the hand's primitives."""
        return self._geom_is_hand.copy()

    @property
    def geometry_is_static(self) -> np.ndarray:
        """(G,) True for the primitives that no joint moves (the robot's fixed base)."""
        return self._geom_is_static.copy()

    def displacement_bound(self, q_points=None, geometry_poses=None) -> np.ndarray:
        """(N-1,) per step of a sequence of N configurations: an upper bound of how far any
        point of any primitive's box lies from where it was at the previous configuration
        (box centre displacement + rotation angle x the box's circumradius).

        Pass q_points (N, dof) or their `geometry_poses` (N, G, 4, 4)."""
        gp = self.geometry_poses(q_points) if geometry_poses is None else self._posed(None, geometry_poses)
        out = np.zeros(max(len(gp) - 1, 0))
        step_displacements(gp, self._geom_radius, out)
        return out

    # ------------------------------------------------------------------ edges (robot/edges.py)
    def motion_validator(self, margins=None) -> MotionValidator:
        """The motion validator with these `edges.Margins` (None: margin 0, contact-free only):
        certify_edges, edge_valid, certify_path, points_ok, ... (robot/edges.py)."""
        return MotionValidator(self, margins)

    # ------------------------------------------------------------------ distances
    # Distances come from the compiled kernels: a cheap lower bound per pair (bounding
    # spheres, each sphere against the other's box), then exact distances in increasing order
    # of the bound only where the question asked (`cutoff`, or the running minimum) needs
    # them: closed forms for sphere/capsule pairs, GJK (to 1e-10 m) for the others. Meshes go
    # through fcl.distance. DISTANCE_TOLERANCE is subtracted from every distance so that
    # each value is a lower bound of the true one (GJK's round-off); contact is 0.
    DISTANCE_TOLERANCE = 1e-9  # m

    @property
    def self_pairs(self) -> list[tuple[str, str, str]]:
        """The checked robot-robot pairs: (link_a, link_b, category), in the order of the
        self-pair axis of `self_clearance`."""
        named = self.__dict__.get("_self_pairs_named")
        if named is None:  # built once: every motion validator and report asks
            named = tuple((self._geom_names[a], self._geom_names[b], str(c))
                          for a, b, c in zip(self._self_i, self._self_j, self._self_cat))
            self._self_pairs_named = named
        return list(named)

    def self_pair_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """(P,) geometry indices of both primitives of each checked self pair."""
        return self._self_i.copy(), self._self_j.copy()

    def padding_matrix(self, padding=0.0, exclude_obstacles=()) -> np.ndarray:
        """(G, O) margin of each robot primitive against each obstacle: `padding` (a number,
        or a (G, O) array), +inf (not checked) for the obstacles named in exclude_obstacles."""
        pad = np.broadcast_to(np.asarray(padding, float), (len(self._geom_names), len(self.obstacle_names))).copy()
        for name in exclude_obstacles:
            pad[:, self._obstacle(name, "exclude_obstacles")] = np.inf
        return pad

    def padding_only(self, name: str, padding=0.0) -> np.ndarray:
        """(G, O) margins that check obstacle `name` alone (`padding`; the others +inf)."""
        return self.padding_matrix(padding, [n for n in self.obstacle_names if n != name])

    def _posed(self, q, geometry_poses):
        if geometry_poses is None:
            if q is None:
                raise ValueError("pass q or geometry_poses")
            return self.geometry_poses(q)
        gp = np.ascontiguousarray(geometry_poses, dtype=float)
        if gp.ndim != 4 or gp.shape[1:] != (len(self._geom_link), 4, 4):
            raise ValueError(f"geometry_poses must have shape (N, {len(self._geom_link)}, 4, 4), got {gp.shape}")
        return gp

    def _fcl_pair_distance(self, gp_k, a, b, kind) -> float:
        """fcl distance (>= 0) of primitive a against obstacle b (kind 0) or primitive b."""
        with self._fcl_lock:
            oa = self._pose_fcl(gp_k, a)
            ob = self._obs_fcl[b] if kind == 0 else self._pose_fcl(gp_k, b)
            d = fcl.distance(oa, ob, fcl.DistanceRequest(), fcl.DistanceResult())
        return max(float(d), 0.0)

    def geometry_clearance(self, q=None, padding=0.0, cutoff=np.inf, geometry_poses=None):
        """Per configuration and primitive, the clearance to the environment minus the margin.

        q (N, dof) or geometry_poses (N, G, 4, 4); padding: a number or (G, O) margins
        (`padding_matrix`; +inf: obstacle not checked); cutoff: a number or (N, G): where
        the value is below it, it is exact, elsewhere it is a lower bound >= cutoff (so
        callers asking "is it at least c?" pay exact distances only near c).

        Returns (clearance (N, G), index of the nearest obstacle (N, G); inf and 0 where no
        obstacle is checked)."""
        gp = self._posed(q, geometry_poses)
        n, g_count = gp.shape[:2]
        pad = np.ascontiguousarray(padding if np.ndim(padding) == 2 else self.padding_matrix(padding), dtype=float)
        if pad.shape != (g_count, len(self.obstacle_names)):
            raise ValueError(f"padding must be a number or a ({g_count}, {len(self.obstacle_names)}) matrix, "
                             f"got shape {pad.shape}")
        cut = _as_matrix(cutoff, (n, g_count))
        env = np.empty((n, g_count))
        nearest = np.empty((n, g_count), np.int64)
        env_clearance_batch(gp, self._geom_type, self._geom_par, self._geom_radius, self._obs_type,
                            self._obs_par, self._obs_pose, self._obs_radius, pad, cut, self._fixed_distances(),
                            env, nearest)
        for g, o in self._mesh_env:
            if np.isfinite(pad[g, o]):
                # A lower bound first (the primitive's bounding sphere against the obstacle's box):
                # fcl runs only where the mesh may be nearer than the cutoff and than the rest.
                local = (gp[:, g, :3, 3] - self._obs_centre[o]) @ self._obs_rot[o]
                lb = np.maximum(np.linalg.norm(np.maximum(np.abs(local) - self._obs_half[o], 0.0), axis=1)
                                - self._geom_radius[g], 0.0) - pad[g, o]
                near = lb < np.minimum(cut[:, g], env[:, g])
                far = ~near & (lb < env[:, g])
                env[far, g], nearest[far, g] = lb[far], o  # a bound >= the cutoff
                for k in np.flatnonzero(near):
                    v = self._fcl_pair_distance(gp[k], g, o, 0) - pad[g, o]
                    if v < env[k, g]:
                        env[k, g], nearest[k, g] = v, o
        env -= self.DISTANCE_TOLERANCE
        nearest[nearest < 0] = 0
        return env, nearest

    def margins_kept(self, q, padding, contact: float, collision_categories=None) -> np.ndarray | None:
        """(N,) for configurations q (N, dof): True where every primitive's clearance to every
        obstacle less its padding (G, O) (`geometry_clearance`) and every checked self pair's
        distance (`self_clearance`), both at the cutoff `contact`, are above 0, and (with
        `collision_categories`) `in_collision` in those categories is False: one compiled pass
        from the configurations, each stopping at its first offence (joint limits not tested).
        None with meshes (fcl): the caller asks those queries then."""
        if self._mesh_env or self._mesh_self:
            return None
        q = np.ascontiguousarray(self.model.check_configuration(q, batch=True))
        pad = np.ascontiguousarray(padding, dtype=float)
        if pad.shape != (len(self._geom_link), len(self.obstacle_names)):
            raise ValueError(f"padding must be a ({len(self._geom_link)}, {len(self.obstacle_names)}) matrix, "
                             f"got shape {pad.shape}")
        collisions = collision_categories is not None
        env, pair_on, _ = self._masks(collision_categories if collisions else ())
        m = self.model
        out = np.empty(len(q), bool)
        margins_kept_batch(q, self.base, *m.fk_tables, len(m.link_names), self._geom_link, self._geom_box_origin,
                           self._geom_type, self._geom_par, self._geom_radius, self._obs_type, self._obs_par,
                           self._obs_pose, self._obs_radius, collisions, self._zero_margin(),
                           np.ascontiguousarray(env), np.ascontiguousarray(pair_on), pad, self._fixed_distances(),
                           self._pairs, float(contact), self.DISTANCE_TOLERANCE, out)
        return out

    def group_clearance(self, q, obstacle: str, group, select, cutoff=np.inf, frames=None, pairs=(), groups=None):
        """Per configuration, each group of primitives' (a hand's fingers') clearance to one obstacle.

        q (N, dof); group (G,) int: each primitive's group (-1: none); select (N, G) bool: the
        primitives counted; frames (N, 4, 4) or None: the robot moved rigidly by them (the
        palm's virtual poses); pairs: indices into `self_pairs` whose contact blocks both
        primitives' groups; groups: how many (F; None: the largest in `group` + 1).

        Returns (dist (N, F): per group the minimum of `geometry_clearance` over its selected
        primitives (exact below cutoff, else a lower bound >= cutoff; inf: none selected), -1.0
        where one is selected and a blocking pair touches; arg (N, F): that primitive, -1 where
        none is selected). One compiled pass (kernels/grouped.py) but with meshes (fcl): what no
        selected primitive needs is not computed, or only bounded: the grasp closing asks
        thousands of these, most of them about one finger or two."""
        o = self._obstacle(obstacle, "obstacle")
        group = np.ascontiguousarray(group, np.int64)
        q = self.model.check_configuration(q, batch=True)
        n, n_g = len(q), len(self._geom_link)
        select = np.ascontiguousarray(np.broadcast_to(np.asarray(select, bool), (n, n_g)) & (group >= 0))
        pairs = np.asarray(pairs, np.int64).reshape(-1)
        n_f = (int(group.max()) + 1 if len(group) else 0) if groups is None else int(groups)
        frames = np.tile(np.eye(4), (n, 1, 1)) if frames is None else np.ascontiguousarray(frames, float)
        gp = self.geometry_poses(q)
        involved = np.concatenate([np.flatnonzero(group >= 0), self._self_i[pairs], self._self_j[pairs]])
        dist, arg = np.empty((n, n_f)), np.empty((n, n_f), np.int64)
        if self._obs_type[o] != MESH and not (self._geom_type[involved] == MESH).any():
            group_clearance_batch(gp, frames, self._geom_type, self._geom_par, self._geom_radius, self._obs_type,
                                  self._obs_par, self._obs_pose, self._obs_radius, o, group, select, float(cutoff),
                                  np.ascontiguousarray(self._pairs[pairs].reshape(-1, 2)), self.DISTANCE_TOLERANCE,
                                  dist, arg)
            return dist, arg
        # Meshes (fcl): the general queries, what no asked group needs only bounded (cutoff -inf).
        gp = frames[:, None] @ gp
        pad = np.full((n_g, len(self.obstacle_names)), np.inf)
        pad[group >= 0, o] = 0.0
        d = self.geometry_clearance(geometry_poses=gp, padding=pad, cutoff=np.where(select, float(cutoff), -np.inf))[0]
        d = np.where(select, d, np.inf)
        dist[:], arg[:] = np.inf, -1
        for f in range(n_f):
            members = np.flatnonzero(group == f)
            if len(members):
                near = members[np.argmin(d[:, members], axis=1)]
                dist[:, f] = d[np.arange(n), near]
                arg[:, f] = np.where(np.isfinite(dist[:, f]), near, -1)
        if len(pairs):
            asked = arg >= 0
            ga, gb = group[self._self_i[pairs]], group[self._self_j[pairs]]
            rel = (np.where(ga >= 0, asked[:, np.maximum(ga, 0)], False)
                   | np.where(gb >= 0, asked[:, np.maximum(gb, 0)], False))
            touching = rel & (self.self_clearance(geometry_poses=gp, pairs=pairs,
                                                  cutoff=np.where(rel, 1e-9, -np.inf)) <= 0)
            for f in range(n_f):
                hit = (ga == f) | (gb == f)
                dist[touching[:, hit].any(axis=1) & asked[:, f], f] = -1.0
        return dist, arg

    def self_clearance(self, q=None, pairs=None, cutoff=np.inf, geometry_poses=None) -> np.ndarray:
        """(N, P') distances of the checked self pairs `pairs` (indices into `self_pairs`;
        default: all), exact where below cutoff (a number or (N, P')), else lower bounds >= cutoff."""
        gp = self._posed(q, geometry_poses)
        if pairs is None:  # every pair: the kernel's array as it is (the certifiers' case, many calls)
            sel = self._pairs
        else:
            pairs = np.asarray(pairs, np.int64).reshape(-1)
            sel = np.ascontiguousarray(self._pairs[pairs].reshape(-1, 2))
        cut = _as_matrix(cutoff, (gp.shape[0], len(sel)))
        out = np.empty((gp.shape[0], len(sel)))
        self_distance_batch(gp, self._geom_type, self._geom_par, self._geom_radius, sel, cut, out)
        if self._mesh_self:  # the mesh pairs through fcl (most robots have none: no loop over the pairs)
            pairs = np.arange(len(self._self_i)) if pairs is None else pairs
            for col in np.flatnonzero(np.isin(pairs, self._mesh_self)):
                p = pairs[col]
                for k in range(gp.shape[0]):
                    out[k, col] = self._fcl_pair_distance(gp[k], self._self_i[p], self._self_j[p], 1)
        out -= self.DISTANCE_TOLERANCE
        return out

    def point_distances(self, point) -> np.ndarray:
        """(O,) distance of a world point to each obstacle (0 inside it)."""
        point = np.asarray(point, float)
        probe = np.eye(4)
        probe[:3, 3] = point
        out = np.empty(len(self.obstacle_names))
        for o in range(len(out)):
            if self._obs_type[o] == MESH:
                obj = fcl.CollisionObject(fcl.Sphere(1e-9), fcl.Transform(np.eye(3), point))
                with self._fcl_lock:
                    out[o] = fcl.distance(obj, self._obs_fcl[o], fcl.DistanceRequest(), fcl.DistanceResult())
            else:
                out[o] = pair_distance(SPHERE, (0.0, 0.0, 0.0), probe, self._obs_type[o],
                                       self._obs_par[o], self._obs_pose[o])
        return np.maximum(out, 0.0)

    def _clearance_masks(self, categories, exclude_obstacles, exclude_links):
        """(robot primitives tested against obstacles, self pairs on, obstacles on)."""
        env, pair_on, cats = self._masks(categories)
        env_on = np.full(len(self.obstacle_names), "environment" in cats)
        for name in exclude_obstacles:
            env_on[self._obstacle(name, "exclude_obstacles")] = False
        if exclude_links:
            env = env.copy()
            for link in exclude_links:
                if link not in self.model.link_index:
                    raise ValueError(f"exclude_links: unknown link {link!r}")
                env[[g for g, name in enumerate(self._geom_names) if name == link]] = False
        return env, pair_on, env_on

    def min_clearance(self, q, categories=("environment",), exclude_obstacles=(), exclude_links=(),
                      geometry_poses=None):
        """The smallest `clearance` over the configurations q (N, dof): (distance, link, other,
        index of the first configuration where it occurs); (inf, '', '', -1) when nothing is
        checked. One branch and bound over the whole sequence: what a path's minimum needs,
        at a fraction of the per-configuration values' cost. geometry_poses: `geometry_poses(q)`
        if the caller has them."""
        q = np.ascontiguousarray(self.model.check_configuration(q, batch=True))
        gp = self._posed(q, geometry_poses)
        env, pair_on, env_on = self._clearance_masks(categories, exclude_obstacles, exclude_links)
        info = np.empty(4, np.int64)
        best = min_distance_over(gp, self._geom_type, self._geom_par, self._geom_radius, self._obs_type,
                                 self._obs_par, self._obs_pose, self._obs_radius, env_on, env,
                                 self._pairs, pair_on, info)
        kind, ia, ib, at = (int(v) for v in info)
        for c, a, b in self._active_mesh_pairs(env, env_on, pair_on):
            for k in range(len(gp)):
                d = self._fcl_pair_distance(gp[k], a, b, c)
                if d < best or (d == best and k < at):
                    best, kind, ia, ib, at = d, c, a, b, k
        if kind < 0:
            return np.inf, "", "", -1
        return (max(max(best, 0.0) - self.DISTANCE_TOLERANCE, 0.0), *self._pair_names(kind, ia, ib), at)

    def _active_mesh_pairs(self, env, env_on, pair_on):
        """(kind, a, b) of the mesh pairs the compiled distances skip: kind 0 robot primitive a
        against obstacle b, 1 the self pair of primitives a and b."""
        for g, o in self._mesh_env:
            if env[g] and env_on[o]:
                yield 0, g, o
        for p in self._mesh_self:
            if pair_on[p]:
                yield 1, self._self_i[p], self._self_j[p]

    def _pair_names(self, kind, a, b) -> tuple[str, str]:
        """(link, other) of a distance's pair: an obstacle (kind 0), a robot link (1), or none."""
        if kind == 0:
            return self._geom_names[a], self.obstacle_names[b]
        if kind == 1:
            return self._geom_names[a], self._geom_names[b]
        return "", ""

    def clearance(self, q, categories=("environment",), exclude_obstacles=(), exclude_links=(),
                  geometry_poses=None) -> ClearanceResult:
        """The exact minimum distance of each configuration (N, dof) (or one (dof,)) to the
        environment (but the obstacles named in exclude_obstacles) and/or between the robot's
        own checked pairs of the given categories, with the pair where it occurs (0: contact;
        +inf and '' when nothing is checked). exclude_links: robot links left out of the
        environment part (e.g. a fixed base)."""
        q = np.ascontiguousarray(self.model.check_configuration(q, batch=True))
        gp = self._posed(q, geometry_poses)
        env, pair_on, env_on = self._clearance_masks(categories, exclude_obstacles, exclude_links)
        n = gp.shape[0]
        dist = np.empty(n)
        kind = np.empty(n, np.int64)
        ia = np.empty(n, np.int64)
        ib = np.empty(n, np.int64)
        min_distance_batch(gp, self._geom_type, self._geom_par, self._geom_radius, self._obs_type,
                           self._obs_par, self._obs_pose, self._obs_radius, env_on, env,
                           self._pairs, pair_on, dist, kind, ia, ib)
        for c, a, b in self._active_mesh_pairs(env, env_on, pair_on):
            for k in range(n):
                d = self._fcl_pair_distance(gp[k], a, b, c)
                if d < dist[k]:
                    dist[k], kind[k], ia[k], ib[k] = d, c, a, b
        names = [self._pair_names(kind[k], ia[k], ib[k]) for k in range(n)]
        links, others = [nm[0] for nm in names], [nm[1] for nm in names]
        dist = np.where(np.isfinite(dist), np.maximum(dist, 0.0) - self.DISTANCE_TOLERANCE, dist)
        return ClearanceResult(np.maximum(dist, 0.0), links, others)
