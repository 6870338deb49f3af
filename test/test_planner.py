# SPDX-License-Identifier: BSD-3-Clause
"""The planner on the paper's two-can task: paths checked by the independent verifier."""
import json

import numpy as np
import pytest

from hand_arm_planning.method.planner import FAILURE_REASONS, HandArmPlanner
from hand_arm_planning.method.verify import verify_plan


@pytest.fixture(scope="module")
def planner(system):
    return HandArmPlanner(system)


@pytest.fixture(scope="module")
def pmd(planner):
    return planner._pmd(planner.config.pmd_file)


# The unconstrained baseline (eager, as in Table II) needs more time to reach the two-can goal
# with a 5 mm margin (docs/benchmarks.md, "cost of safety"): its plan here is checked without it,
# and with seed 0, which solves it with 14 nodes (seed 1 needs over a thousand: 20-60 s, and more
# than max_time on a loaded machine).
@pytest.mark.parametrize("seed, variant", [(1, {}), (0, {"constrained": False, "lazy": False, "padding": 0.0}),
                                           (1, {"use_pmd": False})])
def test_plans_are_valid(planner, task, pmd, seed, variant):
    start, goal = task
    r = planner.plan(start, goal, seed=seed, max_time=60, **variant)
    assert r.success, r.message
    assert verify_plan(planner.system, r, start, goal, pmd) == []
    assert r.constrained == variant.get("constrained", True)
    s = r.stats
    for key in ("nodes", "edges", "collision_checks", "sampling_time", "local_planning_time",
                "total_time", "path_length"):
        assert key in s
    assert s["nodes"] >= 2 and s["path_length"] > 0
    if r.constrained:
        # Every configuration after the start's edge points at P_W.
        assert s["max_pointing_error"] < 1e-6
        assert r.edge_constrained[0] is False and all(r.edge_constrained[1:])


def test_same_seed_same_path(planner, task):
    # The same seed from a fresh roadmap (a kept one would be another start: test_roadmap_memory.py),
    # without restarts (they start after 1 s of wall time: a loaded machine gets there elsewhere).
    a = planner.plan(*task, seed=3, max_time=60, reuse_roadmap=False, restart_after=0.0)
    b = planner.plan(*task, seed=3, max_time=60, reuse_roadmap=False, restart_after=0.0)
    assert a.success and b.success
    assert np.array_equal(a.path, b.path)
    assert verify_plan(planner.system, a, *task) == []


def test_verifier_catches_a_broken_path(planner, task, pmd):
    start, goal = task
    r = planner.plan(start, goal, seed=1, max_time=60)
    r.path = r.path.copy()
    mid = r.waypoint_index[1] + (r.waypoint_index[2] - r.waypoint_index[1]) // 2
    r.path[mid, 4] += 0.3  # kink the arm in a constrained edge
    problems = verify_plan(planner.system, r, start, goal, pmd)
    assert any("pointing error" in p for p in problems)
    assert any("moves" in p for p in problems)


def test_off_subspace_goal_fingers(planner, task, pmd):
    start, goal = task
    goal = goal.copy()
    goal[planner.system.model.joint_index("sah_middle_base")] = 0.05  # the PMDs fix it at 0
    assert planner.system.checker.is_valid(goal)
    r = planner.plan(start, goal, seed=1, max_time=60)
    assert r.success, r.message
    assert not r.goal_on_subspace and r.goal_subspace_residual > 1e-3
    assert verify_plan(planner.system, r, start, goal, pmd) == []


def _colliding_goal(planner, goal):
    q = goal.copy()
    q[planner.system.model.joint_index("sah_thumb_proximal")] = np.radians(70)
    return q


@pytest.mark.parametrize("make, reason, text", [
    (lambda p, s, g: (s[:5], g), "start_invalid", "start has 5 values"),
    (lambda p, s, g: (s, np.where(np.arange(19) == 2, np.nan, g)), "goal_invalid", "joint_3"),
    (lambda p, s, g: (np.where(np.arange(19) == 0, 9.0, s), g), "start_invalid", "joint_1=9 outside"),
    (lambda p, s, g: (s, {"joint_1": 0.0}), "goal_invalid", "missing joint"),
    (lambda p, s, g: (s, {**dict(zip(p.system.model.joint_names, g)), "wrist": 1.0}), "goal_invalid", "unknown joint"),
])
def test_bad_start_and_goal(planner, task, make, reason, text):
    start, goal = make(planner, *task)
    r = planner.plan(start, goal)
    assert not r.success and r.failure_reason == reason and text in r.message
    assert r.failure_reason in FAILURE_REASONS


