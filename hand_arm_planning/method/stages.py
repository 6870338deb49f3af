# SPDX-License-Identifier: BSD-3-Clause
"""The pick as stages over one world snapshot (after MoveIt Task Constructor's stages).

A request is a task: a `SerialContainer` of stages in the order the robot moves through them,

    reach -> approach -> close -> lift -> carry -> place -> release -> retreat

(a plain reach is the first stage alone; an approach, a pick and a place add the others). Each
is a `Stage` with `plan(context) -> Segment` and `verify(system, result, check) -> problems`,
and each defines its safety margins once (method/pick.py, method/place.py) and uses the same
ones to plan and to verify. As in MTC there are two kinds:

- propagators plan from a state another stage fixed: the approach backwards from the grasp;
  the close, the lift, the put-down (`place`), the release and the retreat forwards;
- connectors join two fixed states with the paper's PRM (method/reach.py `solve`): the reach,
  from the start to the approach's pre-grasp (through a pocket's way out, method/pocket.py),
  and the carry, from the lift's end to the put-down's start.

The container plans every propagator first, in the order the task lists them (the close and
lift, then the approach, then the place), so a grasp that cannot close or a blocked approach
fails before any roadmap is built; then the connectors, in motion order. It stitches the
segments into one PlanResult once (path, waypoints, phases, the attached object, the world
after) and turns a stage's failure (PlanningFailure) into the result once. The approach's
corridor is densified with the reach's edges (its corners graded in the same pass), so the
reach's segment holds the phases `reach` and `approach`. `Alternatives` tries tasks in order
(grasp candidates), each with its share of the time left. A third kind, a generator
(`GenerateGrasps`), yields those candidates for an object named by the request: its grasps,
ranked (method/grasps.py), each close following the closing motion found for it.
"""
from __future__ import annotations

import dataclasses
import functools
import time
from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.method.approach import build_approach, reach_problem
from hand_arm_planning.method.grasps import generate_grasps
from hand_arm_planning.method.pick import (AFTER_GRASP, attach_to_close, build_lift, close_hand, close_margins,
                                           follow_closing, lift_margins, pick_target)
from hand_arm_planning.method.place import (PLACE_PHASES, build_place, carry_margins, check_place_request,
                                            placed_world, plan_carry, release_margins, retreat_margins)
from hand_arm_planning.method.pocket import escape_pocket, escape_problem
from hand_arm_planning.method.problem import PlanningFailure
from hand_arm_planning.method.reach import solve
from hand_arm_planning.method.result import PlanResult
from hand_arm_planning.robot.attached import attach_object, support_obstacles
from hand_arm_planning.robot.edges import EdgeCertifier


@dataclass
class Segment:
    """A stage's motion: `path` (P, dof) from the configuration the stage before it ends at
    (path[0]); one waypoint edge to its end, constrained or not (P = 1: a phase of length 0),
    or several, split at `corners`."""

    path: np.ndarray
    constrained: bool = False
    corners: tuple = ()  # indices into path where it turns: more waypoints (the trajectory rests there)


@dataclass
class TaskContext:
    """What the stages of one request share: the world snapshot, the configuration, the stop
    condition, the grasp's planning problem, the PMD loader, the goal's findings, and what each
    stage found so far (`solutions`, by stage name: the approach's Approach, the close's Pick...)."""

    system: object
    config: object
    stop: object
    problem: object
    load_pmd: object
    goal_info: dict
    approach_request: object = None
    closing: object = None  # the grasp's own closing motion (hand waypoints), or None: close_hand
    roadmaps: object = None  # the planner's method/roadmap_memory.RoadmapMemory (the reach's kept roadmap)
    solutions: dict = field(default_factory=dict)

    @property
    def pmd(self):
        return self.load_pmd(self.config.pmd_file)


