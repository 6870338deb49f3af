# SPDX-License-Identifier: BSD-3-Clause
"""Scenes: the robot's base pose, obstacles, named configurations and the target point.

A scene is a YAML file in SI units:

    name: two_cans
    robot_base: {xyz: [x, y, z], rpy: [r, p, y]}        # pose of the URDF root in the world
    obstacles:
      - {name: table, type: box, size: [x, y, z], xyz: [...], rpy: [...]}
      - {name: can, type: cylinder, radius: r, length: l, xyz: [...], rpy: [...]}
      - {name: ball, type: sphere, radius: r, xyz: [...]}
      - {name: part, type: mesh, file: part.stl, scale: [sx, sy, sz], xyz: [...], rpy: [...]}
    configurations:                                      # every actuated joint, radians
      start: {joint_1: 0.0, ...}
      goal: {joint_1: 0.0, ...}
    target_point: [x, y, z]                              # optional P_W
    target_object: NAME                                  # optional: the obstacle being grasped
    robot: ../robots/iiwa14_sah.yaml                     # optional: the scene's robot file
                                                         # (relative to the scene; default: the TX90)

Every loading error names the file and the field.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hand_arm_planning.robot.model import RobotModel
from hand_arm_planning.robot.transforms import pose_matrix
from hand_arm_planning.yamlio import duplicates, excerpt, listing, load_yaml, number, numbers, one_line_name

OBSTACLE_TYPES = ("box", "cylinder", "sphere", "mesh")


@dataclass(frozen=True)
class Obstacle:
    name: str
    type: str
    pose: np.ndarray  # 4x4 world pose
    size: tuple = ()  # box (x, y, z); cylinder (radius, length); sphere (radius,)
    mesh_file: str | None = None
    mesh_scale: tuple = (1.0, 1.0, 1.0)


@dataclass
class Scene:
    name: str
    robot_base: np.ndarray = field(default_factory=lambda: np.eye(4))
    obstacles: list[Obstacle] = field(default_factory=list)
    configurations: dict[str, np.ndarray] = field(default_factory=dict)
    target_point: np.ndarray | None = None
    path: Path | None = None
    target_object: str | None = None  # the obstacle being grasped (None: the one the goal's hand grasps)

    def configuration(self, name: str) -> np.ndarray:
        try:
            return self.configurations[name].copy()
        except KeyError:
            where = f"scene {self.path or self.name}"
            raise ValueError(f"{where}: no configuration named {excerpt(name)}; it has "
                             f"{listing(sorted(self.configurations), 10)}") from None


class SceneError(ValueError):
    pass


MAX_MESH_BYTES = 32 * 1024 * 1024  # a mesh obstacle file (STL/OBJ/DAE) larger than this is refused


MAX_LENGTH = 1.0e4  # m: coordinates and sizes beyond 10 km are refused (a typo, or values at which the
# collision culling's products overflow: a 1e308 m table was "valid" around the robot)


def _vector(value, n, where, bound: float | None = MAX_LENGTH):
    try:
        out = numbers(value, where, n)
    except ValueError as exc:
        raise SceneError(str(exc)) from None
    if bound is not None:
        _bounded(out, where, bound)
    return out


def _bounded(values, where, bound=MAX_LENGTH, unit=" m"):
    big = np.flatnonzero(np.abs(np.atleast_1d(values)) > bound)
    if big.size:
        i = int(big[0])
        shown = f"{where}[{i}]" if np.ndim(values) else where
        raise SceneError(f"{shown}: {float(np.atleast_1d(values)[i]):g}{unit} is beyond the limit of "
                         f"{bound:g}{unit}")


def _positive(value, where, bound: float = MAX_LENGTH, unit=" m"):
    try:
        v = number(value, where, positive=True)
    except ValueError as exc:
        raise SceneError(str(exc)) from None
    _bounded(v, where, bound, unit)
    return v


def _unknown(entry, allowed, where, what="field(s)", suffix=""):
    unknown = sorted(str(k) for k in entry if k not in allowed)
    if unknown:
        raise SceneError(f"{where}: unknown {what} {listing(unknown)}{suffix}")


def _pose(entry, where):
    if not isinstance(entry, dict):
        raise SceneError(f"{where}: expected a mapping with xyz and rpy, got {excerpt(entry)}")
    _unknown(entry, {"xyz", "rpy"}, where, "key(s)")
    return pose_matrix(_vector(entry.get("xyz", [0, 0, 0]), 3, f"{where}.xyz"),
                       _vector(entry.get("rpy", [0, 0, 0]), 3, f"{where}.rpy", bound=None))


def _mesh_path(value, where, base_dir):
    if not isinstance(value, str) or not value:
        raise SceneError(f"{where}: missing field 'file' for a mesh")
    try:
        mesh = Path(value)
        if not mesh.is_absolute() and base_dir is not None:
            mesh = base_dir / mesh
        ok = mesh.is_file()
        size = mesh.stat().st_size if ok else 0
    except (OSError, ValueError) as exc:  # a name too long, a NUL byte
        raise SceneError(f"{where}.file: not a usable path {excerpt(value)}: "
                         f"{getattr(exc, 'strerror', None) or exc}") from None
    if not ok:
        raise SceneError(f"{where}.file: mesh file not found: {excerpt(str(mesh), 200)}")
    if size > MAX_MESH_BYTES:
        raise SceneError(f"{where}.file: {mesh} is larger than the limit of {MAX_MESH_BYTES // 2**20} MiB")
    return mesh


def _mesh_scale(value, where):
    """A positive finite scale: one number or [sx, sy, sz] (NaN, 0 and negative refused)."""
    if isinstance(value, (list, tuple)):
        if len(value) != 3:
            raise SceneError(f"{where}: expected a number or a list of 3 numbers, got {excerpt(value)}")
        return tuple(_positive(v, f"{where}[{i}]", unit="") for i, v in enumerate(value))
    return (_positive(value, where, unit=""),) * 3


def parse_obstacle(entry, where, base_dir: Path | None = None) -> Obstacle:
    """One obstacle from its mapping (the scene file's format); SceneError names `where` and the field."""
    if not isinstance(entry, dict):
        raise SceneError(f"{where}: expected a mapping, got {excerpt(entry)}")
    name = entry.get("name")
    if "name" not in entry:
        raise SceneError(f"{where}: missing field 'name'")
    if not isinstance(name, str) or not name:
        raise SceneError(f"{where}.name: expected a non-empty string, got {excerpt(name)}")
    where = f"{where} ({one_line_name(name)})"
    kind = entry.get("type")
    if kind not in OBSTACLE_TYPES:
        raise SceneError(f"{where}: unknown obstacle type {excerpt(kind)} "
                         f"(expected one of {', '.join(OBSTACLE_TYPES)})")
    allowed = {"name", "type", "xyz", "rpy", {"box": "size", "cylinder": "radius", "sphere": "radius",
                                              "mesh": "file"}[kind]}
    allowed |= {"length"} if kind == "cylinder" else {"scale"} if kind == "mesh" else set()
    _unknown(entry, allowed, where, suffix=f" for type {kind}")
    pose = _pose({k: entry[k] for k in ("xyz", "rpy") if k in entry}, where)
    if kind == "box":
        if "size" not in entry:
            raise SceneError(f"{where}: missing field 'size' ([x, y, z]) for a box")
        size = _vector(entry["size"], 3, f"{where}.size")
        if np.any(size <= 0):
            raise SceneError(f"{where}.size: every side must be positive, got {excerpt(entry['size'])}")
        return Obstacle(name, kind, pose, tuple(size.tolist()))
    if kind == "cylinder":
        for key in ("radius", "length"):
            if key not in entry:
                raise SceneError(f"{where}: missing field '{key}' for a cylinder")
        return Obstacle(name, kind, pose, (_positive(entry["radius"], f"{where}.radius"),
                                           _positive(entry["length"], f"{where}.length")))
    if kind == "sphere":
        if "radius" not in entry:
            raise SceneError(f"{where}: missing field 'radius' for a sphere")
        return Obstacle(name, kind, pose, (_positive(entry["radius"], f"{where}.radius"),))
    if "file" not in entry:
        raise SceneError(f"{where}: missing field 'file' for a mesh")
    mesh = _mesh_path(entry["file"], where, base_dir)
    scale = _mesh_scale(entry.get("scale", [1.0, 1.0, 1.0]), f"{where}.scale")
    return Obstacle(name, kind, pose, (), str(mesh), scale)


def parse_obstacles(entries, where: str, base_dir: Path | None = None) -> list[Obstacle]:
    """A list of obstacle mappings (the scene's `obstacles` format) -> Obstacles with unique names.

    The one obstacle schema: scene files, `hand-arm-plan plan --obstacles` and the node's
    markers all go through it. SceneError (a ValueError) names `where`, the index and the field.
    """
    if entries is None:
        return []
    if not isinstance(entries, list):
        raise SceneError(f"{where}: expected a list of obstacles, got {excerpt(entries)}")
    obstacles = [parse_obstacle(o, f"{where}[{i}]", base_dir) for i, o in enumerate(entries)]
    dup = duplicates(o.name for o in obstacles)
    if dup:
        raise SceneError(f"{where}: duplicate obstacle name(s) {listing(dup)}")
    return obstacles


def joint_values(model: RobotModel, values, where: str, default: np.ndarray | None = None) -> np.ndarray:
    """A {joint_name: radians} mapping -> configuration vector; every joint needed unless `default`.

    Checked by the model's one joint-dict check (RobotModel.joint_values: finite numbers,
    booleans and strings refused); joint limits are checked where the configuration is used
    (the planner names the joint). SceneError names `where`.
    """
    try:
        return model.configuration_from_dict(values, where, default)
    except ValueError as exc:
        raise SceneError(str(exc)) from None


def load_scene(path, model: RobotModel) -> Scene:
    """Read and validate a scene file against the robot model."""
    path = Path(path)
    try:
        found = path.is_file()
    except (OSError, ValueError):
        found = False
    if not found:
        raise SceneError(f"scene file not found: {excerpt(str(path), 300)}")
    try:
        data = load_yaml(path, "scene")
    except ValueError as exc:
        raise SceneError(str(exc)) from None
    return scene_from_dict(data, model, path)


SCENE_FIELDS = ("name", "robot_base", "obstacles", "configurations", "target_point", "target_object", "robot")


def scene_robot_file(path) -> Path | None:
    """The robot file a scene file names (`robot:`, relative to the scene), or None (no such
    key, or the scene file cannot be read: load_scene then says why). SceneError for a
    `robot` value that is not a path to a file."""
    path = Path(path)
    try:
        data = load_yaml(path, "scene") if path.is_file() else None
    except (ValueError, OSError):
        return None
    if not isinstance(data, dict) or data.get("robot") is None:
        return None
    robot = data["robot"]
    if not isinstance(robot, str) or not robot:
        raise SceneError(f"scene {path}: robot must be the path of a robot file, got {excerpt(robot)}")
    full = Path(robot) if Path(robot).is_absolute() else path.parent / robot
    if not full.is_file():
        raise SceneError(f"scene {path}: robot: robot file not found: {excerpt(robot, 200)} (looked for {full})")
    return full


def scene_from_dict(data, model: RobotModel, path: Path | None = None) -> Scene:
    where = f"scene {path}" if path else "scene"
    if not isinstance(data, dict):
        raise SceneError(f"{where}: expected a mapping at the top level")
    _unknown(data, SCENE_FIELDS, where, suffix=f" (known: {list(SCENE_FIELDS)})")
    name = data.get("name")
    if "name" not in data:
        raise SceneError(f"{where}: missing field 'name'")
    if not isinstance(name, str) or not name:
        raise SceneError(f"{where}: field 'name' must be a non-empty string, got {excerpt(name)}")
    base = _pose(data.get("robot_base", {}), f"{where}: robot_base")
    base_dir = path.parent if path else None
    obstacles = parse_obstacles(data.get("obstacles"), f"{where}: obstacles", base_dir)
    configs = {}
    cdata = {} if data.get("configurations") is None else data["configurations"]
    if not isinstance(cdata, dict):
        raise SceneError(f"{where}: configurations must be a mapping of name -> {{joint: value}}, "
                         f"got {excerpt(cdata)}")
    for cname, values in cdata.items():
        configs[str(cname)] = joint_values(model, values, f"{where}: configurations.{one_line_name(cname)}")
    if "start" not in configs:  # a goal is optional: a pose goal or an object to pick needs none
        raise SceneError(f"{where}: configurations must include start")
    target = data.get("target_point")
    if target is not None:
        target = _vector(target, 3, f"{where}: target_point")
    target_object = data.get("target_object")
    if target_object is not None:
        names = [o.name for o in obstacles]
        if not isinstance(target_object, str) or target_object not in names:
            raise SceneError(f"{where}: target_object {excerpt(target_object)} is not one of the obstacles "
                             f"{listing(names)}")
    robot = data.get("robot")
    if robot is not None and (not isinstance(robot, str) or not robot):
        raise SceneError(f"{where}: robot must be the path of a robot file, got {excerpt(robot)}")
    return Scene(name=name, robot_base=base, obstacles=obstacles, configurations=configs,
                 target_point=target, path=path, target_object=target_object)
