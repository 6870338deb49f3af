# SPDX-License-Identifier: BSD-3-Clause
"""The hand-arm planner: the paper's PRM with its samplers and local planner plugged in.

    planner = HandArmPlanner.from_files(scene="two_cans.yaml")
    result = planner.plan(start, goal, max_time=5.0, seed=1)

`goal` is a 19-vector, a {joint: value} dict, an `ObjectGoal` (an obstacle to pick by name: its
grasps generated, method/grasps.py), a `GraspGoal` (palm pose + preshape,
method/goals.py) or a list of GraspGoal candidates. Any of them may have an approach
(method/approach.py: `approach_distance` > 0): the plan then reaches the pre-grasp and moves
the palm straight in; `PlanResult.phases` says where each part of `path` is. `plan` never raises for a bad request:
it returns a PlanResult with success=False and a failure reason from FAILURE_REASONS, with a
message that names the offending field.

The world is the planner's `scene` (robot/planning_scene.py), apart from it: its writers change
it between plans (the node's `~/obstacles` markers, through `scene.update_obstacles`); each plan
works on the snapshot it took at its start and never writes the scene. A pick-and-place result
carries the object where it was put (`PlanResult.moved_obstacles`): `planner.scene.apply(result)`
makes that the next plan's world, once the plan is executed.
"""
from __future__ import annotations

import time

import numpy as np

from hand_arm_planning.hand.pmd import SamplingError, load_pmd_for, resolve_pmd_path
from hand_arm_planning.hand.posture_pool import EAGER_FILL_ENTRIES
from hand_arm_planning.method.approach import approach_request
from hand_arm_planning.method.constraint import warm_up as constraint_warm_up
from hand_arm_planning.method.goals import GraspGoal, ObjectGoal, resolve_grasp_goal
from hand_arm_planning.method.parameters import PlannerConfig  # noqa: F401 (re-exported)
from hand_arm_planning.method.problem import (Node, PlanningFailure, PlanningProblem,  # noqa: F401
                                              check_configuration, finger_sampler, goal_margin_problem,
                                              make_problem)
from hand_arm_planning.method.reach import solve  # noqa: F401 (re-exported)
from hand_arm_planning.method.roadmap_memory import RoadmapMemory
from hand_arm_planning.method.result import FAILURE_REASONS, PlanResult  # noqa: F401 (re-exported)
from hand_arm_planning.method.stages import GenerateGrasps, TaskContext, plan_alternatives, task_for
from hand_arm_planning.planning.adjacency import warm_up as graph_warm_up
from hand_arm_planning.planning.stop import StopCondition
from hand_arm_planning.robot.planning_scene import PlanningScene
from hand_arm_planning.robot.system import HandArmSystem, load_system


