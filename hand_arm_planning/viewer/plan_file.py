# SPDX-License-Identifier: BSD-3-Clause
"""What the viewer shows of one plan (`PlanView`), read from a file or from a planner result.

A file is the JSON of `hand-arm-plan plan` / `demo` (result + timed `points`) or a bare
trajectory ({"joint_names", "points"}); a file with only `path` or `waypoints` is timed here
with the project's time parameterization. Optional keys the viewer shows when present:
`target_point` [x, y, z], `phases` [{"name", "start", "end"}] (indices into `points`; the
planner's own phases give them as `start_point` / `end_point`),
`roadmap_palm_positions` [[x, y, z], ...], `candidate_poses` [4x4, ...] (world palm poses
of grasp candidates) and a pick's `attachment` (method/pick.py: the held object, carried by the
palm from the close on; with `path_point_index`). Every check raises ValueError naming the file
and the field.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.yamlio import excerpt, listing, number, numbers, read_json, one_line_name

MAX_POINTS = 200_000  # configurations in a file to show or render
MAX_MARKERS = 100_000  # roadmap positions or candidate poses in a file


@dataclass(frozen=True)
class Phase:
    """A named part of the motion: points start..end (inclusive) of the trajectory."""

    name: str
    start: int
    end: int


@dataclass(frozen=True)
class Held:
    """A pick's held object: its name, the palm-to-object transform, the first trajectory point
    it is held at, the last (None: to the end) and where it stays after (its place pose)."""

    name: str
    palm_to_object: np.ndarray
    start: int
    end: int | None = None
    place_pose: np.ndarray | None = None


def held_of(attachment, path_point_index, n_points: int, where: str) -> Held | None:
    """The Held of a result's `attachment` (indices into its path) and its path -> point map."""
    if not attachment:
        return None
    if not isinstance(attachment, dict) or not isinstance(attachment.get("object"), str):
        raise ValueError(f"{where}: attachment must be an object with the held object's name")
    t = np.asarray(attachment.get("palm_to_object"), float) if attachment.get("palm_to_object") is not None else None
    if t is None or t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError(f"{where}: attachment.palm_to_object must be a finite 4x4 matrix")
    index = list(path_point_index or [])

    def point(key):
        i = int(number(attachment[key], f"{where}: attachment.{key}", integer=True, low=0, high=len(index) - 1))
        return int(number(index[i], f"{where}: path_point_index[{i}]", integer=True, low=0, high=n_points - 1))
    if not index:
        raise ValueError(f"{where}: an attachment needs path_point_index (the path -> points map)")
    end = point("until_index") if attachment.get("until_index") is not None else None
    place = None
    if end is not None:
        place = np.asarray(attachment.get("place_pose"), float)
        if place.shape != (4, 4) or not np.all(np.isfinite(place)):
            raise ValueError(f"{where}: attachment.place_pose must be a finite 4x4 matrix")
    return Held(attachment["object"], t, point("from_index"), end, place)


@dataclass
class PlanView:
    """A timed motion of the robot and what goes with it, in the scene's world frame."""

    joint_names: list
    times: np.ndarray  # (T,) seconds from the start, non-decreasing
    positions: np.ndarray  # (T, dof), the model's joint order
    target_point: np.ndarray | None = None
    phases: list = field(default_factory=list)  # Phase
    roadmap_palm_positions: np.ndarray | None = None  # (N, 3)
    candidate_poses: np.ndarray | None = None  # (K, 4, 4)
    candidate_qualities: np.ndarray | None = None  # (K, 2): an object goal's grasps' quality, opposition
    source: str = ""
    held: Held | None = None  # a pick's held object

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    def configuration_at(self, t: float) -> np.ndarray:
        """The configuration at time t (clipped to [0, duration]), linear between points."""
        times, q = self.times, self.positions
        if len(times) == 1 or t <= times[0]:
            return q[0].copy()
        if t >= times[-1]:
            return q[-1].copy()
        i = int(np.searchsorted(times, t, side="right")) - 1
        span = times[i + 1] - times[i]
        s = 0.0 if span <= 0 else (t - times[i]) / span
        return q[i] + s * (q[i + 1] - q[i])

    def held_pose(self, t: float, palm_pose) -> np.ndarray | None:
        """The held object's world pose at time t (palm_pose(q) -> 4x4), None before it is held
        (it stands where the scene has it) or without one."""
        h = self.held
        if h is None or t < self.times[h.start]:
            return None
        if h.end is not None and t >= self.times[h.end]:
            return h.place_pose
        return palm_pose(self.configuration_at(t)) @ h.palm_to_object

    def phase_at(self, t: float) -> Phase | None:
        """The phase whose points hold time t (the last one that does), None outside every phase."""
        found = None
        for p in self.phases:
            if self.times[p.start] <= t <= self.times[p.end]:
                found = p
        return found


