# SPDX-License-Identifier: BSD-3-Clause
"""The robot and its world: URDF model and batched FK, closed-form TX90 IK, scenes, collision checking."""
