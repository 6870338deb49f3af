# SPDX-License-Identifier: BSD-3-Clause
"""The `hand-arm-plan` command (also `python -m hand_arm_planning`)."""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import textwrap
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

import hand_arm_planning
from hand_arm_planning import __version__
from hand_arm_planning.cli.bench import add_bench_command
from hand_arm_planning.cli.paths import check_output_file, check_output_folder, is_file
from hand_arm_planning.cli.pmd_commands import add_pmd_commands
from hand_arm_planning.cli.robot_commands import add_robot_commands
from hand_arm_planning.cli.render import render_animation, render_snapshots
from hand_arm_planning.viewer.plan_file import path_of
from hand_arm_planning.method.constraint import SIGHT_DISTANCE
from hand_arm_planning.method.goals import GraspGoal, ObjectGoal
from hand_arm_planning.method.parameters import PARAMETERS, VIEWER_LIGHTINGS, describe_parameters
from hand_arm_planning.robot.scene import MAX_LENGTH, joint_values, parse_obstacles
from hand_arm_planning.robot.transforms import quaternion_rotation
from hand_arm_planning.yamlio import (excerpt, listing, load_yaml, numbers, one_line, one_line_name, parse_json,
                                      read_json)

# The planner stack (robot.system, method.planner, method.timed_plan: python-fcl, the URDF and
# the compiled kernels) costs seconds to import, so the commands that plan import it when they
# run: `--help`, `info --help` and the pmd commands start without it.


def _system(args, plan=None):
    """The system of the command's --robot, --urdf, --scene and --collision-config; a plan
    (check-trajectory, render, view: the file's parsed JSON, or its path) gives the scene and
    robot it was planned in where none of them is given (`plan` writes them into the file)."""
    from hand_arm_planning.robot.system import load_system

    robot, scene = getattr(args, "robot", None), getattr(args, "scene", None)
    given = [getattr(args, k, None) for k in ("robot", "urdf", "scene", "collision_config")]
    if plan is not None and not any(given):
        if not isinstance(plan, dict):
            from hand_arm_planning.yamlio import read_json

            try:
                plan = read_json(plan, "trajectory")
            except ValueError:
                plan = None  # the command reads it again and says what is wrong
        if isinstance(plan, dict):
            files = [plan.get(k) for k in ("robot", "scene")]
            if all(isinstance(f, str) and Path(f).is_file() for f in files):
                robot, scene = files
    return load_system(urdf=getattr(args, "urdf", None), scene=scene,
                       collision_config=getattr(args, "collision_config", None), robot=robot)


def cmd_info(args) -> int:
    """Print the robot's joints and check the scene's named configurations."""
    system = _system(args)
    m, scene = system.model, system.scene
    print(f"robot {m.name} from {m.urdf_path}: {m.dof} actuated joints")
    print(f"  {'joint':<22}{'lower [deg]':>12}{'upper [deg]':>12}{'max vel [deg/s]':>17}")
    for i, n in enumerate(m.joint_names):
        print(f"  {n:<22}{np.degrees(m.lower[i]):>12.1f}{np.degrees(m.upper[i]):>12.1f}"
              f"{np.degrees(m.velocity_limits[i]):>17.1f}")
    mimics = [j for j in m.joints if j.mimic]
    print("  mimic joints: " + ", ".join(f"{j.name} = {j.multiplier:g} * {j.mimic}" for j in mimics))
    print(f"scene {scene.name} from {scene.path}: {len(scene.obstacles)} obstacles "
          f"({', '.join(o.name for o in scene.obstacles)})")
    ok = True
    for name, q in scene.configurations.items():
        problem = system.checker.describe(q)
        sight = system.sight_pose(q)
        p = sight[:3, 3] + SIGHT_DISTANCE * sight[:3, 0]
        print(f"  configuration {name}: {'valid' if not problem else 'INVALID: ' + problem}; "
              f"point P at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m")
        ok &= not problem
    return 0 if ok else 1


def _load_configuration(system, value, what):
    """A scene configuration name, an inline JSON object {joint: radians} or a JSON file of one."""
    flag = f"--{what}"
    if value.lstrip().startswith("{"):  # inline JSON first: it can be longer than a file name may be
        return joint_values(system.model, parse_json(value, f"{flag} (inline JSON)"), flag)
    if value in system.scene.configurations:
        return system.scene.configuration(value)
    if value.endswith(".json") or is_file(value):
        return joint_values(system.model, read_json(value, f"{flag} file"), f"{flag} file {one_line_name(value, 200)}")
    raise ValueError(f"{flag}: {excerpt(value)} is neither a configuration of scene {system.scene.name} "
                     f"({listing(sorted(system.scene.configurations), 10)}), a JSON file nor an inline JSON "
                     "object {\"joint_name\": radians, ...}")


