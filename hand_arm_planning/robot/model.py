# SPDX-License-Identifier: BSD-3-Clause
"""The robot model: joints, limits, kinematic tree and batched forward kinematics.

Built once from a URDF (read by robot/urdf.py); after that everything is arrays. Forward
kinematics takes N configurations of the actuated joints and returns the world poses of
all links at once through a compiled kernel (`kernels/fk.py` `fk_batch`, numba), so samplers and
edge checks pay the Python overhead once per batch (yourdfpy's own FK costs about 200 us
per call). `fk_reference` is the plain numpy version the kernel is tested against.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hand_arm_planning.robot.kernels.fk import fk_batch, pack_fk_plan
from hand_arm_planning.robot.urdf import read_urdf
from hand_arm_planning.yamlio import excerpt, listing, number

__all__ = ["JointInfo", "LinkGeometry", "RobotModel", "LIMIT_TOLERANCE"]

# How far (rad, or m for a prismatic joint) a joint value may lie beyond a limit and still be
# within it: the round-off of IK solutions and of scene files written with 9-10 digits. The one
# tolerance of every joint check (joint dicts from files, messages and the API; limit checks).
LIMIT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class JointInfo:
    name: str
    type: str  # revolute, continuous, prismatic or fixed
    parent: str
    child: str
    origin: np.ndarray  # 4x4, parent link -> joint frame at q = 0
    axis: np.ndarray  # unit 3-vector in the joint frame
    lower: float
    upper: float
    velocity: float
    effort: float
    mimic: str | None = None
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class LinkGeometry:
    """One collision primitive of a link, in the link frame."""

    link: str
    type: str  # box, cylinder, sphere or mesh
    origin: np.ndarray  # 4x4 link -> geometry
    size: tuple = ()  # box: (x, y, z); cylinder: (radius, length); sphere: (radius,)
    mesh_file: str | None = None
    mesh_scale: tuple = (1.0, 1.0, 1.0)
    # For a URDF mesh replaced by its enclosing capsule (robot/mesh_approximation.py): what it
    # approximates and how far beyond the mesh's convex hull the capsule reaches at most.
    approximation: str | None = None
    approximation_error: float = 0.0
    hull: tuple | None = None  # the mesh's convex hull in this frame (points, triangles): python-fcl's shape


@dataclass
class RobotModel:
    """Kinematic model of a URDF robot.

    `joint_names` lists the actuated joints (movable, not mimic) in URDF order: the order
    of every configuration vector `q` in this package.
    """

    name: str
    joints: list[JointInfo]
    link_names: list[str]
    root: str
    geometries: list[LinkGeometry]
    urdf_path: Path | None = None
    # Per actuated joint [rad/s^2]: the controller's limits, from the robot file (URDFs hold
    # none); None for a model read from a URDF alone (robot.system.load_robot sets them).
    acceleration_limits: np.ndarray | None = None
    joint_names: list[str] = field(init=False)
    lower: np.ndarray = field(init=False)
    upper: np.ndarray = field(init=False)
    velocity_limits: np.ndarray = field(init=False)

    def __post_init__(self):
        by_name = {j.name: j for j in self.joints}
        self.joint_names = [j.name for j in self.joints if j.type != "fixed" and j.mimic is None]
        self._joint_index = {n: i for i, n in enumerate(self.joint_names)}
        for j in self.joints:
            if j.mimic is not None and j.mimic not in self._joint_index:
                raise ValueError(f"joint {j.name}: mimics unknown or non-actuated joint {j.mimic}")
        act = [by_name[n] for n in self.joint_names]
        self.lower = np.array([j.lower for j in act])
        self.upper = np.array([j.upper for j in act])
        self.velocity_limits = np.array([j.velocity for j in act])
        self.link_index = {n: i for i, n in enumerate(self.link_names)}
        self.parent_joint = {j.child: j for j in self.joints}
        # Joints in an order where each parent link is posed before its children.
        order, posed = [], {self.root}
        pending = list(self.joints)
        while pending:
            ready = [j for j in pending if j.parent in posed]
            if not ready:
                raise ValueError(f"URDF {self.urdf_path}: links not connected to root {self.root}: "
                                 f"{sorted(j.child for j in pending)}")
            for j in ready:
                order.append(j)
                posed.add(j.child)
            pending = [j for j in pending if j.child not in posed]
        self._fk_plan = []
        for j in order:
            if j.type == "fixed":
                src, mult, off = -1, 0.0, 0.0
            elif j.mimic is not None:
                src, mult, off = self._joint_index[j.mimic], j.multiplier, j.offset
            else:
                src, mult, off = self._joint_index[j.name], 1.0, 0.0
            self._fk_plan.append((self.link_index[j.parent], self.link_index[j.child], j.origin,
                                  j.axis, j.type, src, mult, off))
        self._fk_int, self._fk_float = pack_fk_plan(self._fk_plan, len(self.link_names))
        self._root_index = self.link_index[self.root]

    @property
    def fk_tables(self):
        """(root link index, int table, float table): the packed FK plan the compiled kernels take."""
        return self._root_index, self._fk_int, self._fk_float

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(cls, path) -> "RobotModel":
        """The model of URDF file `path` (robot/urdf.py reads it); ValueError naming what is wrong."""
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"URDF file not found: {path}")
        robot = read_urdf(path)
        joints = []
        for j in robot.joints:
            axis = j.axis
            if j.type != "fixed":
                n = np.linalg.norm(axis)
                if not n > 0:
                    raise ValueError(f"URDF {path}: joint {j.name} has a zero axis")
                axis = axis / n
            lower = -np.inf if j.lower is None else j.lower
            upper = np.inf if j.upper is None else j.upper
            if j.type == "continuous":
                lower, upper = -np.inf, np.inf
            if j.type in ("planar", "floating"):
                raise ValueError(f"URDF {path}: joint {j.name}: type {j.type} is not supported")
            joints.append(JointInfo(
                name=j.name, type=j.type, parent=j.parent, child=j.child, origin=j.origin, axis=axis,
                lower=lower, upper=upper,
                velocity=np.inf if j.velocity is None else j.velocity,
                effort=np.inf if j.effort is None else j.effort,
                mimic=j.mimic, multiplier=j.multiplier, offset=j.offset))
        children = {j.child for j in joints}
        roots = [name for name in robot.link_names if name not in children]
        if len(roots) != 1:
            raise ValueError(f"URDF {path}: expected one root link, found {roots}")
        geoms = [_link_geometry(c, path) for c in robot.collisions]
        return cls(name=robot.name, joints=joints, link_names=list(robot.link_names),
                   root=roots[0], geometries=geoms, urdf_path=path)

    # ------------------------------------------------------------------ configurations
    @property
    def dof(self) -> int:
        return len(self.joint_names)

    def joint_index(self, name: str) -> int:
        try:
            return self._joint_index[name]
        except KeyError:
            raise ValueError(f"unknown joint {name!r}; the robot's joints are {self.joint_names}") from None

    def check_configuration(self, q, what: str = "configuration", batch: bool = False) -> np.ndarray:
        """Validate shape and finiteness; returns a float array ((dof,) or (N, dof))."""
        arr = np.asarray(q, dtype=float) if not isinstance(q, np.ndarray) else q.astype(float, copy=False)
        if batch:
            arr = np.atleast_2d(arr)
            if arr.ndim != 2 or arr.shape[1] != self.dof:
                raise ValueError(f"{what} must have shape (N, {self.dof}), got {arr.shape}")
        elif arr.shape != (self.dof,):
            raise ValueError(f"{what} has {arr.size if arr.ndim == 1 else arr.shape} values, "
                             f"expected {self.dof} ({', '.join(self.joint_names)})")
        # One reduction in the common case (this runs on every call of the hot paths); a
        # non-finite sum may also be an overflow of finite values: check them one by one.
        if not math.isfinite(arr.sum()) and not np.all(np.isfinite(arr)):
            bad = np.unique(np.nonzero(~np.isfinite(np.atleast_2d(arr)))[1])
            raise ValueError(f"{what} is not finite at joint(s) {[self.joint_names[i] for i in bad]}")
        return arr

    def joint_values(self, values, what: str, joints=None, *, partial: bool = False, limits: bool = False,
                     kind: str = "joint") -> dict:
        """The one check of a {joint name: value} mapping (files, messages, the API): {name:
        float} in `joints` order (default: every actuated joint). ValueError naming `what` and
        the joints for: not a mapping, unknown or (unless `partial`) missing names, a value that
        is not a finite number (booleans and strings refused) and, with `limits`, values beyond
        a limit by more than LIMIT_TOLERANCE. `kind` names them in messages ('hand joint')."""
        joints = list(self.joint_names if joints is None else joints)
        if not isinstance(values, dict):
            raise ValueError(f"{what}: expected a mapping {kind} -> value, got {excerpt(values)}")
        known = set(joints)
        unknown = [k for k in values if k not in known]
        if unknown:
            raise ValueError(f"{what}: unknown {kind}(s) {listing(unknown)}; the {kind}s are "
                             f"{listing(joints, len(joints))}")
        missing = [n for n in joints if n not in values]
        if missing and not partial:
            raise ValueError(f"{what}: missing {kind}(s) {listing(missing, len(joints))} (give all {len(joints)})")
        out, nonfinite = {}, []
        for name in joints:
            if name in values:
                v = values[name]
                if isinstance(v, (float, np.floating)) and not math.isfinite(v):
                    nonfinite.append(f"{name}={v}")
                else:
                    out[name] = number(v, f"{what}: joint {name}")
        if nonfinite:
            raise ValueError(f"{what}: non-finite value(s) {', '.join(nonfinite[:5])}"
                             + (f" and {len(nonfinite) - 5} more" if len(nonfinite) > 5 else ""))
        if limits:
            bad = []
            for name, v in out.items():
                i = self._joint_index[name]
                if not self.lower[i] - LIMIT_TOLERANCE <= v <= self.upper[i] + LIMIT_TOLERANCE:
                    bad.append(f"{name}={v:.10g} outside [{self.lower[i]:.10g}, {self.upper[i]:.10g}]")
            if bad:
                raise ValueError(f"{what}: {kind}(s) outside their limits: {'; '.join(bad[:5])}"
                                 + (f"; and {len(bad) - 5} more" if len(bad) > 5 else ""))
        return out

    def configuration_from_dict(self, values: dict, what: str = "configuration",
                                default: np.ndarray | None = None) -> np.ndarray:
        """Joint-name -> value mapping (checked by `joint_values`) to a vector; every joint
        needed unless `default` gives the others."""
        checked = self.joint_values(values, what, partial=default is not None)
        q = np.array(default, float) if default is not None else np.zeros(self.dof)
        for k, v in checked.items():
            q[self._joint_index[k]] = v
        return self.check_configuration(q, what)

    def limit_violations(self, q, tol: float = LIMIT_TOLERANCE) -> list[str]:
        """Human-readable list of the joints of q outside their limits."""
        q = self.check_configuration(q)
        out = []
        for i in np.nonzero((q < self.lower - tol) | (q > self.upper + tol))[0]:
            out.append(f"{self.joint_names[i]}={q[i]:.6g} outside [{self.lower[i]:.6g}, {self.upper[i]:.6g}]")
        return out

    def within_limits(self, q, tol: float = LIMIT_TOLERANCE) -> np.ndarray:
        q = np.asarray(q, float)
        return ((q >= self.lower - tol) & (q <= self.upper + tol)).all(axis=-1)

    # ------------------------------------------------------------------ kinematics
    def fk(self, q, base: np.ndarray | None = None) -> np.ndarray:
        """World poses of all links.

        q: (dof,) or (N, dof). Returns (L, 4, 4) or (N, L, 4, 4), links in `link_names` order,
        expressed in the frame of `base` (the root's pose; identity if None).
        """
        single = np.ndim(q) == 1
        q = self.check_configuration(q)[None] if single else self.check_configuration(q, batch=True)
        poses = np.empty((q.shape[0], len(self.link_names), 4, 4))
        fk_batch(np.ascontiguousarray(q), self._base_array(base), self._root_index,
                 self._fk_int, self._fk_float, poses)
        return poses[0] if single else poses

    @staticmethod
    def _base_array(base) -> np.ndarray:
        if base is None:
            return _EYE4
        base = np.ascontiguousarray(base, dtype=float)
        if base.shape != (4, 4):
            raise ValueError(f"base pose must be a 4x4 matrix, got shape {base.shape}")
        return base

    def fk_reference(self, q, base: np.ndarray | None = None) -> np.ndarray:
        """`fk` in plain numpy (the reference the compiled kernel is tested against)."""
        single = np.ndim(q) == 1
        q = self.check_configuration(q)[None] if single else self.check_configuration(q, batch=True)
        n = q.shape[0]
        poses = np.empty((n, len(self.link_names), 4, 4))
        poses[:, self.link_index[self.root]] = np.eye(4) if base is None else base
        for parent, child, origin, axis, jtype, src, mult, off in self._fk_plan:
            tp = poses[:, parent] @ origin
            if jtype == "fixed":
                poses[:, child] = tp
                continue
            theta = q[:, src] * mult + off
            if jtype == "prismatic":
                motion = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
                motion[:, :3, 3] = theta[:, None] * axis
            else:
                motion = _axis_rotations(axis, theta)
            poses[:, child] = tp @ motion
        return poses[0] if single else poses

    def link_pose(self, q, link: str, base: np.ndarray | None = None) -> np.ndarray:
        if link not in self.link_index:
            raise ValueError(f"unknown link {link!r}")
        return self.fk(q, base)[..., self.link_index[link], :, :]


_EYE4 = np.eye(4)


def _link_geometry(c, urdf_path) -> LinkGeometry:
    """A URDF collision element as the model keeps it: primitives as they are, a mesh as its
    enclosing capsule (robot/mesh_approximation.py; python-fcl gets its convex hull), the bound
    of its error stated."""
    if c.kind != "mesh":
        return LinkGeometry(c.link, c.kind, c.origin, c.size, c.mesh_file, c.mesh_scale)
    from hand_arm_planning.robot.mesh_approximation import enclosing_capsule, load_mesh
    from hand_arm_planning.robot.urdf import mesh_path

    found = mesh_path(c.mesh_file, urdf_path)
    if found is None:
        raise ValueError(f"URDF {urdf_path}: link {c.link}: collision mesh {c.mesh_file!r} not found (relative names "
                         "from the URDF's folder, package://<package>/<path> in a folder above it)")
    try:
        verts, _ = load_mesh(found, c.mesh_scale)
    except ValueError as exc:
        raise ValueError(f"link {c.link}: collision {exc}") from None
    frame, radius, length, error, hull = enclosing_capsule(verts)
    return LinkGeometry(c.link, "capsule", c.origin @ frame, (radius, length),
                        approximation=f"capsule r={radius:.4f} m, length {length:.4f} m holding mesh {c.mesh_file}",
                        approximation_error=error, hull=hull)


def _axis_rotations(axis: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(N, 4, 4) rotations about a fixed unit axis by N angles (Rodrigues, batched)."""
    n = theta.shape[0]
    c, s = np.cos(theta), np.sin(theta)
    x, y, z = axis
    out = np.zeros((n, 4, 4))
    if x == 0.0 and y == 0.0:  # the common z-axis case without the general formula
        sz = s * np.sign(z)
        out[:, 0, 0] = c
        out[:, 0, 1] = -sz
        out[:, 1, 0] = sz
        out[:, 1, 1] = c
        out[:, 2, 2] = 1.0
    else:
        k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
        kk = k @ k
        out[:, :3, :3] = np.eye(3) + s[:, None, None] * k + (1 - c)[:, None, None] * kk
    out[:, 3, 3] = 1.0
    return out
