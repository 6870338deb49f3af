# SPDX-License-Identifier: BSD-3-Clause
"""The paper's method: palm pointing constraint, palm sampler, local planner, planner API and verifier."""
