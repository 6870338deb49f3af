# SPDX-License-Identifier: BSD-3-Clause
"""The arm IK through the system: world palm poses, the scene's base, the URDF limits."""
import numpy as np
import pytest


def test_palm_pose_round_trip_in_scene(system):
    m = system.model
    rng = np.random.default_rng(5)
    qs = rng.uniform(m.lower, m.upper, (300, m.dof))
    palms = system.palm_pose(qs)
    for q, palm in zip(qs, palms):
        sols = system.arm_solutions(palm, q)
        assert len(sols) >= 1
        assert np.abs(sols[0] - q[system.arm_index]).max() < 1e-7  # nearest first with q_ref
        full = np.tile(q, (len(sols), 1))
        full[:, system.arm_index] = sols
        assert np.abs(system.palm_pose(full) - palm).max() < 1e-9


def test_goal_palm_reachable_and_unreachable(system):
    goal = system.scene.configuration("goal")
    palm = system.palm_pose(goal)
    assert len(system.arm_solutions(palm)) >= 1
    far = palm.copy()
    far[:3, 3] += [3.0, 0, 0]
    assert system.arm_solutions(far).shape == (0, 6)


def test_a_urdf_with_another_arm_is_refused(tmp_path):
    import pytest

    from hand_arm_planning.resources import data_path
    from hand_arm_planning.robot.system import load_system

    text = data_path("urdf/tx90_sah.urdf").read_text()
    assert 'xyz="0 0 0.425"' in text  # joint_5's origin: the forearm length
    other = tmp_path / "long_forearm.urdf"
    other.write_text(text.replace('xyz="0 0 0.425"', 'xyz="0 0 0.45"', 1))
    with pytest.raises(ValueError, match="is not the Staubli TX90"):
        load_system(urdf=other)


def test_one_kinematics_object_through_the_system(system):
    kin = system.kinematics
    assert kin.arm_joint_names == [f"joint_{i}" for i in range(1, 7)]
    assert len(kin.hand_joint_names) == 13 and kin.hand_joint_names == system.hand_joint_names
    rng = np.random.default_rng(8)
    m = system.model
    qs = rng.uniform(m.lower, m.upper, (50, m.dof))
    palms = kin.palm_pose(qs)
    br, ok = kin.solver.branches(palms)  # the closed form: batched, world palm poses
    for q, b_all, ok_all, palm in zip(qs, br, ok, palms):
        b = kin.branch_of(q)
        assert ok_all[b]
        assert np.abs(np.angle(np.exp(1j * (b_all[b] - q[kin.arm_index])))).max() < 1e-7
        full = kin.configuration(b_all[ok_all], np.tile(q[kin.hand_index], (ok_all.sum(), 1)))
        assert np.abs(kin.palm_pose(full) - palm).max() < 1e-9  # every reachable branch solves the pose
        # The scalar limit-aware IK finds q's own solution among its rows.
        sols = kin.arm_solutions(palm, q)
        assert np.abs(sols[0] - q[kin.arm_index]).max() < 1e-7


def test_sight_jacobian_matches_finite_differences(system):
    kin, m = system.kinematics, system.model
    q = system.scene.configuration("goal")
    sight, J = kin.sight_jacobian(q)
    np.testing.assert_allclose(sight, kin.sight_pose(q), atol=1e-12)
    h = 1e-6
    for i in range(m.dof):
        e = np.zeros(m.dof)
        e[i] = h
        a, b = kin.sight_pose(q + e), kin.sight_pose(q - e)
        v = (a[:3, 3] - b[:3, 3]) / (2 * h)
        dr = (a[:3, :3] - b[:3, :3]) / (2 * h) @ sight[:3, :3].T  # skew(w)
        w = np.array([dr[2, 1], dr[0, 2], dr[1, 0]])
        np.testing.assert_allclose(J[3:, i], v, atol=1e-7)
        np.testing.assert_allclose(J[:3, i], w, atol=1e-7)
    assert np.abs(J[:, system.hand_index]).max() == 0.0  # the sight frame is on the palm


def test_nearest_arm_solutions_is_the_max_norm_nearest_of_all_solutions(system):
    """The batched choice (palm sampler, goal-branch samples) against arm_solutions' full list."""
    kin, m = system.kinematics, system.model
    rng = np.random.default_rng(4)
    q = rng.uniform(m.lower, m.upper, (200, m.dof))
    palms = kin.palm_pose(q)
    ref = rng.uniform(kin.arm_limits[:, 0], kin.arm_limits[:, 1], 6)
    arm, ok = kin.nearest_arm_solutions(palms, ref)
    assert ok.all()  # poses of in-limit configurations are reachable
    for k in range(len(q)):
        sols = kin.arm_solutions(palms[k])
        best = sols[np.argmin(np.abs(sols - ref).max(axis=1))]
        assert np.abs(arm[k] - ref).max() == pytest.approx(np.abs(best - ref).max(), abs=1e-9)
        assert np.abs(kin.palm_pose(kin.configuration(arm[k], q[k, kin.hand_index])) - palms[k]).max() < 1e-9
    # One branch only: the branch's own solution; unreachable poses are not ok.
    b = kin.branch_of(q[0])
    arm_b, ok_b = kin.nearest_arm_solutions(palms[:1], q[0, kin.arm_index], branch=b)
    assert ok_b[0] and np.abs(arm_b[0] - q[0, kin.arm_index]).max() < 1e-9
    far = palms[:1].copy()
    far[0, :3, 3] += 10.0
    assert not kin.nearest_arm_solutions(far, ref)[1][0]
    assert kin.nearest_arm_solutions(np.zeros((0, 4, 4)), ref)[0].shape == (0, 6)
