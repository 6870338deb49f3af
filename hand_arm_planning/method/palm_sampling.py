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


# A round draws `batch` candidates a request (the random stream is that of drawing them all),
# but their poses and IK are computed a few columns at a time, the next columns only for the
# requests not served yet: as many as make all of them fail with at most CHUNK_MISS, by the
# acceptance seen so far (FIRST_CHUNK before CHUNK_EVIDENCE candidates were evaluated). On the
# two-can task 99 % of the candidates are accepted: computing all 16 computed the IK of 16
# poses for each sample taken.
CHUNK_MISS = 0.05
FIRST_CHUNK = 4
CHUNK_EVIDENCE = 32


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
        # What the candidates gave so far (chunk_size): evaluated, with a pose and an IK
        # solution, their arms tested for self-collision, free.
        self.evaluated = self.solved = self.tested = self.free = 0

    def chunk_size(self) -> int:
        """How many of a request's candidates of a round are evaluated next (CHUNK_MISS): 1
        to `batch`; the whole batch for an IK whose answers depend on the batch (the numeric
        IK's retries: splitting it would change the samples)."""
        if not getattr(self.system.kinematics.solver, "batch_independent", False):
            return self.batch
        if self.evaluated < CHUNK_EVIDENCE:
            return min(FIRST_CHUNK, self.batch)
        rate = self.solved / self.evaluated * (self.free / self.tested if self.tested else 1.0)
        if rate >= 1.0:
            return 1
        if rate <= 0.0:
            return self.batch
        return int(np.clip(np.ceil(np.log(CHUNK_MISS) / np.log1p(-rate)), 1, self.batch))

    def sample(self, rng: np.random.Generator, position, alpha, k: float, arm_ref, stop=None) -> PalmSample | None:
        """One palm sample around (position, alpha), within the half-sizes of k (rho_x,
        rho_alpha: the paper's rho at k = 0 plus k times their growth); None after max_attempts
        rejections or when `stop` (planning.stop.StopCondition or anything with `stop()`) fires."""
        return self.sample_many(rng, np.asarray(position, float)[None], np.array([alpha], float),
                                np.array([k], float), np.asarray(arm_ref, float)[None], stop)[0]

    def sample_many(self, rng: np.random.Generator, positions, alphas, ks, arm_refs, stop=None) -> list:
        """`sample` for B requests at once (positions (B, 3), alphas (B,), ks (B,), arm_refs
        (B, arm dof)), each drawn as `sample` draws it: `batch` candidates a round, the first
        (in draw order) with an IK solution whose arm is free of itself taken (the candidates
        evaluated `chunk_size()` columns at a time, the next ones only for the requests not
        served). One IK and one self-collision call serve every request of a chunk (each
        request's next candidate in a further call only where its first collides), so B
        samples cost little more than one. A list of B PalmSample or None (max_attempts
        rejections, or `stop` fired)."""
        c = self.constraint
        positions, alphas = np.asarray(positions, float), np.asarray(alphas, float)
        ks, arm_refs = np.asarray(ks, float), np.asarray(arm_refs, float)
        out = [None] * len(ks)
        todo = np.arange(len(ks))
        tried, n = 0, self.batch
        while len(todo) and tried < self.max_attempts:
            if tried and stop is not None and stop.stop():
                break
            m = len(todo)
            rho_x = self.rho_x[0] + ks[todo] * self.rho_x[1]
            xyz = positions[todo, None, :] + rng.uniform(-1.0, 1.0, (m, n, 3)) * rho_x[:, None, None]
            if c is not None:
                rho_a = self.rho_alpha[0] + ks[todo] * self.rho_alpha[1]
                a, rot = alphas[todo, None] + rng.uniform(-1.0, 1.0, (m, n)) * rho_a[:, None], None
            else:
                a, rot = np.zeros((m, n)), random_rotations(rng, m * n).reshape(m, n, 3, 3)
            tried += n
            rows, lo = np.arange(m), 0
            while len(rows) and lo < n:
                hi = min(n, lo + self.chunk_size())
                self._evaluate(todo[rows], xyz[rows, lo:hi], a[rows, lo:hi],
                               None if rot is None else rot[rows, lo:hi], arm_refs, out)
                rows = np.array([r for r in rows if out[todo[r]] is None], int)
                lo = hi
            todo = np.array([t for t in todo if out[t] is None], int)
        return out

    def _evaluate(self, owners, xyz, a, rot, arm_refs, out) -> None:
        """Candidates (k, j, .) of the requests `owners` (k,): poses, IK and the arm test, the
        first acceptable of each owner (in column order) into out[owner]."""
        kin, c = self.system.kinematics, self.constraint
        j = xyz.shape[1]
        xyz, a = xyz.reshape(-1, 3), a.reshape(-1)
        owner = np.repeat(owners, j)
        if c is not None:
            keep = (c.distance_to_target(xyz) >= c.min_distance) & c.off_antipode(xyz, self.antipode_margin)
            xyz, a, owner = xyz[keep], a[keep], owner[keep]
            poses = c.palm_pose_on_constraint(xyz, a) if len(xyz) else np.zeros((0, 4, 4))
        else:
            poses = np.tile(np.eye(4), (len(xyz), 1, 1))
            poses[:, :3, :3] = rot.reshape(-1, 3, 3)
            poses[:, :3, 3] = xyz
        self.evaluated += len(owners) * j
        arms, ok, branches = kin.nearest_arm_solutions(poses, arm_refs[owner], return_branch=True)
        self.solved += int(ok.sum())
        self._take_free(np.flatnonzero(ok), owner, arms, branches, poses, xyz, a, out)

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
            # The owners served drop their other candidates (a mask over the owners: np.isin
            # sorts, and this runs a dozen times a batch).
            served = np.zeros(int(owner.max()) + 1, bool)
            served[owner[first[free]]] = True
            cand = cand[~head & ~served[own]]

    def hand_full(self, arm):
        return self.system.kinematics.configuration(arm, self.hand_posture)
