# SPDX-License-Identifier: BSD-3-Clause
"""Palm samplers (the paper's SamplePalm, Algorithm 2) and the unconstrained baseline.

Both draw the palm origin in a cube around a reference position; the constrained sampler
draws alpha around the reference roll and builds the orientation from the constraint
(Eq. 4), the baseline draws the orientation uniformly over SO(3). The arm follows by
closed-form IK (the solution nearest to a reference arm configuration); samples without
an IK solution within limits, or whose arm collides with itself, are rejected. The IK and
FK are the system's (`system.kinematics`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hand_arm_planning.method.constraint import PalmConstraint
from hand_arm_planning.robot.system import HandArmSystem
from hand_arm_planning.robot.transforms import unit_quaternion_matrix


@dataclass
class PalmSample:
    arm: np.ndarray  # (6,) arm joints
    palm: np.ndarray | None  # (x, y, z, alpha) on the constraint, None for the baseline
    pose: np.ndarray  # 4x4 world palm pose
    branch: int | None = None  # the arm's closed-form IK branch (`kinematics.branch_of` numbering)


def random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3, 3) rotations uniform over SO(3) (unit quaternions from 4-D Gaussians)."""
    quat = rng.normal(size=(n, 4))
    unit = quat / np.linalg.norm(quat, axis=1)[:, None]
    return unit_quaternion_matrix(unit[:, [1, 2, 3, 0]])  # the draws' columns are (w, x, y, z)


class PalmSampler:
    """SamplePalm: rho_x = rho_x0 + k rho_x1, rho_alpha = rho_a0 + k rho_a1 (paper: 5 + 20k cm,
    pi/4 + k pi/4), k = 0 at the goal and 1 at the start."""

    CHECK_CHUNK = 4  # candidates per arm self-collision call

    def __init__(self, system: HandArmSystem, constraint: PalmConstraint | None, hand_posture: np.ndarray,
                 rho_x=(0.05, 0.20), rho_alpha=(np.pi / 4, np.pi / 4), batch: int = 16,
                 max_attempts: int = 200, antipode_margin: float = 0.05):
        self.system = system
        self.constraint = constraint
        self.hand_posture = np.asarray(hand_posture, float)  # for the arm self-collision test
        self.rho_x = rho_x
        self.rho_alpha = rho_alpha
        self.batch = batch
        self.max_attempts = max_attempts
        self.antipode_margin = antipode_margin

    def sample(self, rng: np.random.Generator, position, alpha, k: float, arm_ref, stop=None) -> PalmSample | None:
        """One palm sample around (position, alpha), within the half-sizes of k (rho_x,
        rho_alpha: the paper's rho at k = 0 plus k times their growth); None after max_attempts
        rejections or when `stop` (planning.stop.StopCondition or anything with `stop()`) fires."""
        sys_, kin = self.system, self.system.kinematics
        rho_x = self.rho_x[0] + k * self.rho_x[1]
        rho_a = self.rho_alpha[0] + k * self.rho_alpha[1]
        tried = 0
        while tried < self.max_attempts:
            if tried and stop is not None and stop.stop():
                return None
            xyz = position + rng.uniform(-rho_x, rho_x, (self.batch, 3))
            if self.constraint is not None:
                c = self.constraint
                a = alpha + rng.uniform(-rho_a, rho_a, self.batch)
                d = c.target - xyz
                r = d / np.maximum(np.linalg.norm(d, axis=1), 1e-12)[:, None]
                keep = (c.distance_to_target(xyz) >= c.min_distance) & (r @ c.x_ref > -1 + self.antipode_margin)
                xyz, a = xyz[keep], a[keep]
                poses = c.palm_pose_on_constraint(xyz, a) if len(xyz) else np.zeros((0, 4, 4))
            else:
                a = np.zeros(len(xyz))
                poses = np.tile(np.eye(4), (len(xyz), 1, 1))
                poses[:, :3, :3] = random_rotations(rng, len(xyz))
                poses[:, :3, 3] = xyz
            tried += self.batch
            # IK for the whole batch at once (the solution nearest arm_ref), then the arm's
            # self-collision test of those that have one, a few at a time (usually the first
            # passes); the first that passes is taken.
            arms, ok, branches = kin.nearest_arm_solutions(poses, arm_ref, return_branch=True)
            cand = np.flatnonzero(ok)
            for lo in range(0, len(cand), self.CHECK_CHUNK):
                chunk = cand[lo:lo + self.CHECK_CHUNK]
                free = sys_.checker.valid(self.hand_full(arms[chunk]), categories={"arm"})
                if free.any():
                    i = chunk[np.argmax(free)]
                    palm = None if self.constraint is None else np.array([*xyz[i], a[i]])
                    return PalmSample(arms[i], palm, poses[i], int(branches[i]))
        return None

    def hand_full(self, arm):
        return self.system.kinematics.configuration(arm, self.hand_posture)
