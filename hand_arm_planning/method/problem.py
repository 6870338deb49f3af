# SPDX-License-Identifier: BSD-3-Clause
"""One planning problem of the paper's method, built once per request by `make_problem`.

The factory checks the request (start, goal, target point, PMD file) and builds what the
roadmap needs: the constraint (Eqs. 2-5), the palm and finger samplers (Algorithms 1-2),
the local planner (LOCALPLAN) and ONE stop condition (deadline + cancel event) that every
long loop asks. `HandArmPlanner.plan` then runs the algorithm over it (`solve`).
"""
from __future__ import annotations

import collections
import time
from dataclasses import dataclass, field, replace

import numpy as np

from hand_arm_planning.hand.pmd import FingerSampler, SamplingInterrupted, UniformFingerSampler
from hand_arm_planning.method.constraint import SIGHT_DISTANCE, PalmConstraint
from hand_arm_planning.method.local_planner import HandArmLocalPlanner
from hand_arm_planning.method.palm_sampling import PalmSampler
from hand_arm_planning.method.parameters import PlannerConfig
from hand_arm_planning.method.search import arm_on_branch
from hand_arm_planning.planning.stop import StopCondition
from hand_arm_planning.robot.edges import margins_for
from hand_arm_planning.robot.system import HandArmSystem
from hand_arm_planning.robot.validity import StateValidityChecker


class PlanningFailure(Exception):
    def __init__(self, reason, message, goal_info=None):
        super().__init__(message)
        self.reason = reason
        self.goal_info = goal_info or {}  # a grasp goal's IK findings, when that is what failed


# The finger samplers draw the postures of this many clouds at once (one self-collision call
# instead of one per palm sample; the same i.i.d. draws).
FINGER_POOL_CLOUDS = 8


@dataclass
class Node:
    q: np.ndarray
    palm: np.ndarray | None  # (x, y, z, alpha) for nodes on the constraint
    kind: str = "sample"  # start, goal or sample
    ik_branch: int | None = None  # the arm's IK branch, once asked (search.branch_label)


def check_configuration(system: HandArmSystem, q, what: str, reason: str) -> np.ndarray:
    """A 19-vector or {joint: value} dict, checked: shape, values, limits and collisions
    (PlanningFailure(reason) naming the joint or the colliding pair)."""
    m = system.model
    try:
        if isinstance(q, dict):
            q = m.configuration_from_dict(q, what)
        q = m.check_configuration(q, what)
    except ValueError as exc:
        raise PlanningFailure(reason, str(exc)) from None
    problem = StateValidityChecker(system.checker).describe(q, margins=False)
    if problem:
        raise PlanningFailure(reason, f"{what} is invalid: {problem}")
    return q