class Stage:
    """One stage: `plan(ctx)` -> its Segment (None: no motion of its own; the reach: the plan's
    start, a PlanResult), what else it found in ctx.solutions[name]; PlanningFailure when it
    cannot. `annotate(result, span, ctx)`
    (its own fields of the stitched result; span: its (start, end) in the path, None without a
    motion) and `verify(system, result, check)` (problems of its phase; check: VerifyContext)."""

    name = ""
    connector = False  # planned once the propagators have fixed both its ends

    def plan(self, ctx: TaskContext):
        raise NotImplementedError

    def annotate(self, result: PlanResult, span, ctx: TaskContext) -> None:
        """Nothing to add beyond the path and the phase."""

    def verify(self, system, result: PlanResult, check) -> list[str]:
        return []


# ------------------------------------------------------------------------------ the stages
class Reach(Stage):
    """The paper's PRM from the start to the grasp (the approach's pre-grasp, then its corridor
    appended), through a pocket's way out; its result is the stitched plan's start."""

    name, connector = "reach", True

    def plan(self, ctx):
        problem, approach = ctx.problem, ctx.solutions.get("approach")
        if approach is not None:
            problem = reach_problem(problem, approach)
        escape, pocket = escape_pocket(problem)  # a goal in a pocket: the roadmap goes to the way out's exit
        found = {"pocket": pocket}
        original = problem
        problem, escape = escape_problem(problem, escape)

        def restart(p, e):
            """A restart slides out of the goal's pocket where the test said there is none."""
            if pocket and not pocket.get("in_pocket") and "forced" not in found["pocket"]:
                e, found["pocket"] = escape_pocket(original, force=True)
                return escape_problem(original, e)
            return p, e

        memory = ctx.roadmaps if ctx.config.reuse_roadmap else None
        result = ctx.solutions["reach"] = solve(problem, approach, escape, restart, memory)
        pocket = found["pocket"]
        result.goal_info = {**ctx.goal_info, "pocket": pocket} if pocket.get("in_pocket") else dict(ctx.goal_info)
        return result


class Approach(Stage):
    """Backwards from the grasp along the line of sight to the pre-grasp (method/approach.py);
    its corridor is densified with the reach."""

    name = "approach"

    def plan(self, ctx):
        approach = ctx.solutions["approach"] = build_approach(ctx.problem, ctx.approach_request, ctx.pmd)
        ctx.goal_info = {**ctx.goal_info, "approach": approach.info}
        return None  # stitched by the reach


class Close(Stage):
    """The fingers closed on the target until each touches it; the object attached (method/pick.py)."""

    name = "close"

    def plan(self, ctx):
        system, cfg = ctx.system, ctx.config
        target = pick_target(ctx.problem)
        t0 = time.perf_counter()
        corners = ()
        if ctx.closing is not None:
            points, contacts, fingers, corners = follow_closing(system, cfg, ctx.problem.goal, ctx.closing, target)
        else:
            points, contacts, fingers = close_hand(system, cfg, ctx.pmd, ctx.problem.goal, target)
        ctx.solutions["closed_at"] = t1 = time.perf_counter()  # the lift's time runs from here, as it did
        held = ctx.solutions["close"] = attach_to_close(system, cfg, target, points, contacts, fingers)
        held.info["close_time"] = t1 - t0
        return Segment(points, constrained=True, corners=tuple(corners))  # the palm does not move

    def annotate(self, result, span, ctx):
        held = ctx.solutions["close"]
        result.attached_object = held.attached.name
        result.contacts = held.contacts
        result.attachment = {"object": held.attached.name, "link": held.attached.link, "from_index": int(span[1]),
                             "palm_to_object": held.attached.palm_to_object.tolist(), "supports": held.supports}
        result.goal_info = {**result.goal_info, "pick": held.info}
        result.stats.update(close_points=len(held.close), contact_count=len(held.contacts),
                            close_time=held.info["close_time"])

    def verify(self, system, result, check):
        problems, close = [], check.phase("close")
        margins = close_margins(system, check.padding, check.name, close[0])
        cert = EdgeCertifier(system.checker, margins).certify_path(close)
        if not cert.ok:
            problems.append(f"close: {int(np.sum(~cert.point_ok))} points inside the margins and "
                            f"{int(np.sum(~cert.certified))} segments not certified ({margins.describe()})")
        problems += check.steps("close", system.checker, close)
        given = np.asarray((result.attachment or {}).get("palm_to_object", np.full((4, 4), np.nan)))
        if not np.allclose(given, check.attached.palm_to_object, atol=1e-9):
            problems.append("pick: the attachment is not the grasp-time palm-to-object transform")
        return problems


