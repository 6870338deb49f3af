# SPDX-License-Identifier: BSD-3-Clause
"""Tests for hand_arm_planning.robot.ik (closed-form TX90 inverse kinematics)."""

import math

import numpy as np
import pytest

from hand_arm_planning.robot.ik import TX90_LIMITS, TX90IK, tx90_fk, tx90_ik_branches

LO, HI = TX90_LIMITS[:, 0], TX90_LIMITS[:, 1]

# Independent reference model, straight from the URDF table: (origin xyz, axis).
_CHAIN = [
    ((0.0, 0.0, 0.478), (0, 0, 1)),
    ((0.050, 0.0, 0.0), (0, 1, 0)),
    ((0.0, 0.050, 0.425), (0, 1, 0)),
    ((0.0, 0.0, 0.0), (0, 0, 1)),
    ((0.0, 0.0, 0.425), (0, 1, 0)),
    ((0.0, 0.0, 0.100), (0, 0, 1)),
]


def _axis_angle(axis, angle):
    """Rodrigues formula -> 3x3 rotation."""
    k = np.asarray(axis, dtype=float)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def ref_fk(q):
    """Product of one 4x4 per joint: Trans(origin) * Rot(axis, q_i)."""
    T = np.eye(4)
    for (xyz, axis), qi in zip(_CHAIN, q):
        A = np.eye(4)
        A[:3, 3] = xyz
        B = np.eye(4)
        B[:3, :3] = _axis_angle(axis, qi)
        T = T @ A @ B
    return T


def rot_err(Ra, Rb):
    """Rotation angle between (stacks of) rotations, accurate for tiny angles.

    ||Ra - Rb||_F = 2*sqrt(2)*sin(theta/2); arccos(trace) would lose ~1e-8.
    """
    fro = np.linalg.norm(Ra - Rb, axis=(-2, -1))
    return 2.0 * np.arcsin(np.clip(fro / (2.0 * math.sqrt(2.0)), 0.0, 1.0))


def random_q(rng, n):
    return rng.uniform(LO, HI, size=(n, 6))


def random_rotation(rng):
    quat = rng.normal(size=4)
    w, x, y, z = quat / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def assert_reproduces(S, T_target, tool=None, tol=1e-9):
    """Every row of S reproduces T_target (position and rotation) within tol."""
    assert S.ndim == 2 and S.shape[1] == 6
    F = tx90_fk(S)
    if tool is not None:
        F = F @ tool
    pos = np.linalg.norm(F[:, :3, 3] - T_target[:3, 3], axis=1)
    rot = rot_err(F[:, :3, :3], T_target[:3, :3])
    assert pos.max(initial=0.0) < tol
    assert rot.max(initial=0.0) < tol


def assert_within_limits(S):
    assert np.all(S >= LO) and np.all(S <= HI)


def contains(S, q, tol=1e-7):
    return S.shape[0] > 0 and np.abs(S - q).max(axis=1).min() < tol


# ---------------------------------------------------------------------- limits / FK
def test_limits_table():
    deg = np.rad2deg(TX90_LIMITS)
    expected = [[-180, 180], [-130, 147.5], [-145, 145], [-270, 270], [-115, 140], [-270, 270]]
    np.testing.assert_allclose(deg, expected, rtol=0, atol=1e-12)


def test_fk_matches_reference_product():
    rng = np.random.default_rng(1)
    # Include values outside the limits too: FK must not care.
    Q = np.vstack([random_q(rng, 300), rng.uniform(-7, 7, size=(100, 6))])
    T = tx90_fk(Q)
    assert T.shape == (400, 4, 4)
    ref = np.array([ref_fk(q) for q in Q])
    np.testing.assert_allclose(T, ref, rtol=0, atol=1e-12)
    # Single configuration -> single (4, 4).
    np.testing.assert_allclose(tx90_fk(Q[0]), ref[0], rtol=0, atol=1e-12)


def test_fk_zero_is_straight_up():
    T = tx90_fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(T[:3, 3], [0.05, 0.05, 0.478 + 0.425 + 0.425 + 0.1], atol=1e-15)