@dataclass
class PlanningProblem:
    """Everything one run needs; `sample` and `connect` are the PRM's injected callables."""

    system: HandArmSystem
    config: PlannerConfig
    start: np.ndarray
    goal: np.ndarray
    stop: StopCondition
    rng: np.random.Generator
    target: np.ndarray
    constraint: PalmConstraint
    local: HandArmLocalPlanner
    palms: PalmSampler
    fingers: object  # FingerSampler or UniformFingerSampler
    start_node: Node
    goal_node: Node
    goal_on_subspace: bool
    goal_subspace_residual: float
    timers: dict = field(default_factory=lambda: {"sampling": 0.0, "local": 0.0})
    counts: dict = field(default_factory=lambda: {"palm": 0, "nodes": 0})
    interrupted: str = ""  # the sampler's message when the stop condition cut it short
    target_object: str | None = None  # the obstacle being grasped (the target's margins), None: none
    target_object_from: str = "none"  # 'target_object parameter', 'scene target_object', 'goal hand', 'none'
    seeds: list = field(default_factory=list)  # nodes the first sample() hands over (a pocket's slides)
    kept_roadmap: object = None  # planning.prm.KeptRoadmap of earlier plans to start from (method/roadmap_memory.py)

    def __post_init__(self):
        kin = self.system.kinematics
        self.goal_branch = (kin.branch_of(self.goal) if self.config.constrained and self.config.goal_branch_only
                            else None)
        self._start_palm = self.constraint.coordinates(kin.palm_pose(self.start))
        self._goal_palm = self.constraint.coordinates(kin.palm_pose(self.goal))
        self._ready = collections.deque()  # palm samples drawn, not yet handed over (sample)

    # ------------------------------------------------------------ the PRM's callables
    def sample(self) -> list[Node]:
        """One palm sample (SamplePalm around a point of the goal-start segment) with its cloud of
        finger samples; [] when the palm sampler gives up or the stop condition fires. Drawn
        `sample_batch` at a time (`_clouds`) and handed over one by one."""
        if self.seeds:  # method/pocket.py: the slides' states, all at once
            seeds, self.seeds = self.seeds, []
            return seeds
        if not self._ready:
            ts = time.perf_counter()
            try:
                self._ready.extend(self._clouds(int(self.config.sample_batch)))
            finally:
                self.timers["sampling"] += time.perf_counter() - ts
        palm_ok, nodes = self._ready.popleft()
        self.counts["palm"] += palm_ok
        self.counts["nodes"] += len(nodes)
        return nodes

    def _clouds(self, n: int) -> list[tuple[bool, list[Node]]]:
        """n palm samples, each around its own point of the goal-start segment (INTERPOLATE(c_goal,
        c_ini): k = 0 at the goal, 1 at the start; k = 0 for a goal_sample_fraction share), each
        with its cloud of cloudsize finger samples: [(palm found, its valid nodes)]. One IK, one
        arm check and one validity check for all."""
        cfg, rng, kin = self.config, self.rng, self.system.kinematics
        k = np.where(rng.random(n) < cfg.goal_sample_fraction, 0.0, rng.random(n))
        refs = self._goal_palm + k[:, None] * (self._start_palm - self._goal_palm)
        arm_g, arm_s = self.goal[kin.arm_index], self.start[kin.arm_index]
        arm_refs = arm_g + k[:, None] * (arm_s - arm_g)
        samples = self.palms.sample_many(rng, refs[:, :3], refs[:, 3], k, arm_refs, stop=self.stop)
        if self.goal_branch is not None:
            # One IK branch for every constrained node, the goal's (goal_branch_only): the
            # constrained local planner cannot change branch, so nodes on another branch
            # reach the goal only through the start's joint-space edges (method/search.py).
            for i, ps in enumerate(samples):
                if ps is None:
                    continue
                arm = arm_on_branch(self.system, ps.pose, arm_refs[i], self.goal_branch)
                if arm is None:
                    samples[i] = None
                else:
                    ps.arm, ps.branch = arm, self.goal_branch
        found = [ps for ps in samples if ps is not None]
        if not found:
            return [(False, []) for _ in range(n)]
        try:
            hands = self.fingers.sample(rng, cfg.cloudsize * len(found), stop=self.stop)
        except SamplingInterrupted as exc:
            self.interrupted = str(exc)
            return [(False, []) for _ in range(n)]
        # Joint limits, collisions and the safety margins (padding); the finger samplers
        # already rejected hand self-collisions.
        arms = np.repeat(np.array([ps.arm for ps in found]), cfg.cloudsize, axis=0)
        q = kin.configuration(arms, hands)
        ok = self.local.validity.valid(q, categories=("environment", "arm", "hand_arm"))
        out, at = [], 0
        for ps in samples:
            if ps is None:
                out.append((False, []))
                continue
            # The cloud shares one arm, hence the sampler's IK branch (the PRM's neighbour label).
            branch = ps.branch if ps.palm is not None else None
            cloud = slice(at, at + cfg.cloudsize)
            out.append((True, [Node(qi, ps.palm, "sample", ik_branch=branch) for qi in q[cloud][ok[cloud]]]))
            at += cfg.cloudsize
        return out

    def connect(self, a: Node, b: Node):
        tl = time.perf_counter()
        try:
            return self.local.connect(a, b)
        finally:
            self.timers["local"] += time.perf_counter() - tl

    def distance(self, keys, key):
        return self.local.space.distance(keys, key)


