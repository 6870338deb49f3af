# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan bench plan`: seeded planner runs per variant (with and without the palm
constraint, without PMDs) on a scene's start and goal."""
from __future__ import annotations

import os
import platform
import sys

import numpy as np

from hand_arm_planning.cli.bench.common import add_seeded_command

# The planner stack (robot.system, method.planner: python-fcl, the URDF, the compiled kernels)
# and the optional packages are imported by the functions that use them: cli/main.py imports
# this module at every start (the command's parser).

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
            planner.clear_roadmap()  # each run a first query (the kept roadmap: bench reuse)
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


def cmd_bench_plan(args) -> int:
    """N seeded runs of each variant on the scene's start/goal: success rate, nodes, sampling and
    total time (mean +- std, median)."""
    report = planner_figures(runs=args.runs, max_time=args.max_time, scene=args.scene,
                             variants=args.variants)
    print(report)
    return 0


def add_plan_command(bsub) -> None:
    """`hand-arm-plan bench plan`."""
    p = add_seeded_command(bsub, "plan", 30, "seeds per variant", scene=True,
                           help="seeded planner runs with and without the constraint",
                           description=cmd_bench_plan.__doc__)
    p.add_argument("--variants", nargs="+", default=["constrained", "unconstrained"],
                   choices=["constrained", "unconstrained", "no_pmd"], help="variants to run")
    p.set_defaults(func=cmd_bench_plan)
