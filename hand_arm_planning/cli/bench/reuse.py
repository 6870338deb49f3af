# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan bench reuse`: the reach's kept roadmap (method/roadmap_memory.py) in one
long-lived process on the two-can task, seeded runs of each:

- first: a first query, the roadmap built (reuse_roadmap false: as a new planner);
- another start: the same goal from a start moved ~0.05 rad a joint, the roadmap of a first
  query kept;
- from file: another start's query by a new planner (a restarted node) that loads the roadmap
  file of the first query (method/roadmap_file.py), the load timed with the plan;
- another grasp: a new palm pose for the same can (the goal's palm 2-3 cm back along its line of
  sight and rolled +-5 degrees about it, the hand opened half way, the arm by IK; P_W set as the target point, so both
  queries share the line-of-sight constraint: a new P_W is another manifold, whose nodes the
  kept ones are not); another grasp built: the same new grasp as a first query (the roadmap
  built, none kept), for what reuse gains on it;
- goal again: the first goal again after the new grasp, in the same world (a cell going back
  to a grasp it planned before: that goal was carried over as an end of the kept roadmap);
- can moved: that goal once more after can_low moved 2 cm in a random direction in the
  table's plane (a replan of the goal just planned to; the kept roadmap checked again in the
  new world); a direction that puts the can inside the goal's margins is drawn again.

Every plan is verified (`verify_plan`); the figures are the plan calls' wall times."""
from __future__ import annotations

import dataclasses
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hand_arm_planning.cli.bench.common import add_seeded_command, percentile, print_report, report_header

CASES = ("first", "another_start", "from_file", "another_grasp", "another_grasp_built", "goal_again", "can_moved")


def _on_the_same_line(palm, sight, back, roll) -> np.ndarray:
    """The palm pose (4x4) moved `back` m along its line of sight (away from P_W) and rolled by
    `roll` rad about it: its line of sight still passes through the same P_W."""
    from hand_arm_planning.robot.transforms import axis_angle_matrix

    axis, origin = sight[:3, 0], sight[:3, 3]
    R = axis_angle_matrix(axis, roll)
    out = np.array(palm, float)
    out[:3, :3] = R @ out[:3, :3]
    out[:3, 3] = origin + R @ (out[:3, 3] - origin) - back * axis
    return out