def configuration_rows(rows, model, where: str, limit: int = MAX_POINTS) -> np.ndarray:
    """A JSON list of configurations (lists of model.dof numbers) -> (N, dof) array."""
    if not isinstance(rows, list) or len(rows) > limit:
        raise ValueError(f"{where} must be a list of at most {limit:,} configurations")
    dof = model.dof
    return np.array([numbers(r, f"{where}[{i}]", dof) for i, r in enumerate(rows)], float).reshape(-1, dof)


def check_joint_names(data: dict, model, where: str) -> None:
    names = data.get("joint_names")
    if names != model.joint_names:
        missing = [n for n in model.joint_names if not isinstance(names, list) or n not in names]
        extra = [n for n in names if n not in model.joint_names] if isinstance(names, list) else []
        detail = (f"; not in the URDF: {listing(extra)}" if extra else "") + \
                 (f"; missing: {listing(missing)}" if missing else "")
        raise ValueError(f"{where}: joint_names {excerpt(names)} do not match the robot's "
                         f"{len(model.joint_names)} joints ({listing(model.joint_names, 3)}) of URDF "
                         f"{one_line_name(model.urdf_path, 200)}{detail or ' (another order)'}")


def path_of(data, model, where: str) -> np.ndarray:
    """The configurations of a result dict: its `path`, else its `waypoints` (checked)."""
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a JSON object (the output of plan or demo)")
    key = "path" if data.get("path") else "waypoints"
    if not data.get(key):
        raise ValueError(f"{where}: no 'path' or 'waypoints' (a failed plan has nothing to draw)")
    check_joint_names(data, model, where)
    return configuration_rows(data[key], model, f"{where}: {key}")


def read_plan_file(path, model) -> PlanView:
    """The PlanView of a plan or trajectory JSON file (see the module docstring)."""
    where = f"result file {one_line_name(path, 200)}"
    data = read_json(path, "result file")
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a JSON object (the output of plan or demo, or a trajectory)")
    points = data.get("points")
    if points:
        check_joint_names(data, model, where)
        times, positions = _timed_points(points, model, f"{where}: points")
    else:
        if data.get("success") is False:
            reason = data.get("failure_reason") or "no reason given"
            raise ValueError(f"{where}: the plan failed ({excerpt(reason)}): there is no motion to show")
        if data.get("phases"):
            raise ValueError(f"{where}: 'phases' index 'points', and the file has none")
        times, positions = _timed_path(path_of(data, model, where), model, where)
    view = PlanView(list(model.joint_names), times, positions, source=str(path))
    if data.get("target_point") is not None:
        view.target_point = numbers(data["target_point"], f"{where}: target_point", 3)
    view.phases = parse_phases(data.get("phases"), len(times), f"{where}: phases")
    if data.get("roadmap_palm_positions"):
        view.roadmap_palm_positions = _rows(data["roadmap_palm_positions"], 3,
                                            f"{where}: roadmap_palm_positions").reshape(-1, 3)
    if data.get("candidate_poses"):
        poses = _rows(data["candidate_poses"], 16, f"{where}: candidate_poses", flatten=True).reshape(-1, 4, 4)
        view.candidate_poses = poses
    grasps = (data.get("grasp") or {}).get("candidates") if isinstance(data.get("grasp"), dict) else None
    if grasps:  # an object goal's grasps tried: their palm poses, coloured by quality
        if not isinstance(grasps, list) or not all(isinstance(g, dict) for g in grasps):
            raise ValueError(f"{where}: grasp.candidates must be a list of {{palm_pose, quality}}")
        view.candidate_poses = _rows([g.get("palm_pose") for g in grasps], 16, f"{where}: grasp.candidates palm_pose",
                                     flatten=True).reshape(-1, 4, 4)
        quality = numbers([g.get("quality") for g in grasps], f"{where}: grasp.candidates quality", len(grasps))
        opposed = numbers([g.get("opposition", 0.0) for g in grasps], f"{where}: grasp.candidates opposition",
                          len(grasps))
        view.candidate_qualities = np.stack([quality, opposed], axis=1)
    view.held = held_of(data.get("attachment"), data.get("path_point_index"), len(times), where)
    return view


