# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan bench scenes`: seeded planner runs on every scene (success, times, nodes,
edges, path length, the verifier), optionally OMPL RRTConnect beside them."""
from __future__ import annotations

import os
import sys
import time

import numpy as np
import yaml

from hand_arm_planning.cli.bench.common import (add_seeded_command, percentile, print_report, report_header,
                                                scene_files, show_progress)

# The planner stack (robot.system, method.planner: python-fcl, the URDF, the compiled kernels)
# and the optional packages are imported by the functions that use them: cli/main.py imports
# this module at every start (the command's parser).


def scene_figures(runs=20, max_time=10.0, scenes=None, overrides=None, ompl_runs=0, verify=True,
                  progress=True) -> dict:
    """Seeded runs of the planner on every scene: success, median/p95/max total time (a failed
    run counts with the time it took), nodes, edges created vs edges checked, path length and
    the independent verifier (verify_plan) on every success; OMPL RRTConnect (same checker,
    same time limit) when ompl_runs > 0."""
    from hand_arm_planning.method.planner import HandArmPlanner
    from hand_arm_planning.method.verify import verify_plan
    from hand_arm_planning.robot.system import load_system

    if runs < 1:
        raise ValueError(f"--runs must be at least 1, got {runs}")
    if not max_time > 0:
        raise ValueError(f"--max-time must be positive, got {max_time}")
    if ompl_runs < 0:
        raise ValueError(f"--ompl-runs must be >= 0, got {ompl_runs}")
    overrides = dict(overrides or {})
    files = scene_files(scenes)
    t_start = time.perf_counter()
    report = {**report_header(runs=runs, max_time=max_time, overrides=overrides), "scenes": {}}
    config = None
    for file in files:
        system = load_system(scene=file)
        if config is None:
            planner = HandArmPlanner(system)
            config = planner.config
            config.updated(**overrides)  # a bad override: ValueError naming it, before any run
            planner.plan(system.scene.configuration("start"), system.scene.configuration("goal"),
                         seed=0, max_time=min(max_time, 2.0), **overrides)  # warm-up: imports, caches
        planner = HandArmPlanner(system, config)
        start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
        rows = []
        for seed in range(runs):
            if progress:
                show_progress(seed, runs, f"{system.scene.name} seed {seed}")
            planner.clear_roadmap()  # each run a first query (the kept roadmap: bench reuse)
            r = planner.plan(start, goal, seed=seed, max_time=max_time, **overrides)
            s = r.stats
            problems = verify_plan(system, r, start, goal) if (verify and r.success) else []
            rows.append({"seed": seed, "success": bool(r.success), "failure_reason": r.failure_reason,
                         "total_time": float(s.get("total_time", 0.0)), "nodes": s.get("nodes", 0),
                         "edges_created": s.get("edges_created", s.get("local_plans", 0)),
                         "edges_checked": s.get("edges_checked", s.get("local_plans", 0)),
                         "path_length": s.get("path_length"), "joint_path_length": s.get("joint_path_length"),
                         "verified": (not problems) if r.success and verify else None,
                         "verify_problems": problems[:3],
                         # a pick (close: true): the close's and lift's planning times, the contacts
                         **{k: s.get(k) for k in ("close_time", "lift_time", "contact_count")}})
        if progress:
            show_progress(runs, runs, f"{system.scene.name} done")
            print(file=sys.stderr)
        report["scenes"][system.scene.name] = _scene_summary(rows)
        if ompl_runs:
            report["scenes"][system.scene.name]["ompl_rrtconnect"] = _ompl_summary(system, start, goal, ompl_runs,
                                                                                   max_time, progress)
    report["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    report["wall_time"] = round(time.perf_counter() - t_start, 1)
    return report


def _scene_summary(rows) -> dict:
    times = [r["total_time"] for r in rows]
    ok = [r for r in rows if r["success"]]

    def med(k):  # None when no success has the value (a reach has no close_time: no pick columns)
        values = [r[k] for r in ok if r[k] is not None]
        return float(np.median(values)) if values else None
    verified = [r["verified"] for r in ok if r["verified"] is not None]
    return {"runs": len(rows), "success": len(ok) / len(rows),
            "median_time": percentile(times, 50), "p95_time": percentile(times, 95), "max_time": max(times),
            "median_nodes": med("nodes"), "median_edges_created": med("edges_created"),
            "median_edges_checked": med("edges_checked"),
            "mean_edges_created": float(np.mean([r["edges_created"] for r in rows])),
            "mean_edges_checked": float(np.mean([r["edges_checked"] for r in rows])),
            "median_path_length": med("path_length"), "median_joint_path_length": med("joint_path_length"),
            "verified": f"{sum(verified)}/{len(verified)}" if verified else "-",
            "median_close_time": med("close_time"), "median_lift_time": med("lift_time"),
            "median_contacts": med("contact_count"),
            "median_reach_approach_time": float(np.median([r["total_time"] - r["close_time"] - r["lift_time"]
                                                           for r in ok])) if ok and ok[0]["close_time"] else None,
            "failures": sorted({r["failure_reason"] for r in rows if not r["success"]}),
            "verify_problems": [p for r in ok for p in (r["verify_problems"] or [])][:3],
            "per_run": [{k: r[k] for k in ("seed", "success", "total_time", "nodes", "edges_created",
                                           "edges_checked", "joint_path_length")} for r in rows]}


def _ompl_summary(system, start, goal, runs, max_time, progress) -> dict:
    from hand_arm_planning.cli import ompl_baselines

    if not ompl_baselines.ompl_available():
        return {"error": "ompl is not installed (pip install -e '.[ompl]')"}
    rows = []
    for seed in range(runs):
        if progress:
            show_progress(seed, runs, f"OMPL RRTConnect {system.scene.name} {seed}")
        r = ompl_baselines.run_ompl(system, start, goal, "RRTConnect", max_time, seed + 1)
        rows.append(r)
    if progress:
        show_progress(runs, runs, "OMPL done")
        print(file=sys.stderr)
    first = [r["solve_time"] for r in rows]
    ok = [r for r in rows if r["success"]]
    return {"runs": runs, "success": len(ok) / runs,
            "median_first_path_time": percentile([r["solve_time"] for r in ok], 50) if ok else None,
            "median_time": percentile([r["time"] for r in rows], 50), "max_first_path_time": max(first),
            "median_path_length": percentile([r["path_length"] for r in ok], 50) if ok else None}


def scenes_markdown(report) -> str:
    lines = [f"{report['runs']} seeds per scene, max_time {report['max_time']} s, overrides {report['overrides']}; "
             f"{report['machine']}; commit {report['commit']}; load average {report['load_average_start']} "
             "at the start, "
             f"{report['load_average_end']} at the end. Times over all runs (a failure counts with its time); "
             "nodes, edges and path length: medians over the successes; verified: verify_plan on every success.",
             "", "| scene | success | median [s] | p95 [s] | max [s] | nodes | edges created | edges checked | "
             "path length | verified | OMPL RRTConnect (success, median first path [s]) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]

    def fmt(v, d=2): return "-" if v is None else f"{v:.{d}f}"
    pick = any(s.get("median_close_time") is not None for s in report["scenes"].values())
    if pick:  # close: true: the pick's phases
        lines[2] += " reach + approach [s] | close [ms] | lift [ms] | contacts | failures |"
        lines[3] += "---|---|---|---|---|"
    for name, s in report["scenes"].items():
        o = s.get("ompl_rrtconnect")
        ompl = "-" if not o else (o.get("error") or f"{o['success'] * 100:.0f} % of {o['runs']}, "
                                  f"{fmt(o['median_first_path_time'])}")
        lines.append(f"| {name} | {s['success'] * 100:.0f} % | {fmt(s['median_time'])} | {fmt(s['p95_time'])} | "
                     f"{fmt(s['max_time'])} | {fmt(s['median_nodes'], 0)} | {fmt(s['median_edges_created'], 0)} | "
                     f"{fmt(s['median_edges_checked'], 0)} | {fmt(s['median_path_length'])} | {s['verified']} | "
                     f"{ompl} |" + (_pick_cells(s, fmt) if pick else ""))
    return "\n".join(lines)


def _pick_cells(s, fmt) -> str:
    """A scene's pick columns: reach + approach time, close and lift times, contacts, failures."""
    def ms(v): return None if v is None else 1000 * v
    return (f" {fmt(s.get('median_reach_approach_time'))} | {fmt(ms(s.get('median_close_time')), 0)} | "
            f"{fmt(ms(s.get('median_lift_time')), 0)} | {fmt(s.get('median_contacts'), 0)} | "
            f"{', '.join(s['failures']) or '-'} |")