def _goal_pose(values) -> np.ndarray:
    """`--goal-pose X Y Z QX QY QZ QW` -> the 4x4 palm pose (quaternion normalised)."""
    labels = ("X", "Y", "Z", "QX", "QY", "QZ", "QW")
    v = []
    for label, text in zip(labels, values):
        try:
            x = float(text)
        except ValueError:
            raise ValueError(f"--goal-pose {label}: not a number: {excerpt(text)}") from None
        if not np.isfinite(x):
            raise ValueError(f"--goal-pose {label}: not finite: {excerpt(text)}")
        v.append(x)
    big = [f"{label}={x:g}" for label, x in zip(labels, v[:3]) if abs(x) > MAX_LENGTH]
    if big:
        raise ValueError(f"--goal-pose: {', '.join(big)} m is beyond the limit of {MAX_LENGTH:g} m")
    pose = np.eye(4)
    pose[:3, :3] = quaternion_rotation(v[3:], "--goal-pose QX QY QZ QW")
    pose[:3, 3] = v[:3]
    return pose


def _preshape(system, value, flag="--preshape"):
    """`--preshape` (or `--pregrasp`): None/'default', a scene configuration name (its hand
    joints), inline JSON or a YAML/JSON file {hand_joint: radians} with all the hand joints."""
    if value is None or value == "default":
        return None
    names = system.hand_joint_names
    if value.lstrip().startswith("{"):
        data, where = parse_json(value, f"{flag} (inline JSON)"), flag
    elif value in system.scene.configurations:
        q = system.scene.configuration(value)
        return {n: float(q[i]) for n, i in zip(names, system.hand_index)}
    elif is_file(value):
        data, where = load_yaml(value, f"{flag} file"), f"{flag} file {one_line_name(value, 200)}"
    else:
        raise ValueError(f"{flag}: {excerpt(value)} is neither 'default', a configuration of scene "
                         f"{system.scene.name} ({listing(sorted(system.scene.configurations), 10)}), a file "
                         "nor an inline JSON object {\"hand_joint\": radians, ...}")
    return system.model.joint_values(data, where, names, limits=True, kind="hand joint")


def _extra_obstacles(value):
    """`--obstacles FILE.yaml`: a YAML list in the scene's obstacle format."""
    path = Path(value)
    data = load_yaml(path, "--obstacles file")
    where = f"--obstacles file {one_line_name(value, 200)}"
    if not isinstance(data, list):
        raise ValueError(f"{where}: expected a YAML list of obstacles in the scene's format "
                         f"(- {{name: box1, type: box, size: [x, y, z], xyz: [...]}}), got "
                         f"{'an empty file' if data is None else excerpt(data)}")
    return parse_obstacles(data, where, path.parent)


