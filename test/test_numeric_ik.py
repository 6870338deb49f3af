# SPDX-License-Identifier: BSD-3-Clause
"""The numeric IK (robot/numeric_ik.py) against the TX90's closed form on the same poses, and
the iiwa: distinct solutions of a redundant arm, continuous edges, and plans checked as the
TX90's are (collision-free when densified, within limits, the pointing constraint held, start
and goal matched)."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.verify import verify_plan
from hand_arm_planning.resources import data_path
from hand_arm_planning.robot.angles import wrap_angle
from hand_arm_planning.robot.ik import FOLLOW_OK
from hand_arm_planning.robot.system import load_system

IIWA_SCENE = data_path("config/scenes/iiwa_two_cans.yaml")


@pytest.fixture(scope="module")
def tx90_numeric(tmp_path_factory):
    """The TX90 with `ik: numeric`: the same arm, so the closed form is the reference."""
    data = yaml.safe_load(data_path("config/robots/tx90_sah.yaml").read_text())
    for key, rel in (("urdf", "urdf/tx90_sah.urdf"), ("pmd_file", "config/pmd_sah_paper.yaml"),
                     ("allowed_pairs", "config/collision.yaml")):
        data[key] = str(data_path(rel))
    data["arm"]["ik"] = "numeric"
    path = tmp_path_factory.mktemp("robot") / "tx90_numeric.yaml"
    path.write_text(yaml.safe_dump(data))
    return load_system(robot=path)


@pytest.fixture(scope="module")
def iiwa():
    return load_system(scene=IIWA_SCENE)


def _random_configurations(system, n, seed):
    m = system.model
    rng = np.random.default_rng(seed)
    return rng.uniform(np.maximum(m.lower, -np.pi), np.minimum(m.upper, np.pi), (n, m.dof))


def test_every_numeric_solution_is_a_closed_form_solution(system, tx90_numeric):
    """On 40 random TX90 palm poses: each numeric solution puts the palm on the pose (1e-9) and is
    one of the closed form's (mod 2 pi), and together they find most of the closed form's branches."""
    kin_cf, kin_nu = system.kinematics, tx90_numeric.kinematics
    found = total = 0
    for q in _random_configurations(system, 40, 3):
        palm = kin_cf.palm_pose(q)
        closed = kin_cf.arm_solutions(palm, q)
        numeric = kin_nu.arm_solutions(palm, q)
        assert len(numeric) >= 1
        assert np.abs(numeric[0] - q[kin_nu.arm_index]).max() < 1e-6  # the reference's own solution first
        full = kin_nu.configuration(numeric, np.tile(q[kin_nu.hand_index], (len(numeric), 1)))
        assert np.abs(kin_nu.palm_pose(full) - palm).max() < 1e-9
        assert np.all(tx90_numeric.model.within_limits(full))
        for s in numeric:
            assert np.abs(wrap_angle(closed - s)).max(axis=1).min() < 1e-6
        branches = {kin_cf.branch_of(kin_cf.configuration(s, q[kin_cf.hand_index])) for s in closed}
        found += len({kin_cf.branch_of(f) for f in full})
        total += len(branches)
    assert found >= 0.6 * total, (found, total)


def test_nearest_from_a_close_reference_is_the_closed_form_nearest(system, tx90_numeric):
    kin_cf, kin_nu = system.kinematics, tx90_numeric.kinematics
    qs = _random_configurations(system, 200, 5)
    palms = kin_cf.palm_pose(qs)
    ref = qs[:, kin_cf.arm_index] + np.random.default_rng(6).normal(0, 0.05, (len(qs), 6))
    arm_nu, ok_nu = kin_nu.nearest_arm_solutions(palms, ref)
    arm_cf, ok_cf = kin_cf.nearest_arm_solutions(palms, ref)
    assert ok_nu.mean() > 0.95
    both = ok_nu & ok_cf
    assert np.abs(arm_nu[both] - arm_cf[both]).max() < 1e-6


def test_an_edge_is_followed_continuously_and_ends_on_its_second_node(iiwa):
    kin = iiwa.kinematics
    goal = iiwa.scene.configuration("goal")
    palm = kin.palm_pose(goal)
    moved = palm.copy()
    moved[:3, 3] += [0.05, -0.04, 0.03]
    arm_b, ok = kin.nearest_arm_solutions(moved[None], goal[kin.arm_index])
    assert ok[0]
    t = np.linspace(0, 1, 60)
    palms = np.tile(palm, (60, 1, 1))
    palms[:, :3, 3] = palm[:3, 3] + t[:, None] * (moved[:3, 3] - palm[:3, 3])
    code, arm = kin.follow_arm(palms, goal[kin.arm_index], arm_b[0], 0.2)
    assert code == FOLLOW_OK
    assert np.array_equal(arm[0], goal[kin.arm_index]) and np.array_equal(arm[-1], arm_b[0])
    assert np.abs(np.diff(arm, axis=0)).max() < 0.2
    full = kin.configuration(arm, np.tile(goal[kin.hand_index], (60, 1)))
    assert np.abs(kin.palm_pose(full) - palms).max() < 1e-9


def test_the_redundant_arm_offers_several_solutions_for_one_palm_pose(iiwa):
    kin = iiwa.kinematics
    goal = iiwa.scene.configuration("goal")
    sols = kin.arm_solutions(kin.palm_pose(goal), goal)
    assert len(sols) >= 5
    assert np.abs(sols[0] - goal[kin.arm_index]).max() < 1e-6
    r = kin.arm_joint_names.index(iiwa.robot.redundant_joint)
    assert np.ptp(sols[:, r]) > 1.0  # the swept joint spreads them over its range
    full = kin.configuration(sols, np.tile(goal[kin.hand_index], (len(sols), 1)))
    assert np.abs(kin.palm_pose(full) - kin.palm_pose(goal)).max() < 1e-9
    # Distinct: no two within 1e-4 rad of each other in every joint.
    gaps = np.abs(sols[:, None] - sols[None]).max(axis=2) + np.eye(len(sols)) * 10
    assert gaps.min() > 1e-4


def test_a_malformed_pose_is_refused_by_the_numeric_ik(iiwa):
    with pytest.raises(ValueError, match="4x4"):
        iiwa.kinematics.arm_solutions(np.eye(3))
    bad = np.eye(4)
    bad[0, 0] = np.nan
    with pytest.raises(ValueError):
        iiwa.kinematics.arm_solutions(bad)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_iiwa_plans_the_two_can_task(iiwa, seed):
    planner = HandArmPlanner(iiwa)
    start, goal = iiwa.scene.configuration("start"), iiwa.scene.configuration("goal")
    r = planner.plan(start, goal, seed=seed, max_time=30)
    assert r.success, r.message
    assert r.path.shape[1] == 20 and list(r.joint_names) == iiwa.model.joint_names
    assert verify_plan(iiwa, r, start, goal) == []


def test_the_tx90_plans_with_the_numeric_ik_too(tx90_numeric):
    planner = HandArmPlanner(tx90_numeric)
    start, goal = tx90_numeric.scene.configuration("start"), tx90_numeric.scene.configuration("goal")
    r = planner.plan(start, goal, seed=1, max_time=30)
    assert r.success, r.message
    assert verify_plan(tx90_numeric, r, start, goal) == []


def test_an_iiwa_pose_goal_and_pick(iiwa):
    """A palm-pose goal (the arm from the numeric IK) with the approach, close and lift on top."""
    from hand_arm_planning.method.goals import GraspGoal

    planner = HandArmPlanner(iiwa)
    start, goal = iiwa.scene.configuration("start"), iiwa.scene.configuration("goal")
    pose = iiwa.kinematics.palm_pose(goal)
    r = planner.plan(start, GraspGoal(pose), seed=1, max_time=30, approach_distance=0.06, close=True,
                     lift_distance=0.05)
    assert r.success, r.message
    assert [p["name"] for p in r.phases] == ["reach", "approach", "close", "lift"]
    assert r.attached_object == "goal_can"
    assert np.all(iiwa.model.within_limits(r.path))


def test_an_iiwa_pick_and_place(iiwa):
    """The approach, close, lift, carry, put-down, release and retreat on the numeric IK."""
    planner = HandArmPlanner(iiwa)
    start, goal = iiwa.scene.configuration("start"), iiwa.scene.configuration("goal")
    r = planner.plan(start, goal, seed=1, max_time=30, approach_distance=0.06, close=True, lift_distance=0.05,
                     place_pose=[-0.55, 1.0, 0.5603, 0.0, 0.0, 0.0, 1.0])
    assert r.success, r.message
    assert [p["name"] for p in r.phases] == ["reach", "approach", "close", "lift", "carry", "place", "release",
                                             "retreat"]
    assert np.all(iiwa.model.within_limits(r.path))
    assert np.abs(r.path[0] - start).max() < 1e-12


def test_the_default_subspace_from_the_joint_limits_lets_a_new_robot_plan(iiwa, tmp_path):
    """`pmd default --robot FILE`: no glove data, yet the iiwa plans its two-can task with it,
    the fingers on that subspace (verify_plan checks them against the file's PMDs)."""
    from hand_arm_planning.cli.main import main
    from hand_arm_planning.hand.pmd import load_pmd_for

    out = tmp_path / "pmd_default.yaml"
    assert main(["pmd", "default", "--robot", str(iiwa.robot.path), "--out", str(out)]) == 0
    planner = HandArmPlanner(iiwa)
    start, goal = iiwa.scene.configuration("start"), iiwa.scene.configuration("goal")
    r = planner.plan(start, goal, seed=1, max_time=30, pmd_file=str(out))
    assert r.success, r.message
    assert verify_plan(iiwa, r, start, goal, pmd=load_pmd_for(out, iiwa.hand_joint_names)) == []


def test_each_branch_at_once_equals_one_branch_at_a_time(system, iiwa):
    """nearest_arm_solutions_each_branch (the closed form solved once) against per-branch calls
    on the TX90 (8 branches); on the iiwa's numeric IK (1 branch; seeded from its last
    solution, so not call for call the same) every solution reaches its pose."""
    for s in (system, iiwa):
        kin = s.kinematics
        q = _random_configurations(s, 40, 12)
        palms = kin.palm_pose(q)
        palms[::7, :3, 3] += 5.0  # out of reach
        ref = q[0, kin.arm_index]
        arm, ok = kin.nearest_arm_solutions_each_branch(palms, ref)
        assert arm.shape == (kin.n_branches, len(q), len(kin.arm_index)) and ok.shape == (kin.n_branches, len(q))
        assert not ok[:, ::7].any() and ok.any()
        for b in range(kin.n_branches):
            full = kin.configuration(arm[b][ok[b]], q[ok[b]][:, kin.hand_index])
            assert np.abs(kin.palm_pose(full) - palms[ok[b]]).max() < 1e-8
            if s is system:
                arm_b, ok_b = kin.nearest_arm_solutions(palms, ref, branch=b)
                assert (ok_b == ok[b]).all() and np.allclose(arm_b[ok_b], arm[b][ok_b], atol=1e-12)
        empty = kin.nearest_arm_solutions_each_branch(np.zeros((0, 4, 4)), ref)
        assert empty[0].shape == (kin.n_branches, 0, len(kin.arm_index))
