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

from hand_arm_planning.method.constraint import ANTIPODE_MARGIN, PalmConstraint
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


# A request draws as many candidates a round as make all of them fail with at most this
# probability, by the acceptance seen so far (at most `batch`; FIRST_ROUND before it has seen
# ROUND_EVIDENCE candidates): on the two-can task 99 % of the candidates are accepted, and
# 16 a round computed the IK of 16 poses for every sample taken.
ROUND_MISS = 0.05
FIRST_ROUND = 4
ROUND_EVIDENCE = 32


class PalmSampler:
    """SamplePalm: rho_x = rho_x0 + k rho_x1, rho_alpha = rho_a0 + k rho_a1 (paper: 5 + 20k cm,
    pi/4 + k pi/4), k = 0 at the goal and 1 at the start."""

    def __init__(self, system: HandArmSystem, constraint: PalmConstraint | None, hand_posture: np.ndarray,
                 rho_x=(0.05, 0.20), rho_alpha=(np.pi / 4, np.pi / 4), batch: int = 16,
                 max_attempts: int = 200, antipode_margin: float = ANTIPODE_MARGIN):
        self.system = system
        self.constraint = constraint
        self.hand_posture = np.asarray(hand_posture, float)  # for the arm self-collision test
        self.rho_x = rho_x
        self.rho_alpha = rho_alpha
        self.batch = batch
        self.max_attempts = max_attempts
        self.antipode_margin = antipode_margin
        # What the candidates gave so far (round_size): drawn, with a pose and an IK solution,
        # their arms tested for self-collision, free.
        self.drawn = self.solved = self.tested = self.free = 0

    def round_size(self) -> int:
        """Candidates a request draws in the next round (ROUND_MISS): 1 to `batch`."""
        if self.drawn < ROUND_EVIDENCE:
            return min(FIRST_ROUND, self.batch)
        rate = self.solved / self.drawn * (self.free / self.tested if self.tested else 1.0)
        if rate >= 1.0:
            return 1
        if rate <= 0.0:
            return self.batch
        return int(np.clip(np.ceil(np.log(ROUND_MISS) / np.log1p(-rate)), 1, self.batch))

    def sample(self, rng: np.random.Generator, position, alpha, k: float, arm_ref, stop=None) -> PalmSample | None:
        """One palm sample around (position, alpha), within the half-sizes of k (rho_x,
        rho_alpha: the paper's rho at k = 0 plus k times their growth); None after max_attempts
        rejections or when `stop` (planning.stop.StopCondition or anything with `stop()`) fires."""
        return self.sample_many(rng, np.asarray(position, float)[None], np.array([alpha], float),
                                np.array([k], float), np.asarray(arm_ref, float)[None], stop)[0]

    def sample_many(self, rng: np.random.Generator, positions, alphas, ks, arm_refs, stop=None) -> list:
        """`sample` for B requests at once (positions (B, 3), alphas (B,), ks (B,), arm_refs
        (B, arm dof)), each drawn as `sample` draws it: `round_size()` candidates a round, the first
        (in draw order) with an IK solution whose arm is free of itself taken. One IK and one
        self-collision call serve every request of a round (each request's next candidate in
        a further call only where its first collides), so B samples cost little more than one.
        A list of B PalmSample or None (max_attempts rejections, or `stop` fired)."""
        kin, c = self.system.kinematics, self.constraint
        positions, alphas = np.asarray(positions, float), np.asarray(alphas, float)
        ks, arm_refs = np.asarray(ks, float), np.asarray(arm_refs, float)
        out = [None] * len(ks)
        todo = np.arange(len(ks))
        tried = 0
        while len(todo) and tried < self.max_attempts:
            if tried and stop is not None and stop.stop():
                break
            m, n = len(todo), min(self.round_size(), self.max_attempts - tried)
            rho_x = self.rho_x[0] + ks[todo] * self.rho_x[1]
            xyz = (positions[todo, None, :] + rng.uniform(-1.0, 1.0, (m, n, 3)) * rho_x[:, None, None]).reshape(-1, 3)
            owner = np.repeat(todo, n)
            if c is not None:
                rho_a = self.rho_alpha[0] + ks[todo] * self.rho_alpha[1]
                a = (alphas[todo, None] + rng.uniform(-1.0, 1.0, (m, n)) * rho_a[:, None]).ravel()
                keep = (c.distance_to_target(xyz) >= c.min_distance) & c.off_antipode(xyz, self.antipode_margin)
                xyz, a, owner = xyz[keep], a[keep], owner[keep]
                poses = c.palm_pose_on_constraint(xyz, a) if len(xyz) else np.zeros((0, 4, 4))
            else:
                a = np.zeros(len(xyz))
                poses = np.tile(np.eye(4), (len(xyz), 1, 1))
                poses[:, :3, :3] = random_rotations(rng, len(xyz))
                poses[:, :3, 3] = xyz
            tried += n
            arms, ok, branches = kin.nearest_arm_solutions(poses, arm_refs[owner], return_branch=True)
            self.drawn += m * n
            self.solved += int(ok.sum())
            self._take_free(np.flatnonzero(ok), owner, arms, branches, poses, xyz, a, out)
            todo = np.array([t for t in todo if out[t] is None], int)
        return out

    def _take_free(self, cand, owner, arms, branches, poses, xyz, a, out) -> None:
        """For each owner of the candidates `cand` (in draw order, owners ascending), the first
        whose arm is free of itself, into out[owner]: every owner's next untested candidate in
        one self-collision call, until each has one or has none left."""
        while len(cand):
            own = owner[cand]
            head = np.ones(len(cand), bool)
            head[1:] = own[1:] != own[:-1]
            first = cand[head]
            free = self.system.checker.valid(self.hand_full(arms[first]), categories={"arm"})
            self.tested += len(first)
            self.free += int(free.sum())
            for i in first[free]:
                palm = None if self.constraint is None else np.array([*xyz[i], a[i]])
                out[owner[i]] = PalmSample(arms[i], palm, poses[i], int(branches[i]))
            served = owner[first[free]]
            cand = cand[~head & ~np.isin(own, served)]

    def hand_full(self, arm):
        return self.system.kinematics.configuration(arm, self.hand_posture)
