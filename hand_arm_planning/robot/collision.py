"""Collision checking of the robot against a scene and against itself (python-fcl).

Three stages, so that the common case (no collision) never leaves numpy:
1. batched forward kinematics poses every collision primitive of N configurations;
2. a bounding-sphere test and then an exact separating-axis test between oriented boxes
   (each primitive's tight box: boxes are exact, cylinders and spheres are bounded) discard
   pairs that cannot touch;
3. the remaining pairs go to python-fcl's exact narrow phase, which decides.
Pairs of links that are adjacent in the kinematic tree (directly, or through links that
have no geometry) never collide; more allowed pairs can be listed in the config.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path

import fcl
import numpy as np

from hand_arm_planning.robot.model import RobotModel
from hand_arm_planning.robot.scene import Scene
from hand_arm_planning.yamlio import excerpt, load_yaml, one_line

CATEGORIES = ("environment", "arm", "hand", "hand_arm")


@dataclass(frozen=True)
class CollisionPair:
    """A pair found in collision: robot link against an obstacle or another link."""
    first: str
    second: str
    category: str

    def __str__(self):
        return f"{self.first} <-> {self.second}"


@dataclass(frozen=True)
class ClearanceResult:
    """Per configuration: the minimum distance [m] between the robot and what was asked for
    (0 in contact), and the pair where it occurs (robot link, obstacle or link name)."""
    distance: np.ndarray  # (N,)
    link: list  # (N,) robot link names
    other: list  # (N,) obstacle names (environment) or link names (self-collision)


def _fcl_geometry(kind, size, mesh_file=None, scale=(1, 1, 1)):
    if kind == "box":
        return fcl.Box(*size)
    if kind == "cylinder":
        return fcl.Cylinder(size[0], size[1])
    if kind == "sphere":
        return fcl.Sphere(size[0])
    if kind == "mesh":
        verts, tris = _load_mesh(mesh_file, scale)
        m = fcl.BVHModel()
        m.beginModel(len(verts), len(tris))
        m.addSubModel(verts, tris)
        m.endModel()
        return m
    raise ValueError(f"unsupported geometry type {kind!r}")


def _load_mesh(mesh_file, scale):
    import trimesh  # comes with yourdfpy; only needed for mesh obstacles

    try:
        mesh = trimesh.load(mesh_file, force="mesh")
    except Exception as exc:
        raise ValueError(f"mesh file {mesh_file}: cannot be read: {one_line(exc, 200)}") from None
    try:
        verts = np.asarray(mesh.vertices, float) * np.asarray(scale, float)
        tris = np.asarray(mesh.faces, np.int64)
    except (AttributeError, TypeError, ValueError) as exc:
        raise ValueError(f"mesh file {mesh_file}: not a triangle mesh: {one_line(exc, 200)}") from None
    if len(verts) == 0 or len(tris) == 0 or tris.ndim != 2 or tris.shape[1] != 3:
        raise ValueError(f"mesh file {mesh_file}: no triangles")
    if not np.all(np.isfinite(verts)):
        raise ValueError(f"mesh file {mesh_file}: vertices not finite")
    return verts, tris


def _half_extents(kind, size, mesh_file=None, scale=(1, 1, 1)):
    """Half extents and centre offset of a box that holds the primitive, in its own frame."""
    if kind == "box":
        return np.asarray(size, float) / 2.0, np.zeros(3)
    if kind == "cylinder":
        return np.array([size[0], size[0], size[1] / 2.0]), np.zeros(3)
    if kind == "sphere":
        return np.full(3, size[0]), np.zeros(3)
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


def obb_distance_lower_bound(ca, ra, ha, cb, rb, hb, eps=1e-9):
    """A lower bound of the distance between oriented boxes, batched over M pairs (same
    arguments as obb_overlap): the largest gap between the boxes' projections on the 15
    separating axes (a projection on a unit axis never lengthens a distance), 0 where no
    axis separates them."""
    rot = np.einsum("mji,mjk->mik", ra, rb)
    t = np.einsum("mji,mj->mi", ra, cb - ca)
    absr = np.abs(rot) + eps
    gap = (np.abs(t) - ha - np.einsum("mij,mj->mi", absr, hb)).max(axis=1)
    tb = np.einsum("mji,mj->mi", rot, t)
    gap = np.maximum(gap, (np.abs(tb) - np.einsum("mji,mj->mi", absr, ha) - hb).max(axis=1))
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            norm = np.sqrt(np.clip(1.0 - rot[:, i, j] ** 2, 0.0, None))  # |a_i x b_j|
            proj = np.abs(t[:, i2] * rot[:, i1, j] - t[:, i1] * rot[:, i2, j])
            ra_ = ha[:, i1] * absr[:, i2, j] + ha[:, i2] * absr[:, i1, j]
            rb_ = hb[:, j1] * absr[:, i, j2] + hb[:, j2] * absr[:, i, j1]
            ok = norm > 1e-6  # (nearly) parallel axes: the face axes cover them
            g = np.full(len(t), -np.inf)
            g[ok] = (proj[ok] - ra_[ok] - rb_[ok]) / norm[ok]
            gap = np.maximum(gap, g)
    return np.clip(gap, 0.0, None)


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


class CollisionChecker:
    """Validity of configurations: collisions with the scene and self-collisions.

    `hand_links`: links that belong to the hand (default: every link whose name starts with
    'sah_'); they decide which self-collision category a pair falls in.
    """

    def __init__(self, model: RobotModel, scene: Scene | None = None, allowed_pairs=(),
                 hand_prefix: str = "sah_"):
        self.model = model
        self.scene = scene or Scene(name="empty")
        self.base = self.scene.robot_base
        geoms = model.geometries
        if not geoms:
            raise ValueError(f"robot {model.name}: no collision geometry in the URDF")
        self._geom_link = np.array([model.link_index[g.link] for g in geoms])
        self._geom_origin = np.stack([g.origin for g in geoms])
        self._geom_names = [g.link for g in geoms]
        half, off = zip(*(_half_extents(g.type, g.size, g.mesh_file, g.mesh_scale) for g in geoms))
        self._geom_half = np.array(half)
        # Box centre offset folded into the geometry origin (non-zero only for meshes).
        self._geom_box_origin = self._geom_origin.copy()
        self._geom_box_origin[:, :3, 3] += np.einsum("gij,gj->gi", self._geom_origin[:, :3, :3], np.array(off))
        self._geom_radius = np.linalg.norm(self._geom_half, axis=1)
        # From the culling box back to the fcl object's frame (identity but for meshes, whose
        # vertices need not be centred on their box).
        self._box_to_fcl = np.tile(np.eye(4), (len(geoms), 1, 1))
        self._box_to_fcl[:, :3, 3] = -np.array(off)
        self._geom_fcl = [fcl.CollisionObject(_fcl_geometry(g.type, g.size, g.mesh_file, g.mesh_scale))
                          for g in geoms]
        self._geom_is_hand = np.array([g.link.startswith(hand_prefix) for g in geoms])

        for a, b in allowed_pairs:
            for link in (a, b):
                if link not in model.link_index:
                    raise ValueError(f"allowed collision pair ({a}, {b}): unknown link {link!r}")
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
                si.append(i); sj.append(j)
                scat.append("hand" if hi and hj else "arm" if not (hi or hj) else "hand_arm")
        self._self_i, self._self_j = np.array(si, int), np.array(sj, int)
        self._self_cat = np.array(scat)

        self._set_obstacles(self.scene.obstacles)
        self._request = fcl.CollisionRequest()
        self._distance_request = fcl.DistanceRequest()
        # The fcl objects are shared state (set pose, then collide): one thread at a time, so a
        # node can check a goal while its planning thread checks edges.
        self._fcl_lock = threading.Lock()
        self.narrow_phase_calls = 0

    def _set_obstacles(self, obs) -> None:
        """Build the obstacles' part: their culling boxes and fcl objects (static per world)."""
        self.obstacle_names = [o.name for o in obs]
        self._obs_fcl, centres, rots, halves = [], [], [], []
        for o in obs:
            geom = _fcl_geometry(o.type, o.size, o.mesh_file, o.mesh_scale)
            self._obs_fcl.append(fcl.CollisionObject(geom, fcl.Transform(o.pose[:3, :3], o.pose[:3, 3])))
            h, off = _half_extents(o.type, o.size, o.mesh_file, o.mesh_scale)
            centres.append(o.pose[:3, 3] + o.pose[:3, :3] @ off)
            rots.append(o.pose[:3, :3])
            halves.append(h)
        self._obs_centre = np.array(centres).reshape(-1, 3)
        self._obs_rot = np.array(rots).reshape(-1, 3, 3)
        self._obs_half = np.array(halves).reshape(-1, 3)
        self._obs_radius = np.linalg.norm(self._obs_half, axis=1)

    def with_obstacles(self, obstacles, scene: Scene | None = None) -> "CollisionChecker":
        """A checker of the same robot among other obstacles (the robot's geometry, allowed
        pairs and fcl lock are shared; only the obstacles' part is built). `scene`: the scene
        the new checker reports (default: this one's with the new obstacles)."""
        import copy
        import dataclasses

        other = copy.copy(self)
        other.scene = scene if scene is not None else dataclasses.replace(self.scene, obstacles=list(obstacles))
        other._set_obstacles(list(obstacles))
        other.narrow_phase_calls = 0
        return other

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
    def geometry_poses(self, q) -> np.ndarray:
        """(N, G, 4, 4) world poses of the collision boxes."""
        poses = self.model.fk(np.atleast_2d(q), self.base)
        return poses[:, self._geom_link] @ self._geom_box_origin

    def link_poses(self, q) -> np.ndarray:
        """(N, L, 4, 4) world poses of every link (the model's FK in the scene's base frame)."""
        return self.model.fk(np.atleast_2d(q), self.base)

    def geometry_poses_from_links(self, link_poses) -> np.ndarray:
        """geometry_poses from the (N, L, 4, 4) result of link_poses (saves a second FK)."""
        return link_poses[:, self._geom_link] @ self._geom_box_origin

    def _candidates(self, gp, categories):
        """Pairs that pass the sphere and box tests: list of (config, kind, a, b) arrays."""
        centres, rots = gp[..., :3, 3], gp[..., :3, :3]
        found = []
        if "environment" in categories and len(self._obs_fcl):
            d = np.linalg.norm(centres[:, :, None, :] - self._obs_centre[None, None], axis=-1)
            k, g, o = np.nonzero(d < self._geom_radius[None, :, None] + self._obs_radius[None, None, :])
            if len(k):
                hit = obb_overlap(centres[k, g], rots[k, g], self._geom_half[g],
                                  self._obs_centre[o], self._obs_rot[o], self._obs_half[o])
                found.append((k[hit], np.zeros(hit.sum(), int), g[hit], o[hit]))
        cats = [c for c in ("arm", "hand", "hand_arm") if c in categories]
        if cats and len(self._self_i):
            sel = np.isin(self._self_cat, cats)
            pi, pj = self._self_i[sel], self._self_j[sel]
            d = np.linalg.norm(centres[:, pi] - centres[:, pj], axis=-1)
            k, p = np.nonzero(d < self._geom_radius[pi] + self._geom_radius[pj])
            if len(k):
                a, b = pi[p], pj[p]
                hit = obb_overlap(centres[k, a], rots[k, a], self._geom_half[a],
                                  centres[k, b], rots[k, b], self._geom_half[b])
                found.append((k[hit], np.ones(hit.sum(), int), a[hit], b[hit]))
        if not found:
            return np.zeros((0, 4), int)
        cand = np.concatenate([np.stack(f, 1) for f in found])
        return cand[np.argsort(cand[:, 0], kind="stable")]

    def _narrow(self, gp, k, kind, a, b):
        """Exact fcl test of one candidate pair (gp: the culling boxes' poses)."""
        poses = gp[k]
        pa = poses[a] @ self._box_to_fcl[a]
        with self._fcl_lock:
            self.narrow_phase_calls += 1
            oa = self._geom_fcl[a]
            oa.setTransform(fcl.Transform(pa[:3, :3], pa[:3, 3]))
            if kind == 0:
                ob = self._obs_fcl[b]
            else:
                pb = poses[b] @ self._box_to_fcl[b]
                ob = self._geom_fcl[b]
                ob.setTransform(fcl.Transform(pb[:3, :3], pb[:3, 3]))
            return fcl.collide(oa, ob, self._request, fcl.CollisionResult()) > 0

    def _check_categories(self, categories):
        categories = set(categories)
        unknown = categories - set(CATEGORIES)
        if unknown:
            raise ValueError(f"unknown collision categories {sorted(unknown)}; known: {CATEGORIES}")
        return categories

    # ------------------------------------------------------------------ public API
    def in_collision(self, q, categories=CATEGORIES, geometry_poses=None) -> np.ndarray:
        """Bool (N,) for a batch q (N, dof): True where some pair collides.

        geometry_poses: the (N, G, 4, 4) result of `geometry_poses(q)` if the caller has it."""
        categories = self._check_categories(categories)
        q = self.model.check_configuration(q, batch=True)
        gp = self.geometry_poses(q) if geometry_poses is None else geometry_poses
        colliding = np.zeros(q.shape[0], bool)
        for k, kind, a, b in self._candidates(gp, categories):
            if not colliding[k] and self._narrow(gp, k, kind, a, b):
                colliding[k] = True
        return colliding

    def valid(self, q, categories=CATEGORIES) -> np.ndarray:
        """Bool (N,): within joint limits and collision-free."""
        q = self.model.check_configuration(q, batch=True)
        ok = self.model.within_limits(q)
        if np.any(ok):
            ok[ok] = ~self.in_collision(q[ok], categories)
        return ok

    def is_valid(self, q, categories=CATEGORIES) -> bool:
        """One configuration (dof,): within limits and collision-free."""
        q = self.model.check_configuration(q)
        return bool(self.valid(q[None], categories)[0])

    def colliding_pairs(self, q, categories=CATEGORIES) -> list[CollisionPair]:
        """Every colliding pair of one configuration, by link and obstacle names."""
        categories = self._check_categories(categories)
        q = self.model.check_configuration(q)
        gp = self.geometry_poses(q[None])
        pairs = []
        for k, kind, a, b in self._candidates(gp, categories):
            if self._narrow(gp, k, kind, a, b):
                if kind == 0:
                    pair = CollisionPair(self._geom_names[a], self.obstacle_names[b], "environment")
                else:
                    cat = ("hand" if self._geom_is_hand[a] and self._geom_is_hand[b] else
                           "arm" if not (self._geom_is_hand[a] or self._geom_is_hand[b]) else "hand_arm")
                    pair = CollisionPair(self._geom_names[a], self._geom_names[b], cat)
                if pair not in pairs:
                    pairs.append(pair)
        return pairs

    # ------------------------------------------------------------------ geometry and edges
    @property
    def geometry_links(self) -> list[str]:
        """The link of each collision primitive, in the order of `geometry_poses`' axis 1."""
        return list(self._geom_names)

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

    def displacement_bound(self, q_points=None, geometry_poses=None) -> np.ndarray:
        """(N-1,) per step of a sequence of N configurations: an upper bound of how far any
        point of any primitive's box lies from where it was at the previous configuration
        (box centre displacement + rotation angle x the box's circumradius).

        Pass q_points (N, dof) or their `geometry_poses` (N, G, 4, 4)."""
        gp = self.geometry_poses(q_points) if geometry_poses is None else geometry_poses
        if len(gp) < 2:
            return np.zeros(0)
        dc = np.linalg.norm(np.diff(gp[:, :, :3, 3], axis=0), axis=-1)
        r0, r1 = gp[:-1, :, :3, :3], gp[1:, :, :3, :3]
        rel = np.einsum("ngji,ngjk->ngik", r0, r1)
        cos = np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
        return (dc + np.arccos(cos) * self._geom_radius).max(axis=1)

    def densify(self, points, q_from, q_to, resolution: float, max_points: int = 4000,
                with_link_poses: bool = False):
        """Subdivide an interpolation until no primitive moves more than `resolution` per step.

        points(n) -> (n+1, dof) configurations from q_from to q_to, or None when the
        interpolation itself fails. The first step count comes from the endpoints'
        displacement, then it is refined. Returns (q, geometry_poses), or (q, geometry_poses,
        link_poses) with with_link_poses, or None (interpolation failed, or more than
        max_points steps would be needed)."""
        resolution = float(resolution)
        ends = self.displacement_bound(np.stack([q_from, q_to]))
        n = max(2, int(np.ceil(1.5 * float(ends.max()) / resolution)))
        while True:
            if n > max_points:
                return None
            q = points(n)
            if q is None:
                return None
            lp = self.link_poses(q)
            gp = self.geometry_poses_from_links(lp)
            disp = float(self.displacement_bound(geometry_poses=gp).max())
            if disp <= resolution:
                return (q, gp, lp) if with_link_poses else (q, gp)
            n = int(np.ceil(n * disp / resolution * 1.1)) + 1

    # ------------------------------------------------------------------ distances
    # Distances are lower-bounded in numpy first (bounding spheres, then the separating-axis
    # gap of the culling boxes, which contain the primitives) and computed exactly with
    # python-fcl only where the bound does not settle the question asked (`cutoff`).
    DISTANCE_TOLERANCE = 1e-6  # m; subtracted from fcl's distances (GJK round-off)

    @property
    def self_pairs(self) -> list[tuple[str, str, str]]:
        """The checked robot-robot pairs: (link_a, link_b, category), in the order of the
        self-pair axis of `geometry_clearance`."""
        return [(self._geom_names[a], self._geom_names[b], str(c))
                for a, b, c in zip(self._self_i, self._self_j, self._self_cat)]

    def self_pair_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """(P,) geometry indices of both primitives of each checked self pair."""
        return self._self_i.copy(), self._self_j.copy()

    def _fcl_distance(self, pa, oa, ob) -> float:
        oa.setTransform(fcl.Transform(pa[:3, :3], pa[:3, 3]))
        d = fcl.distance(oa, ob, self._distance_request, fcl.DistanceResult())
        return max(0.0, d - self.DISTANCE_TOLERANCE) if d > 0 else 0.0

    def _env_distance(self, gp, k, g, o) -> float:
        with self._fcl_lock:
            return self._fcl_distance(gp[k, g] @ self._box_to_fcl[g], self._geom_fcl[g], self._obs_fcl[o])

    def _self_distance(self, gp, k, a, b) -> float:
        with self._fcl_lock:
            pb = gp[k, b] @ self._box_to_fcl[b]
            self._geom_fcl[b].setTransform(fcl.Transform(pb[:3, :3], pb[:3, 3]))
            return self._fcl_distance(gp[k, a] @ self._box_to_fcl[a], self._geom_fcl[a], self._geom_fcl[b])

    def _env_lower_bounds(self, gp, pad, cutoff, exact=True):
        """(N, G, O) lower bounds of distance - pad, exact (fcl) wherever the bound is below
        cutoff (N, G) (exact=False: box bounds there, no fcl); +inf where pad = +inf."""
        n, g_count, o_count = gp.shape[0], gp.shape[1], len(self._obs_fcl)
        out = np.full((n, g_count, o_count), np.inf)
        if o_count == 0 or n == 0:
            return out
        centres, rots = gp[..., :3, 3], gp[..., :3, :3]
        active = np.isfinite(pad)
        sph = (np.linalg.norm(centres[:, :, None, :] - self._obs_centre[None, None], axis=-1)
               - self._geom_radius[None, :, None] - self._obs_radius[None, None, :])
        val = np.where(active[None], np.maximum(sph, 0.0) - pad[None], np.inf)
        k, g, o = np.nonzero(val < cutoff[:, :, None])
        if len(k):
            box = obb_distance_lower_bound(centres[k, g], rots[k, g], self._geom_half[g],
                                           self._obs_centre[o], self._obs_rot[o], self._obs_half[o])
            val[k, g, o] = np.maximum(val[k, g, o], box - pad[g, o])
            near = (val[k, g, o] < cutoff[k, g]) & exact
            for kk, gg, oo in zip(k[near], g[near], o[near]):
                val[kk, gg, oo] = self._env_distance(gp, kk, gg, oo) - pad[gg, oo]
        return val

    def _self_lower_bounds(self, gp, pairs, cutoff, exact=True):
        """(N, P') lower bounds of the distance of the self pairs `pairs` (indices into the
        checked pairs), exact wherever the bound is below cutoff (N, P') (exact=False: box
        bounds there, no fcl)."""
        a, b = self._self_i[pairs], self._self_j[pairs]
        centres, rots = gp[..., :3, 3], gp[..., :3, :3]
        val = np.maximum(np.linalg.norm(centres[:, a] - centres[:, b], axis=-1)
                         - self._geom_radius[a] - self._geom_radius[b], 0.0)
        k, p = np.nonzero(val < cutoff)
        if len(k):
            box = obb_distance_lower_bound(centres[k, a[p]], rots[k, a[p]], self._geom_half[a[p]],
                                           centres[k, b[p]], rots[k, b[p]], self._geom_half[b[p]])
            val[k, p] = np.maximum(val[k, p], box)
            near = (val[k, p] < cutoff[k, p]) & exact
            for kk, pp in zip(k[near], p[near]):
                val[kk, pp] = self._self_distance(gp, kk, a[pp], b[pp])
        return val

    def padding_matrix(self, padding=0.0, exclude_obstacles=()) -> np.ndarray:
        """(G, O) margin of each robot primitive against each obstacle: `padding` (a number,
        or a (G, O) array), +inf (not checked) for the obstacles named in exclude_obstacles."""
        pad = np.broadcast_to(np.asarray(padding, float), (len(self._geom_names), len(self._obs_fcl))).copy()
        for name in exclude_obstacles:
            if name not in self.obstacle_names:
                raise ValueError(f"unknown obstacle {name!r}; the scene's obstacles are {self.obstacle_names}")
            pad[:, self.obstacle_names.index(name)] = np.inf
        return pad

    def geometry_clearance(self, q=None, padding=0.0, cutoff=np.inf, geometry_poses=None):
        """Per configuration and primitive, the clearance to the environment minus the margin.

        q (N, dof) or geometry_poses (N, G, 4, 4); padding: a number or (G, O) margins
        (`padding_matrix`; +inf: obstacle not checked); cutoff: a number or (N, G): where
        the value is below it, it is exact, elsewhere it is a lower bound >= cutoff (so
        callers asking "is it at least c?" pay fcl only near c).

        Returns (clearance (N, G), index of the nearest obstacle (N, G))."""
        gp = self.geometry_poses(q) if geometry_poses is None else geometry_poses
        n, g_count = gp.shape[:2]
        pad = padding if np.ndim(padding) == 2 else self.padding_matrix(padding)
        cut = np.broadcast_to(np.asarray(cutoff, float), (n, g_count))
        vals = self._env_lower_bounds(gp, pad, cut)
        if vals.shape[2]:
            nearest = np.argmin(vals, axis=2)
            env = np.take_along_axis(vals, nearest[..., None], axis=2)[..., 0]
        else:
            nearest, env = np.zeros((n, g_count), int), np.full((n, g_count), np.inf)
        return env, nearest

    def self_clearance(self, q=None, pairs=None, cutoff=np.inf, geometry_poses=None) -> np.ndarray:
        """(N, P') distances of the checked self pairs `pairs` (default: all), exact where
        below cutoff (a number or (N, P')), else lower bounds >= cutoff."""
        gp = self.geometry_poses(q) if geometry_poses is None else geometry_poses
        pairs = np.arange(len(self._self_i)) if pairs is None else np.asarray(pairs, int)
        cut = np.broadcast_to(np.asarray(cutoff, float), (gp.shape[0], len(pairs)))
        return self._self_lower_bounds(gp, pairs, cut)

    def point_distances(self, point) -> np.ndarray:
        """(O,) distance of a world point to each obstacle (0 inside it)."""
        probe = fcl.CollisionObject(fcl.Sphere(1e-9), fcl.Transform(np.eye(3), np.asarray(point, float)))
        with self._fcl_lock:
            d = [fcl.distance(probe, o, self._distance_request, fcl.DistanceResult()) for o in self._obs_fcl]
        return np.maximum(np.array(d, float), 0.0)

    def clearance(self, q, categories=("environment",), exclude_obstacles=(), exclude_links=()) -> ClearanceResult:
        """The exact minimum distance of each configuration (N, dof) (or one (dof,)) to the
        environment (but the obstacles named in exclude_obstacles) and/or between the robot's
        own checked pairs of the given categories, with the pair where it occurs (0: contact;
        +inf and '' when nothing is checked). exclude_links: robot links left out of the
        environment part (e.g. a fixed base)."""
        categories = self._check_categories(categories)
        q = self.model.check_configuration(q, batch=True)
        gp = self.geometry_poses(q)
        n = len(q)
        best = np.full(n, np.inf)
        link, other = [""] * n, [""] * n
        if "environment" in categories and len(self._obs_fcl):
            pad = self.padding_matrix(0.0, exclude_obstacles)
            for excluded in exclude_links:
                if excluded not in self.model.link_index:
                    raise ValueError(f"unknown link {excluded!r}")
                pad[[g for g, name in enumerate(self._geom_names) if name == excluded]] = np.inf
            # Pass 1: bounds only, then the exact value of each configuration's most promising
            # pair gives an upper bound of its minimum; pass 2 is exact below that bound.
            lb = self._env_lower_bounds(gp, pad, np.full(gp.shape[:2], np.inf), exact=False)
            flat = lb.reshape(n, -1)
            first = np.argmin(flat, axis=1)
            upper = np.empty(n)
            for k in range(n):
                g, o = np.unravel_index(first[k], lb.shape[1:])
                upper[k] = self._env_distance(gp, k, g, o) - pad[g, o] if np.isfinite(flat[k, first[k]]) else np.inf
            vals = self._env_lower_bounds(gp, pad, np.repeat(upper[:, None] + 1e-12, gp.shape[1], 1))
            flat = vals.reshape(n, -1)
            idx = np.argmin(flat, axis=1)
            for k in range(n):
                if flat[k, idx[k]] < best[k]:
                    g, o = np.unravel_index(idx[k], vals.shape[1:])
                    best[k], link[k], other[k] = flat[k, idx[k]], self._geom_names[g], self.obstacle_names[o]
        cats = [c for c in ("arm", "hand", "hand_arm") if c in categories]
        if cats and len(self._self_i):
            pairs = np.nonzero(np.isin(self._self_cat, cats))[0]
            lb = self._self_lower_bounds(gp, pairs, np.full((n, len(pairs)), np.inf), exact=False)
            first = np.argmin(lb, axis=1)
            upper = np.array([self._self_distance(gp, k, self._self_i[pairs[first[k]]], self._self_j[pairs[first[k]]])
                              for k in range(n)])
            vals = self._self_lower_bounds(gp, pairs, np.repeat(upper[:, None] + 1e-12, len(pairs), 1))
            idx = np.argmin(vals, axis=1)
            for k in range(n):
                if vals[k, idx[k]] < best[k]:
                    p = pairs[idx[k]]
                    best[k] = vals[k, idx[k]]
                    link[k], other[k] = self._geom_names[self._self_i[p]], self._geom_names[self._self_j[p]]
        return ClearanceResult(best, link, other)

    def describe(self, q) -> str:
        """'' for a valid configuration, else what is wrong (limits, then colliding pairs)."""
        problems = self.model.limit_violations(q)
        pairs = self.colliding_pairs(q)
        if pairs:
            problems.append("in collision: " + ", ".join(str(p) for p in pairs))
        return "; ".join(problems)
