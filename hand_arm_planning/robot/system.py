# SPDX-License-Identifier: BSD-3-Clause
"""The hand-arm system of one scene: robot model, scene, collision checker and kinematics together."""
from __future__ import annotations

import dataclasses
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hand_arm_planning.robot.collision import CollisionChecker, load_allowed_pairs
from hand_arm_planning.robot.kinematics import HandArmKinematics
from hand_arm_planning.resources import DEFAULT_ROBOT, DEFAULT_SCENE, data_path
from hand_arm_planning.robot.model import RobotModel
from hand_arm_planning.robot.robot_file import RobotSpec, load_robot_file
from hand_arm_planning.robot.scene import Obstacle, Scene, load_scene, scene_robot_file
from hand_arm_planning.robot.transforms import pose_matrix


@dataclass
class HandArmSystem:
    model: RobotModel
    scene: Scene
    checker: CollisionChecker
    kinematics: HandArmKinematics

    # The kinematics' data, for the many callers that index configurations.
    @property
    def robot(self) -> RobotSpec:
        """The robot file this system was built from."""
        return self.kinematics.robot

    @property
    def ik(self):
        return self.kinematics.ik

    @property
    def arm_index(self) -> np.ndarray:  # positions of the arm joints in a configuration vector
        return self.kinematics.arm_index

    @property
    def hand_index(self) -> np.ndarray:  # positions of the hand joints
        return self.kinematics.hand_index

    @property
    def flange_to_palm(self) -> np.ndarray:  # 4x4 fixed transform: the last arm link -> palm
        return self.kinematics.flange_to_palm

    @property
    def hand_joint_names(self) -> list[str]:
        return self.kinematics.hand_joint_names

    def palm_pose(self, q) -> np.ndarray:
        """World pose(s) of the palm frame for configuration(s) q."""
        return self.kinematics.palm_pose(q)

    def sight_pose(self, q) -> np.ndarray:
        """World pose(s) of the line-of-sight frame (its +x is the paper's x_p)."""
        return self.kinematics.sight_pose(q)

    def flange_poses(self, palm_world: np.ndarray) -> np.ndarray:
        """Flange (the last arm link) poses in the robot base frame for world palm poses (..., 4, 4)."""
        return self.kinematics.flange_poses(palm_world)

    def arm_solutions(self, palm_world: np.ndarray, q_ref=None) -> np.ndarray:
        """Arm joint solutions (M, arm dof) within limits that put the palm at palm_world."""
        return self.kinematics.arm_solutions(palm_world, q_ref)

    # ------------------------------------------------------------------ the world
    @property
    def obstacles(self) -> list[Obstacle]:
        return list(self.scene.obstacles)

    def with_obstacles(self, obstacles) -> "HandArmSystem":
        """The same robot in a world whose obstacles are exactly `obstacles` (a list of
        scene.Obstacle with unique names). Nothing is reloaded: the model, the kinematics and
        the robot's collision geometry are shared; only the obstacles' part is built. This
        system is not changed (a running plan keeps it)."""
        obstacles = list(obstacles)
        for i, o in enumerate(obstacles):
            if not isinstance(o, Obstacle):
                raise ValueError(f"obstacles[{i}]: expected a scene.Obstacle, got {type(o).__name__}")
        names = [o.name for o in obstacles]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"duplicate obstacle name(s) {dup}")
        scene = dataclasses.replace(self.scene, obstacles=obstacles)
        return HandArmSystem(self.model, scene, self.checker.with_obstacles(obstacles, scene), self.kinematics)


def load_robot(robot=None, urdf=None, collision_config=None, missing_ok=()) -> tuple[RobotSpec, RobotModel]:
    """The robot file (a path, a RobotSpec, or None: the installed config/robots/tx90_sah.yaml)
    and its URDF's model, checked against each other; `urdf` and `collision_config` replace
    the file's `urdf` and `allowed_pairs`; missing_ok: as load_robot_file's. ValueError naming
    the file, the key and the value."""
    spec = robot if isinstance(robot, RobotSpec) else load_robot_file(robot or data_path(DEFAULT_ROBOT), missing_ok)
    if urdf is not None:
        spec = dataclasses.replace(spec, urdf=Path(urdf))
    if collision_config is not None:
        spec = dataclasses.replace(spec, allowed_pairs_file=Path(collision_config))
    model = RobotModel.from_urdf(spec.urdf)
    spec.check_model(model)
    model.acceleration_limits = spec.acceleration_limits(model.joint_names)
    return spec, model


def load_system(urdf=None, scene=None, collision_config=None, robot=None) -> HandArmSystem:
    """Build the system from files; None means the installed default of each (the robot: the
    scene file's `robot`, else config/robots/tx90_sah.yaml; `urdf` and `collision_config`
    override the robot file's)."""
    if robot is None and scene is not None and not isinstance(scene, Scene):
        robot = scene_robot_file(scene)
    spec, model = load_robot(robot, urdf, collision_config)
    scene_obj = scene if isinstance(scene, Scene) else load_scene(scene or data_path(DEFAULT_SCENE), model)
    allowed = load_allowed_pairs(spec.allowed_pairs_file)
    checker = CollisionChecker(model, scene_obj, allowed, hand_links=spec.hand_links(model))
    return HandArmSystem(model, scene_obj, checker, HandArmKinematics(model, scene_obj.robot_base, spec))


def bench_world_rebuild(system: HandArmSystem | None = None, n: int = 100, repeats: int = 5,
                        seed: int = 0, verbose: bool = False) -> dict:
    """Time `system.with_obstacles` for n random primitive obstacles (boxes, cylinders and
    spheres around the robot): {'obstacles': n, 'repeats', 'best_ms', 'median_ms'}. The
    robot's part is shared, so this is the whole cost of a world change. verbose: print one line."""
    system = system or load_system()
    rng = np.random.default_rng(seed)
    kinds = ("box", "cylinder", "sphere")
    obstacles = []
    for i in range(n):
        kind = kinds[i % 3]
        size = {"box": tuple(rng.uniform(0.02, 0.2, 3)), "cylinder": tuple(rng.uniform(0.02, 0.2, 2)),
                "sphere": (float(rng.uniform(0.02, 0.1)),)}[kind]
        pose = pose_matrix(rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 1.5]), rng.uniform(-np.pi, np.pi, 3))
        obstacles.append(Obstacle(f"bench_{i}", kind, pose, size))
    times = []
    for _ in range(max(1, int(repeats))):
        t = time.perf_counter()
        world = system.with_obstacles(system.obstacles + obstacles)
        times.append(time.perf_counter() - t)
    assert len(world.checker.obstacle_names) == len(system.obstacles) + n
    out = {"obstacles": n, "repeats": len(times), "best_ms": 1000 * min(times),
           "median_ms": 1000 * statistics.median(times)}
    if verbose:
        print(f"world rebuild with {n} primitive obstacles: best {out['best_ms']:.2f} ms, "
              f"median {out['median_ms']:.2f} ms over {out['repeats']} runs")
    return out
