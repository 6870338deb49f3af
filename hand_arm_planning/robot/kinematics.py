# SPDX-License-Identifier: BSD-3-Clause
"""The hand-arm kinematics in one place: palm and sight frames, the arm's IK.

`HandArmKinematics` is reached through the system (`system.kinematics`); the planner, the
samplers, the local planner and the OMPL baselines use it instead of link names or IK
functions of their own. Which joints are the arm's and the hand's, the palm and sight links
and the IK solver come from the robot file (robot/robot_file.py). World frame = the scene's;
the IK works in the robot's base frame and this object converts.

Two IK solvers serve the same operations (`TX90Solver`, `NumericSolver`):
- `tx90`: the Staubli TX90's closed form (robot/ik.py), 8 branches (shoulder x elbow x
  wrist) and every turn of the joints within their limits;
- `numeric`: Levenberg-Marquardt for any 6- or 7-joint arm (robot/numeric_ik.py), seeded
  from a reference; a single "branch" 0 (no closed-form branches), the arm's solutions told
  apart by where they are.
"""
from __future__ import annotations

import numpy as np

from hand_arm_planning.robot.angles import wrap_angle
from hand_arm_planning.robot.ik import (FOLLOW_END, FOLLOW_JUMP, FOLLOW_NO_START, FOLLOW_OK, FOLLOW_UNREACHED,
                                        TX90IK, _as_matrix, _check_transform, follow_branch, nearest_solutions,
                                        tx90_fk, tx90_ik_branches)
from hand_arm_planning.robot.model import RobotModel
from hand_arm_planning.robot.numeric_ik import ArmChain, NumericArmIK
from hand_arm_planning.robot.transforms import invert

N_BRANCHES = 8  # the TX90's closed form: shoulder x elbow x wrist


