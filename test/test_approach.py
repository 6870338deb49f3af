# SPDX-License-Identifier: BSD-3-Clause
"""A grasp's pre-grasp and approach (issue 17): the palm straight in along the line of sight,
certified like any edge, checked before any roadmap; every plan by the independent verifier."""
import numpy as np
import pytest

from hand_arm_planning.method.approach import open_end
from hand_arm_planning.method.goals import GraspGoal
from hand_arm_planning.method.planner import FAILURE_REASONS, HandArmPlanner
from hand_arm_planning.method.timed_plan import plan_and_time
from hand_arm_planning.method.verify import verify_plan
from hand_arm_planning.robot.scene import Obstacle
from hand_arm_planning.robot.system import load_system
from hand_arm_planning.robot.transforms import pose_matrix

APPROACH = 0.06


@pytest.fixture(scope="module")
def planner(system):
    return HandArmPlanner(system)


def _hand(system, q):
    return {n: float(v) for n, v in zip(system.hand_joint_names, q[system.hand_index])}


def _approach_points(r):
    assert [p["name"] for p in r.phases] == ["reach", "approach"]
    reach, approach = r.phases
    assert reach["start"] == 0 and reach["end"] == approach["start"] and approach["end"] == len(r.path) - 1
    return r.path[approach["start"]:]


def test_approach_on_two_cans_is_a_straight_palm_line_along_the_line_of_sight(planner, system, task):
    start, goal = task
    r = planner.plan(start, goal, approach_distance=APPROACH, seed=1)
    assert r.success, r.message
    assert verify_plan(system, r, start, goal) == []
    assert np.array_equal(r.path[-1], goal)  # it ends at the grasp
    pts = _approach_points(r)
    kin = system.kinematics
    sight = kin.sight_pose(pts)
    goal_sight = kin.sight_pose(goal)
    axis, end = goal_sight[:3, 0], goal_sight[:3, 3]
    rel = sight[:, :3, 3] - end
    back = -(rel @ axis)  # how far behind the grasp, along the line of sight
    off_line = np.linalg.norm(rel + back[:, None] * axis, axis=1)
    assert off_line.max() <= 1e-9
    assert abs(back[0] - APPROACH) <= 1e-9 and abs(back[-1]) <= 1e-12
    assert np.all(np.diff(back) < 0)  # monotonically in
    # The orientation never changes on the way in, and the line of sight points at P_W.
    assert np.abs(sight[:, :3, :3] - goal_sight[:3, :3]).max() <= 1e-9
    d = r.target_point - sight[:, :3, 3]
    err = np.arctan2(np.linalg.norm(np.cross(sight[:, :3, 0], d), axis=1), np.sum(sight[:, :3, 0] * d, axis=1))
    assert err.max() <= 1e-9
    # The fingers: the pre-grasp hand, more open than the preshape, until the last share,
    # then to the preshape; the arm on the goal's IK branch all along.
    info = r.goal_info["approach"]
    pre = np.array(info["pregrasp_hand"])
    hands = pts[:, system.hand_index]
    assert np.abs(hands[0] - pre).max() == 0 and np.sum(pre) < np.sum(goal[system.hand_index])
    share = planner.config.approach_finger_share
    still = back >= share * APPROACH - 1e-12
    assert still.sum() >= 2 and np.abs(hands[still] - pre).max() == 0
    assert {kin.branch_of(q) for q in pts[::10]} == {kin.branch_of(goal)}
    # Statistics of the whole motion.
    assert r.stats["approach_points"] == len(pts)
    assert r.stats["max_pointing_error"] < 1e-9


