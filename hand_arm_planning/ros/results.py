# SPDX-License-Identifier: BSD-3-Clause
"""What the node says on `~/result` (diagnostic_msgs/DiagnosticStatus): the status names, the
messages, the failure reasons and the key-values of plans, goals, requests and world changes;
and its start-up log.

Each function returns the text and the key-values (a plan: (success, message, values), what
the job queue keeps); `diagnostic_status` makes the message. docs/ros.md lists the keys and
the failure reasons.
"""
from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from hand_arm_planning.ros.conversions import SHOWN
from hand_arm_planning.yamlio import one_line

# Status names: <node name>/<topic> of what the result is about.
PLAN, OBSTACLES, HAND_PRESHAPE = "plan", "obstacles", "hand_preshape"


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.9g}"
    if isinstance(v, (list, tuple, np.ndarray)):
        return ",".join(_fmt(x) for x in v)
    return str(v)


def diagnostic_status(ok: bool, message: str, values: dict, name: str = "hand_arm_planner/plan",
                      hardware_id: str = "") -> DiagnosticStatus:
    """OK or ERROR status; values become key-value pairs (lists comma-separated, None left out)."""
    status = DiagnosticStatus()
    status.level = DiagnosticStatus.OK if ok else DiagnosticStatus.ERROR
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items() if v is not None]
    return status


# --------------------------------------------------------------------------- errors of any input
def internal_error(where: str, exc: BaseException, tb: str) -> tuple[str, str, dict]:
    """(result text, log text, values) of an unexpected exception in callback `where`: an
    excerpt of the exception only (its text may quote a whole hostile message)."""
    text = f"{where}: internal error: {type(exc).__name__}: {one_line(exc, 300)}"
    log = f"{text}\n{tb if len(tb) <= 4000 else tb[:2000] + ' ... ' + tb[-2000:]}"
    return text, log, {"failure_reason": "internal_error", "error": text}


def refused(text: str, field: str | None = None) -> dict:
    """Values of a refused request (~/plan, ~/hand_preshape)."""
    return {"failure_reason": "invalid_request", "error": text, **({"field": field} if field else {})}


def not_plannable(goal, goal_topic: str) -> str:
    """Why ~/plan cannot plan to the latest goal ('' when it can)."""
    if goal is None:
        return f"no goal yet: publish a goal on {goal_topic}, ~/grasp_pose or ~/grasp_poses first"
    return f"the latest goal (#{goal.seq}) was rejected: {goal.error}" if goal.q is None else ""


def goal_rejected(seq: int, error: str, field: str) -> tuple[str, dict]:
    return f"goal #{seq} rejected: {error}", {"goal": seq, "failure_reason": "goal_invalid", "error": error,
                                              "field": field}


# --------------------------------------------------------------------------- plans
def job_label(job) -> str:
    return f"plan {job.id} (goal #{job.payload.seq}, {job.trigger})"


def job_report(job) -> dict:
    """The values of a finished job's result: which plan, goal and trigger, then the plan's."""
    return {"plan": job.id, "goal": job.payload.seq, "trigger": job.trigger, **job.values}


def plan_failed(job, reason: str, error: str, before: dict | None = None, after: dict | None = None,
                label: str | None = None) -> tuple[bool, str, dict]:
    """A failed plan: 'plan <id> (goal #<seq>) failed: <label or reason>: <error>'."""
    msg = f"plan {job.id} (goal #{job.payload.seq}) failed: {label or reason}: {error}"
    return False, msg, {**(before or {}), "failure_reason": reason, "error": error, **(after or {})}


def goal_values(result) -> dict:
    """Result key-values of a grasp goal: the IK branch used, solutions, rejections and, for
    candidates, each one's status ('index:status:reason', ';'-separated) and the one used."""
    out = {}
    info = getattr(result, "goal_info", None) or {}
    if info.get("branch") is not None:
        out["ik_branch"] = info["branch"]
    if info.get("type") == "pose":
        out["ik_solutions"] = info.get("solutions")
        rej = info.get("rejected") or {}
        out["ik_rejected"] = ",".join(f"{k}={v}" for k, v in rej.items())
    cands = getattr(result, "candidates", None) or []
    if cands:
        out["candidates"] = ";".join(f"{c['index']}:{c['status']}:{c.get('reason') or ''}" for c in cands)
        used = [c["index"] for c in cands if c["status"] == "used"]
        if used:
            out["candidate_used"] = used[0]
    return out


def plan_values(request, result) -> tuple[dict, dict]:
    """(base, stats) of a plan's result: where the start came from, the goal's type and
    values; the planner's numbers and the names of where the minimum clearance is."""
    base = {"start_source": request.start_source, "goal_type": request.kind, **goal_values(result)}
    stats = {k: v for k, v in result.stats.items() if isinstance(v, (int, float, np.number, str))}
    return base, stats