def cmd_plan(args) -> int:
    """Plan from the start to the goal (a configuration, a palm pose with --goal-pose, or an
    object to pick with --object) and write the result as JSON."""
    from hand_arm_planning.method.planner import HandArmPlanner, PlannerConfig
    from hand_arm_planning.method.timed_plan import plan_and_time

    out = check_output_file(args.out, "--out")
    given = [flag for flag, v in (("--goal", args.goal), ("--goal-pose", args.goal_pose), ("--object", args.object))
             if v is not None]
    if len(given) > 1:
        raise ValueError(f"give one of --goal, --goal-pose and --object, not {' and '.join(given)}")
    if args.preshape is not None and args.object is not None:
        raise ValueError("--preshape goes with --goal-pose (an --object's grasps have their own preshapes)")
    if args.preshape is not None and args.goal_pose is None:
        raise ValueError("--preshape goes with --goal-pose (a --goal configuration has its own hand joints)")
    if args.pregrasp is not None and args.approach is None:
        raise ValueError("--pregrasp goes with --approach D (the pre-grasp hand of the approach)")
    if args.approach is not None and not (np.isfinite(args.approach) and args.approach >= 0):
        raise ValueError(f"--approach must be a finite distance >= 0 (m), got {args.approach}")
    pose = _goal_pose(args.goal_pose) if args.goal_pose is not None else None
    system = _system(args)
    planner = HandArmPlanner(system, PlannerConfig.from_yaml(args.config))
    if args.obstacles is not None:
        planner.scene.add_obstacles(_extra_obstacles(args.obstacles))
    start = _load_configuration(system, args.start, "start")
    pregrasp = _preshape(system, args.pregrasp, "--pregrasp")
    if args.object is not None and pregrasp is not None:
        raise ValueError("--pregrasp goes with --goal or --goal-pose (an --object's grasps open by pregrasp_open)")
    if pose is None and pregrasp is not None:  # a configuration goal: its pose, its hand as the preshape
        q = _load_configuration(system, "goal" if args.goal is None else args.goal, "goal")
        hand = {n: float(q[i]) for n, i in zip(system.hand_joint_names, system.hand_index)}
        goal = GraspGoal(system.kinematics.palm_pose(q), hand, args.approach, pregrasp)
    elif pose is not None:
        goal = GraspGoal(pose, _preshape(system, args.preshape), args.approach, pregrasp)
    elif args.object is not None:
        names = [o.name for o in planner.scene.obstacles]
        if args.object not in names:
            raise ValueError(f"--object: unknown object {args.object!r}; the world's obstacles are {names}")
        goal = ObjectGoal(args.object)
    else:
        if args.goal is None and "goal" not in system.scene.configurations:
            raise ValueError(f"scene {system.scene.name} has no 'goal' configuration (it has "
                             f"{sorted(system.scene.configurations)}): give --goal or --goal-pose")
        goal = _load_configuration(system, "goal" if args.goal is None else args.goal, "goal")
    overrides = {}
    if args.no_constraint:
        overrides["constrained"] = False
    if args.no_pmd:
        overrides["use_pmd"] = False
    for key in ("seed", "max_time", "pmd_file", "cloudsize", "k_neighbors"):
        if getattr(args, key) is not None:
            overrides[key] = getattr(args, key)
    if args.approach is not None:
        overrides["approach_distance"] = args.approach
    if args.close:
        overrides["close"] = True
    if args.lift is not None:
        overrides["close"], overrides["lift_distance"] = True, args.lift
    if args.place is not None:
        overrides["close"], overrides["place_pose"] = True, [float(v) for v in args.place]
    roadmap = None
    if args.roadmap is not None:
        from hand_arm_planning.method.roadmap_file import PlannerRoadmapFile

        log = SimpleNamespace(info=lambda m: None, warning=lambda m: print(f"note: {m}", file=sys.stderr))
        roadmap = PlannerRoadmapFile(args.roadmap, planner, log, "--roadmap")
    timed = plan_and_time(planner, start, goal, **overrides)
    result = timed.result
    if roadmap is not None:
        if roadmap.save():
            nodes, edges = planner.roadmaps.size
            print(f"roadmap: {result.stats.get('roadmap', 'built')}"
                  + (f" ({result.stats['roadmap_file']})" if "roadmap_file" in result.stats else "")
                  + f"; {nodes} nodes and {edges} certified edges saved to {args.roadmap}", file=sys.stderr)
    out.parent.mkdir(parents=True, exist_ok=True)
    data = timed.to_json_dict()
    # Where it was planned: check-trajectory, render and view take them when not told.
    data["robot"], data["scene"] = str(system.robot.path), str(Path(system.scene.path).resolve())
    out.write_text(json.dumps(data, indent=1))
    s = result.stats
    if timed.success:
        branch = result.goal_info.get("branch") if pose is not None else None
        print(f"success: {s['nodes']} nodes, {s['edges']} edges, sampling {s['sampling_time']:.3f} s, "
              f"total {s['total_time']:.3f} s, path length {s['path_length']:.3f}, "
              f"{len(result.waypoints)} waypoints, max pointing error {s['max_pointing_error']:.2e} rad"
              f"{_clearance_text(s)}, target object {s.get('target_object') or 'none'} "
              f"({s.get('target_object_from', 'none')})"
              + (f", approach from path index {result.phases[1]['start']}" if len(result.phases) > 1 else "")
              + (f", picks {result.attached_object!r} with {len(result.contacts)} contacts ("
                 + ", ".join(c["finger"] for c in result.contacts) + ")" if result.attached_object else "")
              + (f", IK branch {branch}" if branch is not None else "")
              + (f", grasp {result.grasp['rank']} of {result.grasp['accepted']} for {result.grasp['object']!r} "
                 f"(quality {result.grasp['quality']:.3g}, {result.grasp['tried']} tried)" if result.grasp else "")
              + f" -> {out}")
        return 0
    print(f"failure ({timed.failure_reason}): {one_line(result.message or timed.trajectory_error)} -> {out}",
          file=sys.stderr)
    return 1