# ---------------------------------------------------------------------- round trip
def test_random_round_trip_10000():
    rng = np.random.default_rng(12345)
    n = 10000
    Q = random_q(rng, n)
    T = tx90_fk(Q)
    ik = TX90IK()
    sols = [ik.solve(P) for P in T]
    counts = np.array([s.shape[0] for s in sols])
    assert counts.min() >= 1
    S = np.concatenate(sols)
    idx = np.repeat(np.arange(n), counts)

    # Every solution reproduces its pose.
    F = tx90_fk(S)
    pos = np.linalg.norm(F[:, :3, 3] - T[idx, :3, 3], axis=1)
    rot = rot_err(F[:, :3, :3], T[idx, :3, :3])
    assert pos.max() < 1e-9
    assert rot.max() < 1e-9
    assert_within_limits(S)

    # The generating configuration is among the solutions of its pose.
    d = np.abs(S - Q[idx]).max(axis=1)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    best = np.minimum.reduceat(d, starts)
    assert best.max() < 1e-7

    # No near-duplicates and 2*pi completeness of joints 4 and 6 (checked on a subset).
    for s in sols[:500]:
        if s.shape[0] > 1:
            dd = np.abs(s[:, None, :] - s[None, :, :]).max(axis=2)
            np.fill_diagonal(dd, np.inf)
            assert dd.min() > 1e-9
        for row in s:
            for j in (3, 5):
                for shift in (2 * np.pi, -2 * np.pi):
                    if LO[j] <= row[j] + shift <= HI[j]:
                        other = row.copy()
                        other[j] += shift
                        assert contains(s, other, 1e-12)


def test_eight_branches_with_one_turn_limits():
    # With every joint limited to [-pi, pi] (one turn, so no expansion and no
    # joint-2/3/5 limit active) a pose has 4 solutions per shoulder branch whose
    # elbow triangle closes: up to the 8 classical branches.
    lim = np.tile([-np.pi, np.pi], (6, 1))
    ik = TX90IK(limits=lim)
    rng = np.random.default_rng(2)
    n_eight = 0
    for q in rng.uniform(-2.5, 2.5, size=(200, 6)):
        P = tx90_fk(q)
        S = ik.solve(P)
        # Independent count: wrist centre, sideways offset d, planar reach test.
        w = P[:3, 3] - 0.1 * P[:3, 2]
        x = math.sqrt(w[0] ** 2 + w[1] ** 2 - 0.05 ** 2)
        reach = [math.hypot(xs - 0.05, w[2] - 0.478) < 0.85 for xs in (x, -x)]
        assert S.shape == (4 * sum(reach), 6)
        n_eight += S.shape[0] == 8
        assert_reproduces(S, P)
        assert contains(S, q)
        # 2 elbow branches per shoulder branch, each with 2 wrist branches related
        # by (q4 + pi, -q5, q6 + pi).
        arm = {tuple(np.round(r[:3], 6)) for r in S}
        assert len(arm) == S.shape[0] // 2
        flip = q + np.array([0, 0, 0, np.pi, 0, np.pi])
        flip[4] = -q[4]
        flip = np.mod(flip + np.pi, 2 * np.pi) - np.pi
        assert contains(S, flip)
    assert n_eight > 20


# ---------------------------------------------------------------------- the compiled kernel
def _wrap(a):
    return np.angle(np.exp(1j * a))


def _branch_index(q):
    """The branch (4 * shoulder + 2 * elbow + wrist) of configurations q (N, 6), from the URDF
    table alone: shoulder bit = the wrist centre's x in the link_1 frame is negative (x =
    0.05 + 0.425 sin q2 + 0.425 sin(q2 + q3): joint 2's offset, then the two 0.425 m links
    turned by Ry), elbow bit = sin q3 < 0, wrist bit = sin q5 < 0. Also returns how far each
    configuration is from a bit's boundary (degenerate samples are left out)."""
    x = 0.05 + 0.425 * np.sin(q[:, 1]) + 0.425 * np.sin(q[:, 1] + q[:, 2])
    s3, s5 = np.sin(q[:, 2]), np.sin(q[:, 4])
    b = 4 * (x < 0) + 2 * (s3 < 0) + (s5 < 0)
    return b, np.minimum(np.minimum(np.abs(x), np.abs(s3)), np.abs(s5))


