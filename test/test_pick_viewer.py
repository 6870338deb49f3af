# SPDX-License-Identifier: BSD-3-Clause
"""The browser viewer shows a pick's held object where the palm carries it (issue 18)."""
import json

import numpy as np
import pytest

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.timed_plan import time_result
from hand_arm_planning.viewer.plan_file import read_plan_file

viser = pytest.importorskip("viser", reason="the viewer needs viser: pip install -e '.[viewer]' (make setup does)")
from hand_arm_planning.viewer.scene_view import PlanViewer  # noqa: E402

from viewer_browser import free_port  # noqa: E402

PLACE = [-0.55, 1.0, 0.5603, 0.0, 0.0, 0.0, 1.0]


def test_the_viewer_carries_the_can_and_leaves_it_at_its_place(system, task, tmp_path):
    start, goal = task
    r = HandArmPlanner(system).plan(start, goal, approach_distance=0.06, close=True, place_pose=PLACE, seed=1)
    assert r.success, r.message
    timed = time_result(system.model, r)
    f = tmp_path / "pick.json"
    f.write_text(json.dumps(timed.to_json_dict()))
    view = read_plan_file(f, system.model)
    ph = {p["name"]: p for p in timed.phases}
    assert view.held.name == "goal_can" and view.held.start == ph["close"]["end_point"]
    assert view.held.end == ph["place"]["end_point"]
    can = {o.name: o for o in system.obstacles}["goal_can"]
    viewer = PlanViewer(system, port=free_port())
    try:
        handle = viewer.server.scene._handle_from_node_name["/world/obstacles/goal_can"]
        times = view.times
        for point, expected in ((0, can.pose[:3, 3]),  # before the grasp: where the scene has it
                                (ph["lift"]["end_point"], None),  # lifted: the palm times the grasp transform
                                (len(times) - 1, np.asarray(PLACE[:3]))):  # after the place: at its place
            viewer.set_plan(view, time_s=float(times[point]))
            if expected is None:
                palm = system.palm_pose(view.positions[point])
                grasp = np.linalg.inv(system.palm_pose(r.path[ph["close"]["end"]])) @ can.pose
                expected = (palm @ grasp)[:3, 3]
                assert expected[2] - can.pose[2, 3] == pytest.approx(r.config["lift_distance"], abs=0.002)
            np.testing.assert_allclose(handle.position, expected, atol=1e-6)
    finally:
        viewer.close()
    broken = timed.to_json_dict()
    broken["attachment"]["palm_to_object"] = [[0.0]]
    (tmp_path / "broken.json").write_text(json.dumps(broken))
    with pytest.raises(ValueError, match="attachment.palm_to_object"):
        read_plan_file(tmp_path / "broken.json", system.model)
