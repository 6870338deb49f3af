# SPDX-License-Identifier: BSD-3-Clause
"""The node's roadmap_file over real DDS: a restarted node starts from the roadmap the previous
one saved; a file that is not a roadmap is refused with a warning and left as it is."""
import pytest

rclpy = pytest.importorskip("rclpy")

import ros_helpers as rh  # noqa: E402  (test/ is on sys.path under pytest)

rh.isolate_dds()

ros_node = rh.ros_node


def test_a_restarted_node_starts_from_the_saved_roadmap(ros_node, system, tmp_path):
    names = system.model.joint_names
    goal = system.scene.configuration("goal")
    roadmap = tmp_path / "cell.npz"
    for run, expected in ((0, "built"), (1, "reused")):
        proc, client = ros_node(params={"seed": rh.SEED + run, "roadmap_file": str(roadmap)}, expect_exit=True)
        rh.ready(proc, client)
        client.publish_goal(rh.goal_msg(names, goal))
        status = rh.expect_result(client, 0, True, "ok")
        kv = rh.values(status)
        assert kv["roadmap"] == expected, kv
        if run == 1:
            assert kv["roadmap_file"] == f"loaded {roadmap}" and "roadmap_file" in proc.output
        assert rh.wait_until(lambda: roadmap.is_file(), rh.WAIT)  # saved after the plan
        assert proc.interrupt() == 0, proc.output[-3000:]  # Ctrl-C: the next run is a new process
    notes = tmp_path / "notes.txt"
    notes.write_text("not a roadmap")
    proc, client = ros_node(params={"seed": rh.SEED, "roadmap_file": str(notes)})
    rh.ready(proc, client)
    assert rh.wait_until(lambda: "not a roadmap file" in proc.output, rh.WAIT), proc.output
    client.publish_goal(rh.goal_msg(names, goal))
    rh.expect_result(client, 0, True, "ok")
    assert notes.read_text() == "not a roadmap"
