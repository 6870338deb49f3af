"""The hand-arm system of one scene: robot model, scene, collision checker and arm IK together."""
from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from hand_arm_planning.robot.collision import CollisionChecker, load_allowed_pairs
from hand_arm_planning.robot.ik import TX90IK, tx90_fk
from hand_arm_planning.resources import DEFAULT_COLLISION_CONFIG, DEFAULT_SCENE, DEFAULT_URDF, data_path
from hand_arm_planning.robot.model import RobotModel
from hand_arm_planning.robot.scene import Scene, load_scene
from hand_arm_planning.robot.transforms import invert

ARM_JOINTS = [f"joint_{i}" for i in range(1, 7)]
PALM_LINK = "sah_palm"
SIGHT_LINK = "sah_sight"
FLANGE_LINK = "link_6"


@dataclass
class HandArmSystem:
    model: RobotModel
    scene: Scene
    checker: CollisionChecker
    ik: TX90IK
    arm_index: np.ndarray  # positions of the 6 arm joints in a configuration vector
    hand_index: np.ndarray  # positions of the hand joints
    flange_to_palm: np.ndarray  # 4x4 fixed transform link_6 -> palm

    @property
    def hand_joint_names(self) -> list[str]:
        return [self.model.joint_names[i] for i in self.hand_index]

    def palm_pose(self, q) -> np.ndarray:
        """World pose(s) of the palm frame for configuration(s) q."""
        return self.model.link_pose(q, PALM_LINK, self.scene.robot_base)

    def sight_pose(self, q) -> np.ndarray:
        """World pose(s) of the line-of-sight frame (its +x is the paper's x_p)."""
        return self.model.link_pose(q, SIGHT_LINK, self.scene.robot_base)

    def flange_poses(self, palm_world: np.ndarray) -> np.ndarray:
        """Flange (link_6) poses in the robot base frame for world palm poses (..., 4, 4)."""
        return invert(self.scene.robot_base) @ palm_world @ invert(self.flange_to_palm)

    def arm_solutions(self, palm_world: np.ndarray, q_ref=None) -> np.ndarray:
        """All arm joint solutions (M, 6) within limits that put the palm at palm_world."""
        flange_in_base = self.flange_poses(palm_world)
        ref = None if q_ref is None else np.asarray(q_ref, float)[self.arm_index]
        return self.ik.solve(flange_in_base, ref)


def _check_arm_is_tx90(model: RobotModel, arm_index, limits) -> None:
    """The IK is the TX90's closed form: refuse a URDF whose arm chain is another one."""
    rng = np.random.default_rng(0)
    q = np.tile(np.clip(np.zeros(model.dof), model.lower, model.upper), (8, 1))
    q[:, arm_index] = rng.uniform(np.maximum(limits[:, 0], -np.pi), np.minimum(limits[:, 1], np.pi), (8, 6))
    err = np.abs(model.fk(q)[:, model.link_index[FLANGE_LINK]] - tx90_fk(q[:, arm_index])).max()
    if err > 1e-9:
        raise ValueError(f"URDF {model.urdf_path}: the chain base_link -> {FLANGE_LINK} is not the Staubli TX90's "
                         f"(link poses differ by {err:.3g} from the closed-form IK's model)")


def load_system(urdf=None, scene=None, collision_config=None) -> HandArmSystem:
    """Build the system from files; None means the installed default of each."""
    model = RobotModel.from_urdf(urdf or data_path(DEFAULT_URDF))
    missing = [j for j in ARM_JOINTS if j not in model.joint_names]
    if missing:
        raise ValueError(f"URDF {model.urdf_path}: arm joint(s) {missing} missing (the IK is the TX90's)")
    for link in (PALM_LINK, SIGHT_LINK, FLANGE_LINK):
        if link not in model.link_index:
            raise ValueError(f"URDF {model.urdf_path}: link {link!r} missing")
    scene_obj = scene if isinstance(scene, Scene) else load_scene(scene or data_path(DEFAULT_SCENE), model)
    allowed = load_allowed_pairs(collision_config or data_path(DEFAULT_COLLISION_CONFIG))
    checker = CollisionChecker(model, scene_obj, allowed)
    arm_index = np.array([model.joint_index(j) for j in ARM_JOINTS])
    hand_index = np.array([i for i in range(model.dof) if i not in set(arm_index)])
    q0 = np.zeros(model.dof)
    poses = model.fk(q0)
    flange_to_palm = invert(poses[model.link_index[FLANGE_LINK]]) @ poses[model.link_index[PALM_LINK]]
    limits = np.stack([model.lower[arm_index], model.upper[arm_index]], 1)
    ik = TX90IK(limits=limits)
    _check_arm_is_tx90(model, arm_index, limits)
    return HandArmSystem(model, scene_obj, checker, ik, arm_index, hand_index, flange_to_palm)