class HandArmPlanner:
    def __init__(self, system: HandArmSystem | PlanningScene, config: PlannerConfig | None = None):
        # The live world, apart from the planner: a plan takes one snapshot of it at its start.
        self.scene = system if isinstance(system, PlanningScene) else PlanningScene(system)
        self._config = None
        self._pmd_cache = {}
        self.config = config or PlannerConfig.from_yaml()  # (fills the finger posture pool)
        self.roadmaps = RoadmapMemory()  # the reach's roadmap, kept between plans (reuse_roadmap)
        constraint_warm_up()  # the constraint map's compiled kernel: loaded here, not in the first plan
        graph_warm_up()  # and the roadmap's (planning/adjacency.py)

    @property
    def system(self) -> HandArmSystem:
        """The current world (`scene.snapshot()`; it changes only through the scene's writers)."""
        return self.scene.snapshot()

    @property
    def config(self) -> PlannerConfig:
        """The planner parameters (what the robot file leaves to the robot filled in: the PMD file)."""
        return self._config

    @config.setter
    def config(self, value: PlannerConfig) -> None:
        self._config = value.for_robot(self.scene.snapshot().robot)
        self.fill_finger_pool()

    def fill_finger_pool(self, max_entries: int = EAGER_FILL_ENTRIES) -> int:
        """Fill the process's finger posture pool (`finger_pool`, hand/posture_pool.py) of the
        configuration's finger sampler now, so that no plan pays for a chunk's fill: about 0.1 s
        for the default 16384 entries on the SAH, once a process (planners of the same robot
        and sampler share the pool), done when the planner is made and its configuration set.
        A pool of more than `max_entries` is left to fill as plans read it. Returns the chunks
        filled (0: finger_pool 0 or above max_entries, or full already). A PMD file that does
        not load is left to the plans to report (invalid_request)."""
        cfg = self._config
        if not cfg.finger_pool or cfg.finger_pool > max_entries:
            return 0
        try:
            pmd = self._pmd(cfg.pmd_file) if cfg.use_pmd else None
        except (ValueError, OSError):
            return 0
        return finger_sampler(self.scene.snapshot(), pmd, cfg.finger_pool).fill_pool()

    @classmethod
    def from_files(cls, urdf=None, scene=None, config=None, collision_config=None, robot=None) -> "HandArmPlanner":
        """The planner of files: a robot file (None: config/robots/tx90_sah.yaml), a scene, a
        planner config; `urdf` and `collision_config` replace the robot file's."""
        return cls(load_system(urdf, scene, collision_config, robot=robot), PlannerConfig.from_yaml(config))

    def clear_roadmap(self) -> None:
        """Forget the kept roadmap: the next plan builds afresh."""
        self.roadmaps.clear()

    @property
    def palm_to_sight(self) -> np.ndarray:
        return self.system.kinematics.palm_to_sight

    # ---------------------------------------------------------------- helpers
    def _pmd(self, path: str):
        full = resolve_pmd_path(path)
        if full not in self._pmd_cache:
            self._pmd_cache[full] = load_pmd_for(full, self.system.hand_joint_names)
        return self._pmd_cache[full]

    # ---------------------------------------------------------------- planning
    def plan(self, start, goal, cancel=None, **overrides) -> PlanResult:
        """Plan from start to goal; see PlanResult and the module docstring.

        cancel: an optional threading.Event; once set, planning stops (samplers, roadmap and
        smoothing ask the same stop condition) and returns failure_reason 'cancelled'."""
        t0 = time.perf_counter()
        system = self.system  # this plan's world, whatever happens to self.system meanwhile
        names = list(system.model.joint_names)
        try:
            cfg = self.config.updated(**overrides).for_robot(system.robot)
        except ValueError as exc:
            return PlanResult(False, names, "invalid_request", str(exc))
        stop = StopCondition(cfg.max_time, cancel, start=t0)

        try:
            if isinstance(goal, ObjectGoal):
                return self._timed(self._plan_object(system, cfg, start, goal, stop), stop)
            if isinstance(goal, (list, tuple)) and any(isinstance(g, GraspGoal) for g in goal):
                return self._timed(self._plan_candidates(system, cfg, start, list(goal), stop), stop)
            goal_info = {}
            try:
                approach = approach_request(cfg, system.kinematics, goal if isinstance(goal, GraspGoal) else None)
            except ValueError as exc:
                raise PlanningFailure("invalid_request", str(exc)) from None
            closing = None
            if isinstance(goal, GraspGoal):
                qs = check_configuration(system, start, "start", "start_invalid")
                closing = goal.closing
                goal, goal_info = self._resolve(system, cfg, goal, qs, "goal")
            return self._timed(self._plan_to(system, cfg, start, goal, stop, goal_info, approach, closing), stop)
        except SamplingError as exc:  # e.g. a user's PMD box that holds no posture within limits
            return self._failed(cfg, names, "sampling_failed", str(exc), stop)
        except PlanningFailure as f:
            return self._failed(cfg, names, f.reason, str(f), stop, goal_info=f.goal_info)

    @staticmethod
    def _timed(result: PlanResult, stop) -> PlanResult:
        """total_time: the whole call, the result's statistics and clearance included."""
        result.stats["total_time"] = stop.elapsed()
        return result

    def _failed(self, cfg, names, reason, message, stop, **extra) -> PlanResult:
        return PlanResult(False, names, reason, message, constrained=cfg.constrained, use_pmd=cfg.use_pmd,
                          stats={"total_time": stop.elapsed()}, config=cfg.as_dict(), **extra)

    @staticmethod
    def _resolve(system, cfg, grasp: GraspGoal, qs, where):
        try:
            res = resolve_grasp_goal(system, grasp, qs, where, goal_margin_problem(system, cfg))
        except ValueError as exc:
            raise PlanningFailure("invalid_request", str(exc)) from None
        if res.q is None:
            raise PlanningFailure(res.reason, res.message, res.info)
        return res.q, res.info

    def _plan_to(self, system, cfg, start, goal, stop, goal_info, approach, closing=None) -> PlanResult:
        """One goal configuration: its task (method/stages.py: the reach, and the approach,
        pick and place stages the request asks for) planned over this plan's world; a stage's
        failure is the failed result. closing: the grasp's own closing motion (or None)."""
        problem = make_problem(system, cfg, start, goal, stop, self._pmd)
        goal_info = goal_info or {"type": "configuration", "branch": system.kinematics.branch_of(problem.goal)}
        ctx = TaskContext(system, cfg, stop, problem, self._pmd, goal_info, approach, closing=closing,
                          roadmaps=self.roadmaps)
        try:
            return task_for(cfg, approach).plan(ctx)
        except PlanningFailure as f:
            return self._failed(cfg, list(system.model.joint_names), f.reason, str(f), stop,
                                goal_info={**ctx.goal_info, **f.goal_info})

    def _plan_object(self, system, cfg, start, goal: ObjectGoal, stop) -> PlanResult:
        """An object goal: its grasps generated and ranked (stages.GenerateGrasps, the generator
        stage), the best `grasp_count` planned as grasp candidates in that order."""
        qs = check_configuration(system, start, "start", "start_invalid")
        grasps = GenerateGrasps(goal.name).plan(system, cfg, qs, self._pmd(cfg.pmd_file))
        counts = grasps.rejected_counts()
        best = grasps.candidates[:cfg.grasp_count]
        cfg = cfg.updated(target_object=goal.name)  # the object picked is the one named, whatever is near
        result = self._plan_candidates(system, cfg, qs, grasps.goals()[:cfg.grasp_count], stop, by_distance=False)
        used = next((c["index"] for c in result.candidates if c["status"] == "used"), None)
        result.grasp = {"object": goal.name, "generated": int(grasps.info.get("generated", 0)),
                        "accepted": len(grasps.candidates), "rejected": counts,
                        "tried": used + 1 if used is not None else sum(c["status"] != "not_tried"
                                                                       for c in result.candidates),
                        "candidates": [{"palm_pose": c.palm_pose.tolist(), "quality": float(c.quality),
                                        "opposition": float(c.opposition)} for c in best]}
        if used is not None:
            c = best[used]
            result.grasp.update(rank=int(used), palm_pose=c.palm_pose.tolist(), preshape=c.preshape.tolist(),
                                quality=float(c.quality), opposition=float(c.opposition), contacts=[
                                    {k: (np.asarray(v).tolist() if k in ("point", "normal") else v)
                                     for k, v in contact.items()} for contact in c.contacts])
        return result

    def _plan_candidates(self, system, cfg, start, goals, stop, by_distance: bool = True) -> PlanResult:
        """Grasp candidates (an alternatives container of tasks, method/stages.py): each
        resolved by IK (unreachable or colliding ones skipped with their reason), the rest
        tried nearest-first (the IK solution's joint distance to the start's arm; in the given
        order, e.g. an object's grasps by quality, without `by_distance`), each with an equal
        share of the time left; an approach blocked is known at once and skipped."""
        names = list(system.model.joint_names)
        bad = [i for i, g in enumerate(goals) if not isinstance(g, GraspGoal)]
        if bad:
            raise PlanningFailure("invalid_request", f"goal[{bad[0]}]: a list of grasp candidates holds only "
                                  f"GraspGoal objects, got {type(goals[bad[0]]).__name__}")
        qs = check_configuration(system, start, "start", "start_invalid")
        resolved, cands, approaches = [], [], []
        margin_problem = goal_margin_problem(system, cfg)
        for i, g in enumerate(goals):
            try:
                approaches.append(approach_request(cfg, system.kinematics, g, f"goal[{i}]"))
                res = resolve_grasp_goal(system, g, qs, f"goal[{i}]", margin_problem)
            except ValueError as exc:
                raise PlanningFailure("invalid_request", str(exc)) from None
            resolved.append(res)
            cands.append({"index": i, "status": "not_tried" if res.q is not None else "skipped",
                          "reason": res.reason, "message": res.message, "distance": res.distance,
                          "goal_info": res.info})
        order = [i for i, r in enumerate(resolved) if r.q is not None]
        if by_distance:
            order.sort(key=lambda i: resolved[i].distance)
        r, failures = plan_alternatives(
            order, stop, lambda i, part: self._plan_to(system, cfg, qs, resolved[i].q, part, resolved[i].info,
                                                       approaches[i], goals[i].closing),
            on_failure=lambda r: r.failure_reason == "approach_blocked")
        for i, status, reason, message, failed in failures:
            cands[i].update(status=status, reason=reason, message=message)
            if status == "skipped" and failed is not None:
                cands[i]["goal_info"] = failed.goal_info
        if r is not None:
            i = order[len(failures)]
            cands[i].update(status="used", reason=None, message="ok")
            r.candidates = cands
            r.stats["total_time"] = stop.elapsed()
            r.message = f"planned to candidate {i}" + "".join(
                f"; goal[{c['index']}] {c['status']}: {c['reason']}" for c in cands if c["status"] != "not_tried"
                and c["index"] != i)
            return r
        tried = [c for c in cands if c["status"] == "failed"]
        if not tried:  # every candidate skipped: their one reason, else goal_unreachable
            reasons = {c["reason"] for c in cands}
            reason = reasons.pop() if len(reasons) == 1 else "goal_unreachable"
        elif any(c["reason"] == "cancelled" for c in tried) or (stop() and stop.reason == "cancelled"):
            reason = "cancelled"  # also a cancel that came as the last candidate's share of time ran out
        else:
            reason = "timeout" if any(c["reason"] == "timeout" for c in tried) else tried[-1]["reason"]
        message = f"none of the {len(goals)} grasp candidates could be planned: " + "; ".join(
            f"goal[{c['index']}] {c['status']}: {c['reason']}: {c['message']}" for c in cands)
        return self._failed(cfg, names, reason, message, stop, candidates=cands)
