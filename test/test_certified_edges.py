# SPDX-License-Identifier: BSD-3-Clause
"""Certified motions (robot/edges.py, the checker's motion validator) against cases with a known answer.

2-D: a box translating in the plane (two prismatic joints) along a diagonal that passes the
corner of an obstacle at a known distance. 3-D: a box on a revolute joint swept past a sphere
at a known distance. In both, +0.1 mm of clearance must be certified and -0.1 mm (the sweep
cuts the corner between checked points that are all free) refused; the bound itself is
checked against the motion sampled finely.
"""
import itertools

import numpy as np
import pytest

from hand_arm_planning.robot.collision import CollisionChecker
from hand_arm_planning.robot.edges import EdgeVerdict, Motion, MotionBound, margins_for
from hand_arm_planning.robot.model import RobotModel
from hand_arm_planning.robot.scene import Obstacle, Scene
from hand_arm_planning.robot.transforms import pose_matrix

PLANAR = """<robot name="planar">
  <link name="base"/><link name="slider"/>
  <link name="body"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <joint name="x" type="prismatic"><parent link="base"/><child link="slider"/><axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" velocity="1" effort="1"/></joint>
  <joint name="y" type="prismatic"><parent link="slider"/><child link="body"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" velocity="1" effort="1"/></joint>
</robot>"""

ROTARY = """<robot name="rotary">
  <link name="base"/>
  <link name="arm"><collision><origin xyz="0.5 0 0"/><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <joint name="theta" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
</robot>"""


def _robot(tmp_path, text, obstacles):
    f = tmp_path / "robot.urdf"
    f.write_text(text)
    model = RobotModel.from_urdf(f)
    return CollisionChecker(model, Scene(name="known", obstacles=obstacles))


def _certifier(checker, padding=0.0):
    return checker.motion_validator(margins_for(checker, padding))


def _planar(tmp_path, gap):
    """The moving box's centre runs along x + y = 0.3 + gap sqrt(2): the box passes the
    obstacle's corner at distance `gap` (negative: it cuts through the corner)."""
    block = Obstacle("block", "box", pose_matrix((0, 0, 0)), (0.2, 0.2, 0.2))
    checker = _robot(tmp_path, PLANAR, [block])
    c = 0.3 + gap * np.sqrt(2)
    return checker, np.array([-0.05, c + 0.05]), np.array([c + 0.05, -0.05])


def _rotary(tmp_path, gap):
    """A sphere beyond the box's outer corners: the sweep from -0.3 to 0.3 rad passes it at
    `gap` (the corners reach sqrt(0.55^2 + 0.05^2) from the axis)."""
    rho = 0.02
    r = np.hypot(0.55, 0.05) + rho + gap
    ball = Obstacle("ball", "sphere", pose_matrix((r, 0, 0)), (rho,))
    return _robot(tmp_path, ROTARY, [ball]), np.array([-0.3]), np.array([0.3])


CASES = {"2d": _planar, "3d": _rotary}


@pytest.mark.parametrize("case", sorted(CASES))
def test_clearing_sweep_is_certified(tmp_path, case):
    checker, q0, q1 = CASES[case](tmp_path, 1e-4)
    fine = q0 + np.linspace(0, 1, 20001)[:, None] * (q1 - q0)
    assert checker.clearance(fine).distance.min() == pytest.approx(1e-4, abs=2e-6)  # the known answer
    ok, points = _certifier(checker).certify_segment(q0, q1)
    assert ok and np.all(~checker.in_collision(points))
    # The bisection refined where it had to: near the corner, not everywhere.
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    assert steps.min() < 0.05 * steps.max()
    cert = _certifier(checker).certify_path(points)
    assert cert.ok and cert.segment_lower_bound > 0
    assert cert.min_clearance >= 1e-4 - 2e-6


@pytest.mark.parametrize("case", sorted(CASES))
def test_corner_cut_between_free_points_is_refused(tmp_path, case):
    checker, q0, q1 = CASES[case](tmp_path, -1e-4)
    fine = q0 + np.linspace(0, 1, 20001)[:, None] * (q1 - q0)
    assert np.any(checker.in_collision(fine))  # the motion does touch
    coarse = q0 + np.linspace(0, 1, 28)[:, None] * (q1 - q0)
    assert not np.any(checker.in_collision(coarse))  # ... between checked points that are all free
    cert = _certifier(checker).certify_path(coarse)
    assert np.all(cert.point_ok) and not np.all(cert.certified)
    ok, _ = _certifier(checker).certify_segment(q0, q1)
    assert not ok


