# SPDX-License-Identifier: BSD-3-Clause
"""Grasp generation (method/grasps.py): the Ferrari-Canny quality, the candidates, bad input."""
import fcl
import numpy as np
import pytest

from hand_arm_planning.hand.pmd import load_pmd_for, resolve_pmd_path
from hand_arm_planning.method.grasps import (OPPOSITION_MIN, generate_grasps, grasp_quality, hand_grasp_frame,
                                             hand_span)
from hand_arm_planning.robot.collision import _fcl_geometry
from hand_arm_planning.robot.scene import Obstacle
from hand_arm_planning.robot.transforms import pose_matrix


@pytest.fixture(scope="module")
def pmd(system):
    return load_pmd_for(resolve_pmd_path("config/pmd_sah_paper.yaml"), system.hand_joint_names)


def _world(system, *objects):
    keep = [o for o in system.scene.obstacles if o.name in ("floor", "table")]
    return system.with_obstacles(keep + list(objects))


# ---------------------------------------------------------------------------- quality
def _ring(k, radius=0.03):
    ang = 2 * np.pi * np.arange(k) / k
    p = radius * np.stack([np.cos(ang), np.sin(ang), np.zeros(k)], axis=1)
    return p, p / radius


def test_two_opposing_frictionless_contacts_give_zero():
    p, n = _ring(2)
    assert grasp_quality(p, n, friction=0.0, centre=np.zeros(3)) == 0.0


def test_two_opposing_contacts_with_friction_leave_the_torsion_free():
    """Two point contacts never resist the torsion about the line joining them: the wrenches
    span 5 dimensions only, so the 6-D epsilon is 0 (textbook; soft contacts would be needed)."""
    p, n = _ring(2)
    assert grasp_quality(p, n, friction=0.5, centre=np.zeros(3)) == 0.0


def test_three_contacts_at_120_degrees_beat_two():
    p3, n3 = _ring(3)
    p2, n2 = _ring(2)
    q3 = grasp_quality(p3, n3, friction=0.5, centre=np.zeros(3), torque_scale=0.03)
    assert q3 > 0.0
    assert q3 > grasp_quality(p2, n2, friction=0.5, centre=np.zeros(3), torque_scale=0.03)


def test_contacts_on_one_side_give_zero():
    ang = np.radians([-30.0, 0.0, 30.0])
    p = 0.03 * np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], axis=1)
    assert grasp_quality(p, p / 0.03, friction=0.5, centre=np.zeros(3)) == 0.0


def test_quality_grows_with_friction():
    p, n = _ring(3)
    values = [grasp_quality(p, n, friction=mu, centre=np.zeros(3), torque_scale=0.03) for mu in (0.2, 0.5, 0.9)]
    assert 0.0 < values[0] < values[1] < values[2]


def test_four_contacts_on_a_tetrahedron_are_force_closure_even_without_friction():
    p = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float) / np.sqrt(3) * 0.03
    # Frictionless point contacts need 7 in 3-D: four give 0.
    assert grasp_quality(p, p / 0.03, friction=0.0, centre=np.zeros(3)) == 0.0
    assert grasp_quality(p, p / 0.03, friction=0.5, centre=np.zeros(3)) > 0.0


# ---------------------------------------------------------------------------- bad input
def test_unknown_object_lists_the_obstacles(system, pmd):
    with pytest.raises(ValueError, match=r"unknown object 'mug'; the world's obstacles are \[.*goal_can.*\]"):
        generate_grasps(system, "mug", pmd)


@pytest.mark.parametrize("name", ["table", "floor"])
def test_the_table_is_wider_than_the_span(system, pmd, name):
    span = hand_span(system, pmd)
    assert 0.1 < span < 0.4
    with pytest.raises(ValueError, match=rf"no grasp: {name} is wider than the hand's span \({span:.3f} m\)"):
        generate_grasps(system, name, pmd)


