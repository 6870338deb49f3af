# SPDX-License-Identifier: BSD-3-Clause
"""Benchmark figures of the kernels (FK, IK, collision, clearance, the compiled kernels' start-up).
Printed by `hand-arm-plan bench kernels`."""
from __future__ import annotations

import csv
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from hand_arm_planning.resources import data_path

# cli/main.py imports this module at every start (its subcommands' parsers), so the planner stack
# (robot.system, method.planner: python-fcl, the URDF, the compiled kernels), matplotlib and ompl
# are imported by the functions that use them.


def _median_time(fn, repeats, warm_up=3):
    """Median wall time of fn over `repeats` calls, after `warm_up` untimed calls (the first
    calls of a fresh process pay page faults of new buffers and cache misses)."""
    for _ in range(warm_up):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


_START_SCRIPT = """
import time
t0 = time.perf_counter()
from hand_arm_planning.robot.kernels.warmup import warm_up
t1 = time.perf_counter()
warm_up()
print(t1 - t0, time.perf_counter() - t1)
"""


def start_costs(cold: bool = True) -> dict:
    """Seconds a new process pays for the compiled kernels: importing numba and the kernels
    module, then compiling them (cold: an empty NUMBA_CACHE_DIR; skipped with cold=False) or
    loading them from the on-disk cache (warm: the cache a previous run left)."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        runs = ([("cold", {"NUMBA_CACHE_DIR": tmp})] if cold else []) + [("warm", {})]
        for label, env in runs:
            if label == "warm":  # make sure the regular cache exists, then time a fresh process
                subprocess.run([sys.executable, "-c", _START_SCRIPT], check=True, capture_output=True)
            res = subprocess.run([sys.executable, "-c", _START_SCRIPT], check=True, capture_output=True,
                                 text=True, env={**os.environ, **env})
            imp, compile_s = map(float, res.stdout.split())
            out[f"{label}_start_s"] = round(imp + compile_s, 3)
    return out


def kernel_figures(seed: int = 0, repeats: int = 7, cold_start: bool = True) -> dict:
    from hand_arm_planning.robot.system import load_system

    starts = start_costs(cold=cold_start)
    system = load_system()
    m, checker = system.model, system.checker
    rng = np.random.default_rng(seed)

    q_fk = rng.uniform(m.lower, m.upper, (1000, m.dof))
    t_fk = _median_time(lambda: m.fk(q_fk, system.scene.robot_base), repeats)
    # The same by the process's CPU time: less sensitive to other processes on a loaded machine.
    cpu = []
    for _ in range(repeats):
        t = time.process_time()
        m.fk(q_fk, system.scene.robot_base)
        cpu.append(time.process_time() - t)
    t_fk_cpu = float(np.median(cpu))

    # IK: poses of random in-limit arm configurations, all branches solved per pose.
    q_arm = rng.uniform(m.lower, m.upper, (2000, m.dof))
    palms = system.palm_pose(q_arm)
    per_pose = []
    for _ in range(repeats):
        t = time.perf_counter()
        for p in palms:
            system.arm_solutions(p)
        per_pose.append((time.perf_counter() - t) / len(palms))
    ik_us = float(np.median(per_pose)) * 1e6

    # Collision: random configurations that are valid in the scene, checked in batches of 100.
    valid = []
    while sum(len(v) for v in valid) < 1000:
        q = rng.uniform(m.lower, m.upper, (4000, m.dof))
        valid.append(q[checker.valid(q)])
    q_valid = np.concatenate(valid)[:1000]
    batches = q_valid.reshape(10, 100, m.dof)
    per_cfg = []
    for _ in range(repeats):
        for b in batches:
            t = time.perf_counter()
            checker.in_collision(b)
            per_cfg.append((time.perf_counter() - t) / len(b))
    single = []
    for q in q_valid[:200]:
        t = time.perf_counter()
        checker.is_valid(q)
        single.append(time.perf_counter() - t)
    # Clearance: minimum distance to the environment with the pair's names, same batches.
    clear = []
    for _ in range(repeats):
        for b in batches:
            t = time.perf_counter()
            checker.clearance(b)
            clear.append((time.perf_counter() - t) / len(b))
    clear_single = []
    for q in q_valid[:200]:
        t = time.perf_counter()
        checker.clearance(q)
        clear_single.append(time.perf_counter() - t)
    from hand_arm_planning.robot.system import bench_world_rebuild

    rebuild = bench_world_rebuild(system, n=100, repeats=repeats, seed=seed)
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    return {
        "fk_configs_per_s": round(1000 / t_fk),
        "fk_configs_per_cpu_s": round(1000 / t_fk_cpu) if t_fk_cpu > 0 else None,
        "ik_us_per_pose": round(ik_us, 1),
        "collision_us_per_config": round(float(np.median(per_cfg)) * 1e6, 1),
        "collision_us_single_call": round(float(np.median(single)) * 1e6, 1),
        "clearance_us_per_config": round(float(np.median(clear)) * 1e6, 1),
        "clearance_us_single_call": round(float(np.median(clear_single)) * 1e6, 1),
        "collision_batch_size": 100,
        "world_rebuild_ms_100_obstacles": round(rebuild["median_ms"], 2),
        **{f"kernels_{k}": v for k, v in starts.items()},
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "load_average_1min": round(load, 2),
    }


VARIANTS = {"constrained": {}, "unconstrained": {"constrained": False}, "no_pmd": {"use_pmd": False}}


def planner_figures(runs=30, max_time=10.0, scene=None, variants=("constrained", "unconstrained")) -> str:
    """A markdown table of seeded planner runs per variant on the scene's start/goal."""
    from hand_arm_planning.method.planner import HandArmPlanner
    from hand_arm_planning.robot.system import load_system

    if runs < 1:
        raise ValueError(f"--runs must be at least 1, got {runs}")
    system = load_system(scene=scene)
    planner = HandArmPlanner(system)
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    lines = [f"{runs} seeds per variant, max_time {max_time} s, scene {system.scene.name}; "
             f"{platform.machine()}, {os.cpu_count()} cores; mean +- std and median over all runs "
             "(a failed run counts with the time it took, about max_time)",
             "", "| variant | success | nodes | sampling time [s] | total time [s] | median total [s] |",
             "|---|---|---|---|---|---|"]
    for name in variants:
        rows = []
        for seed in range(runs):
            r = planner.plan(start, goal, seed=seed, max_time=max_time, **VARIANTS[name])
            print(f"\r{name}: run {seed + 1}/{runs}", end="", file=sys.stderr, flush=True)
            rows.append((r.success, r.stats.get("nodes", 0), r.stats.get("sampling_time", 0.0),
                         r.stats.get("total_time", 0.0)))
        print(file=sys.stderr)
        ok = np.array([x[0] for x in rows])
        nodes, samp, tot = (np.array([x[i] for x in rows], float) for i in (1, 2, 3))
        def f(a): return f"{a.mean():.2f} +- {a.std():.2f}"
        lines.append(f"| {name} | {ok.mean() * 100:.0f} % | {nodes.mean():.0f} +- {nodes.std():.0f} | {f(samp)} | "
                     f"{f(tot)} | {np.median(tot):.2f} |")
    return "\n".join(lines)