def test_goal_in_collision_names_the_pair(planner, task):
    start, goal = task
    r = planner.plan(start, _colliding_goal(planner, goal))
    assert r.failure_reason == "goal_invalid"
    assert "in collision: " in r.message and "sah_thumb_distal_link <->" in r.message


@pytest.mark.parametrize("overrides, text", [
    ({"max_time": 0}, "max_time"), ({"max_time": -1}, "max_time"), ({"cloudsize": 0}, "cloudsize"),
    ({"k_neighbors": 2.5}, "k_neighbors"), ({"resolution": "fine"}, "resolution"),
    ({"rho_x": [0.1]}, "rho_x"), ({"colour": 1}, "unknown planner parameter"),
    ({"target_point": [0, 1]}, "target_point"), ({"pmd_file": "/nope.yaml"}, "pmd_file"),
    ({"seed": -1}, "seed"),
])
def test_bad_overrides(planner, task, overrides, text):
    r = planner.plan(*task, **overrides)
    assert not r.success and r.failure_reason == "invalid_request" and text in r.message


def test_target_on_the_palm_and_timeout(planner, task, system):
    start, goal = task
    palm = system.palm_pose(goal)[:3, 3]
    r = planner.plan(start, goal, target_point=palm.tolist())
    assert r.failure_reason == "target_invalid" and "target_point" in r.message
    off = planner.plan(start, goal, target_point=(palm + [0.0, 0.0, 0.3]).tolist())
    assert off.failure_reason == "target_invalid" and "line of sight" in off.message
    t = planner.plan(start, goal, max_time=0.001, seed=2)
    assert not t.success and t.failure_reason == "timeout"