def cmd_grasps(args) -> int:
    """Generate the grasps of an obstacle of the scene (method/grasps.py): palm poses around it,
    preshapes on the PMD subspace closed along the PMDs and the finger joints until contact,
    kept where the thumb opposes another finger, scored by the Ferrari-Canny epsilon of the
    contacts and filtered by reachability, collision with the margins and a free approach;
    write the candidates ranked by quality, then opposition (palm pose, preshape, closing
    motion, closed hand, quality, opposition, contacts) and the rejected ones with their
    reasons as JSON. Exit 1 when none is accepted."""
    from hand_arm_planning.hand.pmd import load_pmd_for, resolve_pmd_path
    from hand_arm_planning.method.grasps import generate_grasps
    from hand_arm_planning.method.planner import PlannerConfig

    out = check_output_file(args.out, "--out")
    if args.count is not None and args.count < 1:
        raise ValueError(f"--count must be at least 1, got {args.count}")
    system = _system(args)
    cfg = PlannerConfig.from_yaml(args.config).for_robot(system.robot)
    names = [o.name for o in system.scene.obstacles]
    if args.object not in names:
        raise ValueError(f"--object: unknown object {args.object!r}; the world's obstacles are {names}")
    start = _load_configuration(system, args.start, "start")
    pmd = load_pmd_for(resolve_pmd_path(cfg.pmd_file), system.hand_joint_names)
    t0 = time.perf_counter()
    grasps = generate_grasps(system, args.object, pmd, padding=cfg.padding, contact_tolerance=cfg.contact_tolerance,
                             friction=cfg.grasp_friction, count=args.count, start=start)
    seconds = time.perf_counter() - t0
    data = {**grasps.to_json(), "seconds": seconds}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=1))
    counts = ", ".join(f"{n} {r}" for r, n in sorted(grasps.rejected_counts().items(), key=lambda kv: -kv[1]))
    best = (f"best quality {grasps.candidates[0].quality:.3g}, opposition {grasps.candidates[0].opposition:.2f}"
            if grasps.candidates else "none accepted")
    print(f"{len(grasps.candidates)} grasps of {args.object!r} ({best}) in {seconds:.3f} s; rejected: "
          f"{counts or 'none'} -> {out}")
    return 0 if grasps.candidates else 1


def _clearance_text(stats) -> str:
    """', min clearance 0.0123 m (link <-> obstacle)' when the stats have it, else ''."""
    if stats.get("min_clearance") is None:
        return ""
    pair = " <-> ".join(str(stats[k]) for k in ("min_clearance_link", "min_clearance_obstacle") if stats.get(k))
    return f", min clearance {stats['min_clearance']:.4f} m" + (f" ({pair})" if pair else "")


def cmd_demo(args) -> int:
    """Plan the paper's two-can task with the constraint; write the trajectory, snapshots, the
    trajectory's profile (profile.png) and statistics."""
    from hand_arm_planning.method.planner import HandArmPlanner, PlannerConfig
    from hand_arm_planning.method.timed_plan import plan_and_time

    out = check_output_folder(args.out, "--out")
    system = _system(args)
    planner = HandArmPlanner(system, PlannerConfig.from_yaml(args.config))
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    overrides = {k: v for k, v in (("seed", args.seed), ("max_time", args.max_time)) if v is not None}
    seed = overrides.get("seed", planner.config.seed)
    print(f"planning {system.scene.name}: start -> goal with PMD fingers and the palm constraint (seed {seed})")
    timed = plan_and_time(planner, start, goal, **overrides)
    result, data = timed.result, timed.to_json_dict()
    out.mkdir(parents=True, exist_ok=True)
    (out / "trajectory.json").write_text(json.dumps(data, indent=1))
    summary = {"success": result.success, "failure_reason": result.failure_reason, "message": result.message,
               **result.stats, "trajectory_duration": data.get("duration"), "seed": seed,
               "scene": system.scene.name}
    (out / "result.json").write_text(json.dumps(summary, indent=1))
    if not timed.success:
        print(f"failure ({timed.failure_reason}): {one_line(result.message or timed.trajectory_error)}",
              file=sys.stderr)
        return 1
    times = [p["time_from_start"] for p in data["points"]]
    idx = render_snapshots(system, result.path, out / "snapshots.png", result.target_point)
    from hand_arm_planning.cli.render import render_profile
    from hand_arm_planning.execution.trajectory import default_acceleration_limits

    render_profile(timed.trajectory, system.model.velocity_limits, default_acceleration_limits(system.model),
                   out / "profile.png", system.kinematics.arm_joint_names, getattr(result, "phases", None))
    s = result.stats
    print(f"success: {s['nodes']} nodes, sampling {s['sampling_time']:.2f} s, total {s['total_time']:.2f} s")
    print(f"path: {len(result.waypoints)} waypoints, length {s['path_length']:.2f} (weighted joint space), "
          f"palm {s['palm_path_length']:.2f} m, max pointing error {s['max_pointing_error']:.1e} rad")
    print(f"trajectory: {len(times)} points, {data['duration']:.2f} s ({data['timing_method']})")
    print(f"wrote {out / 'trajectory.json'}, {out / 'snapshots.png'} ({len(idx)} snapshots), {out / 'profile.png'}, "
          f"{out / 'result.json'}")
    return 0