def test_compiled_branches_agree_with_numpy_fk_round_trips():
    # Reference: numpy only (tx90_fk, checked against the URDF product above, and the branch
    # bits of _branch_index); the compiled kernel must put the generating configuration on
    # its own branch index, and every branch it calls reachable must reproduce the pose.
    rng = np.random.default_rng(21)
    q = rng.uniform(np.maximum(LO, -np.pi), np.minimum(HI, np.pi), size=(3000, 6))
    b, margin = _branch_index(q)
    keep = margin > 1e-6
    q, b = q[keep], b[keep]
    poses = tx90_fk(q)
    br, ok = tx90_ik_branches(poses)
    n = len(q)
    assert br.shape == (n, 8, 6) and ok.shape == (n, 8)
    rows = np.arange(n)
    assert ok[rows, b].all()
    np.testing.assert_allclose(_wrap(br[rows, b] - q), 0.0, atol=1e-9)
    assert np.all(br >= -np.pi) and np.all(br < np.pi)  # every angle in [-pi, pi) (robot/angles.py)
    # Every reachable branch solves the pose, and lies on the branch its index names.
    F = tx90_fk(br[ok])
    target = np.repeat(poses, ok.sum(axis=1), axis=0)
    assert np.abs(F[:, :3, 3] - target[:, :3, 3]).max() < 1e-9
    assert rot_err(F[:, :3, :3], target[:, :3, :3]).max() < 1e-9
    own, own_margin = _branch_index(br[ok])
    index = np.broadcast_to(np.arange(8), ok.shape)[ok]
    assert np.all((own == index) | (own_margin < 1e-6))
    # Reachability per shoulder: the planar triangle closes (4 branches each), else none.
    w = poses[:, :3, 3] - 0.1 * poses[:, :3, 2]
    x = np.sqrt(w[:, 0] ** 2 + w[:, 1] ** 2 - 0.05 ** 2)
    for shoulder, xs in ((0, x), (1, -x)):
        reach = np.hypot(xs - 0.05, w[:, 2] - 0.478) < 0.85
        far = np.abs(np.hypot(xs - 0.05, w[:, 2] - 0.478) - 0.85) > 1e-9
        got = ok[:, 4 * shoulder:4 * shoulder + 4]
        assert np.all(got[far] == reach[far, None])


def test_compiled_solve_agrees_with_compiled_branches():
    # The limit-aware solver (one-turn limits: no pruning, no expansion) returns exactly the
    # reachable branches of the batched kernel, in branch order.
    lim = np.tile([-np.pi, np.pi], (6, 1))
    ik = TX90IK(limits=lim)
    rng = np.random.default_rng(22)
    q = rng.uniform(-2.5, 2.5, size=(300, 6))
    poses = tx90_fk(q)
    br, ok = tx90_ik_branches(poses)
    for P, rows, reach in zip(poses, br, ok):
        np.testing.assert_allclose(ik.solve(P), rows[reach], rtol=0, atol=1e-12)


def test_branches_frames_and_bad_input():
    rng = np.random.default_rng(23)
    poses = tx90_fk(random_q(rng, 50))
    left, right = np.eye(4), np.eye(4)
    left[:3, :3], left[:3, 3] = random_rotation(rng), (0.3, -0.2, 0.1)
    right[:3, :3], right[:3, 3] = random_rotation(rng), (0.0, 0.02, 0.1)
    # poses given as P such that the flange is left @ P @ right
    given = np.linalg.inv(left) @ poses @ np.linalg.inv(right)
    br, ok = tx90_ik_branches(given, left=left, right=right)
    br0, ok0 = tx90_ik_branches(poses)
    assert np.array_equal(ok, ok0)
    np.testing.assert_allclose(_wrap(br[ok] - br0[ok]), 0.0, atol=1e-9)
    # Not finite: reaches nothing (no NaN branch marked reachable).
    bad = poses[:3].copy()
    bad[0, 0, 3] = np.nan
    bad[1, 2, 2] = np.inf
    _, ok_bad = tx90_ik_branches(bad)
    assert not ok_bad[:2].any() and ok_bad[2].any()
    with pytest.raises(ValueError, match=r"poses must have shape \(N, 4, 4\), got shape \(4, 4\)"):
        tx90_ik_branches(poses[0])
    with pytest.raises(ValueError, match=r"left must be a 4x4 matrix"):
        tx90_ik_branches(poses, left=np.eye(3))


