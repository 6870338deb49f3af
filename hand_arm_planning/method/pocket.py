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
   stacks_and_stick's 0-0.8 %, low_shelf's 0 %; the threshold 1 %). Not in a pocket: nothing
   else happens, the planner's random numbers are untouched (the test costs one batch).
2. **The escape tree** (`escape_pocket`): a tree from the goal, grown by two kinds of moves
   that keep what fits: a finger move (the palm and arm fixed: the hand moved a random share
   of the way towards a PMD box posture, so it leaves the goal's hand towards box postures in
   place) and a palm move (the hand fixed: a straight chart move (x, y, z, alpha) of up to
   `pocket_step` in a random direction, the arm by IK on the node's branch nearest its arm).
   Each move is checked at its points (planning.regions.straight_extend: kept up to a step
   short of the first invalid point) and its edge interpolated by the local planner
   (`HandArmLocalPlanner.interpolate`: the same constrained, densified edges as the roadmap's);
   the edges are certified lazily, those of an exit's chain in one batch
   (`HandArmLocalPlanner.validate_many`, the request's margins): a failed edge cuts its node's
   subtree off the tree and the growth goes on. A node is grown from the farther of two tree nodes
   from the goal's palm (half the time; else any node), so the tree follows the free space out.
3. **The exit**: the first tree node at least `pocket_radius` from the goal's palm where the
   PMD box's postures fit (EXIT_FIT of EXIT_SAMPLES box postures valid at its palm and arm)
   and the finger-only edge from its hand to one of them is certified: that box posture is
   the exit (on the PMD subspace, like the roadmap's nodes); or a tree node there whose own
   neighbourhood passes the pocket test (share >= pocket_threshold, half the samples). The
   roadmap is then planned to the exit, and the tree's branch from it to the goal is appended
   to the path (part of the reach phase; stats `pocket_escape_nodes`, `pocket_escape_points`;
   `goal_info['pocket']`).

The escape gets at most `pocket_time_share` of the time left. Without an exit by then, the
roadmap gets the tree's nodes (the first sample hands them over; each is connected to its
nearest nodes like any sample) and is planned to the goal itself with the time that is left.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.hand.pmd import FingerSampler, SamplingInterrupted, UniformFingerSampler
from hand_arm_planning.method.problem import Node, PlanningProblem
from hand_arm_planning.planning.regions import straight_extend

# The pocket test draws this many palm samples (each with one box posture) around the goal;
# the exit test around a tree node half as many.
POCKET_SAMPLES = 256
# Finger moves are checked at steps of at most this many radians of any hand joint; palm moves
# at steps of this many metres.
FINGER_STEP = 0.05
PALM_STEP = 0.004
BOX_POOL = 512  # the pocket's box sampler draws its postures this many at a time
# A tree node is the exit when at least EXIT_FIT of EXIT_SAMPLES box postures fit at its palm.
EXIT_SAMPLES = 64
MIN_SHARE = 0.1  # a move shorter than this share of its full length is dropped
EXIT_FIT = 3


@dataclass
class Escape:
    """A way out of the goal's pocket: nodes from the exit to the goal, their certified edges
    (nodes[i] - nodes[i + 1]) and what is reported (`info`)."""

    nodes: list
    edges: list
    info: dict = field(default_factory=dict)
    tree: list = field(default_factory=list)  # every node of the tree but the goal, parents first

    @property
    def exit(self) -> Node:
        return self.nodes[0]


def box_sampler(problem: PlanningProblem, prefetch: int = 0):
    """A finger sampler like the problem's with its own pool (so the pocket's draws leave the
    planner's own random stream and pool as they are)."""
    system, fingers = problem.system, problem.fingers
    pmd = getattr(fingers, "pmd", None)
    if pmd is not None:
        return FingerSampler.from_robot(pmd, system.model, system.checker, prefetch=prefetch)
    return UniformFingerSampler.from_robot(system.kinematics.hand_joint_names, system.model, system.checker,
                                           prefetch=prefetch)


def pocket_share(problem: PlanningProblem, palm, arm_ref, branch, rng, hands, radius: float) -> float:
    """The share of palm samples in the cube of half-size `radius` around `palm` (x, y, z,
    alpha), each with one of `hands` (n, 13), that are valid nodes (module docstring, 1)."""
    cfg = problem.config
    half = np.array([radius, radius, radius, radius * cfg.rho_alpha[0] / cfg.rho_x[0]])
    points = np.asarray(palm, float) + rng.uniform(-1.0, 1.0, (len(hands), 4)) * half
    return float(node_configurations(problem, points, hands, arm_ref, branch)[1].mean())


def node_configurations(problem: PlanningProblem, palms, hands, arm_ref, branch):
    """(q (n, dof), valid (n,)): the configurations of chart palms (n, 4) with hands (n, 13),
    the arm by IK on `branch` nearest arm_ref, and whether each is a valid node (reached, the
    target distance, joint limits, collisions, the request's margins)."""
    kin, c, system = problem.system.kinematics, problem.constraint, problem.system
    poses = c.palm_pose_on_constraint(palms[:, :3], palms[:, 3])
    arm, ok = kin.nearest_arm_solutions(poses, arm_ref, branch=branch)
    q = kin.configuration(arm, hands)
    ok &= c.distance_to_target(palms[:, :3]) >= c.min_distance
    ok &= system.model.within_limits(q)
    ok[ok] = system.checker.valid(q[ok])
    ok[ok] = problem.local.configurations_clear(q[ok])
    return q, ok


def in_pocket(problem: PlanningProblem, rng=None, sampler=None) -> tuple[bool, float]:
    """(whether the goal is in a pocket, its share): the pocket test at the goal."""
    cfg, kin, goal = problem.config, problem.system.kinematics, problem.goal_node
    rng = np.random.default_rng([cfg.seed, 17]) if rng is None else rng
    sampler = box_sampler(problem) if sampler is None else sampler
    hands = sampler.sample(rng, POCKET_SAMPLES, stop=problem.stop)
    share = pocket_share(problem, goal.palm, goal.q[kin.arm_index], kin.branch_of(goal.q), rng, hands,
                         cfg.pocket_radius)
    return share < cfg.pocket_threshold, share


def escape_pocket(problem: PlanningProblem) -> tuple[Escape | None, dict]:
    """(the way out of the goal's pocket (module docstring) or None, what was found): None when
    the test is off, the goal is not in a pocket or no exit was found within the escape's time
    (the info says which)."""
    cfg = problem.config
    if not cfg.constrained or cfg.pocket_threshold <= 0 or problem.goal_node.palm is None:
        return None, {}
    samplers = []
    try:
        return _escape(problem, samplers)
    finally:  # the plan's finger_draws count the pocket's draws too
        problem.counts["pocket_finger_draws"] = sum(s.attempts for s in samplers)


def _escape(problem: PlanningProblem, samplers: list):
    """escape_pocket's work; the box samplers it makes are appended to `samplers`."""
    cfg, kin = problem.config, problem.system.kinematics
    t0 = time.perf_counter()
    rng = np.random.default_rng([cfg.seed, 17])
    samplers.append(box_sampler(problem))
    try:
        pocket, share = in_pocket(problem, rng, samplers[0])
    except SamplingInterrupted as exc:  # the stop condition fired while the box postures were drawn
        problem.interrupted = str(exc)
        return None, {}
    info = {"goal_share": share, "in_pocket": bool(pocket)}
    if not pocket:
        info["test_time"] = time.perf_counter() - t0
        return None, info
    stop = problem.stop.child(problem.stop.remaining() * cfg.pocket_time_share)
    sampler = box_sampler(problem, BOX_POOL)
    samplers.append(sampler)
    goal = problem.goal_node
    goal = Node(goal.q, np.asarray(goal.palm, float), "goal", ik_branch=kin.branch_of(goal.q))
    nodes, parents, edges = [goal], [-1], [None]
    palms = [goal.palm[:3]]
    heading = [None]  # per node: the unit direction of the last palm move on its branch
    alpha_scale = cfg.rho_alpha[0] / cfg.rho_x[0]
    exit_index, exit_kind, moves, tries = None, "", 0, 0
    dead = set()  # nodes whose edge from their parent failed certification (with their subtrees)

    def usable(j):
        while j >= 0:
            if j in dead:
                return False
            j = parents[j]
        return True

    while not stop.stop():
        if exit_index is not None:
            # The chain's edges, certified in one batch; a failed one cuts its subtree off the tree.
            chain = _branch(parents, exit_index)
            ok = problem.local.validate_many([edges[j] for j in chain[1:]])
            if all(ok):
                break
            dead.update(j for j, good in zip(chain[1:], ok) if not good)
            exit_index = None
        tries += 1
        i = _pick(rng, palms, goal.palm[:3])
        if not usable(i):
            continue
        a = nodes[i]
        try:
            box = sampler.sample(rng, 1, stop=stop)[0]
        except SamplingInterrupted:
            break
        arm_a, hand_a, branch = a.q[kin.arm_index], a.q[kin.hand_index], a.ik_branch
        if rng.random() < 0.5:  # a finger move: the palm and arm stay
            end_hand = hand_a + rng.uniform(0.2, 1.0) * (box - hand_a)
            n = max(2, int(np.ceil(np.abs(end_hand - hand_a).max() / FINGER_STEP)))
            start, end = np.concatenate([a.palm, hand_a]), np.concatenate([a.palm, end_hand])
        else:  # a palm move: the hand stays; half of them biased away from P_W (out of the target's way)
            d = rng.normal(size=3)
            d /= max(np.linalg.norm(d), 1e-12)
            way = rng.random()
            if way < 0.35 and heading[i] is not None:  # on in the direction that led here
                d = heading[i] + 0.5 * d
            elif way < 0.7:  # away from P_W
                out = a.palm[:3] - problem.target
                d = out / max(np.linalg.norm(out), 1e-12) + 0.5 * d
            d *= cfg.pocket_step / max(np.linalg.norm(d), 1e-12)
            target = np.concatenate([a.palm[:3] + d, [a.palm[3] + rng.uniform(-1, 1) * cfg.pocket_step * alpha_scale]])
            n = max(2, int(np.ceil(cfg.pocket_step / PALM_STEP)))
            start, end = np.concatenate([a.palm, hand_a]), np.concatenate([target, hand_a])
        found_q = {}

        def valid(points):
            found_q["q"], ok = node_configurations(problem, points[:, :4], points[:, 4:], arm_a, branch)
            return ok

        got = straight_extend(start, end, n, valid, min_share=MIN_SHARE)
        if got is None:
            continue
        k, point = got
        b = Node(found_q["q"][k], point[:4].copy(), "sample", ik_branch=branch)
        edge = problem.local.interpolate(a, b)  # certified once it is on an exit's chain
        if edge is None:
            continue
        moves += 1
        nodes.append(b)
        parents.append(i)
        edges.append(edge)
        palms.append(b.palm[:3])
        step = b.palm[:3] - a.palm[:3]
        heading.append(step / np.linalg.norm(step) if np.linalg.norm(step) > 1e-9 else heading[i])
        if np.linalg.norm(b.palm[:3] - goal.palm[:3]) < cfg.pocket_radius:
            continue
        candidate = len(nodes) - 1
        out = _box_exit(problem, b, sampler, rng, stop)
        if out is not None:  # box postures fit here: the tree gets one (the finger-only edge to it)
            nodes.append(out[0])
            parents.append(candidate)
            edges.append(out[1])
            palms.append(b.palm[:3])
            heading.append(heading[-1])
            exit_index, exit_kind = len(nodes) - 1, "box posture"
            continue
        try:
            hands = sampler.sample(rng, POCKET_SAMPLES // 2, stop=stop)
        except SamplingInterrupted:
            break
        if pocket_share(problem, b.palm, b.q[kin.arm_index], branch, rng, hands,
                        cfg.pocket_radius) >= cfg.pocket_threshold:
            exit_index, exit_kind = candidate, "open neighbourhood"
    info.update(escape_time=time.perf_counter() - t0, tree_nodes=len(nodes), moves_tried=tries, moves_kept=moves,
                farthest=float(np.max(np.linalg.norm(np.array(palms) - goal.palm[:3], axis=1))))
    if exit_index is None or stop.reason is not None:  # no exit (or its chain not certified in time): the
        info["exit"] = "none found"                     # roadmap gets the tree's nodes, plans to the goal itself
        return Escape([], [], info, tree=nodes[1:]), info
    branch = _branch(parents, exit_index)[::-1]  # from the exit to the goal
    chain, chain_edges = [nodes[j] for j in branch], [edges[j] for j in branch[:-1]]
    info.update(exit="found", exit_kind=exit_kind, chain_nodes=len(chain),
                exit_distance=float(np.linalg.norm(nodes[exit_index].palm[:3] - goal.palm[:3])))
    return Escape(chain, chain_edges, info, tree=nodes[1:]), info


def _box_exit(problem: PlanningProblem, node: Node, sampler, rng, stop):
    """(exit node, its edge from `node`) when the PMD box's postures fit at node's palm: at
    least EXIT_FIT of EXIT_SAMPLES box postures are valid there (the same arm), and the
    finger-only edge from node's hand to one of them can be interpolated (it is certified with
    the rest of the exit's chain); else None."""
    kin, system = problem.system.kinematics, problem.system
    try:
        hands = sampler.sample(rng, EXIT_SAMPLES, stop=stop)
    except SamplingInterrupted:
        return None
    q = kin.configuration(node.q[kin.arm_index], hands)
    ok = system.checker.valid(q)
    ok[ok] = problem.local.configurations_clear(q[ok])
    if ok.sum() < EXIT_FIT:
        return None
    box = Node(q[ok][0], node.palm.copy(), "sample", ik_branch=node.ik_branch)
    edge = problem.local.interpolate(node, box)
    return None if edge is None else (box, edge)


def _branch(parents, j) -> list:
    """The tree's node indices from the root (the goal) to node j."""
    out = [j]
    while parents[out[-1]] >= 0:
        out.append(parents[out[-1]])
    return out[::-1]


def _pick(rng, palms, origin) -> int:
    """A tree node to grow from: any one half the time, else the farther of two from origin."""
    a, b = (int(x) for x in rng.integers(len(palms), size=2))
    if rng.random() < 0.5:
        return a
    return a if np.linalg.norm(palms[a] - origin) >= np.linalg.norm(palms[b] - origin) else b


def escape_problem(problem: PlanningProblem, escape: Escape | None) -> tuple[PlanningProblem, Escape | None]:
    """(the problem of the roadmap, the chain to append to its path or None): with an exit,
    the same problem with the exit as its goal and the chain from it into the goal; without
    one, the same problem whose first sample hands the tree's nodes to the roadmap (each
    connected to its nearest nodes like any sample: the tree's edges among them)."""
    if escape is None:
        return problem, None
    if not escape.nodes:
        return dataclasses.replace(problem, seeds=list(escape.tree)), None
    e = escape.exit
    return dataclasses.replace(problem, goal=e.q, goal_node=Node(e.q, e.palm, "goal", ik_branch=e.ik_branch)), escape
