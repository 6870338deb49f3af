# SPDX-License-Identifier: BSD-3-Clause
"""Plan and time in one call: what the CLI (`plan`, `demo`), the ROS node and the benchmarks
use, so a trajectory is made the same way everywhere.

    timed = plan_and_time(planner, start, goal, velocity_scaling=0.5, seed=3, max_time=5.0)
    timed.success, timed.result (PlanResult), timed.trajectory (TimedTrajectory or None)

The planner plans (`HandArmPlanner.plan(start, goal, cancel=..., **overrides)`); a
successful path is timed by `trajectory.time_parameterize` with the URDF velocity limits and
`default_acceleration_limits`, both scaled, an optional jerk limit (`max_jerk`), at rest at
every inner waypoint (the corners of the piecewise-linear joint path, not blended) and at the
start and end of every phase the result has (`result.phases`: a reach and an approach,
method/approach.py). The phases are given in the trajectory's points too (`TimedPlan.phases`,
through `TimedTrajectory.path_point_index`). A timing failure (ValueError) keeps the plan and
sets `trajectory_error`; `failure_reason` is then 'trajectory_failed'.
"""
from __future__ import annotations

from dataclasses import dataclass, field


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
            data["path_point_index"] = timed["path_point_index"]
            data["stop_points"] = timed["stop_points"]
        else:
            data["points"] = []
            if self.trajectory_error:
                data["trajectory_error"] = self.trajectory_error
        return data


def rest_indices(result) -> list:
    """Indices into result.path where the trajectory stops: the inner waypoints (corners) and
    the ends of the result's phases (a list of {"name", "start", "end"} dicts, if it has one)."""
    stops = set(int(i) for i in list(result.waypoint_index)[1:-1])
    for phase in result.phases:
        stops.update(int(phase[k]) for k in ("start", "end") if k in phase)
    return sorted(i for i in stops if 0 <= i < len(result.path))


def time_result(model, result, velocity_scaling=1.0, acceleration_scaling=1.0, max_jerk=None) -> TimedPlan:
    """Time an existing PlanResult (no timing when it failed)."""
    if not result.success:
        return TimedPlan(result)
    try:
        traj = time_parameterize(result.path, model.velocity_limits, default_acceleration_limits(model),
                                 velocity_scaling, acceleration_scaling, joint_names=model.joint_names,
                                 stops=rest_indices(result), max_jerk=max_jerk)
    except ValueError as exc:
        return TimedPlan(result, None, str(exc))
    points = traj.path_point_index
    timed_phases = [{**ph, "start_point": int(points[ph["start"]]), "end_point": int(points[ph["end"]]),
                     "start_time": float(traj.time_from_start[points[ph["start"]]]),
                     "end_time": float(traj.time_from_start[points[ph["end"]]])} for ph in result.phases]
    return TimedPlan(result, traj, phases=timed_phases)


def plan_and_time(planner, start, goal, /, velocity_scaling=1.0, acceleration_scaling=1.0, cancel=None,
                  max_jerk=None, **overrides) -> TimedPlan:
    """planner.plan(start, goal, cancel=cancel, **overrides), then the time parameterization.

    The first three are positional-only: the overrides may hold a planner key named `planner`."""
    result = planner.plan(start, goal, cancel=cancel, **overrides)
    return time_result(planner.system.model, result, velocity_scaling, acceleration_scaling, max_jerk)
