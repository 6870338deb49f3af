# SPDX-License-Identifier: BSD-3-Clause
"""Before and after in one process: the planner of an older commit against the checkout's,
plan by plan, on the same seeds (docs/benchmarks.md, "Comparing two versions").

    python tools/ab_plans.py --base 1730000 --seeds 100
    python tools/ab_plans.py --base 1730000 --seeds 20 --scenes all   # bench scenes' first queries too

The machine this runs on changes speed by 30-50 % over tens of seconds, so two benchmark
processes run one after the other compare the spells more than the code. Here both versions
live in one process: the base commit's `hand_arm_planning` is copied (git archive) into a
temporary folder as the package `hap_base` (its imports renamed; its data files, config/ and
urdf/, are the base commit's own: a checkout's new parameter in config/planner.yaml would be
unknown to it), and every seed plans with both, the order
switched from seed to seed. Per query kind: the median and p95 of each, the median of the
per-seed ratios (after / before) and how many plans are the same point for point.

The queries are bench reuse's first two on the two-can scene: a first query (the roadmap
built) and another grasp of the same can with the roadmap kept; with --scenes, also each
scene's start to its goal as `bench scenes` plans it (nothing kept). The copy compiles its own
kernels on its first run (about 40 s; kept in the temporary folder's numba cache when
--keep names a folder).
"""
from __future__ import annotations

import argparse
import importlib
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BASE_PACKAGE = "hap_base"


def copy_package(rev: str, folder: Path) -> Path:
    """The package at `rev` in folder/hap_base, its own imports renamed to hap_base, with that
    commit's config/ and urdf/ in folder, which the copy reads its data files from."""
    target = folder / BASE_PACKAGE
    if target.exists():
        return target
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "hand_arm_planning", "config", "urdf"],
                             check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    (folder / "hand_arm_planning").rename(target)
    resources = target / "resources.py"
    text = resources.read_text()
    hook = "def _candidates():\n"
    if hook not in text:
        raise SystemExit(f"{rev}: its resources.py has no _candidates() to point at its own data files")
    own = "    yield Path(__file__).resolve().parents[1]  # ab_plans: the base's own data\n"
    resources.write_text(text.replace(hook, hook + own, 1))
    pattern = re.compile(r"\b(from|import) hand_arm_planning\b")
    quoted = re.compile(r"([\"'])hand_arm_planning\.")
    for path in target.rglob("*.py"):
        text = path.read_text()
        new = quoted.sub(rf"\1{BASE_PACKAGE}.", pattern.sub(rf"\1 {BASE_PACKAGE}", text))
        if new != text:
            path.write_text(new)
    return target


def _setup(package: str) -> dict:
    planner_mod = importlib.import_module(f"{package}.method.planner")
    system_mod = importlib.import_module(f"{package}.robot.system")
    goals = importlib.import_module(f"{package}.method.goals")
    approach = importlib.import_module(f"{package}.method.approach")
    reuse = importlib.import_module(f"{package}.cli.bench.reuse")
    system = system_mod.load_system()
    kin, model = system.kinematics, system.model
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    planner = planner_mod.HandArmPlanner(system)
    planner.plan(start, goal, seed=0, max_time=2.0)  # warm-up: imports, caches
    target = planner.plan(start, goal, seed=0, reuse_roadmap=False).target_point.tolist()
    pmd = planner._pmd(planner.config.pmd_file)
    e, _ = pmd.project(goal[kin.hand_index])
    opened = np.clip(goal[kin.hand_index] + pmd.directions @ (0.5 * (approach.open_end(pmd) - e)),
                     model.lower[kin.hand_index], model.upper[kin.hand_index])
    return {"planner": planner, "start": start, "goal": goal, "target": target, "kin": kin,
            "grasp": goals.GraspGoal, "hand": dict(zip(kin.hand_joint_names, map(float, opened))),
            "line": reuse._on_the_same_line}


def compare(seeds: int, max_time: float = 10.0) -> dict:
    """Both versions on seeds 0..seeds-1 (the base imported as hap_base beforehand)."""
    versions = {"before": _setup(BASE_PACKAGE), "after": _setup("hand_arm_planning")}
    rng = np.random.default_rng(7)
    rows = {w: {"first": [], "another_grasp": [], "paths": []} for w in versions}
    for seed in range(seeds):
        back, roll = rng.uniform(0.02, 0.03), np.radians(rng.uniform(-5.0, 5.0))
        for w in (("before", "after") if seed % 2 == 0 else ("after", "before")):
            v = versions[w]
            planner = v["planner"]
            planner.clear_roadmap()
            t0 = time.perf_counter()
            first = planner.plan(v["start"], v["goal"], seed=seed, target_point=v["target"], max_time=max_time)
            t1 = time.perf_counter()
            pose = v["line"](v["kin"].palm_pose(v["goal"]), v["kin"].sight_pose(v["goal"]), back, roll)
            second = planner.plan(v["start"], v["grasp"](pose, v["hand"]), seed=seed, target_point=v["target"],
                                  max_time=max_time)
            t2 = time.perf_counter()
            if not (first.success and second.success):
                raise SystemExit(f"{w}, seed {seed}: {first.message} / {second.message}")
            rows[w]["first"].append(t1 - t0)
            rows[w]["another_grasp"].append(t2 - t1)
            rows[w]["paths"].append((first.path.tobytes(), second.path.tobytes()))
    out = {"seeds": seeds, "same_plans": sum(a == b for a, b in zip(rows["before"]["paths"], rows["after"]["paths"]))}
    for case in ("first", "another_grasp"):
        b, a = np.array(rows["before"][case]), np.array(rows["after"][case])
        out[case] = {"before_median_ms": 1000 * float(np.median(b)),
                     "before_p95_ms": 1000 * float(np.percentile(b, 95)),
                     "after_median_ms": 1000 * float(np.median(a)), "after_p95_ms": 1000 * float(np.percentile(a, 95)),
                     "ratio_median": float(np.median(a / b))}
    return out


