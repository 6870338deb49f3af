# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan bench grasps`: grasps generated for objects of this module's own making on the
two-can table (a standing and a lying can, a box, a ball, a bottle among cans, a mesh): per
object the generation time, cold (the first call in the process for that shape: the hand's
closing on it included) and warm (the same object again: the hand-object results kept, the
world filters and the ranking run anew), the grasps accepted, the best one's quality and
opposition, and seeded picks of the object (approach 6 cm, close, lift 10 cm) through its
ranked grasps, each verified."""
from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hand_arm_planning.cli.bench.common import add_seeded_command, print_report, report_header

TABLE_TOP = 0.5  # m: the two-can scene's table
SPOT = (-0.47, 1.10)  # where the scene's goal can stands
OBJECTS = ("standing_can", "lying_can", "box", "ball", "bottle_among_cans", "mesh")


def object_worlds(system, folder) -> dict:
    """{name: (system, obstacle name)}: the two-can scene with its goal can replaced by each
    object (the scene's stack of two cans stays beside it; the bottle has two more cans around
    it); the mesh (an icosphere, STL) is written to `folder`."""
    import trimesh

    from hand_arm_planning.robot.scene import parse_obstacle

    others = [o for o in system.scene.obstacles if o.name != "goal_can"]
    x, y = SPOT

    def on_table(name, height, rpy=(0.0, 0.0, 0.0), dx=0.0, dy=0.0, **shape):
        entry = {"name": name, "xyz": [x + dx, y + dy, TABLE_TOP + height / 2 + 1e-4], "rpy": list(rpy), **shape}
        return parse_obstacle(entry, f"bench grasps: {name}")
    mesh = Path(folder) / "ball.stl"
    trimesh.creation.icosphere(subdivisions=2, radius=0.035).export(mesh)
    can = {"type": "cylinder", "radius": 0.0317, "length": 0.1206}
    worlds = {
        "standing_can": [on_table("goal_can", 0.1206, **can)],
        # Lying, nearer the robot: at the goal can's spot a lying can is at the edge of the
        # TX90's reach (the forearm meets the table from the side, the wrist barely reaches over it).
        "lying_can": [on_table("goal_can", 0.0634, rpy=(np.pi / 2, 0.0, 0.3), dx=0.07, dy=-0.15, **can)],
        "box": [on_table("goal_box", 0.11, rpy=(0.0, 0.0, 0.4), type="box", size=[0.05, 0.06, 0.11])],
        "ball": [on_table("goal_ball", 0.07, type="sphere", radius=0.035)],
        "bottle_among_cans": [on_table("bottle", 0.22, type="cylinder", radius=0.025, length=0.22),
                              on_table("can_left", 0.1206, dx=-0.11, dy=0.02, **can),
                              on_table("can_behind", 0.1206, dx=0.02, dy=0.12, **can)],
        "mesh": [on_table("goal_mesh", 0.07, type="mesh", file=str(mesh), scale=1.0)],
    }
    return {name: (system.with_obstacles(others + objs), objs[0].name) for name, objs in worlds.items()}


def grasp_figures(runs: int = 10, max_time: float = 10.0, objects=OBJECTS, repeats: int = 5) -> dict:
    """Per object: the generation time cold (its first call) and warm (median of `repeats`
    more), grasps accepted, the best's quality and opposition, the rejections by reason, and
    `runs` seeded picks (success: planned, the object attached and the plan verified; median
    time)."""
    from hand_arm_planning.hand.pmd import load_pmd_for, resolve_pmd_path
    from hand_arm_planning.method import grasps as grasp_module
    from hand_arm_planning.method.goals import ObjectGoal
    from hand_arm_planning.method.planner import HandArmPlanner, PlannerConfig
    from hand_arm_planning.method.verify import verify_plan
    from hand_arm_planning.robot.system import load_system

    if runs < 0 or repeats < 1:
        raise ValueError(f"--runs must be >= 0 and --repeats >= 1, got {runs} and {repeats}")
    unknown = sorted(set(objects) - set(OBJECTS))
    if unknown:
        raise ValueError(f"--objects: unknown {unknown}; the objects are {list(OBJECTS)}")
    base = load_system()
    cfg = PlannerConfig.from_yaml().for_robot(base.robot)
    pmd = load_pmd_for(resolve_pmd_path(cfg.pmd_file), base.hand_joint_names)
    start = base.scene.configuration("start")
    out = {**report_header(runs=runs, max_time=max_time, repeats=repeats), "objects": {}}
    with tempfile.TemporaryDirectory() as folder:
        worlds = object_worlds(base, folder)
        # A first generation warms the process (compiled kernels loaded, caches filled) so that
        # "cold" is what a new object's shape costs in a running planner.
        grasp_module.generate_grasps(*worlds[objects[0]], pmd, padding=cfg.padding, start=start)
        for name in objects:
            system, target = worlds[name]

            def generate():
                t0 = time.perf_counter()
                g = grasp_module.generate_grasps(system, target, pmd, padding=cfg.padding,
                                                 contact_tolerance=cfg.contact_tolerance,
                                                 friction=cfg.grasp_friction, start=start)
                return g, time.perf_counter() - t0

            grasp_module.forget_hand_results()  # cold: as the first pick of this shape in a process
            grasps, cold = generate()
            warm = [generate()[1] for _ in range(repeats)]
            planner, picks = HandArmPlanner(system, cfg), []
            for seed in range(runs):
                t0 = time.perf_counter()
                planner.clear_roadmap()  # each run a first query (the kept roadmap: bench reuse)
                r = planner.plan(start, ObjectGoal(target), approach_distance=0.06, close=True, lift_distance=0.1,
                                 seed=seed, max_time=max_time)
                seconds = time.perf_counter() - t0
                ok = r.success and r.attached_object == target
                problems = verify_plan(system, r, start, r.path[r.phases[2]["start"]]) if ok else []
                picks.append((ok and not problems, seconds, r.failure_reason if not ok else
                              ("verify: " + problems[0] if problems else None)))
                print(f"\r{name}: pick {seed + 1}/{runs}", end="", file=sys.stderr, flush=True)
            print(file=sys.stderr)
            best = grasps.candidates[0] if grasps.candidates else None
            ok = [t for s, t, _ in picks if s]
            out["objects"][name] = {
                "generation_cold_s": cold, "generation_warm_s": statistics.median(warm),
                "generated": int(grasps.info.get("generated", 0)), "accepted": len(grasps.candidates),
                "best_quality": None if best is None else best.quality,
                "best_opposition": None if best is None else best.opposition,
                "force_closure": sum(c.quality > 0 for c in grasps.candidates),
                "rejected": grasps.rejected_counts(), "pick_success": len(ok) / runs if runs else None,
                "pick_median_s": statistics.median(t for _, t, _ in picks) if picks else None,
                "pick_failures": sorted({str(reason) for s, _, reason in picks if not s})}
    return out


def grasps_markdown(report) -> str:
    lines = [f"{report['runs']} seeded picks per object (approach 6 cm, close, lift 10 cm, each verified), "
             f"max_time {report['max_time']} s; generation warm: median of {report['repeats']}; "
             f"{report['machine']}, commit {report['commit']}, load {report['load_average_start'][0]}", "",
             "| object | generation cold / warm [ms] | grasps accepted (of generated) | force closure | "
             "best quality | best opposition | picks | pick median [s] | failures |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, r in report["objects"].items():
        q = "-" if r["best_quality"] is None else f"{r['best_quality']:.3g}"
        o = "-" if r["best_opposition"] is None else f"{r['best_opposition']:.2f}"
        share = "-" if r["pick_success"] is None else f"{100 * r['pick_success']:.0f} %"
        median = "-" if r["pick_median_s"] is None else f"{r['pick_median_s']:.2f}"
        lines.append(f"| {name} | {1000 * r['generation_cold_s']:.0f} / {1000 * r['generation_warm_s']:.0f} | "
                     f"{r['accepted']} ({r['generated']}) | {r['force_closure']} | {q} | {o} | {share} | {median} | "
                     f"{', '.join(r['pick_failures']) or '-'} |")
    return "\n".join(lines)


def cmd_bench_grasps(args) -> int:
    """Grasps generated for objects of its own making on the two-can table: per object the
    generation time (cold: the first call for its shape; warm: again, the hand-object results
    kept), the grasps accepted, how many are force closure, the best one's quality and
    opposition, and seeded picks through them (success, verified, and median time)."""
    report = grasp_figures(args.runs, args.max_time, args.objects or OBJECTS, args.repeats)
    print_report(report, "objects", "rows", args.json, True, grasps_markdown)
    return 0


def add_grasps_command(bsub) -> None:
    p = add_seeded_command(bsub, "grasps", 10, "seeded picks per object", "grasps of objects of its own making: "
                           "generation time, quality, picks", cmd_bench_grasps.__doc__)
    p.add_argument("--objects", nargs="+", metavar="NAME", help=f"of {', '.join(OBJECTS)} (default: all)")
    p.add_argument("--repeats", type=int, default=5, help="generations timed per object (default 5)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the markdown table")
    p.set_defaults(func=cmd_bench_grasps)
