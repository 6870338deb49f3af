# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan robot check|pairs`: check a robot file, generate its allowed collision pairs.

    hand-arm-plan robot check --robot config/robots/iiwa14_sah.yaml
    hand-arm-plan robot pairs --robot my_robot.yaml --out config/my_pairs.yaml

docs/robots.md walks through adding a robot with them.
"""
from __future__ import annotations

import sys
import time

import numpy as np

from hand_arm_planning.cli.paths import check_output_file
from hand_arm_planning.yamlio import one_line


def _error(msg) -> int:
    print(f"error: {one_line(msg, 1000)}", file=sys.stderr)
    return 2


def check_command(args) -> int:
    """Load the robot file and its URDF, check them against each other, build the collision
    checker and the IK, and print what the planner will use; exit 2 with the error otherwise."""
    from hand_arm_planning.robot.scene import Scene
    from hand_arm_planning.robot.system import load_system

    try:
        system = load_system(robot=args.robot, scene=args.scene or Scene(name="empty"))
    except (ValueError, OSError) as exc:
        return _error(exc)
    spec, kin, model = system.robot, system.kinematics, system.model
    print(f"robot {spec.name}: {spec.path}")
    print(f"  urdf: {spec.urdf} ({len(model.link_names)} links, {len(model.geometries)} collision primitives)")
    print(f"  arm: {len(kin.arm_index)} joints {', '.join(kin.arm_joint_names)}; IK {spec.ik}"
          + (f" (seeds {spec.ik_seeds}, iterations {spec.ik_iterations}"
             + (f", redundancy swept over {kin.arm_joint_names[kin.solver.ik.redundant_joint]}"
                if getattr(kin.solver.ik, "redundant_joint", None) is not None else "") + ")"
             if spec.ik == "numeric" else ""))
    print(f"  hand: {len(kin.hand_index)} joints, palm {kin.palm_link}, sight frame {kin.sight_link}, "
          f"thumb {spec.thumb_joint}")
    for g in model.geometries:
        if g.approximation:
            print(f"  link {g.link}: {g.approximation}; reaches at most {1000 * g.approximation_error:.1f} mm beyond "
                  "the mesh's convex hull")
    print(f"  pmd_file: {spec.pmd_file}")
    print(f"  allowed_pairs: {spec.allowed_pairs_file} ({len(system.checker.allowed_pairs)} link pairs never checked, "
          f"the adjacent ones included; {len(system.checker.self_pairs)} pairs of collision primitives checked)")
    # The IK on the palm poses of random configurations: how many it solves.
    rng = np.random.default_rng(0)
    q = rng.uniform(np.maximum(model.lower, -np.pi), np.minimum(model.upper, np.pi), (args.ik_samples, model.dof))
    palms = kin.palm_pose(q)
    t = time.perf_counter()
    arm, ok = kin.nearest_arm_solutions(palms, np.clip(np.zeros(len(kin.arm_index)), kin.arm_limits[:, 0],
                                                       kin.arm_limits[:, 1]))
    dt = time.perf_counter() - t
    print(f"  IK: {int(ok.sum())} of {len(q)} random palm poses solved from one reference (the arm at 0; "
          f"{1e6 * dt / max(len(q), 1):.0f} us each): a reach measure only, the planner seeds from nearby "
          "configurations")
    return 0


def pairs_command(args) -> int:
    """Generate the robot's allowed collision pairs (robot/collision_pairs.py) and write them."""
    from hand_arm_planning.robot.collision_pairs import generate_allowed_pairs, write_allowed_pairs
    from hand_arm_planning.robot.system import load_robot

    try:
        out = check_output_file(args.out, "--out")
        spec, model = load_robot(args.robot, missing_ok=("pmd_file", "allowed_pairs"))
        t = time.perf_counter()
        report = generate_allowed_pairs(model, samples=args.samples, seed=args.seed,
                                        always_fraction=args.always_fraction)
        write_allowed_pairs(report, out, spec.name, ["hand-arm-plan"] + sys.argv[1:])
    except (ValueError, OSError) as exc:
        return _error(exc)
    counts = report.counts()
    print(f"{spec.name}: {report.samples} random configurations in {time.perf_counter() - t:.1f} s; pairs: "
          + ", ".join(f"{n} {k}" for k, n in counts.items()))
    print(f"wrote {out} ({len(report.allowed_pairs())} allowed pairs; 'never' means never seen in "
          f"{report.samples} samples: check pairs you know can touch)")
    return 0


def add_robot_commands(subparsers):
    p = subparsers.add_parser("robot", help="check a robot file, generate its allowed collision pairs",
                              description="Robot files (docs/robots.md): check one, or generate the allowed "
                                          "collision pairs of its URDF.")
    sub = p.add_subparsers(dest="robot_command", metavar="{check,pairs}")
    sub.required = True
    c = sub.add_parser("check", help="load a robot file and its URDF, check them, print what the planner uses",
                       description=check_command.__doc__)
    c.add_argument("--robot", required=True, help="robot file YAML")
    c.add_argument("--scene", help="a scene YAML to check with it (its configurations against the robot's joints; "
                   "default: an empty world, the robot at the origin)")
    c.add_argument("--ik-samples", type=int, default=200, help="random palm poses the IK is tried on (default 200)")
    c.set_defaults(func=check_command)
    q = sub.add_parser("pairs", help="generate the allowed collision pairs (adjacent, always, never in collision)",
                       description=pairs_command.__doc__ + " As MoveIt's Setup Assistant: adjacent links, pairs "
                       "in collision at the default configuration or in nearly every random one, and pairs "
                       "never in collision in any random one are allowed (not checked).")
    q.add_argument("--robot", required=True, help="robot file YAML (its allowed_pairs file need not exist yet)")
    q.add_argument("--out", required=True, help="the pairs YAML to write (the robot file's allowed_pairs)")
    q.add_argument("--samples", type=int, default=50000, help="random configurations (default 50000)")
    q.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    q.add_argument("--always-fraction", type=float, default=0.95,
                   help="share of samples in collision for 'always' (default 0.95)")
    q.set_defaults(func=pairs_command)