def target_point(system: HandArmSystem, goal: np.ndarray, override=None) -> np.ndarray:
    """P_W: `override` (the target_point parameter) if given, else the scene's target_point,
    else the point SIGHT_DISTANCE (0.14 m) along the goal's line of sight x_p."""
    if override is not None:
        return np.array(override, float)
    if system.scene.target_point is not None:
        return np.asarray(system.scene.target_point, float).copy()
    sight = system.kinematics.sight_pose(goal)
    return sight[:3, 3] + SIGHT_DISTANCE * sight[:3, 0]


def pointing_constraint(system: HandArmSystem, goal: np.ndarray, target, min_distance: float = 0.05) -> PalmConstraint:
    """The palm constraint towards `target` with the goal's sight orientation as alpha = 0."""
    kin = system.kinematics
    return PalmConstraint(target, kin.palm_to_sight, kin.sight_pose(goal), min_distance)


def finger_sampler(system: HandArmSystem, pmd, pool_size: int, prefetch: int = 0):
    """The finger sampler of a plan: on the PMD set `pmd` (None: uniform in the hand joints'
    limits, the baseline), rejecting hand self-collisions, reading the process's posture pool
    of `pool_size` entries (0: none), `prefetch` postures drawn at a time."""
    if pmd is not None:
        return FingerSampler.from_robot(pmd, system.model, system.checker, pool_size, prefetch=prefetch)
    return UniformFingerSampler.from_robot(system.kinematics.hand_joint_names, system.model, system.checker,
                                           pool_size, prefetch=prefetch)


def make_problem(system: HandArmSystem, cfg: PlannerConfig, start, goal, stop: StopCondition,
                 load_pmd, margins=None) -> PlanningProblem:
    """Check the request and build the problem; PlanningFailure names what is wrong.

    start, goal: 19-vectors or {joint: value} dicts; load_pmd(path) -> the PMD set in the
    system's hand joint order. margins: the stage's own safety margins (robot.margins.Margins,
    e.g. the carry's), instead of the request's (`request_margins`)."""
    kin = system.kinematics
    qs = check_configuration(system, start, "start", "start_invalid")
    qg = check_configuration(system, goal, "goal", "goal_invalid")
    try:
        pmd = load_pmd(cfg.pmd_file)
    except (ValueError, OSError) as exc:
        raise PlanningFailure("invalid_request", f"pmd_file: {exc}") from None
    goal_palm_pose = kin.palm_pose(qg)
    goal_sight = kin.sight_pose(qg)
    target = target_point(system, qg, cfg.target_point)
    constraint = pointing_constraint(system, qg, target, cfg.min_target_distance)
    gap = float(constraint.distance_to_target(goal_sight[:3, 3])[0])
    if gap < max(cfg.min_target_distance, 1e-6):
        raise PlanningFailure("target_invalid", f"target_point {target.tolist()} is {gap:.4f} m from the goal's "
                              f"palm origin (minimum min_target_distance={cfg.min_target_distance} m)")
    goal_error = float(constraint.pointing_error(goal_sight))
    if cfg.constrained and goal_error > 1e-6:
        raise PlanningFailure("target_invalid", f"target_point {target.tolist()} is not on the goal's line of sight "
                              f"(pointing error {goal_error:.3g} rad): the goal cannot satisfy the constraint")
    sols = kin.arm_solutions(goal_palm_pose, qg)
    if len(sols) == 0 or np.abs(sols[0] - qg[kin.arm_index]).max() > 1e-6:
        raise PlanningFailure("goal_unreachable", "the IK finds no arm solution for the goal's palm pose")

    # A goal off the PMD subspace (a user's own preshape) needs nothing special: every
    # edge moves the fingers linearly in joint space (on the subspace that is the same as
    # linear in PMD coordinates), and the palm stays on the constraint. The residual is reported.
    _, residual = pmd.project(qg[kin.hand_index])
    residual = float(np.max(np.abs(residual)))

    on = constraint if cfg.constrained else None
    margins, target_source = _margins(system, cfg, target, qs, qg, margins)
    local = HandArmLocalPlanner.from_config(system, on, cfg, margins)
    fingers = finger_sampler(system, pmd if cfg.use_pmd else None, cfg.finger_pool,
                             FINGER_POOL_CLOUDS * cfg.cloudsize)
    palms = PalmSampler(system, on, qg[kin.hand_index], cfg.rho_x, cfg.rho_alpha)
    return PlanningProblem(
        system=system, config=cfg, start=qs, goal=qg, stop=stop, rng=np.random.default_rng(cfg.seed),
        target=target, constraint=constraint, local=local, palms=palms, fingers=fingers,
        start_node=Node(qs, None, "start"),
        goal_node=Node(qg, constraint.coordinates(goal_palm_pose) if cfg.constrained else None, "goal"),
        goal_on_subspace=residual <= cfg.subspace_tolerance, goal_subspace_residual=residual,
        target_object=margins.target, target_object_from=target_source)


