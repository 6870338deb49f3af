# SPDX-License-Identifier: BSD-3-Clause
"""Plan and time in one call: what the CLI (`plan`, `demo`), the ROS node and the benchmarks
use, so a trajectory is made the same way everywhere.

    timed = plan_and_time(planner, start, goal, velocity_scaling=0.5, seed=3, max_time=5.0)
    timed.success, timed.result (PlanResult), timed.trajectory (TimedTrajectory or None)

The planner plans (`HandArmPlanner.plan(start, goal, cancel=..., **overrides)`); a
successful path is timed by `trajectory.time_parameterize` with the URDF velocity limits and
`default_acceleration_limits`, both scaled. A timing failure (ValueError) keeps the plan and
sets `trajectory_error`; `failure_reason` is then 'trajectory_failed'.

A path with phases (a reach and an approach, method/approach.py) is timed phase by phase, at
rest at each phase boundary (the pre-grasp), and the phases are given in the trajectory's
points too (`TimedPlan.phases`): the points are the path's configurations without exact
consecutive duplicates, so a path index maps to a point index by counting the kept ones.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.execution.trajectory import TimedTrajectory, default_acceleration_limits, time_parameterize


@dataclass
class TimedPlan:
    result: object  # PlanResult
    trajectory: TimedTrajectory | None = None
    trajectory_error: str = ""
    # The result's phases with their trajectory points and times: name, start, end (path
    # indices), start_point, end_point, start_time, end_time (s)
    phases: list = field(default_factory=list)

    @property
    def success(self) -> bool:
        return bool(self.result.success) and self.trajectory is not None

    @property
    def failure_reason(self) -> str | None:
        if not self.result.success:
            return self.result.failure_reason
        return None if self.trajectory is not None else "trajectory_failed"

    def to_json_dict(self) -> dict:
        """The plan's JSON with the timed `points` (the same data as the ROS message)."""
        data = self.result.to_json_dict()
        if self.trajectory is not None:
            timed = self.trajectory.to_json_dict()
            data["points"] = timed["points"]
            data["duration"] = timed["duration"]
            data["timing_method"] = timed["method"]
            data["phases"] = [dict(p) for p in self.phases]
        else:
            data["points"] = []
            if self.trajectory_error:
                data["trajectory_error"] = self.trajectory_error
        return data


def point_index(path) -> np.ndarray:
    """(P,) the trajectory point of each path configuration: the points are the path without
    exact consecutive duplicates (`time_parameterize` drops them)."""
    q = np.asarray(path)
    keep = np.ones(len(q), bool)
    keep[1:] = np.any(q[1:] != q[:-1], axis=1)
    return np.cumsum(keep) - 1


def time_result(model, result, velocity_scaling=1.0, acceleration_scaling=1.0) -> TimedPlan:
    """Time an existing PlanResult (no timing when it failed), phase by phase."""
    if not result.success:
        return TimedPlan(result)
    phases = result.phases or [{"name": "path", "start": 0, "end": len(result.path) - 1}]
    parts = []
    try:
        for ph in phases:
            parts.append(time_parameterize(result.path[ph["start"]:ph["end"] + 1], model.velocity_limits,
                                           default_acceleration_limits(model), velocity_scaling,
                                           acceleration_scaling, joint_names=model.joint_names))
    except ValueError as exc:
        return TimedPlan(result, None, str(exc))
    traj = parts[0] if len(parts) == 1 else _joined(parts)
    points = point_index(result.path)
    timed_phases = [{**ph, "start_point": int(points[ph["start"]]), "end_point": int(points[ph["end"]]),
                     "start_time": float(traj.time_from_start[points[ph["start"]]]),
                     "end_time": float(traj.time_from_start[points[ph["end"]]])} for ph in result.phases]
    return TimedPlan(result, traj, phases=timed_phases)


def _joined(parts) -> TimedTrajectory:
    """Trajectories one after the other, each starting where (and at rest as) the previous ends:
    the shared point once (with the earlier part's values)."""
    times, pos, vel, acc, offset = [], [], [], [], 0.0
    for k, tr in enumerate(parts):
        first = 0 if k == 0 else 1
        times.append(tr.time_from_start[first:] + offset)
        pos.append(tr.positions[first:])
        vel.append(tr.velocities[first:])
        acc.append(tr.accelerations[first:])
        offset += tr.duration
    methods = list(dict.fromkeys(tr.method for tr in parts))
    note = "; ".join(f"phase {k}: {tr.note}" for k, tr in enumerate(parts) if tr.note)
    return TimedTrajectory(parts[0].joint_names, np.concatenate(times), np.concatenate(pos), np.concatenate(vel),
                           np.concatenate(acc), "+".join(methods), note)


def plan_and_time(planner, start, goal, /, velocity_scaling=1.0, acceleration_scaling=1.0, cancel=None,
                  **overrides) -> TimedPlan:
    """planner.plan(start, goal, cancel=cancel, **overrides), then the time parameterization.

    The first three are positional-only: the overrides may hold a planner key named `planner`."""
    result = planner.plan(start, goal, cancel=cancel, **overrides)
    return time_result(planner.system.model, result, velocity_scaling, acceleration_scaling)
