#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""The measurement behind `carry_constrained`'s default (docs/benchmarks.md, issue 18).

Plans a pick-and-place on the two-can scene (6 cm approach, close, default lift) to each place
pose on the table, for each seed, with the carry planned in joint space (carry_constrained
false) and on the line-of-sight constraint (true), and prints a markdown table: successes,
the median carry planning time of the successes, and the failures by reason.

    .venv/bin/python tools/carry_constrained.py [--seeds 5] [--max-time 10]
"""
from __future__ import annotations

import argparse
import collections
import os
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hand_arm_planning.method.planner import HandArmPlanner  # noqa: E402
from hand_arm_planning.robot.system import load_system  # noqa: E402

# On the table (its top at z 0.5, the can's centre 0.0603 above it), around the goal can's stack.
PLACES = ([-0.55, 1.00], [-0.40, 0.98], [-0.65, 1.30], [-0.30, 1.30])
CAN_Z = 0.5603


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds per place pose (default 5)")
    parser.add_argument("--max-time", type=float, default=10.0, help="time limit of each plan, s (default 10)")
    opts = parser.parse_args(argv)
    system = load_system()
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    print(f"two cans, approach 0.06 m, close, {len(PLACES)} place poses x {opts.seeds} seeds, max_time "
          f"{opts.max_time} s; load average {[round(x, 2) for x in os.getloadavg()]}\n")
    print("| carry_constrained | success | median carry planning [s] | failures |")
    print("|---|---|---|---|")
    for constrained in (False, True):
        ok, carry, failures = 0, [], collections.Counter()
        for xy in PLACES:
            for seed in range(opts.seeds):
                planner = HandArmPlanner(system)  # its own world: a place moves the can in it
                r = planner.plan(start, goal, approach_distance=0.06, close=True, place_pose=[*xy, CAN_Z, 0, 0, 0, 1],
                                 carry_constrained=constrained, seed=seed, max_time=opts.max_time)
                if r.success:
                    ok += 1
                    carry.append(r.stats["carry_time"])
                else:
                    failures[(r.failure_reason, tuple(xy))] += 1
        listed = "; ".join(f"{n} `{reason}` at {xy}" for (reason, xy), n in sorted(failures.items())) or "-"
        median = f"{statistics.median(carry):.2f}" if carry else "-"
        print(f"| {str(constrained).lower()} | {ok} / {len(PLACES) * opts.seeds} | {median} | {listed} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