def test_the_timed_plan_rests_at_the_pre_grasp(planner, system, task):
    start, goal = task
    timed = plan_and_time(planner, start, goal, approach_distance=APPROACH, seed=2)
    assert timed.success, timed.result.message
    traj, r = timed.trajectory, timed.result
    keep = np.ones(len(r.path), bool)  # the points: the path without exact consecutive duplicates
    keep[1:] = np.any(r.path[1:] != r.path[:-1], axis=1)
    points = np.cumsum(keep) - 1
    assert np.array_equal(traj.path_point_index, points)
    assert len(traj) == points[-1] + 1
    reach, approach = timed.phases
    k = reach["end_point"]
    assert k == approach["start_point"] == points[r.phases[0]["end"]] and approach["end_point"] == len(traj) - 1
    assert np.array_equal(traj.positions[k], r.path[r.phases[0]["end"]])
    assert np.abs(traj.velocities[k]).max() == 0.0  # at rest at the phase boundary
    assert 0 < reach["end_time"] == approach["start_time"] < approach["end_time"] == traj.duration
    assert np.all(np.diff(traj.time_from_start) > 0)
    data = timed.to_json_dict()
    assert [p["name"] for p in data["phases"]] == ["reach", "approach"]


def test_a_pose_goal_with_its_own_approach_and_pregrasp(planner, system, task):
    start, goal = task
    kin = system.kinematics
    # The default pre-grasp hand with the ring finger opened a little more: off the PMD subspace.
    # (The preshape itself would drag the ring fingertip through the can: it wraps behind it.)
    pre = np.array(planner.plan(start, goal, approach_distance=APPROACH, seed=1).goal_info["approach"]["pregrasp_hand"])
    pre[system.hand_joint_names.index("sah_ring_medium")] -= 0.1
    pregrasp = dict(zip(system.hand_joint_names, pre.tolist()))
    g = GraspGoal(kin.palm_pose(goal), _hand(system, goal), approach_distance=0.04, pregrasp=pregrasp)
    r = planner.plan(start, g, seed=1)
    assert r.success, r.message
    assert verify_plan(system, r, start, goal) == []
    assert r.goal_info["approach"]["pregrasp"] == "given" and not r.goal_info["approach"]["pregrasp_on_subspace"]
    assert np.array_equal(r.path[r.phases[0]["end"]][system.hand_index], pre)
    back = np.linalg.norm(kin.sight_pose(r.path[r.phases[1]["start"]])[:3, 3] - kin.sight_pose(goal)[:3, 3])
    assert abs(back - 0.04) <= 1e-9


def test_default_pregrasp_opens_towards_the_pmd_box_open_end(planner, system):
    pmd = planner._pmd(planner.config.pmd_file)
    corner = open_end(pmd)
    assert np.all(np.abs(corner) == pmd.lambdas)
    sums = pmd.postures_from_coordinates(corner).sum()
    for e in np.random.default_rng(0).uniform(-pmd.lambdas, pmd.lambdas, (200, pmd.k)):
        assert pmd.postures_from_coordinates(e).sum() >= sums - 1e-12


def _blocked_planner(planner, system, task):
    """The two-can world with a small sphere (4 mm) where the thumb passes 30 % of the way along
    a free approach: clear of the grasp and the pre-grasp, in the way of the thumb between."""
    r = planner.plan(*task, approach_distance=APPROACH, seed=1)
    a, b = r.phases[1]["start"], r.phases[1]["end"]
    g = system.checker.geometry_links.index("sah_thumb_medium_link")
    centre = system.checker.geometry_poses(r.path[int(a + 0.3 * (b - a))][None])[0, g, :3, 3]
    p = HandArmPlanner(load_system())
    p.scene.add_obstacles([Obstacle("blocker", "sphere", pose_matrix(centre.tolist(), [0, 0, 0]), (0.004,))])
    return p


