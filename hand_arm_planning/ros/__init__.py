# SPDX-License-Identifier: BSD-3-Clause
"""ROS 2 (rclpy) front end of the planner: the only part of the package that imports ROS.

- `planner_node`: the `hand_arm_planner` node (grasp goals in, JointTrajectory out), a thin
  shell over `node_parameters` (the ROS parameters from the schema), `results` (what ~/result
  says), `live_world` (~/obstacles -> the planning scene) and `node_runtime` (signals,
  shutdown, guarded callbacks) and `pick_display` (a pick's ~/result values, its held object on
  ~/markers, ~/place_pose -> the place_pose parameter).
- `fake_controller`: follows JointTrajectory messages and publishes `joint_states`.
- `conversions`: messages <-> plain numpy / planner objects.
- `example_client`: a short rclpy client (what `ros2 topic pub` / `ros2 service call` do).
- `soak`: `planner_soak`, plans with hostile input between them, the node's memory as it goes.

See docs/ros.md.
"""