class Lift(Stage):
    """The palm straight along lift_direction, its orientation held, the object attached."""

    name = "lift"

    def plan(self, ctx):
        held, cfg = ctx.solutions["close"], ctx.config
        held.lift = build_lift(held.attached, cfg, held.close[-1], held.supports) if cfg.lift_distance > 0 else None
        held.info["lift_time"] = time.perf_counter() - ctx.solutions["closed_at"]  # the attachment included
        return None if held.lift is None else Segment(held.lift)

    def annotate(self, result, span, ctx):
        result.stats["lift_points"] = 0 if span is None else span[1] - span[0] + 1
        result.stats["lift_time"] = ctx.solutions["close"].info["lift_time"]

    def verify(self, system, result, check):
        problems, lift, close_end = [], check.phase("lift"), check.phase("close")[-1]
        hold = np.abs(lift[:, system.hand_index] - close_end[system.hand_index]).max()
        if hold > 1e-12:
            problems.append(f"lift: the fingers move ({hold:.3g} rad) while the object is held")
        supports = support_obstacles(check.attached, close_end, check.padding, check.lift_direction)
        lm = lift_margins(check.attached, check.padding, supports)
        lc = EdgeCertifier(check.attached.system.checker, lm).certify_path(lift)
        if not lc.ok:
            problems.append(f"lift: {int(np.sum(~lc.point_ok))} points inside the margins and "
                            f"{int(np.sum(~lc.certified))} segments not certified with {check.name!r} attached "
                            f"({lm.describe()}; supports {supports})")
        return problems + check.steps("lift", check.attached.system.checker, lift,
                                      "a primitive (the object's included)")


class PutDown(Stage):
    """At the place pose: the put-down (a lift in reverse), release and retreat are built and
    checked before any roadmap (method/place.py); this stage holds them, and plans the put-down."""

    name = "place"

    def plan(self, ctx):
        system, cfg, problem = ctx.system, ctx.config, ctx.problem
        approach = ctx.solutions.get("approach")
        pre = (approach.pregrasp.q if approach is not None else problem.goal)[system.kinematics.hand_index]
        distance = ctx.approach_request.distance if ctx.approach_request.distance > 0 else cfg.lift_distance
        place = build_place(system, cfg, ctx.solutions["close"], problem.goal, pre, distance)
        ctx.solutions["place"] = place
        return Segment(place.lower)

    def annotate(self, result, span, ctx):
        place = ctx.solutions["place"]
        result.moved_obstacles = [place.placed]
        result.attachment = {**result.attachment, "until_index": int(span[1]),
                             "place_pose": place.placed.pose.tolist(), "place_supports": place.info["supports"]}
        result.goal_info = {**result.goal_info, "place": place.info}

    def verify(self, system, result, check):
        lower = check.phase("place")
        supports = support_obstacles(check.attached, lower[-1], check.padding, check.lift_direction)
        problems = check.certified("place", check.attached.system.checker, lower,
                                   lift_margins(check.attached, check.padding, supports), attached=True)
        put = check.attached.poses(lower[-1])[0]
        given = np.asarray((result.attachment or {}).get("place_pose", np.full((4, 4), np.nan)))
        if not np.allclose(given, put, atol=1e-9):
            problems.append("place: the reported place pose is not where the palm put the object")
        return problems


