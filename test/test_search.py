# SPDX-License-Identifier: BSD-3-Clause
"""The planner's search variants (method/search.py) on real scenes: eager and lazy PRM and
RRT-Connect, each path checked by the independent verifier; bad values of the new parameters."""
import numpy as np
import pytest

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.search import arm_on_branch, ik_branch_label
from hand_arm_planning.method.verify import verify_plan


@pytest.fixture(scope="module")
def planner(system):
    return HandArmPlanner(system)


VARIANTS = [
    {"planner": "prm", "lazy": False},
    {"planner": "prm", "lazy": True},  # the defaults: deferred interpolation, cycles
    {"planner": "prm", "lazy": True, "defer_interpolation": False, "lazy_cycles": False},
    {"planner": "prm", "lazy": True, "goal_branch_only": False, "same_branch_neighbors": False},
    {"planner": "rrt_connect"},
]


@pytest.mark.parametrize("variant", VARIANTS, ids=lambda v: ",".join(f"{k}={v[k]}" for k in v))
def test_every_search_variant_gives_a_verified_path(planner, task, variant):
    start, goal = task
    r = planner.plan(start, goal, seed=2, max_time=60, **variant)
    assert r.success, r.message
    assert verify_plan(planner.system, r, start, goal) == []
    s = r.stats
    assert s["planner"] == variant["planner"]
    assert s["edges_checked"] >= 1 and s["edges_created"] >= 1
    if variant.get("lazy", True) and variant["planner"] == "prm":
        # Lazy: most roadmap edges are never collision-checked (with deferred interpolation
        # most are not even interpolated: probes refute most candidates first).
        assert s["edges_checked"] <= s["edges_created"] and s["edges_checked"] < s["edges"] / 2
        assert 0 <= s["edges_probe_refuted"] <= s["edges_refuted"] and s["searches"] >= 1
    assert s["max_pointing_error"] < 1e-6


def test_lazy_is_deterministic_per_seed(planner, task):
    start, goal = task
    fixed = {"seed": 4, "max_time": 60, "lazy": True, "reuse_roadmap": False, "restart_after": 0.0}
    a = planner.plan(start, goal, **fixed)
    b = planner.plan(start, goal, **fixed)
    assert a.success and b.success
    assert np.array_equal(a.path, b.path)


def test_ik_branch_label_and_arm_on_branch(planner, task):
    system = planner.system
    start, goal = task
    label = ik_branch_label(system, True)

    from hand_arm_planning.method.problem import Node as N

    g = N(goal, np.zeros(4))
    b = label(g)
    assert 0 <= b < 8
    assert label(N(start, None)) is None  # the start is off the constraint: any branch
    # The goal's own arm is the solution on its branch nearest to itself.
    pose = system.palm_pose(goal)
    arm = arm_on_branch(system, pose, goal[system.arm_index], b)
    assert np.allclose(arm, goal[system.arm_index], atol=1e-6)
    # Another branch gives another arm for the same palm pose (or none).
    other = arm_on_branch(system, pose, goal[system.arm_index], b ^ 1)
    assert other is None or np.abs(other - goal[system.arm_index]).max() > 1e-3
    if other is not None:
        q = goal.copy()
        q[system.arm_index] = other
        assert np.allclose(system.palm_pose(q), pose, atol=1e-6)


@pytest.mark.parametrize("overrides, text", [
    ({"planner": "rrt"}, "planner"), ({"lazy": "yes"}, "lazy"), ({"goal_neighbors": -1}, "goal_neighbors"),
    ({"rrt_range": 0}, "rrt_range"), ({"pocket_radius": -1}, "pocket_radius"),
    ({"goal_branch_only": 1}, "goal_branch_only")])
def test_bad_new_parameters_are_named(planner, task, overrides, text):
    r = planner.plan(*task, **overrides)
    assert not r.success and r.failure_reason == "invalid_request" and text in r.message


class SteppingClock:
    """Test double for the stop condition's clock: every reading is `step` seconds after the
    last, so a search is stopped after a fixed number of readings whatever the machine's speed
    (a real 0.5 s limit let rrt_connect succeed on an idle machine)."""

    def __init__(self, step: float):
        self.now, self.step = 0.0, step

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def test_rrt_connect_failure_reports_the_trees_not_the_two_node_roadmap(planner, task):
    """Issue 20 point 8: the message said '(2 nodes, 0 edges)', the roadmap's (start and goal)."""
    from hand_arm_planning.method.planner import solve
    from hand_arm_planning.method.problem import make_problem
    from hand_arm_planning.planning.stop import StopCondition

    start, goal = task
    # finger_pool 0: the stepping clock counts the finger sampler's stop checks too, and a pool
    # filled by the tests before would make fewer of them
    cfg = planner.config.updated(planner="rrt_connect", max_time=1.0, seed=1, finger_pool=0)
    problem = make_problem(planner.system, cfg, start, goal, StopCondition(1.0, clock=SteppingClock(0.2)),
                           planner._pmd)
    r = solve(problem)
    assert not r.success and r.failure_reason == "timeout", r.message
    n, e = r.stats["nodes"], r.stats["edges"]
    assert n > 2 and e == n - 2
    assert f"({n} nodes, {e} edges in the two trees)" in r.message