# The paper's Table II (C++, PC at 3 GHz, maxtime 300 s): success, nodes, sampling, total.
PAPER_TABLE2 = {
    "with": ("100 %", "90 ± 71", "8.9 ± 6.7", "85 ± 68"),
    "without": ("62 %", "37 ± 9", "169 ± 85", "198 ± 80"),
}
# The paper's Algorithms 3-4 as published: every neighbour checked (eager), no IK-branch
# filtering; the planner's defaults (lazy PRM, one IK branch) are the last row.
PAPER_PRM = {"lazy": False, "same_branch_neighbors": False, "goal_branch_only": False}
TABLE2_VARIANTS = {
    "with": ("PMDs + palm constraint (the paper's method)", dict(PAPER_PRM)),
    "without": ("PMDs, no palm constraint", dict(PAPER_PRM, constrained=False)),
    "no_pmd": ("palm constraint, no PMDs", dict(PAPER_PRM, use_pmd=False)),
    "lazy": ("PMDs + palm constraint, lazy PRM (the planner's defaults)", {}),
}
OMPL_PLANNERS = ("RRTConnect", "PRM", "ProjectedRRTConnect")
CSV_FIELDS = ["variant", "seed", "success", "failure_reason", "nodes", "sampling_time", "first_path_time",
              "total_time", "path_length", "max_pointing_error"]