@pytest.mark.parametrize("case", sorted(CASES))
def test_padding_is_kept_along_the_sweep(tmp_path, case):
    padding = 0.005
    for gap, expected in ((padding + 1e-4, True), (padding - 1e-4, False)):
        checker, q0, q1 = CASES[case](tmp_path, gap)
        coarse = q0 + np.linspace(0, 1, 28)[:, None] * (q1 - q0)
        ok, points = _certifier(checker, padding).certify_segment(q0, q1)
        assert ok is expected, gap
        if ok:
            fine = points[0] + np.linspace(0, 1, 20001)[:, None] * (points[-1] - points[0])
            assert checker.clearance(fine).distance.min() >= padding
    # With padding the clearance at the points alone does not tell: the coarse points keep it.
    assert checker.clearance(coarse).distance.min() > padding


@pytest.mark.parametrize("case", sorted(CASES))
def test_motion_bound_holds(tmp_path, case):
    """No corner of the moving box travels farther than the bound along a step."""
    checker, q0, q1 = CASES[case](tmp_path, 0.01)
    bound = MotionBound(checker)
    cube = np.array(list(itertools.product((-1, 1), repeat=3)), float) * checker.geometry_half_extents[0]
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = q0 + rng.uniform(0, 1) * (q1 - q0)
        b = a + rng.normal(0, 0.05, a.shape)
        lam = bound.world_bound(np.stack([a, b]))[0, 0]
        qs = a + np.linspace(0, 1, 2001)[:, None] * (b - a)
        gp = checker.geometry_poses(qs)[:, 0]
        corners = np.einsum("nij,cj->nci", gp[:, :3, :3], cube) + gp[:, None, :3, 3]
        travelled = np.linalg.norm(np.diff(corners, axis=0), axis=-1).sum(axis=0).max()
        assert travelled <= lam * (1 + 1e-9)
        assert lam <= 1.5 * travelled + 1e-12  # not wildly loose (prismatic pairs add |dx| + |dy|)


def test_motion_bound_holds_on_the_hand_arm(system):
    """On the TX90/SAH: along random straight steps no corner of any primitive's box travels
    farther than lambda_g, and no corner-to-corner distance of a self pair changes by more
    than lambda_ab."""
    checker, m = system.checker, system.model
    bound = MotionBound(checker)
    unit = np.array(list(itertools.product((-1, 1), repeat=3)), float)

    def corners_of(gp): return (np.einsum("ngij,gcj->ngci", gp[..., :3, :3],
                                          unit[None] * checker.geometry_half_extents[:, None])
                                + gp[..., None, :3, 3])
    a_idx, b_idx = checker.self_pair_indices()
    rng = np.random.default_rng(7)
    for _ in range(10):
        q0 = rng.uniform(m.lower, m.upper)
        q1 = np.clip(q0 + rng.normal(0, rng.choice([0.01, 0.1]), m.dof), m.lower, m.upper)
        lp = checker.link_poses(np.stack([q0, q1]))
        world, rel = bound.bounds(np.stack([q0, q1]), lp, checker.geometry_poses_from_links(lp))
        qs = q0 + np.linspace(0, 1, 201)[:, None] * (q1 - q0)
        pts = corners_of(checker.geometry_poses(qs))  # (T, G, 8, 3)
        travelled = np.linalg.norm(np.diff(pts, axis=0), axis=-1).sum(axis=0).max(axis=1)
        assert np.all(travelled <= world[0] * (1 + 1e-9) + 1e-12)
        d = np.linalg.norm(pts[:, a_idx][:, :, :, None] - pts[:, b_idx][:, :, None], axis=-1)  # (T, P, 8, 8)
        assert np.all(np.abs(d - d[0]).max(axis=(0, 2, 3)) <= rel[0] * (1 + 1e-9) + 1e-12)
        fixed_world, fixed_rel = bound.bounds(np.stack([q0, q1]))  # the configuration-free bound is larger
        assert np.all(fixed_world >= world - 1e-12) and np.all(fixed_rel >= rel - 1e-12)


