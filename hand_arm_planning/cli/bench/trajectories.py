# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan bench trajectories` (issue 19): the timed plans' limits under the controller's
cubic and quintic interpolation, and their durations, timed three ways."""
from __future__ import annotations

import os
import platform
import sys
import time

import numpy as np

from hand_arm_planning.cli.bench.common import add_seeded_command, git_commit, scene_files, show_progress

# The planner stack (robot.system, method.planner: python-fcl, the URDF, the compiled kernels)
# and the optional packages are imported by the functions that use them: cli/main.py imports
# this module at every start (the command's parser).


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
    """Seeded plans on every scene, each timed three ways: the old way (limits at the points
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
              "commit": git_commit(), "runs": runs, "max_time": max_time, "max_jerk": max_jerk,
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
                show_progress(seed, runs, f"{system.scene.name} seed {seed}")
            planner.clear_roadmap()  # each run a first query (the kept roadmap: bench reuse)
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
            show_progress(runs, runs, f"{system.scene.name} done")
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
    p = add_seeded_command(bsub, "trajectories", 50, "seeds per scene", per="plan",
                           help="controller-interpolated limits and durations of the timed plans",
                           description=trajectory_figures.__doc__)
    p.add_argument("--scenes", nargs="+", help="scene names (file stems in config/scenes/) or files (default: all)")
    p.add_argument("--max-jerk", type=float, default=50.0,
                   help="jerk limit [rad/s^3] of the third timing (default 50; 0: skip it)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the markdown table")
    p.set_defaults(func=cmd_bench_trajectories)
