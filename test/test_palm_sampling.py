# SPDX-License-Identifier: BSD-3-Clause
"""SamplePalm (Algorithm 2) and the SO(3) baseline: samples on the constraint, in the box,
reachable within limits; the baseline's rotations uniform; the stop condition honoured."""
import numpy as np
import pytest

from hand_arm_planning.method.constraint import SIGHT_DISTANCE, PalmConstraint
from hand_arm_planning.method.palm_sampling import CHUNK_MISS, FIRST_CHUNK, PalmSampler, random_rotations
from hand_arm_planning.planning.stop import StopCondition


@pytest.fixture(scope="module")
def setup(system):
    kin = system.kinematics
    goal = system.scene.configuration("goal")
    sight = kin.sight_pose(goal)
    target = sight[:3, 3] + SIGHT_DISTANCE * sight[:3, 0]
    constraint = PalmConstraint(target, kin.palm_to_sight, sight)
    ref = constraint.coordinates(kin.palm_pose(goal))
    return kin, goal, constraint, ref


@pytest.mark.parametrize("k", [0.0, 0.5])
def test_constrained_samples_point_at_p_w_in_the_box_within_limits(system, setup, k):
    kin, goal, constraint, ref = setup
    sampler = PalmSampler(system, constraint, goal[kin.hand_index])
    rng = np.random.default_rng(4)
    rho_x = 0.05 + k * 0.20
    rho_a = np.pi / 4 + k * np.pi / 4
    got = [sampler.sample(rng, ref[:3], ref[3], k, goal[kin.arm_index]) for _ in range(40)]
    got = [s for s in got if s is not None]
    assert len(got) >= 30
    m = system.model
    for s in got:
        q = sampler.hand_full(s.arm)
        assert np.all(m.within_limits(q[None]))
        assert system.checker.valid(q[None], categories={"arm"})[0]
        np.testing.assert_allclose(kin.palm_pose(q), s.pose, atol=1e-9)  # the IK solves the pose
        assert constraint.pointing_error(kin.sight_pose(q)) < 1e-9  # on the constraint
        assert np.all(np.abs(s.palm[:3] - ref[:3]) <= rho_x + 1e-12)  # in the cube
        assert abs(np.angle(np.exp(1j * (s.palm[3] - ref[3])))) <= rho_a + 1e-12  # in the roll interval
        np.testing.assert_allclose(constraint.coordinates(s.pose), s.palm, atol=1e-9)
        assert np.linalg.norm(constraint.target - s.palm[:3]) >= constraint.min_distance


