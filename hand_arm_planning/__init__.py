# SPDX-License-Identifier: BSD-3-Clause
"""hand_arm_planning: natural reach-to-grasp motion planning for a TX90 arm with a SAH hand.

Rosell et al., "Including virtual constraints in motion planning for anthropomorphic
hands": finger postures sampled on principal motion directions (PMDs), the palm on the
4-D submanifold where its line of sight points at the target, a PRM to connect them.

The core (this package, minus `ros/`) imports no ROS module.
"""
__version__ = "0.1.0"