def test_an_out_of_reach_object_gives_counts_per_reason(system, pmd):
    far = Obstacle("far_can", "cylinder", pose_matrix([3.0, 3.0, 0.56]), (0.03, 0.12))
    gs = generate_grasps(_world(system, far), "far_can", pmd)
    assert len(gs) == 0 and gs.goals() == []
    counts = gs.rejected_counts()
    assert counts == {"unreachable": gs.info["generated"]}
    assert gs.to_json()["rejected_counts"] == counts


def test_every_candidate_is_accounted_for(system, pmd):
    gs = generate_grasps(system, "goal_can", pmd, start=system.scene.configuration("start"))
    assert len(gs) >= 1, gs.rejected_counts()
    assert len(gs) + sum(gs.rejected_counts().values()) == gs.info["generated"]
    frame = hand_grasp_frame(system, pmd)
    centre = np.array([-0.47, 1.10, 0.56])
    for cand, reason in gs.rejected + [(c, "accepted") for c in gs.candidates]:
        # The can's centre sits at the candidate's grasp centre (palm frame) ...
        local = np.linalg.solve(cand.palm_pose, np.append(centre, 1.0))[:3]
        np.testing.assert_allclose(local, cand.grasp_centre, atol=1e-9, err_msg=reason)
        # ... inside the box the fingertips sweep along the wrap axis and the grip, and in
        # front of the palm along its normal.
        w, g, n = local @ frame.basis
        assert frame.low[0] - 1e-9 <= w <= frame.high[0] + 1e-9, reason
        assert frame.knuckles - 1e-9 <= g <= frame.high[1] + 1e-9, reason
        assert n >= frame.palm_front + 0.0317 - 0.01 - 1e-9, reason  # the approach starts inside the palm
        # The can's axis along the wrap axis (tilted at most 0.25 rad) or across it (along the normal).
        axis = cand.palm_pose[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        assert abs(axis @ frame.wrap) > np.cos(0.25) - 1e-9 or abs(axis @ frame.normal) > 1 - 1e-9, reason
        # None approaches from below.
        assert cand.approach[2] <= 0.35 + 1e-9, reason


def test_the_hand_grasp_frame_is_orthonormal_and_faces_the_fingers(system, pmd):
    frame = hand_grasp_frame(system, pmd)
    np.testing.assert_allclose(frame.basis.T @ frame.basis, np.eye(3), atol=1e-12)
    assert np.linalg.det(frame.basis) > 0
    # The SAH's fingers flex about the palm's y axis and close towards its +x (figures.md).
    assert abs(frame.wrap[1]) > 0.99 and frame.normal[0] > 0.9
    assert frame.palm_front < frame.high[2] and frame.knuckles < frame.high[1]


# ---------------------------------------------------------------------------- objects
def _objects(tmp_path):
    import trimesh

    stl = tmp_path / "part.stl"
    trimesh.creation.icosphere(subdivisions=1, radius=0.033).export(stl)
    z = 0.5
    return {
        "box": [Obstacle("obj", "box", pose_matrix([-0.47, 1.10, z + 0.04]), (0.05, 0.06, 0.08))],
        "ball": [Obstacle("obj", "sphere", pose_matrix([-0.47, 1.10, z + 0.035]), (0.035,))],
        "can": [Obstacle("obj", "cylinder", pose_matrix([-0.47, 1.10, z + 0.06]), (0.0317, 0.12))],
        "lying_can": [Obstacle("obj", "cylinder", pose_matrix([-0.47, 1.10, z + 0.03], [np.pi / 2, 0, 0]),
                               (0.03, 0.12))],
        "bottle": [Obstacle("obj", "cylinder", pose_matrix([-0.47, 1.10, z + 0.1]), (0.02, 0.2)),
                   Obstacle("can_a", "cylinder", pose_matrix([-0.35, 1.18, z + 0.06]), (0.0317, 0.12)),
                   Obstacle("can_b", "cylinder", pose_matrix([-0.55, 1.22, z + 0.06]), (0.0317, 0.12))],
        "mesh": [Obstacle("obj", "mesh", pose_matrix([-0.47, 1.10, z + 0.033]), (), str(stl))],
    }


def _fcl_distance(system, q, link, obstacle):
    checker = system.checker
    g = checker.geometry_links.index(link)
    pose = checker.geometry_poses(q[None])[0, g]
    geo = system.model.geometries[g]
    a = fcl.CollisionObject(_fcl_geometry(geo.type, geo.size), fcl.Transform(pose[:3, :3], pose[:3, 3]))
    b = fcl.CollisionObject(_fcl_geometry(obstacle.type, obstacle.size, obstacle.mesh_file, obstacle.mesh_scale),
                            fcl.Transform(obstacle.pose[:3, :3], obstacle.pose[:3, 3]))
    return fcl.distance(a, b, fcl.DistanceRequest(), fcl.DistanceResult())


@pytest.mark.parametrize("kind", ["box", "ball", "can", "lying_can", "bottle", "mesh"])
def test_grasps_of_an_object(system, pmd, tmp_path, kind):
    objects = _objects(tmp_path)[kind]
    world = _world(system, *objects)
    target = objects[0]
    tol, padding = 0.001, 0.005
    gs = generate_grasps(world, "obj", pmd, padding=padding, contact_tolerance=tol,
                         start=system.scene.configuration("start"))
    assert len(gs) >= 1, gs.rejected_counts()
    kin, checker, model = world.kinematics, world.checker, world.model
    ranks = [(c.quality, c.opposition) for c in gs.candidates]
    assert ranks == sorted(ranks, reverse=True)
    hi = kin.hand_index
    for c in gs.candidates:
        assert c.quality >= 0 and c.opposition >= OPPOSITION_MIN
        fingers = {x["finger"] for x in c.contacts}
        assert "thumb" in fingers and len(fingers) >= 2
        closed = c.q.copy()
        closed[hi] = c.closed
        for x in c.contacts:  # fcl's own distance, within its GJK slack on curved pairs
            assert 0 < _fcl_distance(world, closed, x["link"], target) <= tol + 2e-5
        assert checker.valid(c.q[None], padding=padding)[0]
        assert checker.valid(closed[None], padding=padding, obstacle_padding={"obj": 0.0})[0]
        # The object's centre (a mesh: its hull's centroid, the icosphere's centre) at the grasp centre.
        local = np.linalg.solve(c.palm_pose, np.append(target.pose[:3, 3], 1.0))[:3]
        np.testing.assert_allclose(local, c.grasp_centre, atol=1e-6)
        np.testing.assert_allclose(kin.palm_pose(c.q), c.palm_pose, atol=1e-9)
        # The closing motion: from the preshape to the closed hand within the joint limits, the
        # hand clear of the object along it (densified), touching only at its end.
        np.testing.assert_allclose(c.closing[0], c.preshape, atol=1e-12)
        np.testing.assert_allclose(c.closing[-1], c.closed, atol=1e-12)
        steps = np.concatenate([a + (b - a) * np.linspace(0, 1, 41)[:, None]
                                for a, b in zip(c.closing[:-1], c.closing[1:])])
        assert np.all(steps >= model.lower[hi] - 1e-9) and np.all(steps <= model.upper[hi] + 1e-9)
        q = np.repeat(c.q[None], len(steps), axis=0)
        q[:, hi] = steps
        assert checker.valid(q, obstacle_padding={"obj": 0.0}).all()
    if kind == "box":  # a box's faces give force-closure grasps: the first is one
        assert gs.candidates[0].quality > 0


def test_plan_to_the_best_grasps_of_goal_can(system, pmd):
    from hand_arm_planning.method.planner import HandArmPlanner

    start = system.scene.configuration("start")
    gs = generate_grasps(system, "goal_can", pmd, start=start)
    assert len(gs) >= 1, gs.rejected_counts()
    result = HandArmPlanner(system).plan(start, gs.goals()[:5], approach_distance=0.06, close=True,
                                         lift_distance=0.1, seed=0)
    assert result.success, result.message
    assert result.attached_object == "goal_can"


def test_the_hand_results_kept_for_a_shape_give_what_a_fresh_generation_gives(system, pmd):
    """The hand-object part is kept per object shape: a can of the same size elsewhere (turned)
    gets exactly the grasps a generation from nothing gives it."""
    from hand_arm_planning.method.grasps import forget_hand_results

    here = Obstacle("obj", "cylinder", pose_matrix([-0.47, 1.10, 0.56]), (0.0317, 0.12))
    there = Obstacle("obj", "cylinder", pose_matrix([-0.40, 0.95, 0.56], [0.0, 0.0, 0.7]), (0.0317, 0.12))
    start = system.scene.configuration("start")
    forget_hand_results()
    fresh = generate_grasps(_world(system, there), "obj", pmd, start=start)
    forget_hand_results()
    generate_grasps(_world(system, here), "obj", pmd, start=start)
    kept = generate_grasps(_world(system, there), "obj", pmd, start=start)
    assert len(fresh) >= 1 and kept.rejected_counts() == fresh.rejected_counts()
    for a, b in zip(kept.candidates, fresh.candidates, strict=True):
        np.testing.assert_allclose(a.palm_pose, b.palm_pose, atol=1e-12)
        np.testing.assert_allclose(a.closing, b.closing, atol=1e-12)
        assert a.quality == pytest.approx(b.quality, abs=1e-12) and a.opposition == pytest.approx(b.opposition)
        # The contact points are fcl's witness points: equal within its GJK tolerance.
        np.testing.assert_allclose([c["point"] for c in a.contacts], [c["point"] for c in b.contacts], atol=1e-4)


def test_the_arm_search_skips_only_poses_whose_every_preshape_meets_the_world(system, pmd):
    """_arm_solutions looks at the other IK branches of a pose only where one of the preshapes
    is free of the world there (the hand is the same on every branch): elsewhere it keeps the
    nearest solution, which the world filter rejects anyway; everywhere else the choice is the
    full search's."""
    from hand_arm_planning.method.grasps import OPENINGS, _arm_solutions, pmd_line

    kin, m = system.kinematics, system.model
    gs = generate_grasps(system, "goal_can", pmd, start=system.scene.configuration("start"))
    poses = np.array([c.palm_pose for c, _ in gs.rejected] + [c.palm_pose for c in gs.candidates])
    ref = system.scene.configuration("start")[kin.arm_index]
    hands = pmd_line(pmd, OPENINGS, m.lower[kin.hand_index], m.upper[kin.hand_index])
    pad = 0.005
    arm_s, ok_s = _arm_solutions(system, poses, ref, pad, hands)
    arm_f, ok_f = _arm_solutions(system, poses, ref, pad)
    nearest, ok_n = kin.nearest_arm_solutions(poses, ref, thorough=True)
    assert (ok_s == ok_f).all() and (ok_s == ok_n).all() and ok_s.sum() > 100
    free = np.zeros(len(poses), bool)
    for h in hands:
        free[ok_s] |= system.checker.valid(kin.configuration(arm_f[ok_s], h), categories=("environment",),
                                           padding=pad, environment_geometries=system.checker.geometry_is_hand)
    np.testing.assert_allclose(arm_s[free], arm_f[free], atol=1e-12)
    np.testing.assert_allclose(arm_s[ok_s & ~free], nearest[ok_s & ~free], atol=1e-12)
    # Both kinds are there: the skipped poses where the full search found another branch, and
    # poses whose free preshape got another branch than the nearest.
    other = np.abs(arm_f - nearest).max(axis=1) > 1e-6
    assert (ok_s & ~free & other).any() and (free & other).any()
