# SPDX-License-Identifier: BSD-3-Clause
"""The palm constraint's equations against forward kinematics."""
import numpy as np
import pytest

from hand_arm_planning.method.constraint import PalmConstraint
from hand_arm_planning.robot.ik import TX90_LIMITS, tx90_fk, tx90_ik_branches


@pytest.fixture(scope="module")
def setup(system):
    m = system.model
    goal = system.scene.configuration("goal")
    sight = system.sight_pose(goal)
    target = sight[:3, 3] + 0.14 * sight[:3, 0]
    q0 = np.clip(np.zeros(m.dof), m.lower, m.upper)
    poses = m.fk(q0)
    p2s = np.linalg.inv(poses[m.link_index["sah_palm"]]) @ poses[m.link_index["sah_sight"]]
    return system, PalmConstraint(target, p2s, sight), goal


def test_map_points_x_p_at_target_through_fk(setup):
    system, c, goal = setup
    rng = np.random.default_rng(0)
    xyz = c.target + rng.uniform(-0.3, 0.3, (400, 3))
    xyz = xyz[c.distance_to_target(xyz) > 0.05]
    alpha = rng.uniform(-np.pi, np.pi, len(xyz))
    palms = c.palm_pose_on_constraint(xyz, alpha)
    checked = 0
    for palm, p, a in zip(palms, xyz, alpha):
        sols = system.arm_solutions(palm)
        if not len(sols):
            continue
        q = goal.copy()
        q[system.arm_index] = sols[0]
        sight = system.sight_pose(q)  # through the URDF, not the constraint's own transform
        assert np.allclose(sight[:3, 3], p, atol=1e-9)
        assert c.pointing_error(sight) < 1e-9
        assert np.allclose(c.coordinates(system.palm_pose(q)), [*p, a], atol=1e-8)
        checked += 1
    assert checked > 50


def test_goal_has_alpha_zero_and_error_of_a_turned_palm(setup):
    system, c, goal = setup
    coords = c.coordinates(system.palm_pose(goal))
    assert abs(coords[3]) < 1e-12
    turned = goal.copy()
    turned[system.model.joint_index("joint_5")] += 0.2
    assert c.pointing_error(system.sight_pose(turned)) > 0.05
    with pytest.raises(ValueError, match="target point"):
        c.palm_pose_on_constraint(c.target[None], [0.0])


def test_batched_branches_match_fk():
    rng = np.random.default_rng(2)
    q = rng.uniform(TX90_LIMITS[:, 0], TX90_LIMITS[:, 1], (2000, 6))
    br, ok = tx90_ik_branches(tx90_fk(q))
    err = np.abs(tx90_fk(br.reshape(-1, 6)).reshape(-1, 8, 4, 4) - tx90_fk(q)[:, None]).max(axis=(2, 3))
    assert err[ok].max() < 1e-9
    wrapped = np.abs(np.angle(np.exp(1j * (br - q[:, None])))).max(axis=2)
    assert np.all(wrapped.min(axis=1) < 1e-7)  # the generating configuration's branch is there


def test_compiled_map_matches_the_numpy_equations(setup):
    """palm_pose_on_constraint (compiled) against sight_rotation (Eqs. 2-5 in numpy), with
    origins on the x_ref axis through P_W too (beta = 0 and pi: the fixed perpendicular axis)."""
    _, c, _ = setup
    rng = np.random.default_rng(3)
    xyz = c.target + rng.uniform(-0.4, 0.4, (300, 3))
    xyz = np.concatenate([xyz, c.target - 0.2 * c.x_ref[None], c.target + 0.2 * c.x_ref[None]])
    alpha = rng.uniform(-4, 4, len(xyz))
    want = np.zeros((len(xyz), 4, 4))
    want[:, :3, :3] = c.sight_rotation(xyz, alpha)
    want[:, :3, 3] = xyz
    want[:, 3, 3] = 1.0
    want = want @ c.sight_to_palm
    got = c.palm_pose_on_constraint(xyz, alpha)
    assert np.abs(got - want).max() < 1e-12
    assert np.allclose(c.palm_pose_on_constraint(xyz[:1], 0.3), c.palm_pose_on_constraint(xyz[:1], [0.3]))
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        c.palm_pose_on_constraint(np.zeros((2, 2)), [0.0, 0.0])
    # an origin at P_W (the direction to it undefined), first or among others
    for bad in (c.target, c.target + 1e-10):
        for at in (0, 150, len(xyz) - 1):
            pts = xyz.copy()
            pts[at] = bad
            with pytest.raises(ValueError, match="palm origin at the target point"):
                c.palm_pose_on_constraint(pts, alpha)
    near = c.target + np.array([2e-9, 0.0, 0.0])  # 2 nm away: defined
    assert np.isfinite(c.palm_pose_on_constraint(near[None], [0.0])).all()


def test_compiled_coordinates_match_the_numpy_equations(setup):
    """coordinates (compiled) against the inverse in numpy: on the constraint (the map's
    round trip, beta = 0 and pi included) and off it (random palms: the roll of the nearest
    constrained pose, measured on the sight y axis projected normal to r)."""
    system, c, _ = setup
    rng = np.random.default_rng(4)
    q = rng.uniform(system.model.lower, system.model.upper, (300, system.model.dof))
    palms = system.palm_pose(q)
    sight = palms @ c.palm_to_sight
    r = c.target - sight[:, :3, 3]
    r /= np.linalg.norm(r, axis=1)[:, None]
    y0 = (c._align(r) @ c.reference)[:, :, 1]
    y1 = sight[:, :3, 1] - np.sum(sight[:, :3, 1] * r, axis=1)[:, None] * r
    alpha = np.arctan2(np.sum(np.cross(y0, y1) * r, axis=1), np.sum(y0 * y1, axis=1))
    got = c.coordinates(palms)
    assert np.abs(got[:, :3] - sight[:, :3, 3]).max() < 1e-12
    assert np.abs(np.angle(np.exp(1j * (got[:, 3] - alpha)))).max() < 1e-12
    xyz = np.concatenate([c.target + rng.uniform(-0.4, 0.4, (100, 3)),
                          c.target - 0.2 * c.x_ref[None], c.target + 0.2 * c.x_ref[None]])
    roll = rng.uniform(-3, 3, len(xyz))
    back = c.coordinates(c.palm_pose_on_constraint(xyz, roll))
    assert np.abs(back[:, :3] - xyz).max() < 1e-12 and np.abs(np.angle(np.exp(1j * (back[:, 3] - roll)))).max() < 1e-9
    assert c.coordinates(palms[0]).shape == (4,) and np.allclose(c.coordinates(palms[0]), got[0])
    with pytest.raises(ValueError, match=r"shape \(N, 4, 4\)"):
        c.coordinates(np.zeros((2, 3, 3)))