def test_baseline_rotations_are_uniform_over_so3():
    rng = np.random.default_rng(0)
    r = random_rotations(rng, 20000)
    np.testing.assert_allclose(r.transpose(0, 2, 1) @ r, np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    assert np.all(np.linalg.det(r) > 0)
    # Haar measure: E[R] = 0 and the rotation angle has the CDF (t - sin t) / pi.
    assert np.abs(r.mean(axis=0)).max() < 0.02
    angle = np.arccos(np.clip((np.trace(r, axis1=1, axis2=2) - 1) / 2, -1, 1))
    t = np.sort(angle)
    cdf = (t - np.sin(t)) / np.pi
    ks = np.abs(np.arange(1, len(t) + 1) / len(t) - cdf).max()
    assert ks < 0.015  # Kolmogorov-Smirnov distance (critical value at 1 %: 0.0115 for n = 20000)


def test_baseline_sampler_draws_orientations_and_stays_in_the_box(system, setup):
    kin, goal, _, ref = setup
    sampler = PalmSampler(system, None, goal[kin.hand_index])
    rng = np.random.default_rng(2)
    got = [sampler.sample(rng, ref[:3], 0.0, 0.0, goal[kin.arm_index]) for _ in range(20)]
    got = [s for s in got if s is not None]
    assert len(got) >= 10
    for s in got:
        assert s.palm is None
        assert np.all(np.abs(s.pose[:3, 3] - ref[:3]) <= 0.05 + 1e-12)
        np.testing.assert_allclose(kin.palm_pose(sampler.hand_full(s.arm)), s.pose, atol=1e-9)
    z = np.array([s.pose[:3, 2] for s in got])
    assert np.linalg.norm(z.mean(axis=0)) < 0.9  # not one orientation


def test_the_stop_condition_ends_the_attempts(system, setup):
    kin, goal, constraint, ref = setup
    sampler = PalmSampler(system, constraint, goal[kin.hand_index], max_attempts=10_000)
    far = ref[:3] + [5.0, 0.0, 0.0]  # out of reach: every attempt fails
    stop = StopCondition(0.0)  # already past its deadline
    assert sampler.sample(np.random.default_rng(0), far, 0.0, 0.0, goal[kin.arm_index], stop=stop) is None
    assert stop.checks == 1 and stop.reason == "timeout"  # one batch, then it asked and stopped
    counting = StopCondition(None)
    assert sampler.sample(np.random.default_rng(0), far, 0.0, 0.0, goal[kin.arm_index], stop=counting) is None
    assert counting.checks == 10_000 // sampler.batch - 1  # without a stop: every batch, asked between them


def test_candidates_are_evaluated_as_many_columns_at_a_time_as_the_acceptance_asks(system, setup):
    """chunk_size: FIRST_CHUNK before any evidence, 1 where nearly every candidate is taken,
    the whole batch where none is, in between enough that all fail with <= CHUNK_MISS; and the
    samples are those of evaluating every candidate of a round at once (the first acceptable
    in draw order), the same random stream."""
    kin, goal, constraint, ref = setup
    sampler = PalmSampler(system, constraint, goal[kin.hand_index])
    assert sampler.chunk_size() == FIRST_CHUNK
    sampler.evaluated, sampler.solved, sampler.tested, sampler.free = 1000, 995, 995, 990
    assert sampler.chunk_size() == 1
    sampler.solved = sampler.free = 0
    assert sampler.chunk_size() == sampler.batch
    sampler.solved, sampler.tested, sampler.free = 500, 500, 500  # half accepted
    n = sampler.chunk_size()
    assert 0.5 ** n <= CHUNK_MISS < 0.5 ** (n - 1)
    ks = np.array([0.0, 1.0, 0.25, 0.0, 0.5, 0.75, 0.0, 0.1] * 4)
    positions = ref[:3] + np.outer(ks, [0.05, -0.1, 0.08])
    alphas, arm_refs = ref[3] + 0.3 * ks, np.repeat(goal[kin.arm_index][None], len(ks), axis=0)
    chunked = PalmSampler(system, constraint, goal[kin.hand_index])
    whole = PalmSampler(system, constraint, goal[kin.hand_index])
    whole.chunk_size = lambda: whole.batch  # every candidate of a round at once
    for seed in range(3):
        got = chunked.sample_many(np.random.default_rng(seed), positions, alphas, ks, arm_refs)
        want = whole.sample_many(np.random.default_rng(seed), positions, alphas, ks, arm_refs)
        assert [g is None for g in got] == [w is None for w in want]
        for g, w in zip(got, want):
            if g is not None:
                assert np.array_equal(g.arm, w.arm) and np.array_equal(g.palm, w.palm) and g.branch == w.branch
    assert chunked.evaluated < whole.evaluated / 2  # most requests took their first candidates


def test_many_requests_at_once_each_sampled_in_its_own_box(system, setup):
    """sample_many: B requests in one call, each sample on the constraint, in its own request's
    cube and roll interval (its own k), with an arm free of itself that solves its pose."""
    kin, goal, constraint, ref = setup
    sampler = PalmSampler(system, constraint, goal[kin.hand_index])
    rng = np.random.default_rng(9)
    ks = np.array([0.0, 1.0, 0.25, 0.0, 0.5, 0.75, 0.0, 0.1])
    positions = ref[:3] + np.outer(ks, [0.05, -0.1, 0.08])
    alphas = ref[3] + 0.3 * ks
    arm_refs = np.repeat(goal[kin.arm_index][None], len(ks), axis=0)
    got = sampler.sample_many(rng, positions, alphas, ks, arm_refs)
    assert len(got) == len(ks) and sum(s is not None for s in got) >= 6
    for k, p, a, s in zip(ks, positions, alphas, got):
        if s is None:
            continue
        q = sampler.hand_full(s.arm)
        assert system.checker.valid(q[None], categories={"arm"})[0] and np.all(system.model.within_limits(q[None]))
        np.testing.assert_allclose(kin.palm_pose(q), s.pose, atol=1e-9)
        assert constraint.pointing_error(kin.sight_pose(q)) < 1e-9
        assert np.all(np.abs(s.palm[:3] - p) <= 0.05 + k * 0.20 + 1e-12)
        assert abs(np.angle(np.exp(1j * (s.palm[3] - a)))) <= np.pi / 4 * (1 + k) + 1e-12
    # A request out of reach gets None, the others their samples.
    positions[2] += [5.0, 0.0, 0.0]
    got = PalmSampler(system, constraint, goal[kin.hand_index], max_attempts=64).sample_many(
        rng, positions, alphas, ks, arm_refs)
    assert got[2] is None and sum(s is not None for s in got) >= 5