def compare_scenes(names, seeds: int, max_time: float = 10.0) -> dict:
    """Per scene of config/scenes/ (names, or all): both versions' start-to-goal plans on seeds
    0..seeds-1, interleaved as in `compare`."""
    scenes = sorted(p.stem for p in (ROOT / "config" / "scenes").glob("*.yaml")) if names == ["all"] else names
    out = {}
    for name in scenes:
        path = ROOT / "config" / "scenes" / f"{name}.yaml"
        if not path.is_file():
            raise SystemExit(f"--scenes: no scene {name!r} in config/scenes/")
        versions = {}
        for w, package in (("before", BASE_PACKAGE), ("after", "hand_arm_planning")):
            own = Path(importlib.import_module(package).__file__).resolve().parents[1] / "config" / "scenes"
            scene = own / path.name if w == "before" and (own / path.name).is_file() else path
            system = importlib.import_module(f"{package}.robot.system").load_system(scene=scene)
            planner = importlib.import_module(f"{package}.method.planner").HandArmPlanner(system)
            q0, q1 = system.scene.configuration("start"), system.scene.configuration("goal")
            planner.plan(q0, q1, seed=0, max_time=max_time)  # warm-up
            versions[w] = (planner, q0, q1)
        times, same = {"before": [], "after": []}, 0
        for seed in range(seeds):
            paths = {}
            for w in (("before", "after") if seed % 2 == 0 else ("after", "before")):
                planner, q0, q1 = versions[w]
                t0 = time.perf_counter()
                r = planner.plan(q0, q1, seed=seed, max_time=max_time, reuse_roadmap=False)
                times[w].append(time.perf_counter() - t0)
                paths[w] = r.path.tobytes() if r.success else r.failure_reason
            same += paths["before"] == paths["after"]
        b, a = np.array(times["before"]), np.array(times["after"])
        out[name] = {"before_median_ms": 1000 * float(np.median(b)), "after_median_ms": 1000 * float(np.median(a)),
                     "ratio_median": float(np.median(a / b)), "same_plans": same}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", required=True, help="the commit to compare the checkout with (any git revision)")
    ap.add_argument("--seeds", type=int, default=100, help="seeds 0 .. N-1 (default 100)")
    ap.add_argument("--keep", type=Path, help="a folder for the base's copy (kept: its compiled kernels too)")
    ap.add_argument("--scenes", nargs="+", metavar="NAME",
                    help="also these scenes' first queries (file stems in config/scenes/, or all)")
    args = ap.parse_args(argv)
    if args.seeds < 1:
        ap.error(f"--seeds must be at least 1, got {args.seeds}")
    folder = args.keep or Path(tempfile.mkdtemp(prefix="ab_plans_"))
    folder.mkdir(parents=True, exist_ok=True)
    copy_package(args.base, folder)
    os.environ.setdefault("HAND_ARM_PLANNING_SHARE", str(ROOT))
    sys.path.insert(0, str(folder))
    sys.path.insert(0, str(ROOT))
    out = compare(args.seeds)
    print(f"{args.seeds} seeds, {out['same_plans']} of them planned the same (both queries, point for point)")
    print("| query | before median / p95 | after median / p95 | per-seed after/before (median) |")
    print("|---|---|---|---|")
    for case in ("first", "another_grasp"):
        c = out[case]
        print(f"| {case} | {c['before_median_ms']:.1f} / {c['before_p95_ms']:.1f} ms | "
              f"{c['after_median_ms']:.1f} / {c['after_p95_ms']:.1f} ms | {c['ratio_median']:.3f} |")
    if args.scenes:
        print(f"\n| scene ({args.seeds} seeds) | before median | after median | per-seed after/before | same plans |")
        print("|---|---|---|---|---|")
        for name, c in compare_scenes(args.scenes, args.seeds).items():
            print(f"| {name} | {c['before_median_ms']:.1f} ms | {c['after_median_ms']:.1f} ms | "
                  f"{c['ratio_median']:.3f} | {c['same_plans']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