def test_cli_plan_writes_json(tmp_path):
    from hand_arm_planning.cli.main import main

    out = tmp_path / "plan.json"
    assert main(["plan", "--seed", "1", "--max-time", "60", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    for key in ("joint_names", "waypoints", "target_point", "constrained", "stats"):
        assert key in data
    assert len(data["joint_names"]) == 19 and data["success"] and len(data["waypoints"][0]) == 19
    assert main(["plan", "--start", "nowhere", "--out", str(out)]) == 2


def test_cancel_stops_planning(planner, task):
    import threading

    cancel = threading.Event()
    threading.Timer(0.2, cancel.set).start()
    # The unconstrained eager baseline, seed 2, takes seconds (6 s with the compiled kernels; the
    # constrained lazy planner finishes seed 2 before 0.2 s now).
    r = planner.plan(*task, cancel=cancel, seed=2, max_time=30, constrained=False, lazy=False)
    assert r.failure_reason == "cancelled" and r.stats["total_time"] < 5


def test_planner_config_file_errors(tmp_path):
    from hand_arm_planning.method.planner import PlannerConfig

    f = tmp_path / "p.yaml"
    f.write_text("hand_arm_planner:\n  ros__parameters:\n    cloudsize: -1\n")
    with pytest.raises(ValueError, match=r"p.yaml: planner parameter cloudsize"):
        PlannerConfig.from_yaml(f)
    f.write_text("planner: {}\n")
    with pytest.raises(ValueError, match="ros__parameters"):
        PlannerConfig.from_yaml(f)
    assert PlannerConfig.from_yaml().cloudsize == 3


def test_a_pmd_box_outside_the_limits_is_a_failure_not_a_crash(planner, task, tmp_path):
    from hand_arm_planning.hand.pmd import load_pmd, save_pmd
    from hand_arm_planning.resources import data_path

    pmd = load_pmd(data_path("config/pmd_sah_paper.yaml"))
    pmd.mean = pmd.mean + 10.0  # every posture far outside the joint limits
    bad = tmp_path / "far.yaml"
    save_pmd(pmd, bad)
    r = planner.plan(*task, pmd_file=str(bad), max_time=5)
    assert not r.success and r.failure_reason == "sampling_failed" and "valid postures" in r.message


def test_verifier_loads_the_plans_pmd_set(planner, task):
    start, goal = task
    r = planner.plan(start, goal, seed=0, max_time=60)
    r.waypoints = r.waypoints.copy()
    r.waypoints[1, planner.system.model.joint_index("sah_middle_base")] += 0.1
    r.path = r.path.copy()
    r.path[r.waypoint_index[1]] = r.waypoints[1]
    assert any("off the PMD subspace" in p for p in verify_plan(planner.system, r, start, goal))


def _always_self_colliding_pmd(tmp_path):
    """The paper's PMD set shrunk around its mean, where the thumb touches the index finger."""
    from hand_arm_planning.hand.pmd import load_pmd, save_pmd
    from hand_arm_planning.resources import data_path

    pmd = load_pmd(data_path("config/pmd_sah_paper.yaml"))
    pmd.lambdas = pmd.lambdas * 1e-4
    path = tmp_path / "self_colliding.yaml"
    save_pmd(pmd, path)
    return path


@pytest.fixture
def endless_finger_sampler(monkeypatch):
    """FingerSampler without its own attempt limit, so only the stop condition can end it
    (whatever the machine's speed)."""
    from hand_arm_planning.hand import pmd as pmdmod

    original = pmdmod.FingerSampler.from_robot.__func__

    def from_robot(cls, *args, **kw):
        return original(cls, *args, **{**kw, "max_attempts": 10 ** 15})

    monkeypatch.setattr(pmdmod.FingerSampler, "from_robot", classmethod(from_robot))


def test_a_pmd_box_always_in_self_collision_stops_at_max_time(planner, task, tmp_path, system,
                                                              endless_finger_sampler):
    from hand_arm_planning.hand.pmd import load_pmd

    path = _always_self_colliding_pmd(tmp_path)
    box = load_pmd(path).reorder(system.hand_joint_names)
    q = task[1].copy()
    q[system.hand_index] = box.mean
    assert system.checker.in_collision(q[None], categories={"hand"})[0]  # the premise
    r = planner.plan(*task, pmd_file=str(path), max_time=1.0, seed=1)
    # Only the deadline can stop a sampler without an attempt limit.
    assert r.failure_reason == "timeout"
    assert "finger sampling was cut short" in r.message and "in self-collision" in r.message
    assert r.stats["finger_draws"] > 0
    assert r.stats["total_time"] < 30.0  # a generous sanity bound (it returns near 1 s)


def test_cancel_stops_the_finger_sampler(planner, task, tmp_path, endless_finger_sampler):
    import threading

    cancel = threading.Event()
    threading.Timer(0.3, cancel.set).start()
    r = planner.plan(*task, pmd_file=str(_always_self_colliding_pmd(tmp_path)), max_time=600, cancel=cancel)
    assert r.failure_reason == "cancelled" and "finger sampling was cut short" in r.message
    assert r.stats["finger_draws"] > 0


def test_config_goal_reports_its_ik_branch(planner, task):
    r = planner.plan(*task, seed=0, max_time=60)
    assert r.success and r.goal_info == {"type": "configuration",
                                         "branch": planner.system.kinematics.branch_of(task[1])}
    assert verify_plan(planner.system, r, *task) == []
    assert planner.system.kinematics.branch_of(r.path[-1]) == r.goal_info["branch"]


def test_first_plan_uses_the_warmed_up_kernels_only():
    """The compiled kernels a plan calls are loaded when the planner is built (not inside the
    first plan's max_time): after building the planner and one plan, each has one compiled
    version, the warmed-up one (a read-only or other-typed argument would add a second)."""
    import subprocess
    import sys

    code = """
from hand_arm_planning.method import constraint
from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.robot import ik
from hand_arm_planning.planning import adjacency
from hand_arm_planning.robot.kernels import fk, motion, queries
from hand_arm_planning.robot.system import load_system
system = load_system()
planner = HandArmPlanner(system)
KERNELS = (constraint.palm_poses_kernel, ik._nearest_turns, ik._follow_branch, motion.step_displacements,
           motion.motion_bounds, queries.min_distance_over, fk.fk_batch, adjacency.astar, adjacency.join,
           adjacency.nearest_candidates, adjacency.set_edge, adjacency.reachable, adjacency.component_labels,
           adjacency.remove_edge)
before = {k.__name__: len(k.signatures) for k in KERNELS}
r = planner.plan(system.scene.configuration("start"), system.scene.configuration("goal"), seed=1)
after = {k.__name__: len(k.signatures) for k in KERNELS}
print(r.success, before, after)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    success, before, after = out.stdout.strip().split(" ", 1)[0], *out.stdout.strip().split(" ", 1)[1].split("} ")
    assert success == "True"
    assert before + "}" == after, out.stdout
    assert all(int(v.split(": ")[1]) == 1 for v in after.strip("{}").split(", ")), out.stdout