class Carry(Stage):
    """The PRM from the lift's end to the put-down's start, the object attached, the fingers held."""

    name, connector = "carry", True

    def plan(self, ctx):
        carry = plan_carry(ctx.system, ctx.config, ctx.solutions["close"], ctx.solutions["place"], ctx.stop, solve)
        ctx.solutions["carry"] = carry
        return Segment(carry.path)

    def annotate(self, result, span, ctx):
        carry = ctx.solutions["carry"]
        result.stats.update(carry_time=carry.stats["carry_time"], carry_nodes=carry.stats.get("nodes"),
                            carry_points=len(carry.path))

    def verify(self, system, result, check):
        carry, lower = check.phase("carry"), check.phase("place")
        held = np.concatenate([carry, lower])[:, system.kinematics.hand_index]
        problems = []
        if np.abs(held - held[0]).max() > 1e-9:
            problems.append(f"carry: the fingers move ({np.abs(held - held[0]).max():.3g} rad) while the object "
                            "is held")
        return problems + check.certified("carry", check.attached.system.checker, carry,
                                          carry_margins(check.attached, check.padding), attached=True)


class InPlacedWorld(Stage):
    """The release (the fingers open back to the pre-grasp hand) and the retreat (the palm
    straight back along the place's line of sight), in the world with the object standing at
    the place pose; built with the put-down (method/place.py)."""

    def __init__(self, name, margins, text):
        self.name, self._margins, self._text = name, margins, text

    def plan(self, ctx):
        return Segment(getattr(ctx.solutions["place"], self.name))

    def verify(self, system, result, check):
        points, world = check.phase(self.name), check.placed_world()
        return check.certified(self.name, world.checker, points, self._margins(check, world, points[0]),
                               text=self._text)


Release = functools.partial(
    InPlacedWorld, "release", lambda check, world, q: release_margins(world, check.padding, check.name, q),
    "not certified with the hand kept off the placed object")
Retreat = functools.partial(
    InPlacedWorld, "retreat",
    lambda check, world, q: retreat_margins(world, check.padding, check.target_padding, check.name, q),
    "not certified to keep the margins from the placed object and the rest")


AFTER_GRASP_STAGES = {s.name: s for s in (Close(), Lift(), Carry(), PutDown(), Release(), Retreat())}
assert tuple(AFTER_GRASP_STAGES) == ("close", "lift", "carry", "place", "release", "retreat") == AFTER_GRASP


def task_for(config, approach_request) -> "SerialContainer":
    """The stages of one request, in motion order, and the order their propagators are planned."""
    motion = [Reach()]
    if approach_request.distance > 0:
        motion.append(Approach())
    if config.close:
        motion += [AFTER_GRASP_STAGES["close"], AFTER_GRASP_STAGES["lift"]]
    if config.place_pose is not None:
        motion += [AFTER_GRASP_STAGES[n] for n in PLACE_PHASES]
    first = ("close", "lift", "approach", "place", "release", "retreat")  # the grasp before the approach
    return SerialContainer(motion, sorted((s for s in motion if not s.connector), key=lambda s: first.index(s.name)))


