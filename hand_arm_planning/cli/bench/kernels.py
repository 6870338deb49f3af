# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan bench kernels`: the kernels' figures (FK, IK, collision, clearance, the world
rebuild, the compiled kernels' start-up)."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

# The planner stack (robot.system, method.planner: python-fcl, the URDF, the compiled kernels)
# and the optional packages are imported by the functions that use them: cli/main.py imports
# this module at every start (the command's parser).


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


def _per_config_times(fn, batches, repeats) -> list:
    """Seconds per configuration of fn(batch) for each batch, `repeats` times over."""
    out = []
    for _ in range(repeats):
        for b in batches:
            t = time.perf_counter()
            fn(b)
            out.append((time.perf_counter() - t) / len(b))
    return out


def _single_call_times(fn, configurations) -> list:
    """Seconds of fn(q) for each configuration q, one call each."""
    out = []
    for q in configurations:
        t = time.perf_counter()
        fn(q)
        out.append(time.perf_counter() - t)
    return out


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
    """The figures of `bench kernels` (see its description), with the machine and its load."""
    from hand_arm_planning.robot.system import bench_world_rebuild, load_system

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
    per_cfg = _per_config_times(checker.in_collision, batches, repeats)
    single = _single_call_times(checker.is_valid, q_valid[:200])
    # Clearance: minimum distance to the environment with the pair's names, same batches.
    clear = _per_config_times(checker.clearance, batches, repeats)
    clear_single = _single_call_times(checker.clearance, q_valid[:200])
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


def cmd_bench_kernels(args) -> int:
    """Time batched FK (1,000 configurations a call), IK (all branches), collision checks and
    clearance (random valid configurations in the two-can scene), and a new process's start-up cost
    of the compiled kernels (cold: compiling them, warm: loading numba's disk cache). Medians of
    --repeats timed calls after 3 untimed ones."""
    figures = kernel_figures(seed=args.seed, repeats=args.repeats, cold_start=not args.no_cold_start)
    if args.json:
        print(json.dumps(figures, indent=None if args.compact else 2))
    else:
        for k, v in figures.items():
            print(f"{k:32s} {v}")
    return 0


def add_kernels_command(bsub) -> None:
    """`hand-arm-plan bench kernels`."""
    p = bsub.add_parser("kernels", help="FK, IK and collision-check throughput",
                        description=cmd_bench_kernels.__doc__)
    p.add_argument("--no-cold-start", action="store_true",
                   help="skip timing the kernels' cold compilation (it takes 10-30 s); the warm start is still timed")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--compact", action="store_true", help="with --json: on one line")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--repeats", type=int, default=7, help="timed repeats; medians are reported (default 7)")
    p.set_defaults(func=cmd_bench_kernels)