_LAST_MARGINS = None  # (checker, request key, Margins): the newest request's, one slot


def request_margins(system: HandArmSystem, cfg: PlannerConfig, qg, target=None):
    """The safety margins of a request to goal `qg` (robot.edges.margins_for): the target
    object is `target_object` (the parameter, else the scene's), else the obstacle the goal's
    hand grasps. target: P_W (default: target_point(system, qg, cfg.target_point)).
    Returns (margins, where the target came from: 'target_object parameter', 'scene
    target_object', 'goal hand' or 'none'); ValueError names a bad value."""
    global _LAST_MARGINS
    target = target_point(system, qg, cfg.target_point) if target is None else target
    explicit = cfg.target_object or system.scene.target_object
    key = (repr(cfg.padding), repr(cfg.target_padding), explicit or None,
           None if target is None else np.asarray(target, float).tobytes(), np.asarray(qg, float).tobytes())
    last = _LAST_MARGINS
    if last is not None and last[0] is system.checker and last[1] == key:
        margins = last[2]  # the goal's IK choice asked just before make_problem does
    else:
        margins = margins_for(system.checker, cfg.padding, cfg.target_padding, explicit or None,
                              target_point=target, goal=qg)
        _LAST_MARGINS = (system.checker, key, margins)
    margins = replace(margins, matrix=margins.matrix.copy(), relaxed=list(margins.relaxed))
    source = ("target_object parameter" if cfg.target_object else "scene target_object" if explicit
              else margins.target_source)
    return margins, source


def goal_margin_problem(system: HandArmSystem, cfg: PlannerConfig):
    """problem(q) -> '' when the goal configuration q keeps the request's safety margins, else
    what is too close: how the IK choice of a grasp goal prefers the solutions that keep them
    over those only free of contact (method/goals.py)."""
    def problem(q) -> str:
        try:
            margins, _ = request_margins(system, cfg, q)
        except ValueError as exc:
            return str(exc)
        return StateValidityChecker(system.checker, margins).margin_problem(q)
    return problem


def _margins(system: HandArmSystem, cfg: PlannerConfig, target, qs, qg, given=None):
    """The safety margins of the request (`request_margins`), or `given`; start and goal must
    keep them (the goal may sit inside the target's margin, never in contact)."""
    try:
        margins, source = request_margins(system, cfg, qg, target) if given is None else (given, given.target_source)
    except ValueError as exc:
        raise PlanningFailure("invalid_request", str(exc)) from None
    validity = StateValidityChecker(system.checker, margins)
    for q, what, reason in ((qs, "start", "start_invalid"), (qg, "goal", "goal_invalid")):
        problem = validity.margin_problem(q)
        if problem:
            whence = (f"target object from the {source}" if margins.target else
                      "no target object: the goal's hand is near no obstacle and none was named")
            raise PlanningFailure(reason, f"{what} is inside the safety margin ({margins.describe()}; {whence}): "
                                  f"{problem}")
    return margins, source