def _progress(done, total, label, width=30):
    filled = int(width * done / total)
    print(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {label:<28}", end="",
          file=sys.stderr, flush=True)


def _mean_std(values, digits=2):
    a = np.asarray(values, float)
    if len(a) == 0:
        return "-"
    return f"{a.mean():.{digits}f} ± {a.std():.{digits}f}"


def table2(out_dir, runs=10, max_time=10.0, scene=None, use_ompl=True, progress=True) -> dict:
    """Run the Table II comparison; write runs.csv, table2.md and table2.png into out_dir."""
    from hand_arm_planning.method.planner import HandArmPlanner
    from hand_arm_planning.robot.system import load_system

    _check_table2_args(runs, max_time)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    system = load_system(scene=scene)
    planner = HandArmPlanner(system)
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    ompl_planners = _table2_ompl_planners(use_ompl)
    bar = _ProgressBar(runs * (len(TABLE2_VARIANTS) + len(ompl_planners)), progress)
    rows = _table2_our_rows(planner, start, goal, runs, max_time, bar)
    rows += _table2_ompl_rows(system, start, goal, ompl_planners, runs, max_time, bar)
    bar.finish()
    _write_runs_csv(out / "runs.csv", rows)
    summary = summarize(rows)
    (out / "table2.md").write_text(table2_markdown(summary, runs, max_time, system.scene.name))
    table2_plot(summary, out / "table2.png")
    return summary


class _ProgressBar:
    """_progress over a known number of runs (silent if not enabled): `step(label)` before each run."""

    def __init__(self, total, enabled=True):
        self.total, self.enabled, self.done = total, enabled, 0

    def step(self, label):
        if self.enabled:
            _progress(self.done, self.total, label)
        self.done += 1

    def finish(self):
        if self.enabled:
            _progress(self.total, self.total, "done")
            print(file=sys.stderr)


def _check_table2_args(runs, max_time):
    if runs < 1:
        raise ValueError(f"--runs must be at least 1, got {runs}")
    if not max_time > 0:
        raise ValueError(f"--max-time must be positive, got {max_time}")


def _table2_ompl_planners(use_ompl) -> list:
    """The OMPL planners of the table: all of them if use_ompl and ompl is installed, else none."""
    if use_ompl:
        from hand_arm_planning.cli import ompl_baselines

        if ompl_baselines.ompl_available():
            return list(OMPL_PLANNERS)
    return []


def _table2_our_rows(planner, start, goal, runs, max_time, bar) -> list:
    """runs.csv rows of our planner's variants (TABLE2_VARIANTS), seeds 0 .. runs - 1."""
    rows = []
    for variant, (_, overrides) in TABLE2_VARIANTS.items():
        for seed in range(runs):
            bar.step(f"{variant} seed {seed}")
            r = planner.plan(start, goal, seed=seed, max_time=max_time, **overrides)
            s = r.stats
            rows.append({"variant": variant, "seed": seed, "success": int(r.success),
                         "failure_reason": r.failure_reason or "", "nodes": s.get("nodes", 0),
                         "sampling_time": s.get("sampling_time", 0.0),
                         "first_path_time": s.get("first_path_time", ""), "total_time": s.get("total_time", 0.0),
                         "path_length": s.get("joint_path_length", ""),
                         "max_pointing_error": s.get("max_pointing_error", "")})
    return rows


def _table2_ompl_rows(system, start, goal, names, runs, max_time, bar) -> list:
    """runs.csv rows of the OMPL planners `names`, OMPL seeds 1 .. runs (OMPL ignores seed 0)."""
    rows = []
    for name in names:
        from hand_arm_planning.cli.ompl_baselines import run_ompl

        for seed in range(runs):
            bar.step(f"OMPL {name} seed {seed}")
            r = run_ompl(system, start, goal, name, max_time, seed + 1)  # OMPL ignores seed 0
            rows.append({"variant": f"ompl_{name}", "seed": seed, "success": int(r["success"]),
                         "failure_reason": "" if r["success"] else r.get("message", "failed"),
                         "nodes": "", "sampling_time": "", "first_path_time": r.get("solve_time", ""),
                         "total_time": r["time"],
                         "path_length": r.get("path_length", ""),
                         "max_pointing_error": r.get("max_pointing_error", "")})
    return rows