# ----------------------------------------------------------------------------- the checker's edge API
def _plain_bisection(validator, q0, q1, max_points=100000):
    """The certification before issue 20 point 11, kept as the test's reference: bisect the
    steps that are not certified (midpoints, every point checked again each round) until all
    are, a point breaks a margin, or more than max_points would be needed."""
    q = np.stack([q0, q1])
    while True:
        point_ok, certified = validator.check(q)[:2]
        if not np.all(point_ok):
            return False
        if np.all(certified):
            return True
        bad = np.nonzero(~certified)[0]
        if len(q) + len(bad) > max_points:
            return False
        q = np.insert(q, bad + 1, 0.5 * (q[bad] + q[bad + 1]), axis=0)


@pytest.mark.parametrize("case", sorted(CASES))
def test_checker_refuses_an_edge_through_the_obstacle(tmp_path, case):
    checker, q0, q1 = CASES[case](tmp_path, -0.02)  # 2 cm into the obstacle at the closest point
    assert not np.any(checker.in_collision(np.stack([q0, q1])))  # both ends are free
    assert checker.motion_validator().edge_valid(q0, q1) is False
    (verdict,) = checker.motion_validator().certify_edges([Motion.straight(q0, q1)])
    assert isinstance(verdict, EdgeVerdict) and not verdict.valid
    assert np.array_equal(verdict.points, np.stack([q0, q1]))  # a refused edge keeps its own points


@pytest.mark.parametrize("case", sorted(CASES))
def test_checker_certifies_a_clear_edge_with_the_points_it_needed(tmp_path, case):
    checker, q0, q1 = CASES[case](tmp_path, 1e-3)
    assert checker.motion_validator().edge_valid(q0, q1) is True
    (verdict,) = checker.motion_validator().certify_edges([Motion.straight(q0, q1)])
    assert verdict.valid and len(verdict.points) > 2 and len(verdict.params) == len(verdict.points)
    assert np.array_equal(verdict.points[0], q0) and np.array_equal(verdict.points[-1], q1)
    assert np.all(np.diff(verdict.params) > 0)
    # The inserted points are on the segment at their parameters, and they certify on their own.
    assert np.allclose(verdict.points, q0 + verdict.params[:, None] * (q1 - q0), atol=1e-12)
    assert checker.motion_validator().certify_path(verdict.points).ok


@pytest.mark.parametrize("case", sorted(CASES))
def test_checker_edges_honour_the_margins(tmp_path, case):
    """padding 5 mm: a sweep at 5.1 mm certified, one at 4.9 mm refused, with contact-free
    points and motion either way; one batch holds both cases' verdicts apart."""
    padding = 0.005
    verdicts = []
    for gap in (padding + 1e-4, padding - 1e-4):
        checker, q0, q1 = CASES[case](tmp_path, gap)
        margins = margins_for(checker, padding)
        assert checker.motion_validator().edge_valid(q0, q1) is True  # without the margin: free
        assert checker.motion_validator(margins).edge_valid(q0, q1) is (gap > padding)
        validator = checker.motion_validator(margins)
        verdicts.append(validator.certify_edges([Motion.straight(q0, q1), Motion.straight(q1, q0)]))
    assert [[v.valid for v in vs] for vs in verdicts] == [[True, True], [False, False]]


def test_checker_edge_verdicts_agree_with_plain_bisection_on_the_hand_arm(system):
    """On the two-can scene, random short straight edges between free configurations: the
    batched, multi-split certification gives the verdicts of the former plain bisection, with
    the margins of a plan (padding 5 mm) and without."""
    checker, m = system.checker, system.model
    rng = np.random.default_rng(20)
    goal = system.scene.configuration("goal")
    pairs = []
    while len(pairs) < 40:
        q0 = np.clip(goal + rng.normal(0, 0.3, m.dof), m.lower, m.upper)
        q1 = np.clip(q0 + rng.normal(0, rng.choice([0.05, 0.3, 0.6]), m.dof), m.lower, m.upper)
        if not np.any(checker.in_collision(np.stack([q0, q1]))):
            pairs.append((q0, q1))
    for margins in (None, margins_for(checker, 0.005)):
        validator = checker.motion_validator(margins)
        validator = checker.motion_validator(margins)
        got = [v.valid for v in validator.certify_edges([Motion.straight(a, b) for a, b in pairs])]
        assert got == [_plain_bisection(validator, a, b) for a, b in pairs]
        assert 3 <= sum(got) <= len(got) - 3, got  # both verdicts exercised
