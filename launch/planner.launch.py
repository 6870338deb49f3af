# SPDX-License-Identifier: BSD-3-Clause
"""The planner with its stand-in robot (ROS 2 Jazzy launch file; NOT run here: the launch
packages are not installable from a registry on the machine this package was developed on).

    ros2 launch hand_arm_planning planner.launch.py
    ros2 launch hand_arm_planning planner.launch.py namespace:=robot1 use_fake_controller:=false \
        params_file:=/path/to/my_planner.yaml publish_robot_description:=false

Starts `planner_node` (node `hand_arm_planner`) with the installed config/planner.yaml (or
`params_file`) and, unless `use_fake_controller:=false`, `fake_controller` following the
planner's trajectories and publishing `joint_states` in the same namespace. With
robot_state_publisher in the bringup, pass `publish_robot_description:=false`.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "hand_arm_planning"


def generate_launch_description():
    share = get_package_share_directory(PACKAGE)
    namespace = LaunchConfiguration("namespace")
    params_file = LaunchConfiguration("params_file")
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="", description="namespace of both nodes"),
        DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "planner.yaml"),
                              description="ROS parameters file of the planner (section /**/hand_arm_planner)"),
        DeclareLaunchArgument("use_fake_controller", default_value="true",
                              description="start fake_controller as the robot (false: a real controller)"),
        DeclareLaunchArgument("publish_robot_description", default_value="true",
                              description="false when robot_state_publisher publishes robot_description"),
        Node(package=PACKAGE, executable="planner_node", name="hand_arm_planner", namespace=namespace,
             output="screen", emulate_tty=True,
             parameters=[params_file,
                         {"publish_robot_description": LaunchConfiguration("publish_robot_description")}]),
        Node(package=PACKAGE, executable="fake_controller", name="fake_controller", namespace=namespace,
             output="screen", emulate_tty=True, condition=IfCondition(LaunchConfiguration("use_fake_controller"))),
    ])