def _write_runs_csv(path, rows):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        w.writeheader()
        w.writerows(rows)


def summarize(rows) -> dict:
    """Per variant: success rate, and mean/std/median of the numeric columns over successes."""
    by = {}
    for r in rows:
        by.setdefault(r["variant"], []).append(r)
    out = {}
    for variant, rs in by.items():
        ok = [r for r in rs if int(r["success"])]
        def col(k): return [float(r[k]) for r in ok if r[k] not in ("", None)]
        out[variant] = {"runs": len(rs), "success": len(ok) / len(rs), "nodes": col("nodes"),
                        "sampling_time": col("sampling_time"), "first_path_time": col("first_path_time"),
                        "total_time": col("total_time"),
                        "all_total_time": [float(r["total_time"]) for r in rs],
                        "path_length": col("path_length"), "max_pointing_error": col("max_pointing_error")}
    return out


def table2_markdown(summary, runs, max_time, scene_name) -> str:
    lines = [f"# Table II on {scene_name}: {runs} seeded runs per planner, max_time {max_time} s",
             "", f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}. "
             "Nodes, times, path length and pointing error: mean ± std (median) over the successful runs. "
             "First path: before smoothing (ours) or simplification (OMPL, which then simplifies until the "
             "time limit). Path length: joint-space Euclidean length of the returned path; pointing error: the largest "
             "along the path after the start's edge (not held without the constraint). OMPL rows: OMPL "
             "takes a seed only once per process, so only the first OMPL run of a table is reproducible.",
             "", "| planner | success | # nodes | sampling time [s] | total time [s] | median total [s] | "
             "median first path [s] | path length [rad] | max pointing error [rad] |",
             "|---|---|---|---|---|---|---|---|---|"]
    labels = {k: v[0] for k, v in TABLE2_VARIANTS.items()}
    for variant, s in summary.items():
        label = labels.get(variant, variant.replace("ompl_", "OMPL "))
        med = f"{np.median(s['total_time']):.2f}" if s["total_time"] else "-"
        err = f"{max(s['max_pointing_error']):.1e}" if s["max_pointing_error"] else "-"
        first = f"{np.median(s['first_path_time']):.2f}" if s["first_path_time"] else "-"
        lines.append(f"| {label} | {s['success'] * 100:.0f} % | {_mean_std(s['nodes'], 0)} | "
                     f"{_mean_std(s['sampling_time'])} | {_mean_std(s['total_time'])} | {med} | {first} | "
                     f"{_mean_std(s['path_length'])} | {err} |")
        if variant in PAPER_TABLE2:
            p = PAPER_TABLE2[variant]
            lines.append(f"| *paper: {variant} constraints (C++, 3 GHz)* | {p[0]} | {p[1]} | {p[2]} | {p[3]} | | | | |")
    return "\n".join(lines) + "\n"


def table2_plot(summary, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summary)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    data = [summary[n]["total_time"] or [np.nan] for n in names]
    a1.boxplot(data, showfliers=True)
    a1.set_xticks(range(1, len(names) + 1), names, rotation=30, ha="right", fontsize=8)
    a1.set_ylabel("total time of successful runs [s]")
    a1.set_yscale("log")
    a2.bar(range(len(names)), [summary[n]["success"] * 100 for n in names], color="#4080c0")
    a2.set_xticks(range(len(names)), names, rotation=30, ha="right", fontsize=8)
    a2.set_ylabel("success [%]")
    a2.set_ylim(0, 105)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


