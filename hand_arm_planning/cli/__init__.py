# SPDX-License-Identifier: BSD-3-Clause
"""The command line (hand-arm-plan: cli/main.py), benchmarks (cli/bench/), OMPL baselines and pictures."""