def test_solve_does_not_depend_on_the_pose_layout():
    # Read-only, Fortran-ordered, strided and list poses (numba compiles array layouts apart;
    # the solver converts them) give the same solutions.
    ik = TX90IK()
    q = np.array([0.3, 0.2, 0.5, 1.0, 0.7, -1.2])
    P = tx90_fk(q)
    expected = ik.solve(P, q)
    ro = P.copy()
    ro.setflags(write=False)
    stack = np.stack([P, P], axis=-1)  # P = stack[..., 0]: a strided view
    q_ro = q.copy()
    q_ro.setflags(write=False)
    for pose, q_ref in ((ro, q_ro), (np.asfortranarray(P), q.tolist()), (stack[..., 0], q), (P.tolist(), q)):
        np.testing.assert_array_equal(ik.solve(pose, q_ref), expected)


# ---------------------------------------------------------------------- unreachable
@pytest.mark.parametrize(
    "position",
    [
        (3.0, 0.0, 0.5),        # 3 m away: far out of reach
        (0.0, 0.0, 0.9),        # wrist centre on the joint-1 axis (inside the column)
        (0.02, -0.01, 1.0),     # wrist centre within the 0.05 m offset radius
        (0.0, 0.0, -3.0),       # far below
    ],
)
def test_unreachable_returns_empty(position):
    ik = TX90IK()
    P = np.eye(4)
    P[:3, 3] = position
    S = ik.solve(P)
    assert S.shape == (0, 6)
    assert ik.solve(P, np.zeros(6)).shape == (0, 6)


def test_reachable_only_outside_limits_is_empty():
    # Wrist centre exactly at the shoulder point (link_1 frame (0.05, 0.05, 0)),
    # flange pointing down: needs q3 = pi, beyond the +-145 deg limit.
    ik = TX90IK()
    P = np.diag([1.0, -1.0, -1.0, 1.0])
    P[:3, 3] = (0.05, 0.05, 0.478 - 0.1)
    assert ik.solve(P).shape == (0, 6)
    # With unlimited joint 3 it becomes reachable (so the emptiness came from limits).
    lim = TX90_LIMITS.copy()
    lim[2] = (-np.pi, np.pi)
    S = TX90IK(limits=lim).solve(P)
    assert S.shape[0] > 0
    assert np.all(np.abs(S[:, 2]) > TX90_LIMITS[2, 1])
    assert np.any(np.abs(np.abs(S[:, 2]) - np.pi) < 1e-7)
    assert_reproduces(S, P)


# ---------------------------------------------------------------------- singularity
def _singular_rows(S):
    # Rows on the singular wrist branch (other arm branches of the same pose are
    # generally not singular: their forearm points elsewhere).
    return S[np.abs(np.sin(S[:, 4])) < 1e-9]


def test_wrist_singularity():
    rng = np.random.default_rng(7)
    ik = TX90IK()
    Q = random_q(rng, 200)
    Q[:, 4] = 0.0
    for q in Q:
        P = tx90_fk(q)
        S0 = ik.solve(P)
        assert_reproduces(S0, P)
        assert_within_limits(S0)
        sing0 = _singular_rows(S0)
        assert sing0.shape[0] >= 1
        np.testing.assert_array_equal(sing0[:, 3], 0.0)  # no q_ref -> q4 = 0

        S = ik.solve(P, q_ref=q)
        assert_reproduces(S, P)
        assert_within_limits(S)
        sing = _singular_rows(S)
        assert sing.shape[0] >= 1
        np.testing.assert_array_equal(sing[:, 3], q[3])  # q4 taken from q_ref
        # Only q4 + q6 matters: it matches the generating sum mod 2*pi.
        dsum = np.mod(sing[:, 3] + sing[:, 5] - q[3] - q[5] + np.pi, 2 * np.pi) - np.pi
        assert np.abs(dsum).max() < 1e-9
        assert contains(S, q)
        np.testing.assert_allclose(ik.solve(P, q)[0], q, atol=1e-7)


