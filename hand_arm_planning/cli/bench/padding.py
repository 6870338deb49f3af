# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan bench padding` (issue 10): the cost of safety, success and time of the paper's
method on every scene with and without padding, every success verified."""
from __future__ import annotations

import json
import os
import platform

import numpy as np

from hand_arm_planning.cli.bench.common import add_seeded_command, scene_files

# The planner stack (robot.system, method.planner: python-fcl, the URDF, the compiled kernels)
# and the optional packages are imported by the functions that use them: cli/main.py imports
# this module at every start (the command's parser).


def padding_runs(runs: int = 50, max_time: float = 10.0, scenes=None, paddings=(0.0, 0.005),
                 log=None) -> dict:
    """Seeded runs of the paper's method on every scene with each padding (issue 10).

    Every success is checked by the independent verifier (verify_plan_report): every segment
    certified, every configuration outside the margins, and the minimum clearance to every
    non-target obstacle at the points >= padding ("safe"). log: a file to append one JSON
    line per run to (partial results survive an interrupted benchmark)."""
    from hand_arm_planning.method.planner import HandArmPlanner
    from hand_arm_planning.method.verify import verify_plan_report
    from hand_arm_planning.robot.system import load_system

    if runs < 1:
        raise ValueError(f"--runs must be at least 1, got {runs}")
    out = {"runs": runs, "max_time": max_time, "paddings": list(paddings), "scenes": {},
           "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
           "load_average_start": list(os.getloadavg())}
    problems = []
    for path in scene_files(scenes):
        system = load_system(scene=path)
        problems.append((system, HandArmPlanner(system), system.scene.configuration("start"),
                         system.scene.configuration("goal")))
    rows = {(s.scene.name, pad): [] for s, *_ in problems for pad in paddings}
    # Seeds outermost: an interrupted benchmark (see `log`) has the first seeds of every scene.
    for seed in range(runs):
        for system, planner, start, goal in problems:
            for pad in paddings:
                planner.clear_roadmap()  # each run a first query (the kept roadmap: bench reuse)
                r = planner.plan(start, goal, seed=seed, max_time=max_time, padding=pad)
                row = {"scene": system.scene.name, "padding": pad, "seed": seed, "success": r.success,
                       "failure_reason": r.failure_reason, "total_time": r.stats.get("total_time"),
                       "nodes": r.stats.get("nodes"), "path_points": None if r.path is None else len(r.path)}
                if r.success:
                    rep = verify_plan_report(system, r, start, goal)
                    row.update(verified=not rep.problems, problems=rep.problems[:3],
                               certified=rep.certified_segments == rep.segments, segments=rep.segments,
                               min_clearance=rep.min_clearance, min_clearance_link=rep.min_clearance_link,
                               min_clearance_obstacle=rep.min_clearance_obstacle,
                               target_object=rep.target_object, target_clearance=rep.target_clearance,
                               safe=not rep.problems and rep.min_clearance >= pad - 1e-9)
                rows[(system.scene.name, pad)].append(row)
                if log:
                    with open(log, "a") as f:
                        f.write(json.dumps(row) + "\n")
    for (scene, pad), rs in rows.items():
        out["scenes"].setdefault(scene, {})[str(pad)] = _padding_summary(rs)
    out["load_average_end"] = list(os.getloadavg())
    return out


def _padding_summary(rows) -> dict:
    ok = [r for r in rows if r["success"]]
    times = np.array([r["total_time"] for r in ok]) if ok else np.zeros(0)
    clear = [r["min_clearance"] for r in ok]
    return {"runs": len(rows), "successes": len(ok), "success_rate": len(ok) / len(rows),
            "median_time": float(np.median(times)) if len(times) else None,
            "p95_time": float(np.percentile(times, 95)) if len(times) else None,
            "safe": sum(bool(r.get("safe")) for r in ok), "verified": sum(bool(r.get("verified")) for r in ok),
            "min_clearance": min(clear) if clear else None,
            "median_path_points": float(np.median([r["path_points"] for r in ok])) if ok else None}


def padding_table(figures: dict) -> str:
    """Markdown: one row per scene and padding."""
    lines = ["| scene | padding | success | median time | p95 time | safe / verified | min clearance | points |",
             "|---|---|---|---|---|---|---|---|"]

    def fmt(v, f): return "-" if v is None else f.format(v)
    for scene, per in figures["scenes"].items():
        for pad, s in per.items():
            lines.append(f"| {scene} | {float(pad) * 1000:g} mm | {s['successes']}/{s['runs']} | "
                         f"{fmt(s['median_time'], '{:.2f} s')} | {fmt(s['p95_time'], '{:.2f} s')} | "
                         f"{s['safe']} / {s['verified']} | "
                         f"{fmt(s['min_clearance'] and s['min_clearance'] * 1000, '{:.2f} mm')} | "
                         f"{fmt(s['median_path_points'], '{:.0f}')} |")
    return "\n".join(lines)


def cmd_bench_padding(args) -> int:
    """N seeded runs of the paper's method on every scene of config/scenes/ (or --scenes) with each
    padding; every success verified (segments certified, minimum clearance to non-target obstacles
    >= padding)."""
    figures = padding_runs(args.runs, args.max_time, args.scenes, args.paddings, args.log)
    print(json.dumps(figures, indent=1) if args.json else padding_table(figures))
    return 0


def add_padding_command(bsub) -> None:
    """`hand-arm-plan bench padding`."""
    p = add_seeded_command(bsub, "padding", 50, "seeds per scene and padding",
                           help="the cost of safety: success and time with and without padding",
                           description=cmd_bench_padding.__doc__)
    p.add_argument("--scenes", nargs="+", help="scene names of config/scenes/ or YAML files (default: all)")
    p.add_argument("--paddings", nargs="+", type=float, default=[0.0, 0.005], help="paddings in m (default 0 0.005)")
    p.add_argument("--log", help="append one JSON line per run to this file")
    p.add_argument("--json", action="store_true", help="print JSON instead of a markdown table")
    p.set_defaults(func=cmd_bench_padding)