class TX90Solver:
    """The closed-form IK of the TX90 (the arm joints' chain must be the TX90's)."""

    # A pose's solutions do not depend on the other poses of its batch (a caller may split a
    # batch without changing any answer).
    batch_independent = True

    def __init__(self, kin: "HandArmKinematics"):
        self.kin = kin
        self.n_branches = N_BRANCHES
        self.ik = TX90IK(limits=kin.arm_limits)
        self._check_arm_is_tx90()

    def _check_arm_is_tx90(self) -> None:
        kin, model, rng = self.kin, self.kin.model, np.random.default_rng(0)
        lim = kin.arm_limits
        q = np.tile(np.clip(np.zeros(model.dof), model.lower, model.upper), (8, 1))
        q[:, kin.arm_index] = rng.uniform(np.maximum(lim[:, 0], -np.pi), np.minimum(lim[:, 1], np.pi), (8, 6))
        err = np.abs(model.fk(q)[:, model.link_index[kin.flange_link]] - tx90_fk(q[:, kin.arm_index])).max()
        if err > 1e-9:
            raise ValueError(f"URDF {model.urdf_path}: the chain {model.root} -> {kin.flange_link} is not the Staubli "
                             f"TX90's (link poses differ by {err:.3g} from the closed-form IK's model): "
                             "use ik: numeric in the robot file")

    def branches(self, palm_world):
        kin, ik = self.kin, self.ik
        return tx90_ik_branches(palm_world, ik.h, ik.a1, ik.d, ik.l2, ik.l3, ik.l6,
                                left=kin._base_inv, right=kin._palm_to_flange)

    def solutions(self, palm_world, arm_ref):
        return self.ik.solve(self.kin.flange_poses(np.asarray(palm_world, float)), arm_ref)

    def nearest(self, palm_world, arm_ref, branch=None, thorough=False):
        branches, reach = self.branches(palm_world)
        if branch is not None:
            branches, reach = branches[:, branch:branch + 1], reach[:, branch:branch + 1]
        arm, ok, which = nearest_solutions(branches, reach, self.kin.arm_limits, arm_ref)
        if branch is not None:
            which[ok] = branch
        return arm, ok, which

    def nearest_each_branch(self, palm_world, arm_ref):
        branches, reach = self.branches(palm_world)  # once for all branches
        sols = [nearest_solutions(branches[:, b:b + 1], reach[:, b:b + 1], self.kin.arm_limits, arm_ref)
                for b in range(self.n_branches)]
        return np.stack([s[0] for s in sols]), np.stack([s[1] for s in sols])

    def branch_of(self, arm, palm_world) -> int:
        br, ok = self.branches(palm_world[None])
        d = np.abs(wrap_angle(br[0] - arm)).max(axis=1)
        d[~ok[0]] = np.inf
        return int(np.argmin(d))

    def follow(self, palms, arm_from, arm_to, max_step):
        branches, reach = self.branches(palms)
        return follow_branch(branches, reach, arm_from, arm_to, max_step)

    def between(self, palms, left, right):
        branches, reach = self.branches(palms)  # (k, 8, 6), (k, 8)
        lo = left[:, None] + wrap_angle(branches - left[:, None])
        step = np.maximum(np.abs(lo - left[:, None]).max(axis=2), np.abs(lo - right[:, None]).max(axis=2))
        step[~reach] = np.inf
        bi = np.argmin(step, axis=1)
        rows = np.arange(len(palms))
        return lo[rows, bi], step[rows, bi]

    def along(self, palms, branch, seeds):
        branches, reach = self.branches(palms)
        rows = np.arange(len(palms))
        return branches[rows, branch], reach[rows, branch]

    def step_from(self, palm_world, arm_from):
        branches, reach = self.branches(palm_world[None])
        diff = np.abs(wrap_angle(branches[0] - arm_from)).max(axis=1)
        diff[~reach[0]] = np.inf
        bi = int(np.argmin(diff))
        if not np.isfinite(diff[bi]):
            return None
        return arm_from + wrap_angle(branches[0, bi] - arm_from)  # the same turn of each joint as arm_from's

    def goal_report(self, palm_world, arm_ref):
        """(solutions (M, n) nearest arm_ref first, each one's branch (or None), how many
        branches reach the pose, the reaching branches with no solution within limits)."""
        branches, reach = self.branches(palm_world[None])
        branches, reach = branches[0], reach[0]
        sols = self.solutions(palm_world, arm_ref)
        sol_branch = []
        for s in sols:
            d = np.abs(wrap_angle(branches - s)).max(axis=1)
            d[~reach] = np.inf
            b = int(np.argmin(d))
            sol_branch.append(b if d[b] < 1e-6 else None)
        limited = [b for b in range(len(branches)) if reach[b] and b not in sol_branch]
        return sols, sol_branch, int(reach.sum()), limited


