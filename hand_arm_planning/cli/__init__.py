# SPDX-License-Identifier: BSD-3-Clause
"""The command line (hand-arm-plan), benchmarks, OMPL baselines and pictures."""
from hand_arm_planning.cli.main import main

__all__ = ["main"]
