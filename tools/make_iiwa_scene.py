#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Write config/scenes/iiwa_two_cans.yaml: the paper's two-can task for the KUKA iiwa 14 + SAH.

The same floor, table and cans as config/scenes/two_cans.yaml; the iiwa stands on the floor
in front of the table, facing it (BASE below), where the goal can is well inside its reach.
The goal is the TX90 goal's grasp: the same palm pose (the palm pointing at the goal can as in
the paper) and the same hand, the arm from the numeric IK (robot/numeric_ik.py): of the
solutions at least MIN_CLEARANCE from the other obstacles, the one farthest from its joint
limits. The start: the TX90 start's hand, the arm at
START_ARM (upright, the hand above the robot). Both are checked: within limits, collision-free,
at least MIN_CLEARANCE from every obstacle but the floor (and at the goal the goal can,
which the hand is around: it is only collision-free).

Usage: python tools/make_iiwa_scene.py [--check]   (--check: exit 1 if the file differs)
"""
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hand_arm_planning.robot.scene import Scene  # noqa: E402
from hand_arm_planning.robot.system import load_system  # noqa: E402
from hand_arm_planning.robot.transforms import pose_matrix  # noqa: E402

OUT = ROOT / "config" / "scenes" / "iiwa_two_cans.yaml"
ROBOT = ROOT / "config" / "robots" / "iiwa14_sah.yaml"
# Facing +y (the table), 0.95 m from the goal can: the goal's arm then keeps 65 degrees from
# every joint limit (at 0.6 m the elbow is folded within 2 degrees of its limit, and the palm
# can hardly move from the goal on the constraint).
BASE_XYZ, BASE_RPY = [-0.42, 0.15, 0.0], [0.0, 0.0, 1.5707963267948966]
START_ARM = [0.0, -0.5, 0.0, 1.4, 0.0, -0.6, 0.0]  # rad: upright, elbow bent, hand up and back
MIN_CLEARANCE = 0.012


def clearance(system, q, skip=()):
    """The least distance from the robot to an obstacle but the floor (the base stands on it)
    and `skip`."""
    c = system.checker
    names = [n for n in c.obstacle_names if n != "floor" and n not in skip]
    return min(float(c.clearance(q, exclude_obstacles=[o for o in c.obstacle_names if o != n]).distance[0])
               for n in names)


def main():
    tx = load_system(scene=ROOT / "config" / "scenes" / "two_cans.yaml")
    base = pose_matrix(BASE_XYZ, BASE_RPY)
    scene = Scene(name="iiwa_two_cans", robot_base=base, obstacles=list(tx.scene.obstacles))
    iiwa = load_system(robot=ROBOT, scene=scene)
    kin = iiwa.kinematics
    qg_tx, qs_tx = tx.scene.configuration("goal"), tx.scene.configuration("start")
    palm = tx.kinematics.palm_pose(qg_tx)
    hand_goal = qg_tx[tx.hand_index]
    sols = kin.arm_solutions(palm, None)
    best, best_margin, best_cl = None, -1.0, None
    lim = kin.arm_limits
    for arm in sols:
        q = kin.configuration(arm, hand_goal)
        if iiwa.checker.describe(q):
            continue
        cl = clearance(iiwa, q, skip=("goal_can",))  # the hand is around it
        margin = float(np.minimum(arm - lim[:, 0], lim[:, 1] - arm).min())
        if cl >= MIN_CLEARANCE and margin > best_margin:
            best, best_margin, best_cl = q, margin, cl
    if best is None:
        raise SystemExit(f"no goal: none of {len(sols)} IK solutions is free with {MIN_CLEARANCE} m clearance")
    start = kin.configuration(np.array(START_ARM), qs_tx[tx.hand_index])
    problem = iiwa.checker.describe(start)
    if problem or clearance(iiwa, start) < MIN_CLEARANCE:
        raise SystemExit(f"start invalid: {problem or clearance(iiwa, start)}")
    lines = [
        "# The paper's two-can task (config/scenes/two_cans.yaml: the same floor, table and cans) for",
        "# the KUKA LBR iiwa 14 R820 with the SAH hand (config/robots/iiwa14_sah.yaml), written by",
        "# tools/make_iiwa_scene.py: the iiwa stands in front of the table facing it; the goal is the",
        "# TX90 goal's palm pose and hand, the arm from the numeric IK (the collision-free solution",
        f"# farthest from its joint limits of {len(sols)}: {np.degrees(best_margin):.0f} degrees, "
        f"{best_cl * 1000:.1f} mm from the",
        "# other obstacles); the start, the TX90 start's hand",
        "# with the arm upright.",
        "name: iiwa_two_cans",
        "robot: ../robots/iiwa14_sah.yaml",
        f"robot_base: {{xyz: {BASE_XYZ}, rpy: {BASE_RPY}}}",
        "obstacles:",
    ]
    src = (ROOT / "config" / "scenes" / "two_cans.yaml").read_text().splitlines()
    lines += [ln for ln in src if ln.startswith("  - {name:")]
    lines.append("configurations:")
    for cname, q in (("start", start), ("goal", best)):
        lines.append(f"  {cname}:")
        lines += [f"    {n}: {v:.9f}" for n, v in zip(iiwa.model.joint_names, q)]
    text = "\n".join(lines) + "\n"
    if "--check" in sys.argv[1:]:
        return 0 if OUT.read_text() == text else 1
    OUT.write_text(text)
    print(f"wrote {OUT}: goal {np.degrees(best_margin):.0f} degrees from its limits, {best_cl * 1000:.1f} mm "
          f"clearance, of {len(sols)} IK solutions")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