def test_a_blocked_approach_fails_at_once_naming_the_obstacle(planner, system, task):
    start, goal = task
    p = _blocked_planner(planner, system, task)
    direct = p.plan(start, goal, seed=1, approach_distance=0.0)
    assert direct.success, direct.message  # the direct reach is free
    kin = system.kinematics
    pose, hand = kin.palm_pose(goal), _hand(system, goal)
    # The pre-grasp hand that passed the corridor without the blocker, given: the only candidate.
    free = planner.plan(start, goal, seed=1, approach_distance=APPROACH).goal_info["approach"]
    assert free["pregrasp_directions"] == list(range(5))  # the first opening: every PMD direction
    pre = dict(zip(system.hand_joint_names, free["pregrasp_hand"]))
    blocked = GraspGoal(pose, hand, approach_distance=APPROACH, pregrasp=pre)
    r = p.plan(start, blocked, seed=1)
    assert not r.success and r.failure_reason == "approach_blocked" and "approach_blocked" in FAILURE_REASONS
    info = r.goal_info["approach"]
    assert info["blocked_obstacle"] == "blocker" and info["blocked_link"] in r.message
    assert "blocker" in r.message and 0.0 < info["blocked_at"] < APPROACH
    assert f"{info['blocked_at']:.4f} m along it" in r.message
    assert r.stats["total_time"] < p.config.max_time  # no roadmap was tried
    # In a candidate list the blocked candidate is skipped with that reason, the next planned.
    cands = [blocked, GraspGoal(pose, hand, approach_distance=0.0)]
    r = p.plan(start, cands, seed=1)
    assert r.success, r.message
    assert r.candidates[0]["status"] == "skipped" and r.candidates[0]["reason"] == "approach_blocked"
    assert r.candidates[1]["status"] == "used"
    assert verify_plan(p.system, r, start, r.path[-1]) == []
    r = p.plan(start, cands[:1], seed=1)
    assert r.failure_reason == "approach_blocked" and "blocker" in r.message
    # The default pre-grasp tries other openings when the first one's corridor is blocked.
    r = p.plan(start, goal, seed=1, approach_distance=APPROACH)
    assert r.success and r.goal_info["approach"]["pregrasp_directions"] != list(range(5)), r.message
    assert verify_plan(p.system, r, start, goal) == []


@pytest.mark.parametrize("make, field", [
    (lambda s, g: {"approach_distance": -0.01}, "approach_distance"),
    (lambda s, g: {"approach_distance": float("inf")}, "approach_distance"),
    (lambda s, g: {"pregrasp_open": 1.5}, "pregrasp_open"),
    (lambda s, g: {"goal": GraspGoal(s.kinematics.palm_pose(g), None, approach_distance=float("nan"))},
     "goal.approach_distance"),
    (lambda s, g: {"goal": GraspGoal(s.kinematics.palm_pose(g), None, approach_distance="far")},
     "goal.approach_distance"),
    (lambda s, g: {"goal": GraspGoal(s.kinematics.palm_pose(g), None, approach_distance=0.05,
                                     pregrasp={**_hand(s, g), "sah_thumb_roll": 3.0})}, "goal.pregrasp"),
    (lambda s, g: {"goal": [GraspGoal(s.kinematics.palm_pose(g), None, approach_distance=0.05,
                                      pregrasp={"sah_thumb_roll": 1.0})]}, "goal[0].pregrasp"),
])
def test_bad_approach_values_are_invalid_requests_naming_the_field(planner, system, task, make, field):
    start, goal = task
    args = make(system, goal)
    g = args.pop("goal", goal)
    r = planner.plan(start, g, seed=1, **args)
    assert r.failure_reason == "invalid_request" and field in r.message, r.message


def test_a_self_colliding_pregrasp_is_an_invalid_request(planner, system, task):
    start, goal = task
    pmd = planner._pmd(planner.config.pmd_file)
    touching = dict(zip(system.hand_joint_names, pmd.mean.tolist()))  # the thumb touches the index finger
    q = system.kinematics.configuration(goal[system.arm_index], pmd.mean)
    assert not system.checker.valid(q, categories=("hand",))[0]
    g = GraspGoal(system.kinematics.palm_pose(goal), _hand(system, goal), approach_distance=0.05, pregrasp=touching)
    r = planner.plan(start, g, seed=1)
    assert r.failure_reason == "invalid_request" and "goal.pregrasp" in r.message and "itself" in r.message
