# SPDX-License-Identifier: BSD-3-Clause
"""The part of a URDF the planner uses, read with the standard library's XML parser.

Joints (type, parent, child, origin, axis, limits, mimic) and the links' collision geometry
(box, cylinder, sphere, mesh file and scale; also `<capsule radius length>`, which some robots'
files use though the specification has none); visuals, inertials, transmissions and anything
else are not read. yourdfpy reads URDFs fully, but importing it imports trimesh and with it
scipy.spatial and networkx: about 0.5 s more for every process start (the CLI, the node, each
test worker; measured on top of the planner's other imports) for the few fields above. It is
still what the browser viewer reads visuals with, and test_model checks this reader against it.

Values follow the URDF specification (wiki.ros.org/urdf/XML): a missing origin is the
identity, a missing axis (1, 0, 0), a missing mimic multiplier 1 and offset 0; a missing limit
attribute is None (the model makes it unbounded). Anything malformed is a ValueError that names
the file, the joint or link, and the field.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hand_arm_planning.robot.transforms import pose_matrix

__all__ = ["UrdfCollision", "UrdfJoint", "UrdfRobot", "read_urdf"]

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


@dataclass
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # 4x4, the child frame in the parent's
    axis: np.ndarray  # (3,), as written (not normalised)
    lower: float | None
    upper: float | None
    velocity: float | None
    effort: float | None
    mimic: str | None
    multiplier: float
    offset: float


@dataclass
class UrdfCollision:
    link: str
    kind: str  # 'box', 'cylinder', 'sphere', 'capsule' or 'mesh'
    origin: np.ndarray  # 4x4 in the link frame
    size: tuple  # box (x, y, z); cylinder and capsule (radius, length); sphere (radius,); mesh ()
    mesh_file: str | None = None
    mesh_scale: tuple = (1.0, 1.0, 1.0)


@dataclass
class UrdfRobot:
    name: str
    link_names: list
    joints: list
    collisions: list


def _numbers(element, attribute: str, count: int, where: str, default=None) -> tuple | None:
    text = element.get(attribute) if element is not None else None
    if text is None:
        return default
    parts = text.split()
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != count or not all(np.isfinite(values)):
        raise ValueError(f"{where}: {attribute}={text[:60]!r} is not {count} finite number(s)")
    return values


def _size(shape, attribute: str, count: int, where: str) -> tuple:
    """A shape's required numbers (e.g. a box's size): ValueError 'no <shape> <attribute>'."""
    values = _numbers(shape, attribute, count, f"{where} {shape.tag}")
    if values is None:
        raise ValueError(f"{where}: no {shape.tag} {attribute}")
    return values


def _named_twice(names) -> list:
    return sorted({n for n in names if names.count(n) > 1})


def _origin(element, where: str) -> np.ndarray:
    origin = element.find("origin")
    xyz = _numbers(origin, "xyz", 3, f"{where} origin", (0.0, 0.0, 0.0))
    rpy = _numbers(origin, "rpy", 3, f"{where} origin", (0.0, 0.0, 0.0))
    return pose_matrix(xyz, rpy)


def _required(element, attribute: str, where: str) -> str:
    value = element.get(attribute) if element is not None else None
    if not value:
        raise ValueError(f"{where}: no {attribute}")
    return value


def _joint(element) -> UrdfJoint:
    name = _required(element, "name", "a joint")
    where = f"joint {name}"
    kind = _required(element, "type", where)
    if kind not in JOINT_TYPES:
        raise ValueError(f"{where}: unknown type {kind[:40]!r} (one of {', '.join(JOINT_TYPES)})")
    parent = _required(element.find("parent"), "link", f"{where} parent")
    child = _required(element.find("child"), "link", f"{where} child")
    axis = np.array(_numbers(element.find("axis"), "xyz", 3, f"{where} axis", (1.0, 0.0, 0.0)))
    limit, mimic = element.find("limit"), element.find("mimic")

    def limit_value(attribute):
        value = _numbers(limit, attribute, 1, f"{where} limit")
        return None if value is None else value[0]

    return UrdfJoint(name, kind, parent, child, _origin(element, where), axis,
                     limit_value("lower"), limit_value("upper"), limit_value("velocity"), limit_value("effort"),
                     None if mimic is None else _required(mimic, "joint", f"{where} mimic"),
                     1.0 if mimic is None else _numbers(mimic, "multiplier", 1, f"{where} mimic", (1.0,))[0],
                     0.0 if mimic is None else _numbers(mimic, "offset", 1, f"{where} mimic", (0.0,))[0])


def _collisions(link_element, link: str) -> list:
    out = []
    for k, element in enumerate(link_element.findall("collision")):
        where = f"link {link} collision {k}"
        geometry = element.find("geometry")
        shape = None if geometry is None else next(iter(geometry), None)
        if shape is None:
            raise ValueError(f"{where}: no geometry")
        origin, tag = _origin(element, where), shape.tag
        if tag == "box":
            out.append(UrdfCollision(link, "box", origin, _size(shape, "size", 3, where)))
        elif tag in ("cylinder", "capsule"):  # capsule: not in the URDF specification, but in some files
            out.append(UrdfCollision(link, tag, origin, _size(shape, "radius", 1, where)
                                     + _size(shape, "length", 1, where)))
        elif tag == "sphere":
            out.append(UrdfCollision(link, "sphere", origin, _size(shape, "radius", 1, where)))
        elif tag == "mesh":
            scale_text = shape.get("scale")
            if scale_text is not None and len(scale_text.split()) == 1:  # one number: all three axes
                scale = _numbers(shape, "scale", 1, f"{where} mesh") * 3
            else:
                scale = _numbers(shape, "scale", 3, f"{where} mesh", (1.0, 1.0, 1.0))
            out.append(UrdfCollision(link, "mesh", origin, (), _required(shape, "filename", f"{where} mesh"), scale))
        else:
            raise ValueError(f"{where}: unknown geometry {tag[:40]!r} (box, cylinder, sphere, capsule or mesh)")
    return out


def mesh_path(name: str, urdf_path) -> Path | None:
    """The file of a URDF mesh filename, or None when there is none: relative names from the
    URDF's folder, file:// names as paths, package://<package>/<rest> looked up in the folders
    above the URDF (<folder>/<package>/<rest>)."""
    urdf_path = Path(urdf_path)
    if name.startswith("package://"):
        rest = name[len("package://"):]
        candidates = [folder / rest for folder in urdf_path.resolve().parents]
    else:
        path = Path(name[len("file://"):] if name.startswith("file://") else name)
        candidates = [path if path.is_absolute() else urdf_path.parent / path]
    return next((c for c in candidates if c.is_file()), None)


def read_urdf(path) -> UrdfRobot:
    """The robot in URDF file `path` (see the module docstring); ValueError naming what is wrong."""
    path = Path(path)
    try:
        root = ET.parse(str(path)).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"URDF file {path}: cannot be parsed: {exc}") from None
    except OSError as exc:
        raise ValueError(f"URDF file {path}: cannot be read: {exc.strerror or exc}") from None
    try:
        if root.tag != "robot":
            raise ValueError(f"the root element is <{root.tag[:40]}>, not <robot>")
        links = root.findall("link")
        names = [_required(link, "name", "a link") for link in links]
        if _named_twice(names):
            raise ValueError(f"links named more than once: {_named_twice(names)}")
        joints = [_joint(j) for j in root.findall("joint")]
        if _named_twice([j.name for j in joints]):
            raise ValueError(f"joints named more than once: {_named_twice([j.name for j in joints])}")
        known = set(names)
        for j in joints:
            for role, link in (("parent", j.parent), ("child", j.child)):
                if link not in known:
                    raise ValueError(f"joint {j.name}: {role} link {link!r} is not a link of the robot")
        collisions = [c for link, name in zip(links, names) for c in _collisions(link, name)]
        return UrdfRobot(root.get("name", ""), names, joints, collisions)
    except ValueError as exc:
        raise ValueError(f"URDF file {path}: {exc}") from None
