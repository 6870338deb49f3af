# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan bench table2`: the paper's Table II, our method's variants and OMPL planners
on the same problem (runs.csv, table2.md, table2.png)."""
from __future__ import annotations

import csv
import os
import platform
import sys
from pathlib import Path

import numpy as np

from hand_arm_planning.cli.bench.common import add_seeded_command, show_progress
from hand_arm_planning.cli.paths import check_output_folder

# The planner stack (robot.system, method.planner: python-fcl, the URDF, the compiled kernels)
# and the optional packages are imported by the functions that use them: cli/main.py imports
# this module at every start (the command's parser).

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
            show_progress(self.done, self.total, label)
        self.done += 1

    def finish(self):
        if self.enabled:
            show_progress(self.total, self.total, "done")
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
            planner.clear_roadmap()  # each run a first query (the kept roadmap: bench reuse)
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


def cmd_bench_table2(args) -> int:
    """N seeded runs of each variant (with the constraint and PMDs, without the constraint, without
    PMDs) and, if the optional ompl package is installed, OMPL's RRTConnect, PRM and constrained
    RRTConnect on the same problem; writes DIR/runs.csv, DIR/table2.md and DIR/table2.png."""
    check_output_folder(args.out, "--out")  # before the runs, which take minutes
    table2(args.out, runs=args.runs, max_time=args.max_time, scene=args.scene, use_ompl=not args.no_ompl)
    print((Path(args.out) / "table2.md").read_text())
    return 0


def add_table2_command(bsub) -> None:
    """`hand-arm-plan bench table2`."""
    p = add_seeded_command(bsub, "table2", 10, "seeded runs per planner", scene=True,
                           help="the paper's Table II: our method, its baselines and OMPL planners",
                           description=cmd_bench_table2.__doc__)
    p.add_argument("--no-ompl", action="store_true", help="skip the OMPL planners even if ompl is installed")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=cmd_bench_table2)
