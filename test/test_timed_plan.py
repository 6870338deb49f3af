# SPDX-License-Identifier: BSD-3-Clause
"""plan_and_time: the one plan + toppra timing used by the CLI, the node and the benchmarks."""
import threading

import numpy as np

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.timed_plan import plan_and_time, time_result


def test_plan_and_time(system):
    planner = HandArmPlanner(system)
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    timed = plan_and_time(planner, start, goal, velocity_scaling=0.5, seed=0, max_time=30.0)
    assert timed.success and timed.failure_reason is None, timed.result.message
    traj = timed.trajectory
    np.testing.assert_array_equal(traj.positions[0], start)
    np.testing.assert_array_equal(traj.positions[-1], goal)
    assert np.all(np.abs(traj.velocities) <= 0.5 * system.model.velocity_limits * (1 + 1e-6))
    data = timed.to_json_dict()
    assert len(data["points"]) == len(traj) and data["duration"] == traj.duration
    # the same plan timed at full speed is faster, from the same PlanResult
    fast = time_result(system.model, timed.result)
    assert fast.trajectory.duration < traj.duration


def test_plan_and_time_failure_and_cancel(system):
    planner = HandArmPlanner(system)
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    cancel = threading.Event()
    cancel.set()
    timed = plan_and_time(planner, start, goal, cancel=cancel, seed=0)
    assert not timed.success and timed.failure_reason == "cancelled" and timed.trajectory is None
    assert timed.to_json_dict()["points"] == []
    bad = goal.copy()
    bad[0] = np.nan
    timed = plan_and_time(planner, start, bad, seed=0)
    assert not timed.success and timed.failure_reason in ("invalid_request", "goal_invalid")


def test_every_planner_parameter_passes_as_an_override(system):
    """The planner's keys (one is named 'planner') reach planner.plan through plan_and_time."""
    planner = HandArmPlanner(system)
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    timed = plan_and_time(planner, start, goal, planner="rrt_connect", seed=0, max_time=30.0)
    assert timed.result.config["planner"] == "rrt_connect"
    assert timed.success, timed.result.message


def test_rests_at_corners_and_phase_ends_and_profile(system, tmp_path):
    """Issue 19: the timing stops at every inner waypoint and at the ends of the result's phases
    (when it has them); the profile picture marks them and works without phases too."""
    import matplotlib.image as mpimg

    from hand_arm_planning.cli.render import phase_spans, render_profile
    from hand_arm_planning.execution.trajectory import default_acceleration_limits
    from hand_arm_planning.method.timed_plan import rest_indices
    ARM_JOINTS = [f"joint_{i}" for i in range(1, 7)]  # the TX90 scene's arm

    planner = HandArmPlanner(system)
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    r = planner.plan(start, goal, seed=1, max_time=30.0)
    assert r.success, r.message
    corners = list(r.waypoint_index[1:-1])
    assert r.phases == [{"name": "reach", "start": 0, "end": len(r.path) - 1}]  # no approach: one phase
    assert corners and rest_indices(r) == [0, *corners, len(r.path) - 1]
    middle = (r.waypoint_index[-2] + r.waypoint_index[-1]) // 2
    r.phases = [{"name": "transfer", "start": 0, "end": middle}, {"name": "approach", "start": middle,
                                                                  "end": len(r.path) - 1}]
    assert rest_indices(r) == sorted(set(corners) | {0, middle, len(r.path) - 1})
    traj = time_result(system.model, r).trajectory
    for i in [0, middle, len(r.path) - 1, *corners]:
        p = traj.path_point_index[i]
        assert p in traj.stop_points
        assert np.all(traj.velocities[p] == 0) and np.all(traj.accelerations[p] == 0)
    spans = phase_spans(traj, r.phases)
    assert [s[0] for s in spans] == ["transfer", "approach"]
    assert spans[0][2] == spans[1][1] == traj.time_from_start[traj.path_point_index[middle]]
    vlim, alim = system.model.velocity_limits, default_acceleration_limits(system.model)
    for phases, name in ((r.phases, "with.png"), (None, "without.png")):
        render_profile(traj, vlim, alim, tmp_path / name, ARM_JOINTS, phases)
        assert mpimg.imread(tmp_path / name).shape[0] > 400
