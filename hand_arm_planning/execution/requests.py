# SPDX-License-Identifier: BSD-3-Clause
"""What the planner node plans: goals as they arrive, the requests frozen from them, and the
latest goal with the plans asked for it under one lock. Plain Python (no ROS): the node
(ros/planner_node.py) fills them from messages; the job queue (jobs.py) runs the requests."""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from hand_arm_planning.execution.jobs import Busy, Closed, Job, JobQueue


@dataclass
class Goal:
    """A goal as it arrived: its sequence number and what to plan to (or why it was rejected)."""

    seq: int
    q: object  # a 19-vector, a GraspGoal, a list of GraspGoal (candidates); None when rejected
    error: str = ""
    kind: str = "configuration"  # 'configuration' (~/grasp_goal), 'pose' (~/grasp_pose), 'candidates'
    received: float = field(default_factory=time.monotonic)


@dataclass
class Request:
    """What one plan runs with, frozen when it is asked for (a goal's arrival with
    plan_on_goal, or ~/plan): the goal, the start (or why there is none) and the parameters.
    A parameter or joint state that changes later does not change a queued plan."""

    goal: Goal
    start: object  # the start configuration, None when start_error says why not
    start_source: str
    start_error: str
    values: dict  # the planner parameters
    velocity_scaling: float
    acceleration_scaling: float
    max_jerk: float | None = None  # rad/s^3 for every joint, None: no jerk limit

    @property
    def seq(self) -> int:
        return self.goal.seq

    @property
    def kind(self) -> str:
        return self.goal.kind


def freeze_request(goal: Goal, joint_states, param, planner_values: dict) -> Request:
    """The request of a plan to `goal` as things are now: the start from `joint_states` (a
    JointStateMonitor: the latest state within `param('joint_states_timeout')`, else its
    fallback, or why there is none), the planner values and the timing parameters (`param`)."""
    try:
        start, source = joint_states.start(float(param("joint_states_timeout")))
        error = ""
    except ValueError as exc:
        start, source, error = None, "", str(exc)
    return Request(goal, start, source, error, planner_values, param("velocity_scaling"),
                   param("acceleration_scaling"), param("max_jerk") or None)


def same_request(a: Request, b: Request) -> bool:
    """A ~/plan call attaches to a queued or running plan of the same goal and parameters."""
    return a.goal is b.goal and a.values == b.values


class LatestGoal:
    """The latest goal of a planner fed by a JobQueue, and the plans asked for it, under one
    lock: a goal's arrival and a caller's request for the latest goal's plan are each one step,
    so a request can never preempt a newer goal's plan with an older goal (the node read the
    goal, released the lock, then asked for its plan).

    freeze(goal) -> the job payload (what the plan runs with, made when it is asked for);
    same(a, b): whether a caller's payload may attach to a queued or running job's."""

    def __init__(self, jobs: JobQueue, freeze: Callable[[Any], Any], same: Callable[[Any, Any], bool] | None = None):
        self.jobs = jobs
        self._freeze, self._same = freeze, same
        self._lock = threading.Lock()
        self._goal = None
        self._seq = 0

    @property
    def goal(self):
        with self._lock:
            return self._goal

    def next_seq(self) -> int:
        """The sequence number of the next goal (1, 2, ...)."""
        with self._lock:
            self._seq += 1
            return self._seq

    def accept(self, goal, plan: bool, reason: str) -> tuple[Job | None, int]:
        """`goal` becomes the latest; with `plan` its plan is submitted (preempting the earlier
        ones), else the queued and running plans are cancelled with `reason`. Returns (the new
        job or None, how many plans were cancelled); Closed when shutting down."""
        with self._lock:
            self._goal = goal
            if plan:
                return self.jobs.submit(self._freeze(goal), "goal"), 0
            return None, len(self.jobs.cancel(reason))

    def request(self, trigger: str, refusal: Callable[[Any], str]):
        """(goal, job, attached, '') for a caller that will `jobs.wait(job)`, or (goal, None,
        False, why not): refusal(latest goal) says why the goal cannot be planned ('' if it
        can); Busy and Closed become the reason too."""
        with self._lock:
            goal = self._goal
            why = refusal(goal)
            if why:
                return goal, None, False, why
            try:
                job, attached = self.jobs.request(self._freeze(goal), trigger, same=self._same)
            except (Busy, Closed) as exc:
                return goal, None, False, str(exc)
            return goal, job, attached, ""