def add_scenes_command(bsub) -> None:
    """The `bench scenes` subcommand."""
    p = add_seeded_command(bsub, "scenes", 20, "seeds per scene",
                           help="seeded planner runs on every scene of config/scenes/",
                           description=cmd_bench_scenes.__doc__)
    p.add_argument("--scenes", nargs="+", help="scene names (file stems in config/scenes/) or files (default: all)")
    p.add_argument("--planner", help="planner parameter 'planner' (prm or rrt_connect)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="any planner parameter, YAML value (e.g. --set lazy=false --set k_neighbors=15); repeatable")
    p.add_argument("--ompl-runs", type=int, default=0,
                   help="also OMPL RRTConnect, this many seeds per scene (default 0)")
    p.add_argument("--no-verify", action="store_true", help="skip verify_plan on the successes")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the markdown table")
    p.add_argument("--per-run", action="store_true", help="with --json: keep every run's row")
    p.set_defaults(func=cmd_bench_scenes)


def parse_set_options(items, planner=None) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = yaml.safe_load(v)
        except yaml.YAMLError as exc:
            raise ValueError(f"--set {item!r}: value is not valid YAML: {exc}") from None
    if planner is not None:
        out["planner"] = planner
    return out


def cmd_bench_scenes(args) -> int:
    """Seeded planner runs on every scene in config/scenes/ (or --scenes): success, median, p95 and
    max time, nodes, edges created vs checked, path length; the independent verifier on every
    success; optionally OMPL RRTConnect."""
    overrides = parse_set_options(args.set, args.planner)
    report = scene_figures(runs=args.runs, max_time=args.max_time, scenes=args.scenes, overrides=overrides,
                           ompl_runs=args.ompl_runs, verify=not args.no_verify)
    print_report(report, "scenes", "per_run", args.json, args.per_run, scenes_markdown)
    return 0