def cmd_check_trajectory(args) -> int:
    """Check a timed trajectory (JSON: joint_names and points with positions, velocities, optional
    accelerations and time_from_start, e.g. what `plan` or `demo` writes) the way a joint trajectory
    controller runs it: velocity/acceleration (and jerk) limits under the cubic and quintic
    interpolation between the points, the pointing constraint on the constrained edges, start
    and goal (the grasp point: the end of the approach, else of the reach). A plan file's phases
    are checked each by its own rules, with the margins the planner used (from the file's config
    and the scene): reach and approach (the approach on the grasp's line of sight), close (its
    contacts, no penetration), lift, carry and place (the held object's clearance, the lift's and
    put-down's straight lines), release and retreat (around the placed object); collision and
    margins at sub-steps of both interpolations in each phase's world. A file without phases is
    checked as one motion, its last point the goal (an info line says what was skipped). Exit 0:
    every check passed; 1: a check failed (the first reason on the last line; a phase's reason
    names the phase and the point); 2: the file or an option is bad."""
    from hand_arm_planning.method.trajectory_check import check_trajectory
    from hand_arm_planning.yamlio import read_json

    data = read_json(args.file, "trajectory")
    system = _system(args, data)
    configs = system.scene.configurations
    start = _load_configuration(system, args.start, "start") if args.start else (
        system.scene.configuration("start") if "start" in configs else None)
    goal_info = data.get("goal_info") if isinstance(data, dict) and isinstance(data.get("goal_info"), dict) else {}
    # A pose or an object's goal is the file's own grasp, not the scene's goal configuration.
    goal = _load_configuration(system, args.goal, "goal") if args.goal else (
        system.scene.configuration("goal") if "goal" in configs and goal_info.get("type") != "pose" else None)
    for flag, value in (("--velocity-scaling", args.velocity_scaling), ("--acceleration-scaling",
                                                                        args.acceleration_scaling)):
        if not (np.isfinite(value) and 0 < value <= 1):
            raise ValueError(f"{flag} must be in (0, 1], got {value}")
    if not (np.isfinite(args.max_jerk) and args.max_jerk >= 0):
        raise ValueError(f"--max-jerk must be >= 0 (0: not checked), got {args.max_jerk}")
    if args.padding is not None and not (np.isfinite(args.padding) and args.padding >= 0):
        raise ValueError(f"--padding must be >= 0 m, got {args.padding}")
    report = check_trajectory(system, data, start, goal, args.velocity_scaling, args.acceleration_scaling,
                              args.max_jerk or None, args.substeps, args.padding,
                              where=f"trajectory {one_line_name(args.file, 200)}")
    for line in report.lines():
        print(line)
    if not report.ok:
        print(f"check-trajectory: {report.reason}", file=sys.stderr)
        return 1
    return 0


def numba_cache_files() -> list:
    """The on-disk numba cache of this package's kernels (index files, *.nbi): next to the
    modules (their __pycache__) when the package folder is writable, as after `make setup`
    (pip -e) or `colcon build` (in install/ or, with --symlink-install, the source tree); in
    NUMBA_CACHE_DIR when that is set."""
    root = os.environ.get("NUMBA_CACHE_DIR") or str(Path(hand_arm_planning.__file__).parent)
    return sorted(Path(root).rglob("*.nbi"))


def cmd_warmup(args) -> int:
    """Compile every cached kernel with the types a plan uses (or load them, when the cache is
    warm): the kernels' own warm-ups, then seeded plans of the demo task and of the iiwa's
    two-can task (the numeric IK) to a configuration and to a palm pose, timed as the node
    times them. `make setup` runs it, so that the first
    `hand-arm-plan demo` and a started node load machine code instead of compiling it."""
    from hand_arm_planning.method.planner import HandArmPlanner, PlannerConfig
    from hand_arm_planning.method.timed_plan import plan_and_time
    from hand_arm_planning.robot import ik
    from hand_arm_planning.robot.kernels import warmup as kernel_warmup

    before = {p: p.stat().st_mtime for p in numba_cache_files()}
    t0 = time.perf_counter()
    kernel_warmup.warm_up()
    ik.warm_up()
    from hand_arm_planning.resources import data_path
    from hand_arm_planning.robot.system import load_system

    # The demo task, then the iiwa's (the numeric IK's kernels, with the types a plan passes).
    for system in (_system(args), load_system(scene=data_path("config/scenes/iiwa_two_cans.yaml"))):
        planner = HandArmPlanner(system, PlannerConfig.from_yaml(args.config))
        start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
        hand = {n: float(goal[i]) for n, i in zip(system.hand_joint_names, system.hand_index)}
        for target in (goal, GraspGoal(system.palm_pose(goal), hand)):
            timed = plan_and_time(planner, start, target, seed=1, max_time=60)
            if not timed.success:
                print(f"warmup: a plan failed ({timed.failure_reason}): {one_line(timed.result.message)}",
                      file=sys.stderr)
                return 1
    after = numba_cache_files()
    written = [p for p in after if before.get(p) != p.stat().st_mtime]
    print(f"warmup: {time.perf_counter() - t0:.1f} s; numba cache {len(after)} kernels in "
          f"{os.environ.get('NUMBA_CACHE_DIR') or Path(__file__).parents[1]}, {len(written)} compiled now")
    return 0