# ------------------------------------------------------------------------------ the containers
class SerialContainer:
    """Stages in motion order; plans the propagators (in `order`) and then the connectors, and
    stitches what they planned into one PlanResult."""

    def __init__(self, stages, order=None):
        self.stages = list(stages)
        self.order = list(order) if order is not None else [s for s in self.stages if not s.connector]

    def plan(self, ctx: TaskContext) -> PlanResult:
        """The stitched result; the reach's failed search is returned as it is (failure_reason
        timeout or cancelled); PlanningFailure from any other stage (the carry's failed search
        among them) propagates."""
        check_place_request(ctx.config)  # a place without a pick or a lift, refused before anything is built
        segments = {}
        for stage in self.order:
            segments[stage.name] = stage.plan(ctx)
        result = None
        for stage in (s for s in self.stages if s.connector):
            segments[stage.name] = stage.plan(ctx)
            if result is None:  # the reach: the plan's start
                result = segments[stage.name]
                if not result.success:
                    return result
        return self._stitch(result, segments, ctx)

    def _stitch(self, result, segments, ctx) -> PlanResult:
        """The stages after the reach appended in motion order: path, waypoints, phases, each
        stage's own fields."""
        path, waypoints = [result.path], [result.waypoints]
        index, constrained, phases = list(result.waypoint_index), list(result.edge_constrained), list(result.phases)
        end, spans = len(result.path) - 1, {}
        for stage in self.stages[1:]:
            seg = segments[stage.name]
            if not isinstance(seg, Segment):  # no motion of its own (the approach: in the reach's)
                spans[stage.name] = None
                continue  # a one-point segment (a close that starts in contact) is a phase of length 0
            start, end = end, end + len(seg.path) - 1
            path.append(seg.path[1:])
            for c in sorted(int(c) for c in seg.corners if 0 < int(c) < len(seg.path) - 1):
                waypoints.append(seg.path[c:c + 1])
                index.append(start + c)
                constrained.append(seg.constrained)
            waypoints.append(seg.path[-1:])
            index.append(end)
            constrained.append(seg.constrained)
            phases.append({"name": stage.name, "start": int(start), "end": int(end)})
            spans[stage.name] = (start, end)
        result.path, result.waypoints = np.concatenate(path), np.concatenate(waypoints)
        result.waypoint_index, result.edge_constrained, result.phases = index, constrained, phases
        for stage in self.stages[1:]:
            stage.annotate(result, spans[stage.name], ctx)
        return result


class GenerateGrasps:
    """A generator stage (MoveIt Task Constructor's kind): an obstacle's grasps (method/grasps.py),
    ranked, each a grasp goal for the alternatives container of the pick's tasks."""

    name = "generate_grasps"

    def __init__(self, object_name: str):
        self.object_name = object_name

    def plan(self, system, cfg, start, pmd):
        """The GraspSet of the object (its accepted candidates ranked; at least one), or
        PlanningFailure: invalid_request (an unknown object, one wider than the hand's span),
        goal_unreachable (no grasp pose around it has an arm solution), grasp_failed (none
        passes the filters: the counts per reason)."""
        name = self.object_name
        try:
            grasps = generate_grasps(system, name, pmd, padding=cfg.padding, contact_tolerance=cfg.contact_tolerance,
                                     friction=cfg.grasp_friction, start=start)
        except ValueError as exc:
            raise PlanningFailure("invalid_request", str(exc)) from None
        counts = grasps.rejected_counts()
        if not grasps.candidates:
            if set(counts) == {"unreachable"}:
                raise PlanningFailure("goal_unreachable", f"{name} is out of reach: none of the "
                                      f"{counts['unreachable']} grasp poses around it has an arm solution")
            example = grasps.info.get("collision_preshape_example")
            raise PlanningFailure("grasp_failed", f"no grasp of {name} passes the filters: " + ", ".join(
                f"{n} {reason}" for reason, n in sorted(counts.items(), key=lambda kv: -kv[1]))
                + (f"; what blocks a collision_preshape one: {example}" if example else ""))
        return grasps


def plan_alternatives(candidates, stop, plan_one, on_failure=None):
    """`Alternatives`: the first success of plan_one(candidate, stop) over the candidates in
    order, the k-th of n with an equal share of the time left (remaining / (n - k), so time a
    fast failure leaves goes to the next). plan_one returns a PlanResult or raises
    PlanningFailure; on_failure(result) -> True records a failed result as skipped, not failed
    (e.g. known at once); returns (result or None, [(candidate, status, reason, message,
    result or None)] of the candidates before it)."""
    failures = []
    for k, candidate in enumerate(candidates):
        part = stop.child(stop.remaining() / (len(candidates) - k))
        try:
            r = plan_one(candidate, part)
        except PlanningFailure as f:  # this candidate's request is refused (e.g. inside the margin)
            failures.append((candidate, "skipped", f.reason, str(f), None))
            continue
        if r.success:
            return r, failures
        failures.append((candidate, "skipped" if on_failure and on_failure(r) else "failed", r.failure_reason,
                         r.message, r))
        if stop.cancel is not None and stop.cancel.is_set():
            break
    return None, failures


