# SPDX-License-Identifier: BSD-3-Clause
"""The robot file: which URDF, which joints are the arm and which the hand, the palm and its
line-of-sight frame, the IK solver, the PMD and allowed-collision-pairs files, the default
preshape and the controller's limits. Everything below it reads names and counts from here
(through `RobotSpec`), never from code. docs/robots.md describes the format step by step.

    format: hand_arm_planning/robot-v1
    name: tx90_sah
    urdf: ../../urdf/tx90_sah.urdf          # paths are relative to this file
    arm:
      joints: [joint_1, ..., joint_6]       # base to flange: 6 or 7 revolute joints
      ik: tx90                              # tx90 (closed form) or numeric
      # numeric only (all optional): seeds, iterations, redundant_joint
    hand:
      joints: [sah_thumb_roll, ...]         # every other actuated joint of the URDF
      palm_link: sah_palm                   # the palm: the goal's palm pose is this link's
      sight_frame: sah_sight                # fixed to the palm; its +x is the line of sight
      thumb: sah_thumb_roll                 # the thumb's first joint (grasps need the thumb)
      default_preshape: {sah_thumb_roll: 1.33, ...}   # every hand joint, radians
    pmd_file: ../pmd_sah_paper.yaml
    allowed_pairs: ../collision.yaml
    controller:                             # optional: acceleration limits, rad/s^2
      arm_acceleration: 5.0
      hand_acceleration: 10.0

`load_robot_file` checks the file alone (keys, types, files that exist);
`RobotSpec.check_model` checks it against its URDF (joints, links, the chains); both raise
one ValueError naming the file, the key and the value.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hand_arm_planning.yamlio import excerpt, listing, number, one_line_name, read_yaml_mapping

__all__ = ["RobotSpec", "load_robot_file", "IK_SOLVERS", "ROBOT_FORMAT"]

ROBOT_FORMAT = "hand_arm_planning/robot-v1"
IK_SOLVERS = ("tx90", "numeric")
_TOP = ("format", "name", "urdf", "arm", "hand", "pmd_file", "allowed_pairs", "controller")
_REQUIRED_TOP = ("urdf", "arm", "hand", "pmd_file", "allowed_pairs")
_ARM = ("joints", "ik", "seeds", "iterations", "redundant_joint")
_HAND = ("joints", "palm_link", "sight_frame", "thumb", "default_preshape")
_CONTROLLER = ("arm_acceleration", "hand_acceleration")


@dataclass(frozen=True)
class RobotSpec:
    """A robot file, read and checked (see the module docstring). Paths are absolute."""

    path: Path | None
    name: str
    urdf: Path
    arm_joints: tuple
    hand_joints: tuple
    palm_link: str
    sight_frame: str
    thumb_joint: str
    ik: str = "tx90"
    ik_seeds: int = 8
    ik_iterations: int = 60
    redundant_joint: str | None = None
    default_preshape: dict = field(default_factory=dict)
    pmd_file: Path | None = None
    allowed_pairs_file: Path | None = None
    arm_acceleration: float = 5.0
    hand_acceleration: float = 10.0

    @property
    def where(self) -> str:
        return f"robot file {one_line_name(self.path, 200)}" if self.path else f"robot {self.name}"

    def acceleration_limits(self, joint_names) -> np.ndarray:
        """Per-joint acceleration limits [rad/s^2] for `joint_names` (arm or hand value)."""
        arm = set(self.arm_joints)
        return np.array([self.arm_acceleration if n in arm else self.hand_acceleration for n in joint_names])

    def check_model(self, model) -> None:
        """ValueError naming this file, the key and the value where the URDF's model does not
        fit: a joint or link it lacks, joints neither arm nor hand, an arm chain that does not
        end at the palm (or a moving joint on it that is not the arm's), a sight frame not
        fixed to the palm, a hand joint off the palm's subtree, a body without geometry."""
        where = self.where
        urdf = f"URDF {one_line_name(model.urdf_path, 200)}"
        actuated = set(model.joint_names)
        joints = {j.name: j for j in model.joints}
        for key, names in (("arm.joints", self.arm_joints), ("hand.joints", self.hand_joints)):
            for n in names:
                if n not in joints:
                    raise ValueError(f"{where}: {key}: joint {excerpt(n)} is not in the {urdf} (its actuated "
                                     f"joints: {listing(model.joint_names, 30)})")
                if n not in actuated:
                    raise ValueError(f"{where}: {key}: joint {excerpt(n)} of the {urdf} is "
                                     f"{'a mimic joint' if joints[n].mimic else 'fixed'}; list actuated joints only")
        for key, link in (("hand.palm_link", self.palm_link), ("hand.sight_frame", self.sight_frame)):
            if link not in model.link_index:
                raise ValueError(f"{where}: {key}: link {excerpt(link)} is not in the {urdf}")
        other = [n for n in model.joint_names if n not in set(self.arm_joints) | set(self.hand_joints)]
        if other:
            raise ValueError(f"{where}: hand.joints: the {urdf}'s actuated joint(s) {listing(other)} are in "
                             f"neither arm.joints nor hand.joints (every actuated joint must be in one)")
        for j in self.arm_joints:
            if joints[j].type not in ("revolute", "continuous"):
                raise ValueError(f"{where}: arm.joints: {j} is {joints[j].type}; the arm's joints must be revolute")
        # The chain root -> palm: its moving joints must be exactly the arm's, in order.
        chain, link = [], self.palm_link
        while link in model.parent_joint:
            j = model.parent_joint[link]
            if j.type != "fixed":
                chain.append(j.name)
            link = j.parent
        chain.reverse()
        if chain != list(self.arm_joints):
            missing = [j for j in self.arm_joints if j not in chain]
            if missing:
                raise ValueError(f"{where}: arm.joints: {listing(missing)} not on the chain from "
                                 f"{model.root} to the palm {self.palm_link} (that chain's joints: "
                                 f"{listing(chain, 12)}): the arm chain does not reach the palm")
            raise ValueError(f"{where}: arm.joints: {listing(self.arm_joints, 12)} must be the moving joints from "
                             f"{model.root} to the palm {self.palm_link} in that order: {listing(chain, 12)}")
        # The sight frame: the palm itself or below it through fixed joints only.
        link = self.sight_frame
        while link != self.palm_link:
            j = model.parent_joint.get(link)
            if j is None or j.type != "fixed":
                raise ValueError(f"{where}: hand.sight_frame: {self.sight_frame} is not fixed to the palm "
                                 f"{self.palm_link} (it must be the palm or a link below it through fixed joints)")
            link = j.parent
        below_palm = self.hand_links(model)
        for n in self.hand_joints:
            if joints[n].child not in below_palm:
                raise ValueError(f"{where}: hand.joints: {n} does not move a link below the palm {self.palm_link}")
        if self.thumb_joint not in self.hand_joints:
            raise ValueError(f"{where}: hand.thumb: {excerpt(self.thumb_joint)} is not one of hand.joints")
        if self.redundant_joint is not None and self.redundant_joint not in self.arm_joints:
            raise ValueError(f"{where}: arm.redundant_joint: {excerpt(self.redundant_joint)} is not one of arm.joints")
        if self.ik == "tx90" and len(self.arm_joints) != 6:
            raise ValueError(f"{where}: arm.ik: tx90 is the closed form of a 6-joint arm; "
                             f"this arm has {len(self.arm_joints)} (use ik: numeric)")
        if self.default_preshape:  # every hand joint, within its limits
            model.joint_values(self.default_preshape, f"{where}: hand.default_preshape", list(self.hand_joints),
                               limits=True, kind="hand joint")
        # Bodies without collision geometry: every arm joint's body and the palm need one, and
        # every hand joint's subtree (a finger's phalanx and what it carries).
        with_geometry = {g.link for g in model.geometries}
        if self.palm_link not in with_geometry:
            raise ValueError(f"{where}: hand.palm_link: the {urdf}'s link {self.palm_link} has no collision geometry")
        for key, names in (("arm.joints", self.arm_joints), ("hand.joints", self.hand_joints)):
            for n in names:
                body = _rigid_body(model, joints[n].child) if key == "arm.joints" else _subtree(model, joints[n].child)
                if not body & with_geometry:
                    raise ValueError(f"{where}: {key}: the {urdf}'s link {joints[n].child} (moved by {n}) has no "
                                     f"collision geometry")

    def hand_links(self, model) -> set:
        """The palm link and every link below it."""
        return _subtree(model, self.palm_link)


def _subtree(model, link: str) -> set:
    out, todo = {link}, [link]
    while todo:
        parent = todo.pop()
        for j in model.joints:
            if j.parent == parent and j.child not in out:
                out.add(j.child)
                todo.append(j.child)
    return out


def _rigid_body(model, link: str) -> set:
    """`link` and the links fixed to it (through fixed joints, either way)."""
    out, todo = {link}, [link]
    while todo:
        cur = todo.pop()
        for j in model.joints:
            if j.type != "fixed":
                continue
            for a, b in ((j.parent, j.child), (j.child, j.parent)):
                if a == cur and b not in out:
                    out.add(b)
                    todo.append(b)
    return out


def _names(value, where: str, key: str, minimum: int = 1) -> tuple:
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        raise ValueError(f"{where}: {key} must be a list of joint names, got {excerpt(value)}")
    dup = sorted({v for v in value if value.count(v) > 1})
    if dup:
        raise ValueError(f"{where}: {key}: joint(s) {listing(dup)} listed twice")
    if len(value) < minimum:
        raise ValueError(f"{where}: {key}: at least {minimum} joint(s) needed, got {len(value)}")
    return tuple(value)


def _name(value, where: str, key: str) -> str:
    if not isinstance(value, str) or not value:
        raise ValueError(f"{where}: {key} must be a name (a string), got {excerpt(value)}")
    return value


def _keys(value: dict, where: str, allowed, required=()) -> dict:
    """value, with no key outside `allowed` and every key of `required`; ValueError otherwise."""
    unknown = [k for k in value if k not in allowed]
    if unknown:
        raise ValueError(f"{where}unknown key(s) {listing(unknown)} (known: {', '.join(allowed)})")
    missing = [k for k in required if k not in value]
    if missing:
        raise ValueError(f"{where}missing key(s) {', '.join(missing)}")
    return value


def _mapping(data, key: str, where: str, allowed, required=()) -> dict:
    value = data.get(key)
    if not isinstance(value, dict):
        raise ValueError(f"{where}: {key} must be a mapping, got {excerpt(value)}")
    return _keys(value, f"{where}: {key}: ", allowed, required)


def _file(base: Path, value, where: str, key: str, missing_ok=()) -> Path:
    if not isinstance(value, str) or not value:
        raise ValueError(f"{where}: {key} must be a file path (a string), got {excerpt(value)}")
    path = Path(value)
    path = path if path.is_absolute() else (base / path)
    if not path.is_file() and key not in missing_ok:
        raise ValueError(f"{where}: {key}: file not found: {one_line_name(value, 200)} "
                         f"(looked for {one_line_name(path.resolve(), 300)})")
    return path.resolve()


def load_robot_file(path, missing_ok=()) -> RobotSpec:
    """Read and check a robot file (the URDF is checked against it by `check_model`, which
    `robot.system.load_system` calls). ValueError naming the file, the key and the value.
    missing_ok: keys whose files may not exist yet ('pmd_file', 'allowed_pairs': the commands
    that write them)."""
    path = Path(path)
    where = f"robot file {one_line_name(path, 200)}"
    if not path.is_file():
        raise ValueError(f"{where}: file not found")
    data = _keys(read_yaml_mapping(path, "robot file"), f"{where}: ", _TOP, _REQUIRED_TOP)
    fmt = data.get("format", ROBOT_FORMAT)
    if fmt != ROBOT_FORMAT:
        raise ValueError(f"{where}: format: {excerpt(fmt)} is not {ROBOT_FORMAT}")
    base = path.resolve().parent
    arm = _mapping(data, "arm", where, _ARM, ("joints", "ik"))
    hand = _mapping(data, "hand", where, _HAND, ("joints", "palm_link", "sight_frame", "thumb"))
    arm_joints = _names(arm["joints"], where, "arm.joints", 6)
    if len(arm_joints) > 7:
        raise ValueError(f"{where}: arm.joints: {len(arm_joints)} joints; arms of 6 or 7 joints are supported")
    ik = arm["ik"]
    if ik not in IK_SOLVERS:
        raise ValueError(f"{where}: arm.ik: {excerpt(ik)} is not one of {', '.join(IK_SOLVERS)}")
    if ik == "tx90" and any(k in arm for k in ("seeds", "iterations", "redundant_joint")):
        raise ValueError(f"{where}: arm: seeds, iterations and redundant_joint are options of ik: numeric")
    seeds = int(number(arm.get("seeds", 8), f"{where}: arm.seeds", integer=True, low=1, high=256))
    iterations = int(number(arm.get("iterations", 60), f"{where}: arm.iterations", integer=True, low=1, high=10000))
    redundant = arm.get("redundant_joint")
    if redundant is not None:
        redundant = _name(redundant, where, "arm.redundant_joint")
    hand_joints = _names(hand["joints"], where, "hand.joints", 1)
    both = sorted(set(arm_joints) & set(hand_joints))
    if both:
        raise ValueError(f"{where}: joint(s) {listing(both)} in both arm.joints and hand.joints")
    preshape = hand.get("default_preshape", {})
    if not isinstance(preshape, dict):
        raise ValueError(f"{where}: hand.default_preshape must be a mapping joint -> radians, got {excerpt(preshape)}")
    preshape = {str(k): number(v, f"{where}: hand.default_preshape.{k}") for k, v in preshape.items()}
    controller = _mapping(data, "controller", where, _CONTROLLER) if "controller" in data else {}
    acc = {k: number(controller.get(k, d), f"{where}: controller.{k}", low=0.0)
           for k, d in (("arm_acceleration", 5.0), ("hand_acceleration", 10.0))}
    for k, v in acc.items():
        if not (v > 0 and math.isfinite(v)):
            raise ValueError(f"{where}: controller.{k} must be positive, got {v}")
    name = data.get("name", path.stem)
    return RobotSpec(
        path=path.resolve(), name=_name(name, where, "name"), urdf=_file(base, data["urdf"], where, "urdf"),
        arm_joints=arm_joints, hand_joints=hand_joints,
        palm_link=_name(hand["palm_link"], where, "hand.palm_link"),
        sight_frame=_name(hand["sight_frame"], where, "hand.sight_frame"),
        thumb_joint=_name(hand["thumb"], where, "hand.thumb"), ik=ik, ik_seeds=seeds, ik_iterations=iterations,
        redundant_joint=redundant, default_preshape=preshape,
        pmd_file=_file(base, data["pmd_file"], where, "pmd_file", missing_ok),
        allowed_pairs_file=_file(base, data["allowed_pairs"], where, "allowed_pairs", missing_ok),
        arm_acceleration=acc["arm_acceleration"], hand_acceleration=acc["hand_acceleration"])
