# SPDX-License-Identifier: BSD-3-Clause
"""Where a first query's time goes: wall-clock wrappers (time.perf_counter) around the planner's
phases, over seeded two-can first queries in one process (docs/benchmarks.md, "Where the time
goes"). cProfile inflates Python-heavy code about 2 x; these wrappers cost a few microseconds a
call.

    python tools/phase_profile.py --runs 50            # the markdown table
    python tools/phase_profile.py --runs 50 --json

Per phase: the median per plan and the share of the summed time of all plans. The phases nest:
the candidate-path checks hold the interpolation and the certification (the plan's own
interpolation_time and validation_time); sampling, neighbour joining, the rebuilt components,
A* and the checks are the search's parts; result assembly holds the path's exact clearance.
"""
from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PHASES = ("problem set-up (make_problem)", "pocket test", "sampling", "neighbour joining", "components rebuilt",
          "A*", "candidate-path checks", "interpolation", "certification", "smoothing", "result assembly",
          "path clearance")


def _wrap(owner, name, label, spent):
    fn = getattr(owner, name)

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[label] += time.perf_counter() - t0

    setattr(owner, name, timed)


def profile(runs: int) -> dict:
    import hand_arm_planning.method.planner as planner_module
    import hand_arm_planning.method.reach as reach
    import hand_arm_planning.method.stages as stages
    import hand_arm_planning.planning.prm as prm
    from hand_arm_planning.method.problem import PlanningProblem
    from hand_arm_planning.robot.edges import MotionValidator
    from hand_arm_planning.robot.system import load_system

    spent = collections.defaultdict(float)
    for owner, name, label in ((planner_module, "make_problem", PHASES[0]), (stages, "escape_pocket", PHASES[1]),
                               (PlanningProblem, "sample", PHASES[2]), (prm, "connect_node_lazy", PHASES[3]),
                               (prm.Roadmap, "rebuild_components", PHASES[4]), (prm, "astar", PHASES[5]),
                               (prm.Roadmap, "shortest_path", PHASES[5]),  # the roadmap's A* (compiled)
                               (prm.LazyEdges, "check_path", PHASES[6]), (reach, "smooth", PHASES[9]),
                               (reach, "join_escape", PHASES[9]), (reach, "_assemble", PHASES[10]),
                               (MotionValidator, "path_clearance", PHASES[11])):
        _wrap(owner, name, label, spent)
    system = load_system()
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    planner = planner_module.HandArmPlanner(system)
    planner.plan(start, goal, seed=0, max_time=2.0)  # warm-up: imports, caches
    rows = []
    for seed in range(runs):
        spent.clear()
        t0 = time.perf_counter()
        r = planner.plan(start, goal, seed=seed, reuse_roadmap=False)
        total = time.perf_counter() - t0
        if not r.success:
            raise SystemExit(f"seed {seed}: {r.message}")
        rows.append({**spent, "total": total, PHASES[7]: r.stats.get("interpolation_time", 0.0),
                     PHASES[8]: r.stats.get("validation_time", 0.0)})
    whole = sum(r["total"] for r in rows)
    return {"runs": runs, "median_total_ms": 1000 * float(np.median([r["total"] for r in rows])),
            "phases": {p: {"median_ms": 1000 * float(np.median([r.get(p, 0.0) for r in rows])),
                           "share": float(sum(r.get(p, 0.0) for r in rows) / whole)} for p in PHASES}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50, help="seeded first queries (default 50)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f"--runs must be at least 1, got {args.runs}")
    report = profile(args.runs)
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print(f"{report['runs']} two-can first queries, median {report['median_total_ms']:.1f} ms a plan\n")
    print("| where | median a plan | share |\n|---|---|---|")
    for p, v in report["phases"].items():
        print(f"| {p} | {v['median_ms']:.1f} ms | {100 * v['share']:.0f} % |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