def test_wrist_singularity_q_ref_q4_out_of_limits_uses_zero():
    ik = TX90IK()
    q = np.array([0.2, 0.1, 0.4, 1.0, 0.0, 1.0])
    P = tx90_fk(q)
    q_ref = q.copy()
    q_ref[3] = 10.0  # outside +-270 deg
    S = ik.solve(P, q_ref=q_ref)
    assert_reproduces(S, P)
    sing = _singular_rows(S)
    sing = sing[np.abs(sing[:, 0] - q[0]) < 1e-9]  # the generating arm branch
    assert sing.shape[0] == 2
    np.testing.assert_array_equal(sing[:, 3], 0.0)
    # q6 absorbs the sum q4 + q6 = 2.0, and both 2*pi equivalents appear.
    assert np.any(np.abs(sing[:, 5] - 2.0) < 1e-9)
    assert np.any(np.abs(sing[:, 5] - (2.0 - 2 * np.pi)) < 1e-9)


# ---------------------------------------------------------------------- > 360 deg ranges
def test_joint_ranges_beyond_full_turn():
    ik = TX90IK()
    q = np.array([0.3, 0.2, 0.5, 4.0, 0.7, -4.2])
    P = tx90_fk(q)
    S = ik.solve(P)
    assert contains(S, q)
    assert_reproduces(S, P)

    q = np.array([-0.5, 0.4, -0.3, 2.0, 0.6, 0.1])
    S = ik.solve(tx90_fk(q))
    q_minus = q.copy()
    q_minus[3] -= 2 * np.pi  # -4.28 rad, inside -270 deg
    assert contains(S, q)
    assert contains(S, q_minus)
    # q6 = 0.1: q6 - 2*pi = -6.18 is out of range and must NOT appear.
    q_bad = q.copy()
    q_bad[5] -= 2 * np.pi
    assert not contains(S, q_bad)


def test_joint1_both_ends_at_pi():
    ik = TX90IK()
    q = np.array([np.pi, 0.3, 0.4, 0.2, 0.5, 0.1])
    S = ik.solve(tx90_fk(q))
    q_neg = q.copy()
    q_neg[0] = -np.pi
    assert contains(S, q)
    assert contains(S, q_neg)
    assert_within_limits(S)


def test_configuration_at_limits():
    ik = TX90IK()
    for q in (
        np.array([0.3, HI[1], LO[2], HI[3], HI[4], LO[5]]),
        np.array([-0.7, LO[1], HI[2], LO[3], LO[4], HI[5]]),
    ):
        P = tx90_fk(q)
        S = ik.solve(P)
        assert contains(S, q, 1e-7)
        assert_within_limits(S)
        assert_reproduces(S, P)


# ---------------------------------------------------------------------- tool
def test_tool_transform():
    rng = np.random.default_rng(3)
    tool = np.eye(4)
    tool[:3, :3] = random_rotation(rng)
    tool[:3, 3] = (0.01, -0.02, 0.12)
    ik = TX90IK(tool=tool)
    for q in random_q(rng, 50):
        P_tool = tx90_fk(q) @ tool
        np.testing.assert_allclose(ik.fk(q), P_tool, atol=1e-15)
        S = ik.solve(P_tool)
        assert contains(S, q)
        assert_reproduces(S, P_tool, tool=tool)
        np.testing.assert_allclose(ik.solve(P_tool, q)[0], q, atol=1e-7)
    # Without the tool the same pose is (generally) a different problem.
    q = np.array([0.3, 0.2, 0.5, 1.0, 0.7, -1.2])
    assert not contains(TX90IK().solve(tx90_fk(q) @ tool), q)


# ---------------------------------------------------------------------- nearest first
def test_solve_with_q_ref_puts_the_generating_config_first():
    rng = np.random.default_rng(11)
    ik = TX90IK()
    for q in random_q(rng, 200):
        P = tx90_fk(q)
        q_ref = q + rng.normal(scale=1e-4, size=6)
        S = ik.solve(P, q_ref)
        np.testing.assert_allclose(S[0], q, atol=1e-7)
        # solve() with q_ref is sorted nearest first.
        dist = np.linalg.norm(S - q_ref, axis=1)
        assert np.all(np.diff(dist) >= 0)


def test_unreachable_with_q_ref_is_empty():
    P = np.eye(4)
    P[:3, 3] = (0.0, 3.0, 0.478)
    assert TX90IK().solve(P, np.zeros(6)).shape == (0, 6)