class NumericSolver:
    """Numeric IK (robot/numeric_ik.py) behind the same operations as TX90Solver: seeded
    from the reference (the configuration an operation starts from, or the joint-space
    interpolation along an edge), so the arm stays near it; one branch, 0."""

    n_branches = 1
    # `nearest` retries a pose that fails from the last solution found in its batch: the
    # answers depend on how poses are batched.
    batch_independent = False

    def __init__(self, kin: "HandArmKinematics", seeds: int, iterations: int, redundant_joint: int | None):
        self.kin = kin
        chain = ArmChain(kin.model, kin.arm_joint_names, kin.palm_link)
        self.ik = NumericArmIK(chain, kin.arm_limits, seeds, iterations, redundant_joint)

    def _root(self, palm_world):
        return self.kin._base_inv @ np.asarray(palm_world, float)

    def solutions(self, palm_world, arm_ref):
        pose = _check_transform(_as_matrix(palm_world, "pose"), "pose", 1e-6)
        return self.ik.solutions(self._root(pose), None if arm_ref is None else np.asarray(arm_ref, float))

    def nearest(self, palm_world, arm_ref, branch=None, thorough=False):
        palm_world = np.asarray(palm_world, float)
        if branch not in (None, 0):
            n = len(palm_world)
            return np.zeros((n, self.ik.chain.n)), np.zeros(n, bool), np.full(n, -1, np.int64)
        arm, ok = self.ik.nearest(self._root(palm_world), arm_ref, thorough)
        return arm, ok, np.where(ok, 0, -1).astype(np.int64)

    def nearest_each_branch(self, palm_world, arm_ref):
        arm, ok, _ = self.nearest(palm_world, arm_ref)
        return arm[None], ok[None]

    def branch_of(self, arm, palm_world) -> int:
        return 0

    def follow(self, palms, arm_from, arm_to, max_step):
        """The arm continued pose to pose from arm_from (each solved from the last, moved by
        the joint-space interpolation's step and pulled a little towards it: a 7-joint arm's
        self-motion follows the interpolation; the last pose from arm_to): FOLLOW_UNREACHED
        where a pose is not reached, FOLLOW_JUMP where consecutive solutions are more than
        max_step apart, FOLLOW_END where the last is not arm_to."""
        arm, solved = self.ik.follow(self._root(palms), arm_from, arm_to)
        if np.abs(arm[0] - arm_from).max() > 1e-6:
            return FOLLOW_NO_START, arm
        if solved < len(palms):
            return FOLLOW_UNREACHED, arm
        if len(palms) > 1 and np.abs(np.diff(arm, axis=0)).max() > max_step:
            return FOLLOW_JUMP, arm
        if np.abs(arm[-1] - arm_to).max() > 1e-6:
            return FOLLOW_END, arm
        arm[0], arm[-1] = arm_from, arm_to
        return FOLLOW_OK, arm

    def between(self, palms, left, right):
        arm, ok, _ = self.ik.solve(self._root(palms), 0.5 * (left + right))
        step = np.maximum(np.abs(arm - left).max(axis=1), np.abs(arm - right).max(axis=1))
        step[~ok] = np.inf
        return arm, step

    def along(self, palms, branch, seeds):
        arm, ok, _ = self.ik.solve(self._root(palms), seeds)
        return arm, ok

    def step_from(self, palm_world, arm_from):
        arm, ok, _ = self.ik.solve(self._root(palm_world[None]), arm_from)
        return arm[0] if ok[0] else None

    def goal_report(self, palm_world, arm_ref):
        sols = self.solutions(palm_world, arm_ref)
        return sols, [0] * len(sols), int(len(sols) > 0), []


