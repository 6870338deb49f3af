# SPDX-License-Identifier: BSD-3-Clause
"""The node with another robot: the installed planner_node (and the fake controller) given the
iiwa's robot file and scene, over real DDS. The JointTrajectory carries the 7 + 13 joints."""
import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

import ros_helpers as rh  # noqa: E402  (test/ is on sys.path under pytest)

rh.isolate_dds()

from hand_arm_planning.resources import data_path  # noqa: E402
from hand_arm_planning.robot.system import load_system  # noqa: E402

ros_node = rh.ros_node
ROBOT, SCENE = data_path("config/robots/iiwa14_sah.yaml"), data_path("config/scenes/iiwa_two_cans.yaml")


def test_the_iiwa_goal_plan_trajectory_over_dds(ros_node):
    system = load_system(robot=ROBOT, scene=SCENE)
    names = system.model.joint_names
    assert len(names) == 20
    controller, _ = ros_node("fake_controller", {"rate": 50.0, "robot_file": str(ROBOT), "scene": str(SCENE)},
                             client=False)
    proc, client = ros_node(params={"seed": rh.SEED, "robot_file": str(ROBOT), "scene": str(SCENE)})
    rh.ready(proc, client)
    desc = client.wait_for(lambda: client.descriptions, rh.WAIT)
    assert 'name="iiwa_joint_7"' in desc[0].data  # robot_description: the iiwa's URDF
    # the fake controller publishes the iiwa's 20 joints at the scene's start
    js = client.wait_for(lambda: client.joint_states, rh.WAIT)[-1]
    assert list(js.name) == names, controller.output
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    client.publish_goal(rh.goal_msg(names, goal, np.random.default_rng(1).permutation(len(names))))
    status = rh.expect_result(client, 0, True, "ok")
    traj = client.wait_for(lambda: client.trajectories, rh.WAIT)[0]
    assert list(traj.joint_names) == names and len(traj.joint_names) == 7 + 13
    rh.check_trajectory(system, traj, status, start, goal)
