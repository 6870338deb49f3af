"""Benchmark figures of the kernels (FK, IK, collision, clearance, the compiled kernels' start-up).
Printed by `hand-arm-plan bench kernels`."""
from __future__ import annotations

import os
import platform
import sys
import time

import numpy as np


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


_START_SCRIPT = """
import time
t0 = time.perf_counter()
from hand_arm_planning.robot import kernels
t1 = time.perf_counter()
kernels.warm_up()
print(t1 - t0, time.perf_counter() - t1)
"""


def start_costs() -> dict:
    """Seconds a new process pays for the compiled kernels: importing numba and the kernels
    module, then compiling them (cold: an empty NUMBA_CACHE_DIR) or loading them from the
    on-disk cache (warm: the cache a previous run left)."""
    import subprocess
    import tempfile

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, env in (("cold", {"NUMBA_CACHE_DIR": tmp}), ("warm", {})):
            if label == "warm":  # make sure the regular cache exists, then time a fresh process
                subprocess.run([sys.executable, "-c", _START_SCRIPT], check=True, capture_output=True)
            res = subprocess.run([sys.executable, "-c", _START_SCRIPT], check=True, capture_output=True,
                                 text=True, env={**os.environ, **env})
            imp, compile_s = map(float, res.stdout.split())
            out[f"{label}_start_s"] = round(imp + compile_s, 3)
    return out


def kernel_figures(seed: int = 0, repeats: int = 7, cold_start: bool = True) -> dict:
    from hand_arm_planning.robot.system import load_system

    starts = start_costs() if cold_start else {}
    system = load_system()
    m, checker = system.model, system.checker
    rng = np.random.default_rng(seed)

    q_fk = rng.uniform(m.lower, m.upper, (1000, m.dof))
    t_fk = _median_time(lambda: m.fk(q_fk, system.scene.robot_base), repeats)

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
        f = lambda a: f"{a.mean():.2f} +- {a.std():.2f}"
        lines.append(f"| {name} | {ok.mean() * 100:.0f} % | {nodes.mean():.0f} +- {nodes.std():.0f} | {f(samp)} | "
                     f"{f(tot)} | {np.median(tot):.2f} |")
    return "\n".join(lines)


# The paper's Table II (C++, PC at 3 GHz, maxtime 300 s): success, nodes, sampling, total.
PAPER_TABLE2 = {
    "with": ("100 %", "90 ± 71", "8.9 ± 6.7", "85 ± 68"),
    "without": ("62 %", "37 ± 9", "169 ± 85", "198 ± 80"),
}
TABLE2_VARIANTS = {
    "with": ("PMDs + palm constraint (the paper's method)", {}),
    "without": ("PMDs, no palm constraint", {"constrained": False}),
    "no_pmd": ("palm constraint, no PMDs", {"use_pmd": False}),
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
    import csv
    from pathlib import Path

    from hand_arm_planning.method.planner import HandArmPlanner
    from hand_arm_planning.robot.system import load_system

    if runs < 1:
        raise ValueError(f"--runs must be at least 1, got {runs}")
    if not max_time > 0:
        raise ValueError(f"--max-time must be positive, got {max_time}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    system = load_system(scene=scene)
    planner = HandArmPlanner(system)
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    ompl_rows = []
    planners = []
    if use_ompl:
        from hand_arm_planning.cli import ompl_baselines

        if ompl_baselines.ompl_available():
            planners = list(OMPL_PLANNERS)
    total = runs * (len(TABLE2_VARIANTS) + len(planners))
    done = 0
    rows = []
    for variant, (_, overrides) in TABLE2_VARIANTS.items():
        for seed in range(runs):
            if progress:
                _progress(done, total, f"{variant} seed {seed}")
            r = planner.plan(start, goal, seed=seed, max_time=max_time, **overrides)
            s = r.stats
            rows.append({"variant": variant, "seed": seed, "success": int(r.success),
                         "failure_reason": r.failure_reason or "", "nodes": s.get("nodes", 0),
                         "sampling_time": s.get("sampling_time", 0.0),
                         "first_path_time": s.get("first_path_time", ""), "total_time": s.get("total_time", 0.0),
                         "path_length": s.get("joint_path_length", ""),
                         "max_pointing_error": s.get("max_pointing_error", "")})
            done += 1
    for name in planners:
        from hand_arm_planning.cli.ompl_baselines import run_ompl

        for seed in range(runs):
            if progress:
                _progress(done, total, f"OMPL {name} seed {seed}")
            r = run_ompl(system, start, goal, name, max_time, seed + 1)  # OMPL ignores seed 0
            ompl_rows.append({"variant": f"ompl_{name}", "seed": seed, "success": int(r["success"]),
                              "failure_reason": "" if r["success"] else r.get("message", "failed"),
                              "nodes": "", "sampling_time": "", "first_path_time": r.get("solve_time", ""),
                              "total_time": r["time"],
                              "path_length": r.get("path_length", ""),
                              "max_pointing_error": r.get("max_pointing_error", "")})
            done += 1
    if progress:
        _progress(total, total, "done")
        print(file=sys.stderr)
    all_rows = rows + ompl_rows
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        w.writeheader()
        w.writerows(all_rows)
    summary = summarize(all_rows)
    (out / "table2.md").write_text(table2_markdown(summary, runs, max_time, system.scene.name))
    table2_plot(summary, out / "table2.png")
    return summary


def summarize(rows) -> dict:
    """Per variant: success rate, and mean/std/median of the numeric columns over successes."""
    by = {}
    for r in rows:
        by.setdefault(r["variant"], []).append(r)
    out = {}
    for variant, rs in by.items():
        ok = [r for r in rs if int(r["success"])]
        col = lambda k: [float(r[k]) for r in ok if r[k] not in ("", None)]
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
