"""Benchmark figures of the kernels (FK, IK, collision). Printed by `hand-arm-plan bench kernels`."""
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


def kernel_figures(seed: int = 0, repeats: int = 7) -> dict:
    from .system import load_system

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
    return {
        "fk_configs_per_s": round(1000 / t_fk),
        "ik_us_per_pose": round(ik_us, 1),
        "collision_us_per_config": round(float(np.median(per_cfg)) * 1e6, 1),
        "collision_us_single_call": round(float(np.median(single)) * 1e6, 1),
        "collision_batch_size": 100,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
    }


VARIANTS = {"constrained": {}, "unconstrained": {"constrained": False}, "no_pmd": {"use_pmd": False}}


def planner_figures(runs=30, max_time=10.0, scene=None, variants=("constrained", "unconstrained")) -> str:
    """A markdown table of seeded planner runs per variant on the scene's start/goal."""
    from .planner import HandArmPlanner
    from .system import load_system

    if runs < 1:
        raise ValueError(f"--runs must be at least 1, got {runs}")
    system = load_system(scene=scene)
    planner = HandArmPlanner(system)
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    lines = [f"{runs} seeds per variant, max_time {max_time} s, scene {system.scene.name}; "
             f"{platform.machine()}, {os.cpu_count()} cores",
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
