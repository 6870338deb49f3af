# SPDX-License-Identifier: BSD-3-Clause
"""The stage containers (method/stages.py) on toy stages: the order they plan in, how they
stitch, a zero-length phase, a failure, and the alternatives' time shares. The real stages are
exercised by the planner's pick and place tests (test_pick.py, test_place.py)."""
import numpy as np
import pytest

from hand_arm_planning.method.parameters import PlannerConfig
from hand_arm_planning.method.problem import PlanningFailure
from hand_arm_planning.method.result import PlanResult
from hand_arm_planning.method.stages import Segment, SerialContainer, Stage, TaskContext, plan_alternatives
from hand_arm_planning.planning.stop import StopCondition


class ToyReach(Stage):
    """Test double of the reach: a connector whose 'search' is a fixed 2-D path."""

    name, connector = "reach", True

    def __init__(self, log):
        self.log = log

    def plan(self, ctx):
        self.log.append(self.name)
        path = np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]])
        return PlanResult(True, ["x", "y"], waypoints=path[[0, 2]], path=path, waypoint_index=[0, 2],
                          edge_constrained=[True], phases=[{"name": "reach", "start": 0, "end": 2}])


class ToyMove(Stage):
    """Test double of a propagator: a straight move of `steps` points from where the plan is."""

    connector = False

    def __init__(self, name, end, steps, log, fail=False):
        self.name, self.end, self.steps, self.log, self.fail = name, np.array(end, float), steps, log, fail
        self.span = None

    def plan(self, ctx):
        self.log.append(self.name)
        if self.fail:
            raise PlanningFailure("grasp_failed", f"{self.name}: no")
        return Segment(np.linspace(self.end - 0.1 * (self.steps - 1), self.end, self.steps), constrained=True)

    def annotate(self, result, span, ctx):
        self.span = span


def context():
    return TaskContext(None, PlannerConfig(), StopCondition(10.0), None, None, {})


def test_propagators_plan_first_connectors_after_and_stitching_keeps_motion_order():
    log = []
    a, b = ToyMove("close", [1.0, 1.0], 3, log), ToyMove("lift", [1.0, 2.0], 2, log)
    task = SerialContainer([ToyReach(log), a, b], order=[b, a])  # planned lift first, stitched in motion order
    r = task.plan(context())
    assert log == ["lift", "close", "reach"]
    assert [(p["name"], p["start"], p["end"]) for p in r.phases] == [("reach", 0, 2), ("close", 2, 4), ("lift", 4, 5)]
    assert r.waypoint_index == [0, 2, 4, 5] and r.edge_constrained == [True, True, True]
    assert len(r.path) == 6 and np.allclose(r.waypoints[-1], [1.0, 2.0])
    assert a.span == (2, 4) and b.span == (4, 5)


def test_a_one_point_segment_is_a_phase_of_length_zero():
    """A close that starts in contact: its phase is there, of length 0, and its stage is told."""
    log = []
    still = ToyMove("close", [1.0, 0.0], 1, log)
    r = SerialContainer([ToyReach(log), still]).plan(context())
    assert [(p["name"], p["start"], p["end"]) for p in r.phases] == [("reach", 0, 2), ("close", 2, 2)]
    assert r.waypoint_index == [0, 2, 2] and len(r.path) == 3 and still.span == (2, 2)


def test_a_failing_propagator_stops_the_task_before_the_connector():
    log = []
    task = SerialContainer([ToyReach(log), ToyMove("close", [1, 1], 3, log, fail=True)])
    with pytest.raises(PlanningFailure, match="close: no"):
        task.plan(context())
    assert log == ["close"]  # no roadmap for a grasp that cannot close


def test_alternatives_try_in_order_with_a_share_of_the_time_left_and_record_why():
    shares, stop = [], StopCondition(9.0)

    def plan_one(candidate, part):
        shares.append(round(part.remaining(), 1))
        if candidate == "refused":
            raise PlanningFailure("goal_invalid", "refused")
        return PlanResult(candidate == "good", [], "timeout" if candidate == "slow" else None)

    r, failures = plan_alternatives(["refused", "slow", "good", "never"], stop, plan_one)
    assert r is not None and r.success
    tried = [(c, s, reason) for c, s, reason, _, _ in failures]
    assert tried == [("refused", "skipped", "goal_invalid"), ("slow", "failed", "timeout")]
    assert shares[0] == pytest.approx(9.0 / 4, abs=0.2) and len(shares) == 3  # the last never tried