# ----------------------------------------------------------------------------- bench scenes
def scene_files(names=None) -> list:
    """The scene files of config/scenes/ (installed share directory), sorted; names: a subset
    by file stem or paths to other scene files."""
    folder = data_path("config/scenes")
    available = {p.stem: p for p in sorted(Path(folder).glob("*.yaml"))}
    if not names:
        return list(available.values())
    out = []
    for n in names:
        if n in available:
            out.append(available[n])
        elif Path(n).is_file():
            out.append(Path(n))
        else:
            raise ValueError(f"--scenes: no scene {n!r} in {folder} (there: {sorted(available)}) and no such file")
    return out


def _percentile(values, q):
    return float(np.percentile(np.asarray(values, float), q)) if len(values) else None


def _git_commit() -> str | None:
    try:
        r = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).resolve().parent,
                           capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=Path(__file__).resolve().parent, capture_output=True, text=True, timeout=5)
        return (r.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")) if r.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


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
    load_start = os.getloadavg()
    t_start = time.perf_counter()
    report = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
              "commit": _git_commit(), "runs": runs, "max_time": max_time, "overrides": overrides,
              "load_average_start": [round(x, 2) for x in load_start], "scenes": {}}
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
                _progress(seed, runs, f"{system.scene.name} seed {seed}")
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
            _progress(runs, runs, f"{system.scene.name} done")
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
            "median_time": _percentile(times, 50), "p95_time": _percentile(times, 95), "max_time": max(times),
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
            _progress(seed, runs, f"OMPL RRTConnect {system.scene.name} {seed}")
        r = ompl_baselines.run_ompl(system, start, goal, "RRTConnect", max_time, seed + 1)
        rows.append(r)
    if progress:
        _progress(runs, runs, "OMPL done")
        print(file=sys.stderr)
    first = [r["solve_time"] for r in rows]
    ok = [r for r in rows if r["success"]]
    return {"runs": runs, "success": len(ok) / runs,
            "median_first_path_time": _percentile([r["solve_time"] for r in ok], 50) if ok else None,
            "median_time": _percentile([r["time"] for r in rows], 50), "max_first_path_time": max(first),
            "median_path_length": _percentile([r["path_length"] for r in ok], 50) if ok else None}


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


