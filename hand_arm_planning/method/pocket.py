# SPDX-License-Identifier: BSD-3-Clause
"""The way out of a pocket (issue 17): a goal whose neighbourhood holds almost no roadmap node.

A tight grasp puts the hand among the target's neighbours: near the goal the palm points at
P_W, and a hand with the PMD box's postures does not fit there (a can standing on the goal
can, a board just above the hand). The ordinary samplers then almost never give a node near
the goal, and the goal's own hand (often off the PMD subspace: a thumb opened to clear the
can above) is the only kind of hand that fits. So:

1. **The pocket test** (`pocket_share`, one batch, its own random stream): palm samples
   uniform in a cube of half-size `pocket_radius` around the goal's palm on the constraint
   (alpha by pocket_radius x rho_alpha[0] / rho_x[0]), the arm by IK on the goal's branch,
   each with a posture of the finger sampler (the PMD box): the share that are valid nodes
   (limits, collisions, margins, the target distance). Below `pocket_threshold` the goal is
   in a pocket. Decided from the problem only (POCKET_SAMPLES samples, 4 cm, seeds 0-9: the
   two-can goal 3.9-7.8 %, window's 2.0-5.9 %, can_row's 0.4-2.7 %, can_under_can's and
   stacks_and_stick's 0-0.8 %, low_shelf's 0 %; the threshold 1 %). The samples are drawn
   in chunks, and the test stops once enough are valid (`in_pocket`: an open goal costs one
   chunk). Not in a pocket: nothing else happens, the planner's random numbers are untouched.
2. **The slides** (`escape_pocket`): the way out is a narrow corridor in which the palm, its
   roll and the fingers must change together (docs/benchmarks.md, issue 17: the free space
   near `can_under_can`'s goal that reaches out is another component of a dense roadmap, a
   roll and a hand away, and random trees and samplers did not find the passage). So the
   escape follows the obstacles instead of sampling: a slide (`SlideChart.slide`) takes small
   steps (`pocket_step` metres of palm, roll and hand together) from the goal, heading away
   from P_W (plus a random spread) with the hand heading for a PMD box posture; every step is
   pushed off what is near and projected onto the margins linearised there (per collision
   primitive and self pair within SLIDE_ACTIVE over its margin, gradients by finite
   differences), so it slides along the can above instead of stopping at it, and is kept
   when it reaches a valid node. The hand moves in (PMD coordinates, beta): mean + E e +
   beta r, r the goal hand's offset from the subspace, so it leaves the goal's own posture
   (beta = 1) for the subspace (beta = 0) and every state's fingers are on the subspace but
   for a share of the goal's offset (`verify_plan` checks that). A slide that ends without an
   exit is gone on from (half the time) by the next, with a new heading and box posture.
3. **The exit**: the first state of a slide's way (with those it goes on from) at least
   `pocket_radius` from the goal's palm, its hand on the subspace, whose neighbourhood is
   open (the pocket test's share >= EXIT_SHARE there). Every CHAIN_STRIDE-th state of the way
   from the goal to it is a node of the chain, each edge interpolated by the local planner
   (`HandArmLocalPlanner.interpolate`: the roadmap's constrained, densified edges) and all of
   them certified in one batch (`validate_many`, the request's margins; a failed edge is
   taken state by state). The roadmap is then planned to the exit, and the chain from it to
   the goal is appended to the path (part of the reach phase; stats `pocket_escape_nodes`,
   `pocket_escape_points`; `goal_info['pocket']`).

The escape gets at most `pocket_time_share` of the time left. Without an exit by then, the
roadmap gets the slides' states as nodes (the first sample hands them over; each is connected
to its nearest nodes like any sample) and is planned to the goal itself with the time left.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.hand.pmd import SamplingInterrupted
from hand_arm_planning.method.problem import Node, PlanningProblem, finger_sampler

# The pocket test draws this many palm samples (each with one box posture) around the goal;
# the exit test around a slide's state half as many.
POCKET_SAMPLES = 256
POCKET_CHUNK = 32  # the pocket test draws its samples this many at a time (in_pocket)
BOX_POOL = 512  # the pocket's box sampler draws its postures this many at a time
# The slide (SlideChart.slide): what is nearer than SLIDE_ACTIVE over its margin constrains a
# step, which keeps SLIDE_BUFFER over it (linearised); SLIDE_PUSH: how hard near things push
# the step away (towards the corridor's middle); at most SLIDE_STEPS steps a slide.
SLIDE_ACTIVE = 0.02
SLIDE_BUFFER = 0.0015
SLIDE_PUSH = 0.5
SLIDE_STEPS = 120
SLIDE_SPREAD = 0.7  # the heading: away from P_W plus this much of a random unit direction
PROJECTIONS = 50  # at most this many projections onto the linearised margins a step
HAND_METRES_PER_RAD = 0.05  # a radian of the hand's joints counts as this many metres of a step
HAND_SETTLE = 0.01  # m (of the metric): nearer than this to its goal the hand slows down
BETA_SNAP = 0.02  # a goal-offset share below this is set to 0: the hand is on the PMD subspace
# The exit: a state with the hand on the subspace, at least pocket_radius from the goal's
# palm, whose neighbourhood holds at least EXIT_SHARE valid nodes (the two-can goal's own:
# 4-8 %; the 1 % of the pocket test gave exits that were pockets for the roadmap).
EXIT_SHARE = 0.1
CHAIN_STRIDE = 4  # the chain's nodes: every CHAIN_STRIDE-th state of the slides (finer where needed)
SHORTCUT_TRIES = 32  # shortcuts from a chain node: to at most this many later ones (a long chain stays cheap)


@dataclass
class Escape:
    """A way out of the goal's pocket: nodes from the exit to the goal, their certified edges
    (nodes[i] - nodes[i + 1]) and what is reported (`info`)."""

    nodes: list
    edges: list
    info: dict = field(default_factory=dict)
    tree: list = field(default_factory=list)  # without an exit: the slides' states (every CHAIN_STRIDE-th) as nodes

    @property
    def exit(self) -> Node:
        return self.nodes[0]


def box_sampler(problem: PlanningProblem, prefetch: int = 0):
    """A finger sampler like the problem's with its own prefetch and its own reading of the
    posture pool (so the pocket's draws leave the planner's own random stream and reading as
    they are)."""
    return finger_sampler(problem.system, getattr(problem.fingers, "pmd", None), problem.config.finger_pool,
                          prefetch)


def pocket_share(problem: PlanningProblem, palm, arm_ref, branch, rng, hands, radius: float) -> float:
    """The share of palm samples in the cube of half-size `radius` around `palm` (x, y, z,
    alpha), each with one of `hands` (n, 13), that are valid nodes (module docstring, 1)."""
    cfg = problem.config
    half = np.array([radius, radius, radius, radius * cfg.rho_alpha[0] / cfg.rho_x[0]])
    points = np.asarray(palm, float) + rng.uniform(-1.0, 1.0, (len(hands), 4)) * half
    return float(node_configurations(problem, points, hands, arm_ref, branch)[1].mean())


def node_configurations(problem: PlanningProblem, palms, hands, arm_ref, branch, margins: bool = True):
    """(q (n, dof), valid (n,)): the configurations of chart palms (n, 4) with hands (n, 13),
    the arm by IK on `branch` nearest arm_ref, and whether each is a valid node (reached, the
    target distance, joint limits, collisions, the request's margins; margins=False: all but
    the margins, for a caller that measures the clearances itself)."""
    kin, c = problem.system.kinematics, problem.constraint
    poses = c.palm_pose_on_constraint(palms[:, :3], palms[:, 3])
    arm, ok = kin.nearest_arm_solutions(poses, arm_ref, branch=branch)
    q = kin.configuration(arm, hands)
    ok &= c.distance_to_target(palms[:, :3]) >= c.min_distance
    ok[ok] = problem.local.validity.valid(q[ok], margins=margins)
    return q, ok


def in_pocket(problem: PlanningProblem, rng=None, sampler=None) -> tuple[bool, float]:
    """(whether the goal is in a pocket, its share): the pocket test at the goal, POCKET_SAMPLES
    samples drawn POCKET_CHUNK at a time; it stops as soon as pocket_threshold x POCKET_SAMPLES
    of them are valid (the goal is then not in a pocket whatever the rest would give: the same
    verdict at a fraction of the cost where the goal is open). The share is over the samples
    drawn."""
    cfg, kin, goal = problem.config, problem.system.kinematics, problem.goal_node
    rng = np.random.default_rng([cfg.seed, 17]) if rng is None else rng
    sampler = box_sampler(problem) if sampler is None else sampler
    enough = cfg.pocket_threshold * POCKET_SAMPLES
    branch, arm_ref = kin.branch_of(goal.q), goal.q[kin.arm_index]
    half = np.array([1.0, 1.0, 1.0, cfg.rho_alpha[0] / cfg.rho_x[0]]) * cfg.pocket_radius
    valid = drawn = 0
    while drawn < POCKET_SAMPLES and valid < enough:
        n = min(POCKET_CHUNK, POCKET_SAMPLES - drawn)
        hands = sampler.sample(rng, n, stop=problem.stop)
        points = np.asarray(goal.palm, float) + rng.uniform(-1.0, 1.0, (n, 4)) * half
        valid += int(node_configurations(problem, points, hands, arm_ref, branch)[1].sum())
        drawn += n
    share = valid / drawn
    return share < cfg.pocket_threshold, share


def escape_pocket(problem: PlanningProblem, force: bool = False) -> tuple[Escape | None, dict]:
    """(the way out of the goal's pocket (module docstring) or None, what was found): None when
    the test is off, the goal is not in a pocket or no exit was found within the escape's time
    (the info says which). force: slide out whatever the test says (the reach's restart, when
    a roadmap to the goal itself found no path: the test's share is random, near its threshold)."""
    cfg = problem.config
    if not cfg.constrained or cfg.pocket_threshold <= 0 or problem.goal_node.palm is None:
        return None, {}
    samplers = []
    try:
        return _escape(problem, samplers, force)
    finally:  # the plan's finger_draws count the pocket's draws too
        problem.counts["pocket_finger_draws"] = sum(s.attempts for s in samplers)


def _escape(problem: PlanningProblem, samplers: list, force: bool = False):
    """escape_pocket's work; the box samplers it makes are appended to `samplers`."""
    cfg, kin = problem.config, problem.system.kinematics
    t0 = time.perf_counter()
    rng = np.random.default_rng([cfg.seed, 17, 1] if force else [cfg.seed, 17])
    samplers.append(box_sampler(problem))
    try:
        pocket, share = in_pocket(problem, rng, samplers[0])
    except SamplingInterrupted as exc:  # the stop condition fired while the box postures were drawn
        problem.interrupted = str(exc)
        return None, {}
    info = {"goal_share": share, "in_pocket": bool(pocket or force), **({"forced": True} if force else {})}
    pocket = pocket or force
    if not pocket:
        info["test_time"] = time.perf_counter() - t0
        return None, info
    stop = problem.stop.child(problem.stop.remaining() * cfg.pocket_time_share)
    sampler = box_sampler(problem, BOX_POOL)
    samplers.append(sampler)
    goal = problem.goal_node
    goal = Node(goal.q, np.asarray(goal.palm, float), "goal", ik_branch=kin.branch_of(goal.q))
    chart = SlideChart(problem, goal)
    slides = []  # (the slide it goes on from the end of, or -1: the goal; states (n, d); q (n, dof))
    tried, found = 0, None
    try:  # the exit test's box postures: one set for every state tested
        hands = sampler.sample(rng, POCKET_SAMPLES // 2, stop=stop)
    except SamplingInterrupted:
        hands = None
    while hands is not None and found is None and not stop.stop():
        tried += 1
        try:
            box = sampler.sample(rng, 1, stop=stop)[0]
        except SamplingInterrupted:
            break
        parent = -1 if not slides or rng.random() < 0.5 else int(rng.integers(len(slides)))
        x0, q0 = (chart.x_goal, goal.q) if parent < 0 else (slides[parent][1][-1], slides[parent][2][-1])
        out = x0[:3] - problem.target
        heading = out / max(np.linalg.norm(out), 1e-12) + SLIDE_SPREAD * _unit(rng.normal(size=3))
        states, qs = chart.slide(x0, q0, _unit(heading), chart.box_coordinates(box), stop)
        if not len(states):
            continue
        slides.append((parent, states, qs))
        found = _slide_exit(problem, chart, slides, len(slides) - 1, hands, rng, stop)
    states_all = [s for _, st, _ in slides for s in st]
    info.update(escape_time=time.perf_counter() - t0, slides=tried, slide_states=len(states_all),
                farthest=float(max((np.linalg.norm(s[:3] - goal.palm[:3]) for s in states_all), default=0.0)))
    if found is None or stop.reason is not None:  # no exit (or its chain not certified in time): the
        info["exit"] = "none found"                # roadmap gets slide states as nodes, plans to the goal itself
        tree = [Node(q, s[:4].copy(), "sample", ik_branch=goal.ik_branch)
                for _, st, qs in slides for s, q in list(zip(st, qs))[CHAIN_STRIDE - 1::CHAIN_STRIDE]]
        return Escape([], [], info, tree=tree), info
    chain, chain_edges, exit_distance = found
    info.update(exit="found", exit_kind="slide", chain_nodes=len(chain), exit_distance=exit_distance,
                joined_at=0)  # join_escape: the chain node (from the exit) the roadmap's path joins
    return Escape(chain, chain_edges, info, tree=[]), info


def _unit(v):
    return v / max(np.linalg.norm(v), 1e-12)


class SlideChart:
    """The coordinates a slide moves in, and the slide (module docstring, 2).

    x = (palm x, y, z, alpha, PMD coordinates e (k), beta): the palm on the constraint, the arm
    by IK on the goal's branch, the hand mean + E e + beta r, r the goal hand's offset from the
    PMD subspace (so x_goal, beta = 1, is the goal hand exactly, and beta = 0 is on the subspace).
    Without a PMD set the hand coordinates are the hand joints themselves (no beta). A step is
    measured in metres: the palm's, alpha x rho_x[0] / rho_alpha[0], and HAND_METRES_PER_RAD for
    each radian the hand's joints move."""

    def __init__(self, problem: PlanningProblem, goal: Node):
        self.problem, self.goal = problem, goal
        kin, cfg = problem.system.kinematics, problem.config
        self.validator = problem.local.validator.certifier
        self.branch = goal.ik_branch
        hand = goal.q[kin.hand_index]
        pmd = getattr(problem.fingers, "pmd", None)
        if pmd is not None:
            e, _ = pmd.project(hand)
            self.mean, self.directions = pmd.mean, pmd.directions
            offset = hand - (self.mean + self.directions @ e)
            self.offset = offset if np.linalg.norm(offset) > 1e-12 else None
            hand_x = np.concatenate([e, [1.0]]) if self.offset is not None else e
            hand_m = np.full(len(hand_x), HAND_METRES_PER_RAD)
            if self.offset is not None:
                hand_m[-1] *= np.linalg.norm(self.offset)
        else:
            self.mean, self.directions, self.offset = np.zeros(len(hand)), np.eye(len(hand)), None
            hand_x, hand_m = hand.copy(), np.full(len(hand), HAND_METRES_PER_RAD)
        self.x_goal = np.concatenate([goal.palm, hand_x])
        self.metres = np.concatenate([[1.0, 1.0, 1.0, cfg.rho_x[0] / cfg.rho_alpha[0]], hand_m])
        self.eps = np.concatenate([[1e-4] * 3, [2e-3], np.full(len(hand_x), 2e-3)])
        self.eps[4:] = np.minimum(self.eps[4:], 1e-4 / np.maximum(hand_m, 1e-12))
        self.k = self.directions.shape[1]

    def hands(self, x) -> np.ndarray:
        """The hand joints (n, 13) of coordinates x (n, d)."""
        h = self.mean + x[:, 4:4 + self.k] @ self.directions.T
        if self.offset is not None:
            h = h + x[:, -1:] * self.offset
        return h

    def box_coordinates(self, hand) -> np.ndarray:
        """The hand coordinates of a box posture (on the subspace: beta 0)."""
        e = np.linalg.lstsq(self.directions, np.asarray(hand, float) - self.mean, rcond=None)[0]
        return np.concatenate([e, [0.0]]) if self.offset is not None else e

    def evaluate(self, x, arm_ref):
        """(q (n, dof), valid node (n,), clearance over the margins (n, G + P)) at coordinates x:
        a valid node keeps every margin (clearance > 0, the motion validator's point test)."""
        q, ok = node_configurations(self.problem, x[:, :4], self.hands(x), arm_ref, self.branch, margins=False)
        gp = self.problem.system.checker.geometry_poses(q)
        n, v = len(q), self.validator
        cut = SLIDE_ACTIVE + 0.002  # exact below it (a nudge moves a clearance far less): all a step needs
        env, slf = v.values(gp, np.full((n, gp.shape[1]), cut), np.full((n, len(v.pairs)), cut))
        c = np.hstack([env, slf])
        return q, ok & np.all(c > 0, axis=1), c

    def slide(self, x, q, heading, hand_goal, stop):
        """States (n, d) and configurations (n, dof) of one slide from x (configuration q):
        steps of pocket_step metres (the metric above) towards the palm heading and the hand
        goal, pushed off and projected along every primitive and self pair nearer than
        SLIDE_ACTIVE over its margin (linearised by finite differences: the step keeps
        SLIDE_BUFFER over the margin), each kept when the configuration it reaches is a valid
        node; until SLIDE_STEPS steps or a step that fails three halvings."""
        kin, m, h = self.problem.system.kinematics, self.metres, self.problem.config.pocket_step
        states, qs = [], []
        arm_ref = q[kin.arm_index]
        for _ in range(SLIDE_STEPS):
            if stop.stop():
                break
            q_all, ok, c = self.evaluate(np.vstack([x, x + np.diag(self.eps)]), arm_ref)
            if not ok[0]:
                break
            grad = (c[1:] - c[0]) / self.eps[:, None]
            grad[~ok[1:]] = 0.0  # a coordinate whose nudge leaves the valid nodes does not count
            active = np.isfinite(c[0]) & (c[0] < SLIDE_ACTIVE)
            a_rows, values = (grad[:, active] / m[:, None]).T, c[0][active]  # d clearance / d metre
            u = np.zeros(len(x))
            u[:3] = heading
            dh = (hand_goal - x[4:]) * m[4:]
            u[4:] = _unit(dh) * min(1.0, np.linalg.norm(dh) / HAND_SETTLE)
            for row, value in zip(a_rows, values):  # away from what is near: the middle of the corridor
                u += SLIDE_PUSH * (SLIDE_ACTIVE - value) / SLIDE_ACTIVE * _unit(row)
            u *= h / max(np.linalg.norm(u), 1e-12)
            for _ in range(PROJECTIONS):  # onto every linearised margin (Kaczmarz: the worst one each time)
                if not len(values):
                    break
                slack = values + a_rows @ u - SLIDE_BUFFER
                worst = int(np.argmin(slack))
                if slack[worst] >= -1e-7:
                    break
                u -= slack[worst] / max(a_rows[worst] @ a_rows[worst], 1e-12) * a_rows[worst]
            delta = u / m
            if self.offset is not None:  # beta stays in [0, 1] and settles at 0 (on the subspace)
                beta = x[-1] + delta[-1]
                delta[-1] = (0.0 if beta < BETA_SNAP else min(beta, 1.0)) - x[-1]
            for _ in range(3):
                x_new = x + delta
                q_new, ok_new, c_new = self.evaluate(x_new[None], q_all[0][kin.arm_index])
                if ok_new[0] and np.all(c_new[0] > 0.5 * SLIDE_BUFFER):
                    break
                delta *= 0.5
            else:
                break
            x, arm_ref = x_new, q_new[0][kin.arm_index]
            states.append(x)
            qs.append(q_new[0])
        return np.array(states), np.array(qs)


def _slide_exit(problem: PlanningProblem, chart: SlideChart, slides, j, hands, rng, stop):
    """(chain from the exit to the goal, its certified edges, the exit's palm distance from the
    goal) when slide j (with the slides it goes on from) leads out, else None. The exit: the
    first state of the way at least pocket_radius from the goal's palm, with its hand on the
    PMD subspace (beta 0), whose neighbourhood is open (the pocket test's share >= EXIT_SHARE).
    The nearest such state: the roadmap reaches it as easily as a farther one (at 10 seeds of
    can_under_can: 0.25 s median against 0.49 s, and 1 seed of 10 at 8 s) and the path is shorter."""
    kin, cfg, goal = problem.system.kinematics, problem.config, chart.goal
    states, qs, last = [], [], j
    while j >= 0:  # the states from the goal to slide j's end (each slide goes on from its parent's end)
        parent, st, q = slides[j]
        states[:0], qs[:0] = list(st), list(q)
        j = parent
    dist = np.array([np.linalg.norm(s[:3] - goal.palm[:3]) for s in states])
    exit_k = None
    for k in range(len(states) - len(slides[last][1]), len(states)):  # slide j's own states: the others
        # were tested when their slides ended
        if stop.stop():
            break
        if dist[k] < cfg.pocket_radius:
            continue
        if chart.offset is not None and abs(states[k][-1]) > 1e-9:
            continue
        if pocket_share(problem, states[k][:4], qs[k][kin.arm_index], chart.branch, rng, hands,
                        cfg.pocket_radius) >= EXIT_SHARE:
            exit_k = k
            break
    if exit_k is None:
        return None
    nodes = [goal] + [Node(q, s[:4].copy(), "sample", ik_branch=chart.branch)
                      for s, q in zip(states[:exit_k + 1], qs[:exit_k + 1])]
    chain, edges = _certified_chain(problem, nodes)
    if chain is None:
        return None
    chain, edges = _shortcut(problem, chain, edges)
    return chain[::-1], edges[::-1], float(dist[exit_k])


def _certified_chain(problem: PlanningProblem, nodes):
    """(nodes, edges) from the goal along a slide's states: every CHAIN_STRIDE-th state a node,
    a segment whose edge fails taken state by state; (None, None) if one of those fails too."""
    local = problem.local
    keep = list(range(0, len(nodes), CHAIN_STRIDE))
    if keep[-1] != len(nodes) - 1:
        keep.append(len(nodes) - 1)
    coarse = [local.space.interpolate(nodes[a], nodes[b]) for a, b in zip(keep, keep[1:])]
    ok = local.validator.validate_many([e for e in coarse if e is not None])
    verdict = iter(ok)
    chain, edges = [nodes[0]], []
    for (a, b), edge in zip(zip(keep, keep[1:]), coarse):
        if edge is not None and next(verdict):
            chain.append(nodes[b])
            edges.append(edge)
            continue
        fine = [local.space.interpolate(nodes[i], nodes[i + 1]) for i in range(a, b)]
        if any(e is None for e in fine) or not all(local.validator.validate_many(fine)):
            return None, None
        chain += nodes[a + 1:b + 1]
        edges += fine
    return chain, edges


def _farthest_edge(problem: PlanningProblem, a: Node, chain, lowest: int):
    """(j, edge) of the farthest chain[j], j >= lowest, that a certified edge from node a
    reaches, among SHORTCUT_TRIES indices spread from the chain's end down to `lowest` (all
    of them in a short chain); None when none is reached."""
    if lowest > len(chain) - 1:
        return None
    local = problem.local
    far = np.unique(np.linspace(lowest, len(chain) - 1, SHORTCUT_TRIES).astype(int))[::-1]
    tries = [(int(j), local.space.interpolate(a, chain[j])) for j in far]
    tries = [(j, e) for j, e in tries if e is not None]
    verdicts = local.validator.validate_many([e for _, e in tries]) if tries else []
    return next(((j, e) for (j, e), good in zip(tries, verdicts) if good), None)


def _shortcut(problem: PlanningProblem, chain, edges):
    """A certified chain (goal first) with greedy shortcuts: from each node the farthest later
    node that a certified edge reaches among SHORTCUT_TRIES spread over the rest (else the
    chain's own edge). Fewer corners, where the timed trajectory comes to rest, and a shorter
    way out."""
    nodes, kept, i = [chain[0]], [], 0
    while i < len(chain) - 1:
        j, edge = _farthest_edge(problem, chain[i], chain, i + 2) or (i + 1, edges[i])
        nodes.append(chain[j])
        kept.append(edge)
        i = j
    return nodes, kept


def join_escape(problem: PlanningProblem, roadmap, path: list, escape: Escape | None):
    """(path, escape) with the roadmap's path (node indices, start first, the exit last) joined
    to the escape's chain as deep into the pocket as a certified edge allows: the first path
    node after the start (the paper's smoothing leaves the start's edge alone) with such an
    edge to a chain node nearer the goal than the exit, to the chain node nearest the goal it
    reaches; the path then ends at that node and the escape starts there. Unchanged when no
    such edge is certified (or there is no escape). The chain node joined is the escape's
    info['joined_at'] (0: the exit)."""
    if escape is None or len(escape.nodes) < 3 or len(path) < 2:
        return path, escape
    chain = escape.nodes
    for i in range(1, len(path)):
        a = roadmap.nodes[path[i]]
        # from the exit itself (the path's last node), chain[1] is its own edge
        hit = _farthest_edge(problem, a, chain, 1 if i < len(path) - 1 else 2)
        if hit is not None:
            j, edge = hit
            escape.info["joined_at"] = j  # reported in goal_info['pocket'] (the same dict)
            return path[:i + 1], Escape([a] + chain[j:], [edge] + escape.edges[j:], escape.info, escape.tree)
    return path, escape


def escape_problem(problem: PlanningProblem, escape: Escape | None) -> tuple[PlanningProblem, Escape | None]:
    """(the problem of the roadmap, the chain to append to its path or None): with an exit,
    the same problem with the exit as its goal and the chain from it into the goal; without
    one, the same problem whose first sample hands the slides' states to the roadmap (each
    connected to its nearest nodes like any sample)."""
    if escape is None:
        return problem, None
    if not escape.nodes:
        return dataclasses.replace(problem, seeds=list(escape.tree)), None
    e = escape.exit
    return dataclasses.replace(problem, goal=e.q, goal_node=Node(e.q, e.palm, "goal", ik_branch=e.ik_branch)), escape
