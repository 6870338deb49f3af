# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan bench`: benchmarks that print figures, a module per command.

kernels.py (FK, IK, collision, clearance, the kernels' start-up), plan.py (seeded runs per
variant), table2.py (the paper's Table II), padding.py (the cost of safety), scenes.py (every
scene), trajectories.py (the timed plans under the controller's interpolation); common.py:
what they share. `bench viewer` is viewer/bench.py's.
"""
from __future__ import annotations

from hand_arm_planning.cli.bench.families import add_families_command
from hand_arm_planning.cli.bench.grasps import add_grasps_command
from hand_arm_planning.cli.bench.kernels import add_kernels_command
from hand_arm_planning.cli.bench.padding import add_padding_command
from hand_arm_planning.cli.bench.plan import add_plan_command
from hand_arm_planning.cli.bench.reuse import add_reuse_command
from hand_arm_planning.cli.bench.scenes import add_scenes_command
from hand_arm_planning.cli.bench.table2 import add_table2_command
from hand_arm_planning.cli.bench.trajectories import add_trajectories_command
from hand_arm_planning.viewer.bench import add_viewer_command

__all__ = ["add_bench_command"]


def add_bench_command(sub) -> None:
    """The `bench` command and its subcommands (in this order in `bench --help`), on the
    top-level subparsers `sub`."""
    bench = sub.add_parser("bench", help="benchmarks that print figures",
                           description="Benchmarks that print figures.")
    bsub = bench.add_subparsers(dest="bench_command", metavar="BENCH")
    bsub.required = True
    add_kernels_command(bsub)
    add_plan_command(bsub)
    add_table2_command(bsub)
    add_padding_command(bsub)  # issue 10
    add_scenes_command(bsub)  # issue 11
    add_trajectories_command(bsub)  # issue 19
    add_families_command(bsub)
    add_grasps_command(bsub)
    add_reuse_command(bsub)  # issue 30
    add_viewer_command(bsub)  # issue 21
