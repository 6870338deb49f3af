# SPDX-License-Identifier: BSD-3-Clause
"""The tight scenes' families (cli/bench/families.py): deterministic distinct variants,
obstacles that do not intersect but where one stands on another, a goal that is free and grasps
the moved goal can as the scene's goal grasps its can, and `bench families` printing its figures."""
import functools
import json
import subprocess
import sys

import numpy as np
import pytest

from hand_arm_planning.cli.bench.common import scene_files
from hand_arm_planning.cli.bench.families import FAMILIES, GOAL_CAN, family_variants
from hand_arm_planning.robot.collision import CollisionChecker
from hand_arm_planning.robot.system import load_system

COUNT = 4


@functools.lru_cache(maxsize=None)
def _system(name):
    return load_system(scene=scene_files([name])[0])


@functools.lru_cache(maxsize=None)
def _variants(name, seed):
    return tuple(family_variants(name, COUNT, seed, system=_system(name)))


def _layout(v):
    return [(o.name, np.round(o.pose, 12).tolist(), tuple(np.round(o.size, 12))) for o in v.system.scene.obstacles]


@pytest.mark.parametrize("name", FAMILIES)
def test_variants_are_deterministic_and_distinct(name):
    a, b = _variants(name, 0), _variants(name, 1)
    again = family_variants(name, 2, 0, system=_system(name))
    assert len(a) == COUNT and [v.index for v in a] == list(range(COUNT))
    for x, y in zip(again, a):  # same seed: the same scenes (and a shorter family is a prefix)
        assert _layout(x) == _layout(y) and np.array_equal(x.goal, y.goal)
    layouts = [json.dumps(_layout(v)) for v in a + b]
    assert len(set(layouts)) == len(layouts)  # every variant differs, across seeds too
    original = [(o.name, np.round(o.pose, 12).tolist(), tuple(np.round(o.size, 12)))
                for o in _system(name).scene.obstacles]
    assert all(_layout(v) != original for v in a)  # and none is the scene itself
    assert not any(np.array_equal(x.goal, y.goal) for x, y in zip(a, b))


@pytest.mark.parametrize("name", FAMILIES)
def test_obstacles_do_not_intersect_but_on_their_supports(name):
    for v in _variants(name, 0):
        obs = v.system.scene.obstacles
        names = [o.name for o in obs]
        assert sorted(names) == sorted(o.name for o in _system(name).scene.obstacles)
        for i, a in enumerate(obs):
            for b in obs[i + 1:]:
                if frozenset((a.name, b.name)) not in v.supports:
                    assert not CollisionChecker.obstacles_touch(a, b), (name, v.index, a.name, b.name)
        for o in obs:  # what stands on something rests on it: its bottom within 1 mm of a support's top
            if o.name in ("floor", "table") or o.type != "cylinder":
                continue
            below = [s for s in obs if frozenset((s.name, o.name)) in v.supports]
            bottom = o.pose[2, 3] - o.size[1] / 2
            tops = [s.pose[2, 3] + (s.size[2] / 2 if s.type == "box" else s.size[1] / 2) for s in below]
            assert min(abs(bottom - t) for t in tops) < 1e-3, (name, v.index, o.name)


@pytest.mark.parametrize("name", FAMILIES)
def test_goal_is_free_and_grasps_the_moved_can(name):
    base = _system(name)
    goal0 = base.scene.configuration("goal")
    can0 = next(o.pose for o in base.scene.obstacles if o.name == GOAL_CAN)
    palm_to_can0 = np.linalg.inv(base.palm_pose(goal0)) @ can0
    moved = 0
    for v in _variants(name, 0):
        s = v.system
        assert s.checker.describe(v.goal) == "" and s.checker.describe(v.start) == ""
        can = next(o.pose for o in s.scene.obstacles if o.name == GOAL_CAN)
        palm_to_can = np.linalg.inv(s.palm_pose(v.goal)) @ can
        assert np.abs(palm_to_can - palm_to_can0).max() < 1e-6, (name, v.index)
        assert np.array_equal(v.start, base.scene.configuration("start"))
        assert np.array_equal(v.goal[s.hand_index], goal0[s.hand_index])  # the hand is the scene's
        assert s.kinematics.branch_of(v.goal) == base.kinematics.branch_of(goal0)
        moved += not np.allclose(can, can0)
    assert moved == COUNT


def test_bad_family_and_count_are_refused():
    with pytest.raises(ValueError, match="no family"):
        family_variants("no_such_family", 2, 0)
    with pytest.raises(ValueError, match="at least 1"):
        family_variants("can_row", 0, 0)


def test_bench_families_prints_the_figures():
    out = subprocess.run([sys.executable, "-m", "hand_arm_planning", "bench", "families", "--variants", "2",
                          "--families", "can_row", "--max-time", "10", "--json", "--per-variant"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    report = json.loads(out.stdout)
    f = report["families"]["can_row"]
    assert list(report["families"]) == ["can_row"] and f["variants"] == 2 and len(f["per_variant"]) == 2
    ok = [r for r in f["per_variant"] if r["success"]]
    assert f["success"] == len(ok) / 2
    assert f["verified"] == (f"{len(ok)}/{len(ok)}" if ok else "-")
    assert f["max_time"] >= f["p95_time"] >= f["median_time"] > 0
    assert f["redrawn"] == sum(f["redraws"].values())
    assert len(f["failed_variants"]) == 2 - len(ok) and sum(f["failures"].values()) == 2 - len(ok)


def test_a_reach_without_a_path_restarts_and_slides_out_of_the_pocket():
    """stacks_and_stick's variant 30 with planner seed 5: the pocket test's random share says the
    goal can (under another can) is not in a pocket, and the roadmap to the goal itself finds no
    path. Without restarts the plan times out; with them (restart_after 1 s, the default) the
    restart slides out of the pocket anyway, and the plan is found and verified. (Of seeds 0-299,
    23 have the test say so with the finger posture pool, 17 with fresh draws (66 among them);
    the 8 tried all behave like this one.)"""
    from hand_arm_planning.method.planner import HandArmPlanner
    from hand_arm_planning.method.verify import verify_plan

    v = family_variants("stacks_and_stick", 31, 0, system=_system("stacks_and_stick"))[30]
    planner = HandArmPlanner(v.system)
    stuck = planner.plan(v.start, v.goal, seed=5, max_time=2.5, restart_after=0.0)
    assert stuck.failure_reason == "timeout" and "pocket" not in stuck.goal_info
    r = planner.plan(v.start, v.goal, seed=5, max_time=10.0)
    assert r.success, r.message
    assert r.stats["restarts"] >= 1 and r.goal_info["pocket"]["forced"] and r.goal_info["pocket"]["in_pocket"]
    assert verify_plan(v.system, r, v.start, v.goal) == []
