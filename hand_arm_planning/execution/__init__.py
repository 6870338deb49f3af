# SPDX-License-Identifier: BSD-3-Clause
"""Executing plans, without ROS: trajectory timing (toppra), the node's job queue and its start state."""
