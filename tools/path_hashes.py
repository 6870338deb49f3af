# SPDX-License-Identifier: BSD-3-Clause
"""Fingerprints of what the planner plans, for refactors that must not change behaviour.

    python tools/path_hashes.py --out before.json          # at the old commit
    python tools/path_hashes.py --compare before.json      # at the new one: exit 1 on any change

A fixed set of seeded requests: every scene of config/scenes/ to its goal configuration, and on
the two-can scene a pose goal, grasp candidates, a pick (approach, close, lift) and a pick and
place. For each: success, failure reason, the densified path's SHA-256 (its float64 bytes), the
phases, the attached object and the world after the plan. Timing is not compared (a slower
machine must not change a path: max_time is far above what these plans take).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PLACE = [-0.55, 1.0, 0.5603, 0.0, 0.0, 0.0, 1.0]  # on the table beside where the goal can stood


def _fingerprint(result, planner) -> dict:
    scene = getattr(planner, "scene", None)
    if hasattr(scene, "apply"):  # the world after an executed plan (older planners wrote it themselves)
        scene.apply(result)
    obstacles = scene.obstacles if hasattr(scene, "apply") else planner.obstacles
    path = None if result.path is None else np.ascontiguousarray(result.path, dtype=np.float64)
    return {"success": bool(result.success), "failure_reason": result.failure_reason,
            "path": None if path is None else hashlib.sha256(path.tobytes()).hexdigest()[:16],
            "points": None if path is None else len(path),
            "phases": [[p["name"], int(p["start"]), int(p["end"])] for p in result.phases],
            "attached_object": result.attached_object,
            "world_after": hashlib.sha256(json.dumps(
                [[o.name, np.round(np.asarray(o.pose), 12).tolist()] for o in obstacles]).encode()
            ).hexdigest()[:16]}


def requests(seeds):
    """(name, scene file, plan(planner, start, goal, seed) -> PlanResult) of every request."""
    from hand_arm_planning.method.goals import GraspGoal

    scenes = sorted((ROOT / "config" / "scenes").glob("*.yaml"))
    for scene in scenes:
        for seed in seeds:
            yield f"{scene.stem}/seed{seed}", scene, lambda p, s, g, seed=seed: p.plan(s, g, seed=seed, max_time=60)
    two = ROOT / "config" / "scenes" / "two_cans.yaml"
    for seed in seeds:
        yield (f"two_cans/pose/seed{seed}", two,
               lambda p, s, g, seed=seed: p.plan(s, GraspGoal(p.system.kinematics.palm_pose(g)), seed=seed,
                                                 max_time=60))
        yield (f"two_cans/candidates/seed{seed}", two,
               lambda p, s, g, seed=seed: p.plan(s, [GraspGoal(np.eye(4)), GraspGoal(p.system.kinematics.palm_pose(g))],
                                                 seed=seed, max_time=60))
        yield (f"two_cans/pick/seed{seed}", two,
               lambda p, s, g, seed=seed: p.plan(s, g, approach_distance=0.06, close=True, lift_distance=0.1,
                                                 seed=seed, max_time=60))
        yield (f"two_cans/place/seed{seed}", two,
               lambda p, s, g, seed=seed: p.plan(s, g, approach_distance=0.06, close=True, place_pose=PLACE,
                                                 seed=seed, max_time=60))


def fingerprints(seeds) -> dict:
    from hand_arm_planning.method.planner import HandArmPlanner

    out = {}
    for name, scene, plan in requests(seeds):
        planner = HandArmPlanner.from_files(scene=str(scene))
        start, goal = planner.system.scene.configuration("start"), planner.system.scene.configuration("goal")
        out[name] = _fingerprint(plan(planner, start, goal), planner)
        print(name, out[name], file=sys.stderr, flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=3, help="seeds 0 .. N-1 of every request (default 3)")
    ap.add_argument("--out", help="write the fingerprints to this JSON file")
    ap.add_argument("--compare", help="compare with this JSON file; exit 1 on any difference")
    args = ap.parse_args(argv)
    got = fingerprints(range(args.seeds))
    if args.out:
        Path(args.out).write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
    if args.compare:
        want = json.loads(Path(args.compare).read_text())
        diff = [k for k in sorted(got) if want.get(k) != got.get(k)]  # --seeds may ask for fewer than the file has
        for k in diff:
            print(f"changed: {k}: {want.get(k)} -> {got.get(k)}")
        print(f"{len(got) - len(diff)} of {len(got)} requests plan what they planned before")
        return 1 if diff else 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
