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

Every loading error names the file and the field.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from hand_arm_planning.robot.model import RobotModel
from hand_arm_planning.robot.transforms import pose_matrix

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
    target_object: str | None = None  # the obstacle being grasped (None: the one nearest P_W)

    def configuration(self, name: str) -> np.ndarray:
        try:
            return self.configurations[name].copy()
        except KeyError:
            where = f"scene {self.path or self.name}"
            raise ValueError(f"{where}: no configuration named {name!r}; it has "
                             f"{sorted(self.configurations)}") from None


class SceneError(ValueError):
    pass


def _vector(value, n, where):
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise SceneError(f"{where}: expected a list of {n} numbers, got {value!r}")
    try:
        out = np.array([float(v) for v in value])
    except (TypeError, ValueError):
        raise SceneError(f"{where}: non-numeric value in {value!r}") from None
    if not np.all(np.isfinite(out)):
        raise SceneError(f"{where}: not finite: {value!r}")
    return out


def _positive(value, where):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SceneError(f"{where}: expected a positive number, got {value!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise SceneError(f"{where}: expected a positive number, got {value!r}")
    return v


def _pose(entry, where):
    if not isinstance(entry, dict):
        raise SceneError(f"{where}: expected a mapping with xyz and rpy, got {entry!r}")
    unknown = set(entry) - {"xyz", "rpy"}
    if unknown:
        raise SceneError(f"{where}: unknown key(s) {sorted(unknown)}")
    return pose_matrix(_vector(entry.get("xyz", [0, 0, 0]), 3, f"{where}.xyz"),
                       _vector(entry.get("rpy", [0, 0, 0]), 3, f"{where}.rpy"))


def parse_obstacle(entry, where, base_dir: Path | None = None) -> Obstacle:
    if not isinstance(entry, dict):
        raise SceneError(f"{where}: expected a mapping, got {entry!r}")
    name = entry.get("name")
    if not isinstance(name, str) or not name:
        raise SceneError(f"{where}: missing field 'name'")
    where = f"{where} ({name})"
    kind = entry.get("type")
    if kind not in OBSTACLE_TYPES:
        raise SceneError(f"{where}: unknown obstacle type {kind!r} (expected one of {', '.join(OBSTACLE_TYPES)})")
    allowed = {"name", "type", "xyz", "rpy", {"box": "size", "cylinder": "radius", "sphere": "radius",
                                              "mesh": "file"}[kind]}
    allowed |= {"length"} if kind == "cylinder" else {"scale"} if kind == "mesh" else set()
    unknown = set(entry) - allowed
    if unknown:
        raise SceneError(f"{where}: unknown field(s) {sorted(unknown)} for type {kind}")
    pose = _pose({k: entry[k] for k in ("xyz", "rpy") if k in entry}, where)
    if kind == "box":
        if "size" not in entry:
            raise SceneError(f"{where}: missing field 'size' ([x, y, z]) for a box")
        size = _vector(entry["size"], 3, f"{where}.size")
        if np.any(size <= 0):
            raise SceneError(f"{where}.size: every side must be positive, got {entry['size']!r}")
        return Obstacle(name, kind, pose, tuple(size))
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
    if "file" not in entry or not isinstance(entry["file"], str):
        raise SceneError(f"{where}: missing field 'file' for a mesh")
    mesh = Path(entry["file"])
    if not mesh.is_absolute() and base_dir is not None:
        mesh = base_dir / mesh
    if not mesh.is_file():
        raise SceneError(f"{where}.file: mesh file not found: {mesh}")
    scale = entry.get("scale", [1.0, 1.0, 1.0])
    scale = (float(scale),) * 3 if isinstance(scale, (int, float)) else tuple(_vector(scale, 3, f"{where}.scale"))
    return Obstacle(name, kind, pose, (), str(mesh), scale)


def load_scene(path, model: RobotModel) -> Scene:
    """Read and validate a scene file against the robot model."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"scene file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise SceneError(f"scene {path}: not valid YAML: {exc}") from None
    return scene_from_dict(data, model, path)


def scene_from_dict(data, model: RobotModel, path: Path | None = None) -> Scene:
    where = f"scene {path}" if path else "scene"
    if not isinstance(data, dict):
        raise SceneError(f"{where}: expected a mapping at the top level")
    known = {"name", "robot_base", "obstacles", "configurations", "target_point", "target_object"}
    unknown = set(data) - known
    if unknown:
        raise SceneError(f"{where}: unknown field(s) {sorted(unknown)} (known: {sorted(known)})")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise SceneError(f"{where}: missing field 'name'")
    base = _pose(data.get("robot_base", {}), f"{where}: robot_base")
    obstacles_data = data.get("obstacles") or []
    if not isinstance(obstacles_data, list):
        raise SceneError(f"{where}: obstacles must be a list")
    base_dir = path.parent if path else None
    obstacles = [parse_obstacle(o, f"{where}: obstacles[{i}]", base_dir) for i, o in enumerate(obstacles_data)]
    names = [o.name for o in obstacles]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SceneError(f"{where}: duplicate obstacle name(s) {dup}")
    configs = {}
    cdata = data.get("configurations") or {}
    if not isinstance(cdata, dict):
        raise SceneError(f"{where}: configurations must be a mapping of name -> {{joint: value}}")
    for cname, values in cdata.items():
        cw = f"{where}: configurations.{cname}"
        if not isinstance(values, dict):
            raise SceneError(f"{cw}: expected a mapping joint_name -> radians")
        try:
            configs[str(cname)] = model.configuration_from_dict(values, cw)
        except ValueError as exc:
            raise SceneError(str(exc)) from None
    missing = [n for n in ("start", "goal") if n not in configs]
    if missing:
        raise SceneError(f"{where}: configurations must include {' and '.join(missing)}")
    target = data.get("target_point")
    if target is not None:
        target = _vector(target, 3, f"{where}: target_point")
    target_object = data.get("target_object")
    if target_object is not None and target_object not in names:
        raise SceneError(f"{where}: target_object {target_object!r} is not one of the obstacles {names}")
    return Scene(name=name, robot_base=base, obstacles=obstacles, configurations=configs,
                 target_point=target, path=path, target_object=target_object)