# ------------------------------------------------------------------------------ verification
@dataclass
class VerifyContext:
    """What the stages' verifiers share, rebuilt from the scene and the result's config only."""

    system: object
    result: PlanResult
    resolution: float
    name: str
    attached: object = None

    def __post_init__(self):
        cfg = self.result.config or {}
        self.padding = cfg.get("padding", 0.0)
        self.target_padding = cfg.get("target_padding", 0.0)
        d = np.asarray(cfg.get("lift_direction", (0.0, 0.0, 1.0)), float)
        self.lift_direction = d / np.linalg.norm(d)
        self._phases = {p["name"]: p for p in self.result.phases}
        self._world = None

    def phase(self, name) -> np.ndarray:
        p = self._phases[name]
        return np.asarray(self.result.path)[p["start"]:p["end"] + 1]

    def steps(self, name, checker, points, what="a primitive") -> list[str]:
        """A problem when a primitive moves more than `resolution` between two points."""
        steps = checker.displacement_bound(points)
        if len(steps) and steps.max() > self.resolution * (1 + 1e-9):
            return [f"{name}: {what} moves {steps.max() * 1000:.2f} mm between checks"]
        return []

    def certified(self, name, checker, points, margins, attached=False, text=None) -> list[str]:
        """Problems of phase `name`'s points: not certified to keep `margins` (`text`, else the
        counts), a primitive moving more than `resolution` between two of them."""
        cert = EdgeCertifier(checker, margins).certify_path(points)
        counts = (f"{int(np.sum(~cert.point_ok))} points inside the margins and {int(np.sum(~cert.certified))} "
                  "segments not certified" + (f" with {self.name!r} attached" if attached else ""))
        problems = [] if cert.ok else [f"{name}: {text or counts}"]
        return problems + self.steps(name, checker, points)

    def placed_world(self):
        """The world with the object where the put-down left it."""
        if self._world is None:
            self._world = placed_world(self.system, self.name, self.attached.poses(self.phase("place")[-1])[0])
        return self._world


def verify_after_grasp(system, result, resolution: float = 0.005) -> list[str]:
    """Problems of a pick result's stages after the grasp (verify_plan calls it): each stage's
    verifier on its phase, with its own margins, the object attached at the close's end as the
    scene and the result's config say."""
    _, g = pre_grasp_part(result)
    if g is None:
        return []
    name = result.attached_object
    if name is None or name not in system.checker.obstacle_names:
        return [f"pick: the attached object {name!r} is not an obstacle of the scene"]
    problems = []
    inside = system.model.within_limits(np.asarray(result.path)[g:])
    if not np.all(inside):
        problems.append(f"pick: {int(np.sum(~inside))} configurations of the close and lift outside the joint limits")
    check = VerifyContext(system, result, resolution, name)
    check.attached = attach_object(system, name, check.phase("close")[-1])
    present = {p["name"] for p in result.phases}
    placed = [n for n in PLACE_PHASES if n in present]
    if placed and len(placed) < len(PLACE_PHASES):
        problems.append(f"place: the phases {list(PLACE_PHASES)} are not all there (only {placed})")
    for stage in AFTER_GRASP_STAGES.values():
        if stage.name in present and (stage.name not in PLACE_PHASES or len(placed) == len(PLACE_PHASES)):
            problems += stage.verify(system, result, check)
    return problems


def pre_grasp_part(result):
    """(the result cut at the grasp: reach and approach only, the close's start index) of a pick
    result; (result, None) for any other."""
    close = next((p for p in result.phases if p["name"] == "close"), None)
    if close is None:
        return result, None
    g = int(close["start"])
    keep = [k for k, i in enumerate(result.waypoint_index) if i <= g]
    cut = dataclasses.replace(result, path=np.asarray(result.path)[:g + 1],
                              waypoints=np.asarray(result.waypoints)[keep],
                              waypoint_index=[result.waypoint_index[k] for k in keep],
                              edge_constrained=list(result.edge_constrained)[:len(keep) - 1],
                              phases=[p for p in result.phases if p["name"] not in AFTER_GRASP])
    return cut, g