class HandArmKinematics:
    """FK of the palm and sight frames and the arm IK of one robot placed at `base` (4x4).

    robot: its RobotSpec (robot/robot_file.py), already checked against `model`."""

    def __init__(self, model: RobotModel, base: np.ndarray, robot):
        self.model = model
        self.robot = robot
        self.palm_link, self.sight_link = robot.palm_link, robot.sight_frame
        self.base = np.asarray(base, float)
        self._base_inv = invert(self.base)  # the IK's frame changes, computed once (hot path)
        self.arm_index = np.array([model.joint_index(j) for j in robot.arm_joints])
        hand = {model.joint_index(j) for j in robot.hand_joints}
        self.hand_index = np.array(sorted(hand))  # URDF order, as in a configuration
        self.flange_link = model.joints[[j.name for j in model.joints].index(robot.arm_joints[-1])].child
        poses = model.fk(np.clip(np.zeros(model.dof), model.lower, model.upper))
        li = model.link_index
        self.flange_to_palm = invert(poses[li[self.flange_link]]) @ poses[li[self.palm_link]]
        self.palm_to_sight = invert(poses[li[self.palm_link]]) @ poses[li[self.sight_link]]
        self._palm_to_flange = invert(self.flange_to_palm)
        self.arm_limits = np.stack([model.lower[self.arm_index], model.upper[self.arm_index]], 1)
        if robot.ik == "tx90":
            self.solver = TX90Solver(self)
        else:
            redundant = None if robot.redundant_joint is None else list(robot.arm_joints).index(robot.redundant_joint)
            self.solver = NumericSolver(self, robot.ik_seeds, robot.ik_iterations, redundant)
        self.n_branches = self.solver.n_branches
        preshape = robot.default_preshape or {
            n: float(np.clip(0.0, model.lower[model.joint_index(n)], model.upper[model.joint_index(n)]))
            for n in robot.hand_joints}
        self.default_preshape = {n: float(preshape[n]) for n in self.hand_joint_names}
        # The moving joints between the root and the sight frame, for sight_jacobian.
        chain, name = [], self.sight_link
        while name != model.root:
            j = model.parent_joint[name]
            if j.type != "fixed":
                src = model.joint_index(j.mimic if j.mimic is not None else j.name)
                chain.append((li[j.parent], np.asarray(j.origin, float), np.asarray(j.axis, float), j.type, src,
                              j.multiplier if j.mimic is not None else 1.0))
            name = j.parent
        self._sight_chain = chain[::-1]

    @property
    def ik(self):
        """The solver's own IK object (TX90IK or NumericArmIK)."""
        return self.solver.ik

    # ------------------------------------------------------------------ names
    @property
    def arm_joint_names(self) -> list[str]:
        return [self.model.joint_names[i] for i in self.arm_index]

    @property
    def hand_joint_names(self) -> list[str]:
        return [self.model.joint_names[i] for i in self.hand_index]

    @property
    def arm_dof(self) -> int:
        return len(self.arm_index)

    def configuration(self, arm, hand) -> np.ndarray:
        """Full configuration(s) from arm (..., arm dof) and hand (..., hand dof) joints."""
        arm, hand = np.asarray(arm, float), np.asarray(hand, float)
        shape = arm.shape[:-1]
        if hand.shape[:-1] != shape:
            shape = np.broadcast_shapes(shape, hand.shape[:-1])
        q = np.empty(shape + (self.model.dof,))
        q[..., self.arm_index] = arm
        q[..., self.hand_index] = hand
        return q

    # ------------------------------------------------------------------ FK
    def palm_pose(self, q) -> np.ndarray:
        """World pose(s) of the palm frame for configuration(s) q."""
        return self.model.link_pose(q, self.palm_link, self.base)

    def sight_pose(self, q) -> np.ndarray:
        """World pose(s) of the line-of-sight frame (its +x is the paper's x_p)."""
        return self.model.link_pose(q, self.sight_link, self.base)

    def palm_and_sight_poses(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(palm_pose(q), sight_pose(q)) from one forward kinematics (a path's statistics
        need both)."""
        poses = self.model.fk(q, self.base)
        li = self.model.link_index
        return poses[..., li[self.palm_link], :, :], poses[..., li[self.sight_link], :, :]

    def sight_jacobian(self, q):
        """(sight pose 4x4, J (6, dof)) for one configuration: J's rows are the sight frame's
        angular velocity (0:3) and its origin's linear velocity (3:6), world frame, per joint
        velocity (mimic joints add to the joint they follow)."""
        poses = self.model.fk(np.asarray(q, float), self.base)
        sight = poses[self.model.link_index[self.sight_link]]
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
        """Flange (the last arm link) poses in the robot base frame for world palm poses (..., 4, 4)."""
        return self._base_inv @ palm_world @ self._palm_to_flange

    # ------------------------------------------------------------------ IK
    def arm_solutions(self, palm_world: np.ndarray, q_ref=None) -> np.ndarray:
        """Arm joint solutions (M, arm dof) within limits that put the palm at palm_world
        (one 4x4), nearest to q_ref's arm first (q_ref: a full configuration): the closed
        form's every branch and turn, or the numeric solver's distinct solutions from its
        seeds (a 7-joint arm's redundancy swept). ValueError for a malformed pose (not 4x4,
        NaN, not a rotation)."""
        ref = None if q_ref is None else np.asarray(q_ref, float)[self.arm_index]
        return self.solver.solutions(np.asarray(palm_world, float), ref)

    def nearest_arm_solutions(self, palm_world: np.ndarray, arm_ref, branch: int | None = None,
                              return_branch: bool = False, thorough: bool = False):
        """For N world palm poses at once, the arm solution within the joint limits nearest
        to arm_ref: closed form, over every branch (or only `branch`) and every turn (+- 2 pi
        k) of each joint, in the largest joint difference (max norm); numeric, the solution
        reached from arm_ref (else from the last solution found and, `thorough`, from the
        solver's fixed seeds: poses far from arm_ref).

        arm_ref: (arm dof,) or (N, arm dof). Returns (arm (N, n), ok (N,)): ok False where no
        solution within the joint limits was found; with return_branch also the branch (N,)
        each solution is on (-1 where not ok)."""
        palm_world = np.asarray(palm_world, float)
        if len(palm_world) == 0:
            n = self.arm_dof
            empty = (np.zeros((0, n)), np.zeros(0, bool), np.zeros(0, np.int64))
            return empty if return_branch else empty[:2]
        arm, ok, which = self.solver.nearest(palm_world, arm_ref, branch, thorough)
        return (arm, ok, which) if return_branch else (arm, ok)

    def nearest_arm_solutions_each_branch(self, palm_world: np.ndarray, arm_ref):
        """nearest_arm_solutions on each branch alone, at once (the closed form solved once):
        (arm (B, N, n), ok (B, N))."""
        palm_world = np.asarray(palm_world, float)
        if len(palm_world) == 0:
            return np.zeros((self.n_branches, 0, self.arm_dof)), np.zeros((self.n_branches, 0), bool)
        return self.solver.nearest_each_branch(palm_world, arm_ref)

    def branch_of(self, q) -> int:
        """Which branch configuration q's arm is on (the closed form's 8: 4 shoulder + 2
        elbow + wrist; numeric: 0)."""
        q = np.asarray(q, float)
        return self.solver.branch_of(q[self.arm_index], self.palm_pose(q))

    def follow_arm(self, palms, arm_from, arm_to, max_step: float):
        """The arm along N palm poses from arm_from (at the first) to arm_to (at the last),
        continuously: (code, arm (N, n)), code FOLLOW_OK or why not (ik.follow_branch's codes)."""
        return self.solver.follow(palms, np.asarray(arm_from, float), np.asarray(arm_to, float), max_step)

    def arm_between(self, palms, left, right):
        """For k palm poses, the arm solution nearest both neighbours left and right (k, n)
        (unwrapped to them): (arm (k, n), its largest joint step to them (k,), inf where none)."""
        return self.solver.between(palms, np.asarray(left, float), np.asarray(right, float))

    def arm_along(self, palms, branch, seeds):
        """The arm for P palm poses on the given branches (P,) (closed form: the branch's own
        angles in [-pi, pi); numeric: solved from `seeds` (P, n)): (arm (P, n), reached (P,))."""
        return self.solver.along(palms, branch, seeds)

    def arm_step(self, palm_world, arm_from):
        """The arm for one palm pose nearest arm_from (no limits applied; the closed form
        keeps arm_from's turns), or None when out of reach."""
        return self.solver.step_from(np.asarray(palm_world, float), np.asarray(arm_from, float))

    def goal_report(self, palm_world, arm_ref):
        """(solutions within limits nearest arm_ref first, each one's branch, how many branches
        reach the pose, the reaching branches without a solution within the limits)."""
        return self.solver.goal_report(np.asarray(palm_world, float), np.asarray(arm_ref, float))


__all__ = ["N_BRANCHES", "HandArmKinematics", "TX90Solver", "NumericSolver", "FOLLOW_OK"]
