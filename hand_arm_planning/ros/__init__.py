# SPDX-License-Identifier: BSD-3-Clause
"""ROS 2 (rclpy) front end of the planner: the only part of the package that imports ROS.

- `planner_node`: the `hand_arm_planner` node (grasp goals in, JointTrajectory out).
- `fake_controller`: follows JointTrajectory messages and publishes `joint_states`.
- `conversions`: messages <-> plain numpy / planner objects.
- `example_client`: a short rclpy client (what `ros2 topic pub` / `ros2 service call` do).

See docs/ros.md.
"""