# ---------------------------------------------------------------------- bad input
def _good_pose():
    return tx90_fk(np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]))


def test_bad_pose_shape():
    with pytest.raises(ValueError, match=r"pose must be a 4x4 matrix, got shape \(3, 3\)"):
        TX90IK().solve(np.eye(3))
    with pytest.raises(ValueError, match=r"pose must be a 4x4 matrix, got shape \(16,\)"):
        TX90IK().solve(np.zeros(16))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_bad_pose_non_finite(bad):
    P = _good_pose()
    P[1, 3] = bad
    with pytest.raises(ValueError, match="pose contains NaN or inf"):
        TX90IK().solve(P)


def test_bad_pose_not_orthonormal():
    P = _good_pose()
    P[0, 0] += 1e-3
    with pytest.raises(ValueError, match="pose rotation part is not orthonormal"):
        TX90IK().solve(P)
    # A 1e-8 perturbation is within the tolerance and accepted.
    P = _good_pose()
    P[0, 0] += 1e-8
    assert TX90IK().solve(P).shape[1] == 6


def test_bad_pose_reflection_and_bottom_row():
    P = _good_pose()
    P[:3, 0] *= -1.0
    with pytest.raises(ValueError, match="pose rotation part is a reflection"):
        TX90IK().solve(P)
    P = _good_pose()
    P[3, 0] = 0.5
    with pytest.raises(ValueError, match="pose bottom row"):
        TX90IK().solve(P)


def test_bad_q_ref():
    ik = TX90IK()
    P = _good_pose()
    with pytest.raises(ValueError, match="q_ref has 5 values, expected 6"):
        ik.solve(P, q_ref=np.zeros(5))
    with pytest.raises(ValueError, match="q_ref has 7 values, expected 6"):
        ik.solve(P, np.zeros(7))
    with pytest.raises(ValueError, match="q_ref contains NaN or inf"):
        ik.solve(P, [0, 0, np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match="q_ref must be a 1-D"):
        ik.solve(P, q_ref=np.zeros((2, 3)))


def test_bad_tool_and_limits():
    with pytest.raises(ValueError, match=r"tool must be a 4x4 matrix, got shape \(3, 4\)"):
        TX90IK(tool=np.zeros((3, 4)))
    with pytest.raises(ValueError, match=r"limits must have shape \(6, 2\)"):
        TX90IK(limits=np.zeros((5, 2)))


def test_follow_branch_reproduces_a_continuous_arm_motion_and_names_failures():
    from hand_arm_planning.robot.ik import (FOLLOW_END, FOLLOW_JUMP, FOLLOW_NO_START, FOLLOW_OK,
                                            FOLLOW_UNREACHED, follow_branch, tx90_ik_branches)

    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(20):
        qa = rng.uniform(-2.0, 2.0, 6)
        qa[2] = rng.uniform(0.5, 2.0)  # away from the elbow and wrist singularities: one branch
        qa[4] = rng.uniform(0.5, 1.5)
        qb = qa + rng.uniform(-0.3, 0.3, 6)
        path = qa + np.linspace(0, 1, 60)[:, None] * (qb - qa)
        br, ok = tx90_ik_branches(tx90_fk(path))
        code, arm = follow_branch(br, ok, qa, qb, 0.2)
        if code == FOLLOW_UNREACHED:
            continue
        assert code == FOLLOW_OK
        assert np.abs(arm - path).max() < 1e-8  # unwrapped: the same angles, not mod 2 pi
        assert np.array_equal(arm[0], qa) and np.array_equal(arm[-1], qb)
        other = qb.copy()
        other[5] += 2 * np.pi  # the same pose, another turn of joint 6
        assert follow_branch(br, ok, qa, other, 0.2)[0] == FOLLOW_END
        assert follow_branch(br, ok, qa + 0.01, qb, 0.2)[0] == FOLLOW_NO_START
        assert follow_branch(br[::6], ok[::6], qa, qb, 1e-3)[0] == FOLLOW_JUMP
        lost = ok.copy()
        lost[30] = False
        assert follow_branch(br, lost, qa, qb, 0.2)[0] == FOLLOW_UNREACHED
        checked += 1
    assert checked >= 10