@pytest.mark.parametrize("planner_name", ["prm", "rrt_connect"])
def test_the_lazy_edge_order_reaches_smoothing(planner, task, planner_name):
    """Issue 20 point 8: the LazyEdges handed to smoothing was rebuilt without edge_priority, so
    smoothing validated longest-first whatever lazy_edge_order said; SearchOutcome declares it."""
    from hand_arm_planning.method.problem import make_problem
    from hand_arm_planning.method.search import SearchOutcome, search
    from hand_arm_planning.planning.prm import longest_first
    from hand_arm_planning.planning.stop import StopCondition

    start, goal = task
    cfg = planner.config.updated(lazy=True, lazy_edge_order="shortest", planner=planner_name, seed=1, max_time=60)
    p = make_problem(planner.system, cfg, start, goal, StopCondition(cfg.max_time), planner._pmd)
    out = search(p)
    assert isinstance(out, SearchOutcome) and out.success and out.lazy is not None
    assert out.lazy.edge_priority is not longest_first
    e = next(iter(out.roadmap.edges.values()))
    assert out.lazy.edge_priority(e, None, None) == float(e.cost)  # 'shortest': the edge's cost


class CancelledAsAPartEnds:
    """Test double for the whole run's stop condition: a real StopCondition whose parts
    (`child`) set the cancel event the moment their own time runs out. That is the race a
    preemption or ~/cancel can meet on a running node, made certain: the part ended by its
    time, the whole run by a cancel (CI met it once: a preempted plan said 'timeout')."""

    def __new__(cls, max_time):
        import threading

        from hand_arm_planning.planning.stop import StopCondition

        class Part(StopCondition):
            def stop(self):
                stopped = super().stop()
                if self.reason == "timeout":
                    self.cancel.set()
                return stopped

            __call__ = stop

        class Whole(StopCondition):
            def child(self, max_time):
                c = Part(None, self.cancel, clock=self.clock)
                c.deadline = min(self.deadline, c.start + max(0.0, float(max_time)))
                return c

        return Whole(max_time, threading.Event())


def test_a_cancel_as_a_restart_budget_runs_out_is_a_cancel(planner, task):
    """reach.solve's restarts: the part's 'timeout' was reported although the whole run was
    cancelled (then the node told a preempted client 'timeout', not 'preempted')."""
    from hand_arm_planning.method.planner import solve
    from hand_arm_planning.method.problem import make_problem

    start, goal = task
    # max_joint_step tiny: no edge is valid, so the first part runs out of its 0.1 s
    cfg = planner.config.updated(max_joint_step=0.001, restart_after=0.1, max_time=60, seed=1,
                                 reuse_roadmap=False)
    stop = CancelledAsAPartEnds(cfg.max_time)
    r = solve(make_problem(planner.system, cfg, start, goal, stop, planner._pmd))
    assert stop.cancel.is_set() and not r.success
    assert r.failure_reason == "cancelled" and r.message.startswith("cancelled after"), r.message
    assert r.stats["restarts"] == 0 and r.stats["total_time"] < 30


def test_a_cancel_as_the_last_candidates_share_runs_out_is_a_cancel(planner, task):
    """The grasp-candidate alternatives: the last candidate's share of the time ran out and the
    cancel came then; the plan said 'timeout'."""
    from hand_arm_planning.method.goals import GraspGoal

    start, goal = task
    system = planner.system
    hand = {n: float(v) for n, v in zip(system.hand_joint_names, goal[system.hand_index])}
    goals = [GraspGoal(system.kinematics.palm_pose(goal), hand)]
    cfg = planner.config.updated(max_joint_step=0.001, restart_after=0.0, max_time=0.3, seed=1,
                                 reuse_roadmap=False)
    stop = CancelledAsAPartEnds(cfg.max_time)
    r = planner._plan_candidates(system, cfg, start, goals, stop)
    assert stop.cancel.is_set() and not r.success
    assert r.failure_reason == "cancelled", r.message
    assert "goal[0] failed: timeout" in r.message  # the candidate's own part did run out