def failure_of(job, result) -> tuple[str, str]:
    """(reason, text) of a failed plan; a cancel says who cancelled (preempted, ~/cancel, shutdown)."""
    if result.failure_reason == "cancelled" and job.cancel_reason:
        return job.cancel_kind, f"{job.cancel_reason} ({result.message})"
    return result.failure_reason, result.message


def plan_succeeded(job, timed, base: dict, stats: dict, waypoint_index) -> tuple[bool, str, dict]:
    """A plan and its trajectory: the one-line summary and every value docs/ros.md lists."""
    result, traj = timed.result, timed.trajectory
    summary = (f"{len(traj)} points, {traj.duration:.2f} s trajectory ({traj.method}); "
               f"{stats.get('nodes', 0)} nodes, {stats.get('edges', 0)} edges, "
               f"{stats.get('path_nodes', len(result.waypoints))} waypoints, planned in "
               f"{stats.get('total_time', 0.0):.2f} s; max pointing error "
               f"{stats.get('max_pointing_error', 0.0):.2g} rad")
    if stats.get("min_clearance") is not None:
        summary += (f"; min clearance {stats['min_clearance'] * 1000:.2f} mm "
                    f"({stats.get('min_clearance_link')} - {stats.get('min_clearance_obstacle')})")
    if result.candidates:  # which candidate, and why the others were skipped
        summary += f"; {result.message}"
    elif "ik_branch" in base and job.payload.kind == "pose":
        summary += f"; IK branch {base['ik_branch']}"
    msg = f"plan {job.id} (goal #{job.payload.seq}) ok: {summary}"
    return True, msg, {
        **base, **stats, "points": len(traj), "duration": traj.duration,
        "time_parameterization": traj.method, "target_point": list(result.target_point),
        "waypoint_times": [float(traj.time_from_start[i]) for i in waypoint_index],
        "edge_constrained": list(result.edge_constrained),
        "goal_on_subspace": bool(result.goal_on_subspace),
        # The phases' boundaries as trajectory times (reach, and approach with an approach)
        **{f"phase_{p['name']}_{end}_s": p[f"{end}_time"] for p in timed.phases for end in ("start", "end")}}


# --------------------------------------------------------------------------- the world
def world_changed(update) -> str:
    """The log line of a world change (a live_world.WorldUpdate that changed the world)."""
    c = update.counts
    return (f"world: {len(update.obstacles)} obstacles ({c['added']} added, {c['replaced']} replaced, "
            f"{c['removed']} removed by ~/obstacles), rebuilt in {update.build_ms:.1f} ms")


def world_report(update) -> tuple[bool, str, dict]:
    """The result of one ~/obstacles message: what changed, the world's size, the markers refused."""
    c = update.counts
    summary = (f"{c.get('added', 0)} added, {c.get('replaced', 0)} replaced, "
               f"{c.get('removed', 0)} removed; the world has {update.size} obstacles")
    values = {"obstacles": update.size, **c}
    if not update.errors:
        return True, f"obstacles: {summary}", values
    more = len(update.errors) - SHOWN
    shown = "; ".join(update.errors[:SHOWN]) + (f"; and {more} more" if more > 0 else "")
    text = f"obstacles: {len(update.errors)} marker(s) refused ({summary}): {shown}"
    return False, text, {**values, "failure_reason": "obstacle_invalid", "field": "obstacles", "error": shown}


# --------------------------------------------------------------------------- the start-up log
def loaded(system, cfg, joint_states_topic: str, start_configuration: str, plan_on_goal: bool) -> list[str]:
    """The node's start-up log lines: what was loaded and where plans start from."""
    s, m = system.scene, system.model
    target = ("P_W " + np.array2string(s.target_point, precision=3) if s.target_point is not None
              else "P_W 0.14 m along each goal's line of sight")
    return [f"URDF {m.urdf_path}: {m.dof} joints ({len(system.arm_index)} arm + {len(system.hand_index)} hand)",
            f"scene {s.path} '{s.name}': {len(s.obstacles)} obstacles ({', '.join(o.name for o in s.obstacles)}); "
            f"{target}",
            f"PMD file {cfg.pmd_file}; seed {cfg.seed}, max_time {cfg.max_time} s, constrained {cfg.constrained}, "
            f"use_pmd {cfg.use_pmd}",
            f"start: {joint_states_topic} when received, else scene configuration '{start_configuration}'; "
            f"plan_on_goal {plan_on_goal}"]