def parse_phases(value, n_points: int, where: str) -> list:
    """[{"name", "start", "end"}, ...] -> [Phase]; indices in [0, n_points), start <= end.

    The planner's timed phases (method/timed_plan.py) carry `start_point` / `end_point`
    (trajectory points) beside `start` / `end` (path indices): the point indices are used then."""
    if value is None:
        return []
    if not isinstance(value, list):
        raise ValueError(f"{where}: expected a list of {{\"name\", \"start\", \"end\"}}, got {excerpt(value)}")
    phases = []
    for i, p in enumerate(value):
        at = f"{where}[{i}]"
        if not isinstance(p, dict):
            raise ValueError(f"{at}: expected an object {{\"name\", \"start\", \"end\"}}, got {excerpt(p)}")
        keys = ("start_point", "end_point") if "start_point" in p or "end_point" in p else ("start", "end")
        missing = [k for k in ("name",) + keys if k not in p]
        if missing:
            raise ValueError(f"{at}: missing {listing(missing)}")
        if not isinstance(p["name"], str) or not p["name"]:
            raise ValueError(f"{at}.name: expected a non-empty string, got {excerpt(p['name'])}")
        start = int(number(p[keys[0]], f"{at}.{keys[0]}", integer=True, low=0, high=n_points - 1))
        end = int(number(p[keys[1]], f"{at}.{keys[1]}", integer=True, low=0, high=n_points - 1))
        if end < start:
            raise ValueError(f"{at}: end {end} is before start {start}")
        phases.append(Phase(p["name"], start, end))
    return phases


def plan_view_from_trajectory(joint_names, trajectory, target_point=None, roadmap_palm_positions=None,
                              candidate_poses=None, phases=None, source: str = "", attachment=None) -> PlanView:
    """A PlanView of a TimedTrajectory (execution/trajectory.py), e.g. the node's last plan."""
    times = np.asarray(trajectory.time_from_start, float)
    view = PlanView(list(joint_names), times, np.asarray(trajectory.positions, float), source=source)
    view.target_point = None if target_point is None else np.asarray(target_point, float).reshape(3)
    if roadmap_palm_positions is not None and len(roadmap_palm_positions):
        view.roadmap_palm_positions = np.asarray(roadmap_palm_positions, float).reshape(-1, 3)
    if candidate_poses is not None and len(candidate_poses):
        view.candidate_poses = np.asarray(candidate_poses, float).reshape(-1, 4, 4)
    view.phases = parse_phases(phases, len(times), "phases")
    view.held = held_of(attachment, getattr(trajectory, "path_point_index", None), len(times), "result")
    return view


def _timed_points(points, model, where):
    if not isinstance(points, list) or len(points) > MAX_POINTS:
        raise ValueError(f"{where} must be a list of at most {MAX_POINTS:,} trajectory points")
    dof = model.dof
    positions = np.empty((len(points), dof))
    times = np.empty(len(points))
    for i, p in enumerate(points):
        if not isinstance(p, dict) or "positions" not in p or "time_from_start" not in p:
            raise ValueError(f"{where}[{i}]: expected an object with 'positions' and 'time_from_start', "
                             f"got {excerpt(p)}")
        positions[i] = numbers(p["positions"], f"{where}[{i}].positions", dof)
        times[i] = number(p["time_from_start"], f"{where}[{i}].time_from_start", low=0)
    back = np.flatnonzero(np.diff(times) < 0)
    if back.size:
        i = int(back[0]) + 1
        raise ValueError(f"{where}[{i}].time_from_start: {times[i]:g} s is before the previous point's "
                         f"{times[i - 1]:g} s")
    return times, positions


def _timed_path(path, model, where):
    from hand_arm_planning.execution.trajectory import default_acceleration_limits, time_parameterize

    if len(path) == 1:
        return np.zeros(1), path
    try:
        traj = time_parameterize(path, model.velocity_limits, default_acceleration_limits(model),
                                 joint_names=model.joint_names)
    except ValueError as exc:
        raise ValueError(f"{where}: the path cannot be timed: {exc}") from None
    return np.asarray(traj.time_from_start, float), np.asarray(traj.positions, float)


def _rows(value, width, where, flatten=False):
    if not isinstance(value, list) or len(value) > MAX_MARKERS:
        raise ValueError(f"{where}: expected a list of at most {MAX_MARKERS:,} entries")
    out = []
    for i, row in enumerate(value):
        if flatten and isinstance(row, list) and row and isinstance(row[0], list):
            row = [x for r in row for x in (r if isinstance(r, list) else [r])]
        out.append(numbers(row, f"{where}[{i}]", width))
    return np.array(out, float).reshape(len(out), width)