MAX_SNAPSHOTS = 100  # render --count


def cmd_render(args) -> int:
    """Draw a planned trajectory (the JSON of `plan` or `demo`) as snapshots along the path."""
    if not 1 <= args.count <= MAX_SNAPSHOTS:
        raise ValueError(f"--count must be in [1, {MAX_SNAPSHOTS}], got {args.count}")
    check_output_file(args.out, "--out")
    if args.gif:
        check_output_file(args.gif, "--gif")
    data = read_json(args.file, "trajectory")
    system = _system(args, data)
    where = f"trajectory {one_line_name(args.file, 200)}"
    path = path_of(data, system.model, where)
    target = data.get("target_point")
    if target is not None:
        target = numbers(target, f"{where}: target_point", 3)
    phases = data.get("phases") or None  # a plan's phases; a pick's held object (attachment) drawn carried
    if phases is not None and not (isinstance(phases, list) and all(
            isinstance(p, dict) and isinstance(p.get("start"), int) and not isinstance(p.get("start"), bool)
            for p in phases)):
        raise ValueError(f"{where}: phases must be a list of {{name, start, end}} with integer path indices")
    attachment = data.get("attachment") or None
    if attachment is not None and not isinstance(attachment, dict):
        raise ValueError(f"{where}: attachment must be a mapping")
    try:
        render_snapshots(system, path, args.out, target, count=args.count, phases=phases, attachment=attachment)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    print(f"wrote {args.out}")
    if args.gif:
        render_animation(system, path, args.gif, target, attachment=attachment)
        print(f"wrote {args.gif}")
    return 0


def cmd_view(args) -> int:
    """Serve a 3-D page of a planned result in the browser (viser): the robot, the obstacles, P_W
    and the goal's line of sight, the palm path (by phase, where the file has `phases`), the
    roadmap's palm positions and grasp candidates where the file has them; a time slider and
    play/pause. It plays in a loop when opened; --time T opens it paused at T seconds."""
    from hand_arm_planning.viewer.plan_file import read_plan_file
    from hand_arm_planning.viewer.scene_view import PlanViewer, check_port

    check_port(args.host, args.port)  # before loading anything: a taken port costs one line
    system = _system(args, args.file)
    plan = read_plan_file(args.file, system.model)
    if args.time is not None and not (np.isfinite(args.time) and 0 <= args.time <= plan.duration):
        raise ValueError(f"--time {args.time:g}: must be in [0, {plan.duration:.3f}] s (the plan's duration)")
    viewer = PlanViewer(system, args.host, args.port, title=f"hand-arm-plan view {Path(args.file).name}",
                        lighting=args.lighting)
    viewer.set_plan(plan, args.time)
    state = "playing in a loop" if args.time is None else f"paused at {args.time:g} s"
    print(f"serving {one_line_name(args.file, 200)} ({len(plan.times)} points, {plan.duration:.2f} s, {state}) at "
          f"{viewer.url} (Ctrl-C to stop)", flush=True)
    try:
        while True:  # short sleeps: Ctrl-C may reach one of viser's threads, and the main thread
            time.sleep(0.2)  # raises KeyboardInterrupt only once it wakes (a sleep(3600) hung for an hour)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    return 0


def planner_option(parser, flag: str, key: str, kind) -> None:
    """An option overriding planner parameter `key`, its help text from the parameter schema."""
    p = PARAMETERS[key]
    extra = [f"schema default {p.default!r}" if isinstance(p.default, str) else f"schema default {p.default:g}"]
    if p.range_text():
        extra.append(f"range {p.range_text()}")
    text = f"{p.description} (default: the --config file's; {', '.join(extra)})"
    parser.add_argument(flag, type=kind, help=text.replace("%", "%%"))


NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)(e[-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


CONFIG_HELP = ("planner parameters YAML: a ROS parameters file, or a sectioned one (planner: {roadmap: ..., grasp: "
               "...}, as config/planner_sections.yaml); default: the installed config/planner.yaml")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hand-arm-plan",
        description="Reach-to-grasp planning for an arm with an anthropomorphic hand (PMDs + palm constraint + "
        "PRM); the reference robot, a TX90 with a SAH hand, unless --robot names another.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    def files(p):
        p.add_argument("--robot", help="robot file YAML (default: the installed config/robots/tx90_sah.yaml; "
                       "docs/robots.md)")
        p.add_argument("--urdf", help="robot URDF instead of the robot file's urdf")
        p.add_argument("--scene", help="scene YAML (default: the installed config/scenes/two_cans.yaml)")
        p.add_argument("--collision-config", help="allowed collision pairs YAML instead of the robot file's "
                       "allowed_pairs")

    p = sub.add_parser("info", help="print the robot's joints and check the scene's configurations",
                       description=cmd_info.__doc__)
    files(p)
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("demo", help="the main job: plan the paper's two-can task, write trajectory and pictures",
                       description=cmd_demo.__doc__)
    files(p)
    p.add_argument("--config", help=CONFIG_HELP)
    planner_option(p, "--seed", "seed", int)
    planner_option(p, "--max-time", "max_time", float)
    p.add_argument("--out", default="demo_out", help="output folder (default demo_out)")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("warmup", help="compile the numba kernels once (make setup runs it: the first plan then "
                       "loads them)", description=cmd_warmup.__doc__)
    files(p)
    p.add_argument("--config", help=CONFIG_HELP)
    p.set_defaults(func=cmd_warmup)

    p = sub.add_parser("grasps", help="the ranked grasps of an obstacle (quality, contacts, why others were "
                       "rejected) as JSON", description=cmd_grasps.__doc__)
    files(p)
    p.add_argument("--object", required=True, metavar="NAME", help="an obstacle of the scene")
    p.add_argument("--count", type=int, help="keep the best N (default: all accepted)")
    p.add_argument("--start", default="start", help="start configuration: the reach cost's reference (default: "
                   "the scene's 'start')")
    p.add_argument("--config", help=CONFIG_HELP)
    p.add_argument("--out", required=True, help="output JSON")
    p.set_defaults(func=cmd_grasps)

    p = sub.add_parser("check-trajectory", help="check a timed trajectory as a controller would run it "
                       "(limits between the points, collision, pointing, start/goal; a plan's phases each by its "
                       "own rules); exit 1 on a failure",
                       description=cmd_check_trajectory.__doc__)
    files(p)
    p.add_argument("file", help="trajectory JSON (joint_names, points), e.g. from `plan` or `demo`")
    p.add_argument("--start", help="start configuration (scene name, JSON file or inline JSON; default: the "
                   "scene's 'start' if it has one)")
    p.add_argument("--goal", help="goal configuration, checked at the grasp point (the end of the approach, else "
                   "of the reach; without phases the last point); default: the scene's 'goal' if it has one")
    p.add_argument("--velocity-scaling", type=float, default=1.0, help="share of the URDF velocity limits (default 1)")
    p.add_argument("--acceleration-scaling", type=float, default=1.0,
                   help="share of the default acceleration limits, arm 5 and hand 10 rad/s^2 (default 1)")
    p.add_argument("--max-jerk", type=float, default=0.0, help="jerk limit [rad/s^3] for every joint (default 0: "
                   "not checked)")
    p.add_argument("--substeps", type=int, default=10, help="samples per segment for the collision check "
                   "(default 10)")
    p.add_argument("--padding", type=float, help="safety margin [m] in every phase (default: the file's config, "
                   "else 0.005)")
    p.set_defaults(func=cmd_check_trajectory)

    p = sub.add_parser("render", help="draw a planned trajectory as snapshots (PNG, optional GIF)",
                       description=cmd_render.__doc__)
    files(p)
    p.add_argument("file", help="the JSON written by `plan` or `demo`")
    p.add_argument("--out", required=True, help="output PNG")
    p.add_argument("--count", type=int, default=6, help="number of snapshots (default 6)")
    p.add_argument("--gif", help="also write an animated GIF here")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("view", help="look at a plan in 3-D in the browser: robot, world, line of sight, playback",
                       description=cmd_view.__doc__)
    files(p)
    p.add_argument("file", help="the JSON written by `plan` or `demo` (trajectory.json), or a trajectory")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1; 0.0.0.0 for "
                   "every interface)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080)")
    p.add_argument("--time", type=float, help="open paused at this time [s] instead of playing in a loop")
    p.add_argument("--lighting", choices=VIEWER_LIGHTINGS, default="environment",
                   help="environment (default: an environment map) or plain (the default lights alone: for a "
                   "browser without a GPU, where software WebGL spends seconds on the map)")
    p.set_defaults(func=cmd_view)

    add_bench_command(sub)  # cli/bench/

    p = sub.add_parser("plan", help="plan a reach-to-grasp motion and write it as JSON",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description=textwrap.fill(" ".join(cmd_plan.__doc__.split()) + " START/GOAL: a configuration "
                                                 "name of the scene, a JSON file or an inline JSON object "
                                                 "{joint_name: radians}.", 100),
                       epilog="The --config file sets every planner parameter (the options above override a few):\n\n"
                              + describe_parameters(node=False).replace("%", "%%"))
    files(p)
    p.add_argument("--start", default="start", help="start configuration (default: the scene's 'start')")
    p.add_argument("--goal", help="goal configuration (default: the scene's 'goal')")
    p.add_argument("--roadmap", metavar="FILE", help="a static cell's roadmap: start from FILE's kept roadmap where it "
                   "exists and matches (the robot, world, P_W, margins and roadmap parameters; else a note says what "
                   "differs and the roadmap is built afresh), then save the kept roadmap to FILE (a file that is "
                   "not a roadmap, or is truncated or corrupt, is left as it is)")
    p.add_argument("--object", metavar="NAME", help="instead of --goal: pick this obstacle of the world: its grasps "
                   "generated and ranked by quality (method/grasps.py), the best grasp_count tried in order (with "
                   "--approach D --close --lift H as for a palm pose); the JSON gains `grasp`")
    p.add_argument("--goal-pose", nargs=7, metavar=("X", "Y", "Z", "QX", "QY", "QZ", "QW"),
                   help="instead of --goal: the palm (sah_palm) pose in the scene's world frame, position in m "
                        "and quaternion (normalised here; zero or non-finite is an error); the arm goal is the "
                        "collision-free IK solution nearest the start")
    p.add_argument("--preshape", help="with --goal-pose: the hand preshape: 'default' (the default), a scene "
                   "configuration name (its hand joints), a YAML/JSON file or inline JSON {hand_joint: radians} "
                   "of all 13 hand joints")
    p.add_argument("--approach", type=float, metavar="D",
                   help="approach: plan to the pre-grasp D m back along the goal's line of sight, then move the "
                        "palm straight in (the approach_distance parameter; 0: the direct reach)")
    p.add_argument("--pregrasp", help="with --approach: the pre-grasp hand, as --preshape ('default': the "
                   "preshape opened by pregrasp_open). With a --goal configuration the goal becomes its palm pose "
                   "and hand (the IK solution nearest the start)")
    p.add_argument("--close", action="store_true", help="pick: after the approach close the fingers on the target "
                   "object until each touches it (contact_tolerance) or reaches its limit, attach the object to the "
                   "palm and lift it (the close parameter; the JSON then has the phases close and lift, "
                   "attached_object and contacts)")
    p.add_argument("--lift", type=float, metavar="H", help="pick (implies --close): lift the object H m straight "
                   "along lift_direction (default world +z) with the palm's orientation held (the lift_distance "
                   "parameter; 0: no lift)")
    p.add_argument("--place", nargs=7, type=float, metavar=("X", "Y", "Z", "QX", "QY", "QZ", "QW"),
                   help="pick and place (implies --close): after the lift carry the object to this world pose (m, "
                        "quaternion normalised), put it down, open the fingers back to the pre-grasp and retreat "
                        "along the line of sight (the place_pose parameter; the JSON adds the phases carry, place, "
                        "release, retreat)")
    p.add_argument("--obstacles", help="YAML list of obstacles in the scene's format (name, type, size/radius/"
                   "length/file/scale, xyz, rpy), added to the scene's")
    p.add_argument("--config", help=CONFIG_HELP)
    p.add_argument("--no-constraint", action="store_true", help="baseline: palm orientation uniform over SO(3)")
    p.add_argument("--no-pmd", action="store_true", help="baseline: fingers uniform in their 13 joint limits")
    for flag, key, kind in (("--seed", "seed", int), ("--max-time", "max_time", float), ("--pmd-file", "pmd_file", str),
                            ("--cloudsize", "cloudsize", int), ("--k-neighbors", "k_neighbors", int)):
        planner_option(p, flag, key, kind)
    p.add_argument("--out", required=True, help="output JSON file")
    p.set_defaults(func=cmd_plan)
    # --goal-pose takes negative numbers: argparse reads only -1 and -1.5 as numbers, so that
    # -1e-3 or -inf would be taken for options; they reach the --goal-pose check instead.
    p._negative_number_matcher = NEGATIVE_NUMBER

    add_pmd_commands(sub)
    add_robot_commands(sub)
    return parser


def main(argv=None) -> int:
    """Run one command; a bad file or argument gives one line `error: ...` and exit 2."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # every input check raises ValueError naming the file and field
        print(f"error: {one_line(exc, 1000)}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file that vanished or cannot be written after the checks
        name = f" {one_line_name(exc.filename, 200)}" if getattr(exc, "filename", None) else ""
        print(f"error:{name} {exc.strerror or one_line(exc, 1000)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
