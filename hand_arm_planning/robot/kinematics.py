# SPDX-License-Identifier: BSD-3-Clause
"""The hand-arm kinematics in one place: palm and sight frames, the arm's closed-form IK.

`HandArmKinematics` is reached through the system (`system.kinematics`); the planner, the
samplers, the local planner and the OMPL baselines use it instead of link names or IK
functions of their own. World frame = the scene's; the IK works in the robot's base frame
and this object converts.
"""
from __future__ import annotations

import numpy as np

from hand_arm_planning.robot.angles import wrap_angle
from hand_arm_planning.robot.ik import TX90IK, nearest_solutions, tx90_fk, tx90_ik_branches
from hand_arm_planning.robot.model import RobotModel
from hand_arm_planning.robot.transforms import invert

ARM_JOINTS = tuple(f"joint_{i}" for i in range(1, 7))
PALM_LINK = "sah_palm"
SIGHT_LINK = "sah_sight"
FLANGE_LINK = "link_6"
N_BRANCHES = 8  # shoulder x elbow x wrist


class HandArmKinematics:
    """FK of the palm and sight frames and the arm IK of one robot placed at `base` (4x4)."""

    @staticmethod
    def check_model(model: RobotModel) -> None:
        """ValueError naming the URDF and the joint or link this class needs and it lacks."""
        missing = [j for j in ARM_JOINTS if j not in model.joint_names]
        if missing:
            raise ValueError(f"URDF {model.urdf_path}: arm joint(s) {missing} missing (the IK is the TX90's)")
        for link in (PALM_LINK, SIGHT_LINK, FLANGE_LINK):
            if link not in model.link_index:
                raise ValueError(f"URDF {model.urdf_path}: link {link!r} missing")

    def __init__(self, model: RobotModel, base: np.ndarray):
        self.check_model(model)
        self.model = model
        self.base = np.asarray(base, float)
        self._base_inv = invert(self.base)  # the IK's frame changes, computed once (hot path)
        self.arm_index = np.array([model.joint_index(j) for j in ARM_JOINTS])
        self.hand_index = np.array([i for i in range(model.dof) if i not in set(self.arm_index)])
        poses = model.fk(np.clip(np.zeros(model.dof), model.lower, model.upper))
        li = model.link_index
        self.flange_to_palm = invert(poses[li[FLANGE_LINK]]) @ poses[li[PALM_LINK]]
        self.palm_to_sight = invert(poses[li[PALM_LINK]]) @ poses[li[SIGHT_LINK]]
        self._palm_to_flange = invert(self.flange_to_palm)
        self.arm_limits = np.stack([model.lower[self.arm_index], model.upper[self.arm_index]], 1)
        self.ik = TX90IK(limits=self.arm_limits)
        self._check_arm_is_tx90()
        # The moving joints between the root and the sight frame, for sight_jacobian.
        chain, name = [], SIGHT_LINK
        while name != model.root:
            j = model.parent_joint[name]
            if j.type != "fixed":
                src = model.joint_index(j.mimic if j.mimic is not None else j.name)
                chain.append((li[j.parent], np.asarray(j.origin, float), np.asarray(j.axis, float), j.type, src,
                              j.multiplier if j.mimic is not None else 1.0))
            name = j.parent
        self._sight_chain = chain[::-1]

    # ------------------------------------------------------------------ names
    @property
    def arm_joint_names(self) -> list[str]:
        return [self.model.joint_names[i] for i in self.arm_index]

    @property
    def hand_joint_names(self) -> list[str]:
        return [self.model.joint_names[i] for i in self.hand_index]

    def configuration(self, arm, hand) -> np.ndarray:
        """Full configuration(s) from arm (..., 6) and hand (..., 13) joints."""
        arm, hand = np.asarray(arm, float), np.asarray(hand, float)
        shape = np.broadcast_shapes(arm.shape[:-1], hand.shape[:-1])
        q = np.empty(shape + (self.model.dof,))
        q[..., self.arm_index] = arm
        q[..., self.hand_index] = hand
        return q

    # ------------------------------------------------------------------ FK
    def palm_pose(self, q) -> np.ndarray:
        """World pose(s) of the palm frame for configuration(s) q."""
        return self.model.link_pose(q, PALM_LINK, self.base)

    def sight_pose(self, q) -> np.ndarray:
        """World pose(s) of the line-of-sight frame (its +x is the paper's x_p)."""
        return self.model.link_pose(q, SIGHT_LINK, self.base)

    def sight_jacobian(self, q):
        """(sight pose 4x4, J (6, dof)) for one configuration: J's rows are the sight frame's
        angular velocity (0:3) and its origin's linear velocity (3:6), world frame, per joint
        velocity (mimic joints add to the joint they follow)."""
        poses = self.model.fk(np.asarray(q, float), self.base)
        sight = poses[self.model.link_index[SIGHT_LINK]]
        o = sight[:3, 3]
        J = np.zeros((6, self.model.dof))
        for parent, origin, axis, jtype, src, mult in self._sight_chain:
            frame = poses[parent] @ origin
            a = frame[:3, :3] @ axis * mult
            if jtype == "prismatic":
                J[3:, src] += a
            else:
                J[:3, src] += a
                J[3:, src] += np.cross(a, o - frame[:3, 3])
        return sight, J

    def flange_poses(self, palm_world: np.ndarray) -> np.ndarray:
        """Flange (link_6) poses in the robot base frame for world palm poses (..., 4, 4)."""
        return self._base_inv @ palm_world @ self._palm_to_flange

    # ------------------------------------------------------------------ IK
    def arm_solutions(self, palm_world: np.ndarray, q_ref=None) -> np.ndarray:
        """All arm joint solutions (M, 6) within limits that put the palm at palm_world (one
        4x4), nearest to q_ref's arm first (q_ref: a full configuration). ValueError for a
        malformed pose (not 4x4, NaN, not a rotation)."""
        flange_in_base = self.flange_poses(np.asarray(palm_world, float))
        ref = None if q_ref is None else np.asarray(q_ref, float)[self.arm_index]
        return self.ik.solve(flange_in_base, ref)

    def arm_branches(self, palm_world: np.ndarray):
        """The 8 closed-form branches for N world palm poses at once (no limits): q (N, 8, 6)
        with angles in [-pi, pi), ok (N, 8) where the branch reaches the pose."""
        ik = self.ik
        return tx90_ik_branches(palm_world, ik.h, ik.a1, ik.d, ik.l2, ik.l3, ik.l6,
                                left=self._base_inv, right=self._palm_to_flange)

    def nearest_arm_solutions(self, palm_world: np.ndarray, arm_ref, branch: int | None = None,
                              return_branch: bool = False):
        """For N world palm poses at once, the arm solution within the joint limits nearest
        to arm_ref in the largest joint difference (max norm), over every branch (or only
        `branch`) and every turn (+- 2 pi k) of each joint: a solution of `arm_solutions` with
        the smallest max-norm distance (ties aside; singular wrists, where `arm_solutions`
        chooses q4, are not treated apart). Per branch each joint's turn is chosen alone (that
        minimises the max norm), then the branch with the smallest maximum wins.

        arm_ref: (6,) or (N, 6). Returns (arm (N, 6), ok (N,)): ok False where no branch
        reaches the pose with every joint inside its limits; with return_branch also the
        branch (N,) each solution is on (as `branch_of` numbers them; -1 where not ok). One
        batched branch solve."""
        palm_world = np.asarray(palm_world, float)
        if len(palm_world) == 0:
            empty = (np.zeros((0, 6)), np.zeros(0, bool), np.zeros(0, np.int64))
            return empty if return_branch else empty[:2]
        branches, reach = self.arm_branches(palm_world)  # (N, 8, 6), (N, 8)
        if branch is not None:
            branches, reach = branches[:, branch:branch + 1], reach[:, branch:branch + 1]
        arm, ok, which = nearest_solutions(branches, reach, self.arm_limits, arm_ref)
        if branch is not None:
            which[ok] = branch
        return (arm, ok, which) if return_branch else (arm, ok)

    def branch_of(self, q) -> int:
        """Which of the 8 branches (4 shoulder + 2 elbow + wrist) configuration q's arm is on."""
        q = np.asarray(q, float)
        br, ok = self.arm_branches(self.palm_pose(q)[None])
        d = np.abs(wrap_angle(br[0] - q[self.arm_index])).max(axis=1)
        d[~ok[0]] = np.inf
        return int(np.argmin(d))

    def _check_arm_is_tx90(self) -> None:
        """The IK is the TX90's closed form: refuse a URDF whose arm chain is another one."""
        model, rng = self.model, np.random.default_rng(0)
        lim = self.arm_limits
        q = np.tile(np.clip(np.zeros(model.dof), model.lower, model.upper), (8, 1))
        q[:, self.arm_index] = rng.uniform(np.maximum(lim[:, 0], -np.pi), np.minimum(lim[:, 1], np.pi), (8, 6))
        err = np.abs(model.fk(q)[:, model.link_index[FLANGE_LINK]] - tx90_fk(q[:, self.arm_index])).max()
        if err > 1e-9:
            raise ValueError(f"URDF {model.urdf_path}: the chain base_link -> {FLANGE_LINK} is not the Staubli "
                             f"TX90's (link poses differ by {err:.3g} from the closed-form IK's model)")


__all__ = ["ARM_JOINTS", "PALM_LINK", "SIGHT_LINK", "FLANGE_LINK", "N_BRANCHES", "HandArmKinematics",
           "TX90IK"]
