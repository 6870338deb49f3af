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


def numeric_ik_figures(system, q, rng, repeats: int) -> dict:
    """The numeric IK (robot/numeric_ik.py) against the TX90's closed form on the same poses (the
    palm poses of configurations q): the TX90 with `ik: numeric` in its robot file, and the iiwa.
    near: from a reference 0.05 rad (normal, per joint) from the pose's own arm, batched (the
    samplers' and edges' case), against the closed form's batched nearest; far: from the fixed
    seeds (the grasp generator's `thorough`), its success; all: the distinct solutions of one
    pose (a goal's), us per pose and the share of the closed form's branches found."""
    import dataclasses

    from hand_arm_planning.resources import data_path
    from hand_arm_planning.robot.scene import Scene
    from hand_arm_planning.robot.system import load_system

    kin = system.kinematics
    numeric = load_system(robot=dataclasses.replace(system.robot, ik="numeric"), scene=system.scene).kinematics
    palms = kin.palm_pose(q)
    arm = q[:, kin.arm_index]
    ref = arm + rng.normal(0.0, 0.05, arm.shape)
    out = {}
    for name, k in (("closed_form", kin), ("numeric", numeric)):
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            _, ok = k.nearest_arm_solutions(palms, ref)
            times.append((time.perf_counter() - t) / len(palms))
        out[f"ik_{name}_near_us_per_pose"] = round(float(np.median(times)) * 1e6, 2)
        out[f"ik_{name}_near_success"] = round(float(ok.mean()), 4)
    far = np.clip(np.zeros(len(kin.arm_index)), kin.arm_limits[:, 0], kin.arm_limits[:, 1])
    _, ok = numeric.nearest_arm_solutions(palms[:300], far, thorough=True)
    out["ik_numeric_far_success"] = round(float(ok.mean()), 4)
    found = total = 0
    t_all = 0.0
    for p in palms[:100]:
        t = time.perf_counter()
        sols = numeric.arm_solutions(p)
        t_all += time.perf_counter() - t
        found += len({kin.branch_of(kin.configuration(s, q[0, kin.hand_index])) for s in sols})
        total += len({kin.branch_of(kin.configuration(s, q[0, kin.hand_index])) for s in kin.arm_solutions(p)})
    out["ik_numeric_all_us_per_pose"] = round(t_all / 100 * 1e6, 1)
    out["ik_numeric_all_branch_share"] = round(found / max(total, 1), 3)
    iiwa = load_system(robot=data_path("config/robots/iiwa14_sah.yaml"), scene=Scene(name="empty"))
    ik, m = iiwa.kinematics, iiwa.model
    qi = rng.uniform(np.maximum(m.lower, -np.pi), np.minimum(m.upper, np.pi), (len(q), m.dof))
    pi = ik.palm_pose(qi)
    refi = qi[:, ik.arm_index] + rng.normal(0.0, 0.05, (len(qi), len(ik.arm_index)))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        _, ok = ik.nearest_arm_solutions(pi, refi)
        times.append((time.perf_counter() - t) / len(pi))
    out["ik_iiwa_near_us_per_pose"] = round(float(np.median(times)) * 1e6, 2)
    out["ik_iiwa_near_success"] = round(float(ok.mean()), 4)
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
    numeric = numeric_ik_figures(system, q_arm, rng, repeats)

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
        **numeric,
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
    """Time batched FK (1,000 configurations a call), IK (the closed form's all branches; the
    numeric IK against it on the same TX90 poses, near a reference and from afar, and on the
    iiwa), collision checks and clearance (random valid configurations in the two-can scene), and
    a new process's start-up cost of the compiled kernels (cold: compiling them, warm: loading
    numba's disk cache). Medians of --repeats timed calls after 3 untimed ones."""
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
                   help="skip timing the kernels' cold compilation (it takes 30-40 s on 2 cores); "
                        "the warm start is still timed")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--compact", action="store_true", help="with --json: on one line")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--repeats", type=int, default=7, help="timed repeats; medians are reported (default 7)")
    p.set_defaults(func=cmd_bench_kernels)
