# SPDX-License-Identifier: BSD-3-Clause
"""A grasped object attached to the palm: one more robot link, so every check covers it.

After the grasp the object moves rigidly with the palm. `attach_object` builds the robot with
one extra link `attached:<name>`, fixed to the palm link, whose collision primitive is the
obstacle's own shape placed by the grasp-time palm-to-object transform; the world loses the
obstacle. A CollisionChecker built on that model treats the object like any other link:
distances to the environment (compiled kernels; fcl for meshes), self pairs against the arm,
and its motion bound along a step (robot/edges.py `MotionBound`: the palm's joint chain
carries it) for certification. Pairs of the object with the hand's links (the palm, the
fingers) are allowed: the fingers hold it. Nothing of the kernels changes.

`support_obstacles` names what the object stands on: obstacles within the padding of it whose
distance grows when the object moves along the lift (a table under a can, not a can on top
of it). The lift may leave contact with them; everything else keeps `padding`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hand_arm_planning.robot.collision import CollisionChecker
from hand_arm_planning.robot.model import JointInfo, LinkGeometry, RobotModel
from hand_arm_planning.robot.system import HandArmSystem

ATTACHED_PREFIX = "attached:"


@dataclass
class AttachedObject:
    """The object held by the palm: its name, the grasp-time palm-to-object transform, and the
    system (robot with the object as a link, world without it) that checks it."""

    name: str
    palm_to_object: np.ndarray  # (4, 4)
    system: HandArmSystem
    obstacle: object  # scene.Obstacle at grasp time

    @property
    def link(self) -> str:
        return ATTACHED_PREFIX + self.name

    @property
    def geometry_index(self) -> int:
        """The object's primitive among the attached checker's geometries (the last one)."""
        return len(self.system.checker.geometry_links) - 1

    def poses(self, q) -> np.ndarray:
        """(N, 4, 4) world poses of the object at configurations q (N, dof): the palm's pose
        times the grasp-time transform."""
        return self.system.kinematics.palm_pose(np.atleast_2d(q)) @ self.palm_to_object

    def obstacle_at(self, pose) -> object:
        """The object as a scene obstacle at a world pose (e.g. where it was put down)."""
        return dataclasses.replace(self.obstacle, pose=np.asarray(pose, float).copy())


def find_obstacle(system: HandArmSystem, name: str):
    """The scene obstacle called name; ValueError naming the obstacles otherwise."""
    for o in system.scene.obstacles:
        if o.name == name:
            return o
    raise ValueError(f"target object {name!r} is not an obstacle of the scene; its obstacles are "
                     f"{[o.name for o in system.scene.obstacles]}")


def attach_object(system: HandArmSystem, name: str, q_grasp) -> AttachedObject:
    """The system with obstacle `name` attached to the palm as held at configuration q_grasp."""
    obstacle = find_obstacle(system, name)
    model = system.model
    palm = system.kinematics.palm_pose(np.asarray(q_grasp, float))
    palm_to_object = np.linalg.inv(palm) @ obstacle.pose
    link = ATTACHED_PREFIX + name
    palm_link = system.kinematics.palm_link
    joint = JointInfo(f"attach_{name}", "fixed", palm_link, link, np.eye(4), np.array([1.0, 0.0, 0.0]),
                      0.0, 0.0, 0.0, 0.0)
    geometry = LinkGeometry(link, obstacle.type, palm_to_object, tuple(obstacle.size), obstacle.mesh_file,
                            tuple(obstacle.mesh_scale))
    extended = RobotModel(model.name, list(model.joints) + [joint], list(model.link_names) + [link], model.root,
                          list(model.geometries) + [geometry], model.urdf_path, model.acceleration_limits)
    checker = system.checker
    hand_links = sorted({g for g, h in zip(checker.geometry_links, checker.geometry_is_hand) if h} | {palm_link})
    allowed = [tuple(p) for p in checker.allowed_pairs if len(p) == 2] + [(h, link) for h in hand_links]
    scene = dataclasses.replace(system.scene, obstacles=[o for o in system.scene.obstacles if o.name != name])
    extended_checker = CollisionChecker(extended, scene, allowed, hand_links=checker.hand_links)
    attached = HandArmSystem(extended, scene, extended_checker, system.kinematics)
    return AttachedObject(name, palm_to_object, attached, obstacle)


def support_obstacles(attached: AttachedObject, q_grasp, padding: float, direction, probe: float = 0.002) -> list:
    """Names of the obstacles the object stands on at q_grasp: within `padding` of it (or
    touching) and at least probe / 2 farther from it once it is moved `probe` m along `direction`."""
    checker = attached.system.checker
    g = attached.geometry_index
    gp = checker.geometry_poses(np.asarray(q_grasp, float)[None])
    moved = gp.copy()
    moved[0, g, :3, 3] += probe * np.asarray(direction, float)
    out = []
    names = checker.obstacle_names
    for o, name in enumerate(names):
        only = checker.padding_matrix(0.0, [n for k, n in enumerate(names) if k != o])
        here = checker.geometry_clearance(geometry_poses=gp, padding=only)[0][0, g]
        if here >= padding:
            continue
        there = checker.geometry_clearance(geometry_poses=moved, padding=only)[0][0, g]
        if there > here + 0.5 * probe:  # a side neighbour's distance stays (up to round-off)
            out.append(name)
    return out