def reuse_figures(runs: int = 20, max_time: float = 10.0) -> dict:
    """Per case: success, verified, median, p95 and max wall time of `runs` seeded plans."""
    from hand_arm_planning.method.approach import open_end
    from hand_arm_planning.method.goals import GraspGoal
    from hand_arm_planning.method.planner import HandArmPlanner
    from hand_arm_planning.method.verify import verify_plan
    from hand_arm_planning.robot.system import load_system

    if runs < 1:
        raise ValueError(f"--runs must be at least 1, got {runs}")
    system = load_system()
    scene = system.scene
    start, goal = scene.configuration("start"), scene.configuration("goal")
    kin, model = system.kinematics, system.model
    rng = np.random.default_rng(7)
    planner = HandArmPlanner(system)
    planner.plan(start, goal, seed=0, max_time=min(max_time, 2.0))  # warm-up: imports, caches
    target = planner.plan(start, goal, seed=0, reuse_roadmap=False).target_point
    # The new grasp's hand: the preshape opened half way to the PMD box's open end (a wrapped
    # hand moved back would drag its fingertips through the can).
    pmd = planner._pmd(planner.config.pmd_file)
    e, _ = pmd.project(goal[kin.hand_index])
    opened = np.clip(goal[kin.hand_index] + pmd.directions @ (0.5 * (open_end(pmd) - e)),
                     model.lower[kin.hand_index], model.upper[kin.hand_index])
    open_hand = {n: float(v) for n, v in zip(kin.hand_joint_names, opened)}
    rows = {c: [] for c in CASES}
    folder = Path(tempfile.mkdtemp(prefix="bench_reuse_"))

    def run(case, world, q0, g, by=None, before=None, **kw):
        by = by or planner
        t0 = time.perf_counter()
        if before is not None:
            before(by)
        r = by.plan(q0, g, max_time=max_time, **kw)
        seconds = time.perf_counter() - t0
        q_goal = g if not isinstance(g, GraspGoal) else (r.path[-1] if r.success else None)
        problems = verify_plan(world, r, q0, q_goal) if r.success else []
        ok = r.success and not problems
        rows[case].append({"success": bool(r.success), "verified": bool(ok), "seconds": seconds,
                           "roadmap": r.stats.get("roadmap"), "nodes": r.stats.get("nodes"),
                           "failure_reason": r.failure_reason, "message": None if r.success else r.message[:200],
                           "verify_problems": problems[:3]})

    for seed in range(runs):
        print(f"\rbench reuse: run {seed + 1}/{runs}", end="", file=sys.stderr, flush=True)
        planner.scene.set_obstacles(list(scene.obstacles))
        planner.clear_roadmap()
        run("first", planner.system, start, goal, seed=seed, reuse_roadmap=False, target_point=target.tolist())
        planner.plan(start, goal, seed=seed, target_point=target.tolist())  # the roadmap of a first query, kept
        q = start.copy()
        q[kin.arm_index] += rng.normal(0.0, 0.05, len(kin.arm_index))
        q = np.clip(q, model.lower, model.upper)
        run("another_start", planner.system, q, goal, seed=seed, target_point=target.tolist())
        # A new planner (a restarted node) from the roadmap file of that first query: load + plan.
        planner.roadmaps.save(folder / "roadmap.npz")
        fresh = HandArmPlanner(system)

        def load(p):
            p.roadmaps.load(folder / "roadmap.npz", p.system)

        run("from_file", fresh.system, q, goal, by=fresh, before=load, seed=seed, target_point=target.tolist())
        pose = _on_the_same_line(kin.palm_pose(goal), kin.sight_pose(goal), rng.uniform(0.02, 0.03),
                                 np.radians(rng.uniform(-5.0, 5.0)))
        run("another_grasp", planner.system, start, GraspGoal(pose, open_hand), seed=seed,
            target_point=target.tolist())
        # The same new grasp as a first query (nothing kept, nothing kept after): what reuse gains on it.
        run("another_grasp_built", planner.system, start, GraspGoal(pose, open_hand), seed=seed,
            reuse_roadmap=False, target_point=target.tolist())
        # Back to the first goal (its certified edges carried over as an end by the new grasp's query).
        run("goal_again", planner.system, start, goal, seed=seed, target_point=target.tolist())
        for _ in range(20):  # a direction that leaves the goal outside the margins
            obstacles = list(scene.obstacles)
            i = next(k for k, o in enumerate(obstacles) if o.name == "can_low")
            moved = obstacles[i].pose.copy()
            turn = rng.uniform(0.0, 2 * np.pi)
            moved[:2, 3] += 0.02 * np.array([np.cos(turn), np.sin(turn)])
            obstacles[i] = dataclasses.replace(obstacles[i], pose=moved)
            world = system.with_obstacles(obstacles)
            rest = [n for n in world.checker.obstacle_names if n != "can_low"]
            if world.checker.geometry_clearance(goal[None], padding=world.checker.padding_matrix(0.0, rest))[0].min() \
                    > 0.006:  # the moved can keeps more than the padding from the goal
                break
        planner.scene.set_obstacles(obstacles)
        run("can_moved", planner.system, start, goal, seed=seed, target_point=target.tolist())
    print(file=sys.stderr)
    shutil.rmtree(folder, ignore_errors=True)
    out = {**report_header(runs=runs, max_time=max_time), "cases": {}}
    for case, rs in rows.items():
        times = [r["seconds"] for r in rs]
        out["cases"][case] = {
            "success": sum(r["success"] for r in rs) / len(rs), "verified": sum(r["verified"] for r in rs),
            "median_s": statistics.median(times), "p95_s": percentile(times, 95), "max_s": max(times),
            "reused": sum(r["roadmap"] == "reused" for r in rs), "rows": rs}
    return out


def reuse_markdown(report) -> str:
    lines = [f"{report['runs']} seeded runs of each case in one process (two_cans), max_time {report['max_time']} s; "
             f"{report['machine']}, commit {report['commit']}, load {report['load_average_start'][0]}", "",
             "| case | success | verified | roadmap reused | median [ms] | p95 [ms] | max [ms] |",
             "|---|---|---|---|---|---|---|"]
    for case, r in report["cases"].items():
        lines.append(f"| {case} | {100 * r['success']:.0f} % | {r['verified']}/{report['runs']} | {r['reused']} | "
                     f"{1000 * r['median_s']:.0f} | {1000 * r['p95_s']:.0f} | {1000 * r['max_s']:.0f} |")
    return "\n".join(lines)


def cmd_bench_reuse(args) -> int:
    """The reach's kept roadmap on the two-can task, in one process: a first query (built), the
    same goal from another start (also by a new planner from the roadmap file), a new grasp
    pose for the same can (the same P_W; also as a first query, for comparison), the first
    goal again, and again after a can moved 2 cm; per case success, verified, how often the
    roadmap was reused, median, p95 and max time."""
    report = reuse_figures(args.runs, args.max_time)
    print_report(report, "cases", "rows", args.json, args.per_run, reuse_markdown)
    return 0


def add_reuse_command(bsub) -> None:
    p = add_seeded_command(bsub, "reuse", 20, "runs of each case", "the kept roadmap: second queries, a replan "
                           "after a can moved, against a first query", cmd_bench_reuse.__doc__)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the markdown table")
    p.add_argument("--per-run", action="store_true", help="with --json: keep each run's row")
    p.set_defaults(func=cmd_bench_reuse)