def add_scenes_command(bsub, run) -> None:
    """The `bench scenes` subcommand (called from cli/main.py)."""
    p = bsub.add_parser("scenes", help="seeded planner runs on every scene of config/scenes/",
                        description="Seeded planner runs on every scene in config/scenes/ (or --scenes): success, "
                                    "median, p95 and max time, nodes, edges created vs checked, path length; the "
                                    "independent verifier on every success; optionally OMPL RRTConnect.")
    p.add_argument("--runs", type=int, default=20, help="seeds per scene (default 20)")
    p.add_argument("--max-time", type=float, default=10.0, help="time limit per run in s (default 10)")
    p.add_argument("--scenes", nargs="+", help="scene names (file stems in config/scenes/) or files (default: all)")
    p.add_argument("--planner", help="planner parameter 'planner' (prm or rrt_connect)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="any planner parameter, YAML value (e.g. --set lazy=false --set k_neighbors=15); repeatable")
    p.add_argument("--ompl-runs", type=int, default=0,
                   help="also OMPL RRTConnect, this many seeds per scene (default 0)")
    p.add_argument("--no-verify", action="store_true", help="skip verify_plan on the successes")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the markdown table")
    p.add_argument("--per-run", action="store_true", help="with --json: keep every run's row")
    p.set_defaults(func=run)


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
    overrides = parse_set_options(args.set, args.planner)
    report = scene_figures(runs=args.runs, max_time=args.max_time, scenes=args.scenes, overrides=overrides,
                           ompl_runs=args.ompl_runs, verify=not args.no_verify)
    if args.json:
        if not args.per_run:
            for s in report["scenes"].values():
                s.pop("per_run", None)
        print(json.dumps(report, indent=1))
    else:
        print(scenes_markdown(report))
    return 0


# ---------------------------------------------------------------------------- bench padding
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
    figures = padding_runs(args.runs, args.max_time, args.scenes, args.paddings, args.log)
    print(json.dumps(figures, indent=1) if args.json else padding_table(figures))
    return 0


def add_padding_command(bsub) -> None:
    """`hand-arm-plan bench padding`: registered by cli/main.py."""
    p = bsub.add_parser("padding", help="the cost of safety: success and time with and without padding",
                        description="N seeded runs of the paper's method on every scene of config/scenes/ "
                                    "(or --scenes) with each padding; every success verified (segments "
                                    "certified, minimum clearance to non-target obstacles >= padding).")
    p.add_argument("--runs", type=int, default=50, help="seeds per scene and padding (default 50)")
    p.add_argument("--max-time", type=float, default=10.0, help="time limit per run in s (default 10)")
    p.add_argument("--scenes", nargs="+", help="scene names of config/scenes/ or YAML files (default: all)")
    p.add_argument("--paddings", nargs="+", type=float, default=[0.0, 0.005], help="paddings in m (default 0 0.005)")
    p.add_argument("--log", help="append one JSON line per run to this file")
    p.add_argument("--json", action="store_true", help="print JSON instead of a markdown table")
    p.set_defaults(func=cmd_bench_padding)


# ---------------------------------------------------------------------------- bench trajectories (issue 19)
def _interpolation_maxima(traj, vmax, amax, jmax=None, per_segment=20) -> dict:
    """Largest velocity/limit and acceleration/limit under the controller's cubic and quintic
    interpolation: analytic (controller_splines) and sampled at per_segment instants a segment."""
    from hand_arm_planning.execution.controller_splines import limit_ratios, sample

    t, q, v, a = traj.time_from_start, traj.positions, traj.velocities, traj.accelerations
    out = {}
    for interp, r in limit_ratios(t, q, v, a, vmax, amax, jmax).items():
        _, _, vs, acs = sample(t, q, v, a if interp == "quintic" else None, per_segment)
        out[interp] = {"velocity": float(r["velocity"].max()), "acceleration": float(r["acceleration"].max()),
                       "velocity_sampled": float((np.abs(vs) / vmax).max()),
                       "acceleration_sampled": float((np.abs(acs) / amax).max())}
        if "jerk" in r:
            out[interp]["jerk"] = float(r["jerk"].max())
    return out


def trajectory_figures(runs=50, max_time=10.0, scenes=None, max_jerk=50.0, progress=True) -> dict:
    """Seeded plans on every scene, each timed three ways: before issue 19 (limits at the points
    only: `pointwise_time_parameterize`), now (`time_result`: at rest at the corners, both
    interpolations within the limits) and now with `max_jerk` (0: skipped). Per scene: the
    largest velocity/limit and acceleration/limit under cubic and quintic interpolation
    (analytic and sampled, 20 points a segment) over all seeds, median durations and the
    median ratio of durations to the old ones, median timing cost."""
    from hand_arm_planning.execution.trajectory import default_acceleration_limits, pointwise_time_parameterize
    from hand_arm_planning.method.planner import HandArmPlanner
    from hand_arm_planning.method.timed_plan import time_result
    from hand_arm_planning.robot.system import load_system

    if runs < 1:
        raise ValueError(f"--runs must be at least 1, got {runs}")
    if not max_jerk >= 0:
        raise ValueError(f"--max-jerk must be >= 0, got {max_jerk}")
    files = scene_files(scenes)
    report = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
              "commit": _git_commit(), "runs": runs, "max_time": max_time, "max_jerk": max_jerk,
              "load_average_start": [round(x, 2) for x in os.getloadavg()], "scenes": {}}
    t_start = time.perf_counter()
    variants = ("old", "new") + (("jerk",) if max_jerk else ())
    for file in files:
        system = load_system(scene=file)
        m = system.model
        vmax, amax = m.velocity_limits, default_acceleration_limits(m)
        jmax = np.full(m.dof, max_jerk) if max_jerk else None
        planner = HandArmPlanner(system)
        start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
        rows = []
        for seed in range(runs):
            if progress:
                _progress(seed, runs, f"{system.scene.name} seed {seed}")
            r = planner.plan(start, goal, seed=seed, max_time=max_time)
            if not r.success:
                rows.append(None)
                continue
            row = {}
            for name in variants:
                t0 = time.perf_counter()
                if name == "old":
                    traj = pointwise_time_parameterize(r.path, vmax, amax, names=m.joint_names)
                else:
                    traj = time_result(m, r, max_jerk=max_jerk if name == "jerk" else None).trajectory
                cost = time.perf_counter() - t0
                row[name] = {"duration": traj.duration, "time": cost, "points": len(traj),
                             **_interpolation_maxima(traj, vmax, amax, jmax if name == "jerk" else None)}
            rows.append(row)
        if progress:
            _progress(runs, runs, f"{system.scene.name} done")
            print(file=sys.stderr)
        ok = [x for x in rows if x is not None]
        scene = {"plans": len(ok)}
        for name in variants:
            s = {"median_duration": float(np.median([x[name]["duration"] for x in ok])) if ok else None,
                 "median_timing_time": float(np.median([x[name]["time"] for x in ok])) if ok else None}
            if name != "old" and ok:
                s["median_duration_vs_old"] = float(np.median([x[name]["duration"] / x["old"]["duration"]
                                                               for x in ok]))
                s["max_duration_vs_old"] = float(max(x[name]["duration"] / x["old"]["duration"] for x in ok))
            for interp in ("cubic", "quintic"):
                for k in ok[0][name][interp] if ok else ():
                    s[f"{interp}_{k}"] = float(max(x[name][interp][k] for x in ok))
            scene[name] = s
        report["scenes"][system.scene.name] = scene
    report["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    report["wall_time"] = round(time.perf_counter() - t_start, 1)
    return report


def trajectories_markdown(report) -> str:
    lines = [f"{report['runs']} seeds per scene (successful plans timed), max_time {report['max_time']} s; "
             f"{report['machine']}; commit {report['commit']}; load average {report['load_average_start']} at the "
             f"start, {report['load_average_end']} at the end. Ratios: the largest over all plans of the scene of "
             "|velocity| / limit and |acceleration| / limit of any joint under the controller's interpolation, "
             "analytic (sampled at 20 points a segment in brackets). old: limits at the points only (before "
             f"issue 19); new: the default; jerk: new with max_jerk {report['max_jerk']:g} rad/s^3. Durations: "
             "medians; vs old: median (max) of the per-plan ratio.", "",
             "| scene | plans | timing | cubic v | cubic a | quintic v | quintic a | duration [s] | vs old | "
             "timing cost [s] |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in report["scenes"].items():
        for variant in ("old", "new", "jerk"):
            x = s.get(variant)
            if not x or x.get("median_duration") is None:
                continue

            def pair(k): return f"{x[k]:.3f} ({x[k + '_sampled']:.3f})"
            vs_old = (f"{x['median_duration_vs_old']:.3f} ({x['max_duration_vs_old']:.3f})"
                      if "median_duration_vs_old" in x else "1")
            jerk = (f", jerk {max(x.get('cubic_jerk', 0), x.get('quintic_jerk', 0)):.3f}" if variant == "jerk" else "")
            lines.append(f"| {name} | {s['plans']} | {variant}{jerk} | {pair('cubic_velocity')} | "
                         f"{pair('cubic_acceleration')} | {pair('quintic_velocity')} | "
                         f"{pair('quintic_acceleration')} | "
                         f"{x['median_duration']:.3f} | {vs_old} | {x['median_timing_time']:.3f} |")
    return "\n".join(lines)


def cmd_bench_trajectories(args) -> int:
    import json

    report = trajectory_figures(runs=args.runs, max_time=args.max_time, scenes=args.scenes, max_jerk=args.max_jerk)
    print(json.dumps(report, indent=1) if args.json else trajectories_markdown(report))
    return 0


def add_trajectories_command(bsub) -> None:
    """The `bench trajectories` subcommand (issue 19)."""
    p = bsub.add_parser("trajectories", help="controller-interpolated limits and durations of the timed plans",
                        description=trajectory_figures.__doc__)
    p.add_argument("--runs", type=int, default=50, help="seeds per scene (default 50)")
    p.add_argument("--max-time", type=float, default=10.0, help="time limit per plan in s (default 10)")
    p.add_argument("--scenes", nargs="+", help="scene names (file stems in config/scenes/) or files (default: all)")
    p.add_argument("--max-jerk", type=float, default=50.0,
                   help="jerk limit [rad/s^3] of the third timing (default 50; 0: skip it)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the markdown table")
    p.set_defaults(func=cmd_bench_trajectories)
