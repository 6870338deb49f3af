# SPDX-License-Identifier: BSD-3-Clause
"""The finger posture pool (hand/posture_pool.py, `finger_pool`): valid postures of the real
hand's PMD sampler, the same entries whatever the order chunks are filled in, read from a start
the plan's own stream draws; a plan's result does not depend on what ran before it."""
import numpy as np
import pytest

from hand_arm_planning.hand.pmd import FingerSampler, PmdSet, SamplingInterrupted, UniformFingerSampler, load_pmd
from hand_arm_planning.hand.posture_pool import CHUNK, EAGER_FILL_ENTRIES, PosturePool, shared_pool
from hand_arm_planning.resources import data_path


@pytest.fixture(scope="module")
def paper(system):
    return load_pmd(data_path("config/pmd_sah_paper.yaml")).reorder(system.hand_joint_names)


def _sampler(system, pmd, **kw):
    return FingerSampler.from_robot(pmd, system.model, system.checker, **kw)


def test_entries_are_valid_postures_of_the_sampler(system, paper):
    pool = PosturePool(2 * CHUNK)
    s = _sampler(system, paper)
    q, e = pool.take(s, 0, 2 * CHUNK)
    assert q.shape == (2 * CHUNK, 13) and e.shape == (2 * CHUNK, paper.k)
    m = system.model
    full = np.tile(np.clip(np.zeros(m.dof), m.lower, m.upper), (len(q), 1))
    full[:, system.hand_index] = q
    assert np.all(m.within_limits(full))
    assert not np.any(system.checker.in_collision(full, categories={"hand"}))
    assert np.all(paper.in_box(e))
    np.testing.assert_allclose(paper.postures_from_coordinates(e), q, atol=1e-12)
    assert len(np.unique(q, axis=0)) == len(q)  # independent draws, no repeats
    # the fills were counted as the sampler's draws, rejections included (the SAH's box collides)
    assert s.rejected_collision > 0 and s.attempts >= 2 * CHUNK + s.rejected_collision + s.rejected_limits


def test_entries_do_not_depend_on_the_fill_order(system, paper):
    forward, backward = PosturePool(3 * CHUNK), PosturePool(3 * CHUNK)
    s = _sampler(system, paper)
    a, _ = forward.take(s, 0, 3 * CHUNK)
    for c in (2, 0, 1):
        backward.take(s, c * CHUNK + 5, 1)
    b, _ = backward.take(s, 0, 3 * CHUNK)
    np.testing.assert_array_equal(a, b)
    assert backward.filled.all()


def test_fill_fills_every_chunk_with_what_reading_fills(system, paper):
    read, filled = PosturePool(3 * CHUNK), PosturePool(3 * CHUNK)
    s = _sampler(system, paper)
    a, _ = read.take(s, 0, 3 * CHUNK)
    filled.take(s, CHUNK, 1)  # one chunk read first: fill fills the other two
    assert filled.fill(s) == 2 and filled.filled.all()
    assert filled.fill(s) == 0  # full: nothing to do
    np.testing.assert_array_equal(filled.q, a)


def test_a_planner_fills_its_samplers_pool_when_it_is_made(system, task, tmp_path):
    from hand_arm_planning.method.planner import HandArmPlanner
    from hand_arm_planning.method.problem import finger_sampler

    planner = HandArmPlanner(system)
    cfg = planner.config
    pool = finger_sampler(system, planner._pmd(cfg.pmd_file), cfg.finger_pool).pool
    assert pool is not None and pool.filled.all() and planner.fill_finger_pool() == 0
    r = planner.plan(*task, seed=11, max_time=60, reuse_roadmap=False)
    assert r.success and r.stats["finger_draws"] == 0  # no plan pays for a fill
    # the uniform baseline's sampler has a pool of its own, filled when the config asks for it
    planner.config = cfg.updated(use_pmd=False)
    uniform = finger_sampler(system, None, cfg.finger_pool).pool
    assert uniform is not pool and uniform.filled.all()
    # a pool too large to fill at once is left to the reads
    big = EAGER_FILL_ENTRIES + CHUNK
    HandArmPlanner(system, cfg.updated(finger_pool=big))
    assert not finger_sampler(system, planner._pmd(cfg.pmd_file), big).pool.filled.any()
    # a PMD file that does not load is the plans' to report, not the constructor's
    broken = tmp_path / "broken.yaml"
    broken.write_text("not: a pmd set\n")
    other = HandArmPlanner(system, cfg.updated(pmd_file=str(broken)))
    bad = other.plan(*task, seed=1, max_time=5)
    assert bad.failure_reason == "invalid_request" and "pmd_file" in bad.message, bad.message


def test_reading_wraps_round_and_the_size_is_whole_chunks(system, paper):
    pool = PosturePool(CHUNK + 1)
    assert pool.size == 2 * CHUNK and pool.chunks == 2
    s = _sampler(system, paper)
    q, _ = pool.take(s, pool.size - 10, 30)
    np.testing.assert_array_equal(q[:10], pool.q[-10:])
    np.testing.assert_array_equal(q[10:], pool.q[:20])
    # a read longer than the pool meets its first entries again, every chunk filled
    longer = PosturePool(3 * CHUNK)
    q, _ = longer.take(s, CHUNK + 7, 3 * CHUNK + 20)
    assert longer.filled.all() and len(q) == 3 * CHUNK + 20
    np.testing.assert_array_equal(q[:20], q[3 * CHUNK:])
    assert longer.take(s, 0, 0)[0].shape == (0, 13)  # nothing read, nothing filled
    with pytest.raises(ValueError, match="at least 1 entry"):
        PosturePool(0)


def test_a_sampler_reads_on_from_where_its_stream_says(system, paper):
    s1 = _sampler(system, paper, pool_size=4 * CHUNK)
    s2 = _sampler(system, paper, pool_size=4 * CHUNK)
    assert s1.pool is s2.pool  # one pool per model and distribution
    a = np.concatenate([s1.sample(np.random.default_rng(4), 100), s1.sample(np.random.default_rng(99), 50)])
    b = s2.sample(np.random.default_rng(4), 150)  # the start comes from the first request's stream
    np.testing.assert_array_equal(a, b)
    start = int(np.random.default_rng(4).integers(4 * CHUNK))
    idx = (start + np.arange(150)) % (4 * CHUNK)
    np.testing.assert_array_equal(b, s1.pool.q[idx])
    np.testing.assert_array_equal(s2.last_coordinates, s1.pool.e[idx])
    # another distribution (the uniform baseline, another PMD box) has a pool of its own
    u = UniformFingerSampler.from_robot(system.hand_joint_names, system.model, system.checker,
                                        pool_size=4 * CHUNK)
    other = PmdSet(paper.joint_names, paper.mean, paper.directions, 0.5 * paper.lambdas)
    assert u.pool is not s1.pool and _sampler(system, other, pool_size=4 * CHUNK).pool is not s1.pool
    assert shared_pool(system.model, ("another key",), 256) is not s1.pool


def test_a_stop_while_filling_leaves_the_chunk_unfilled(system, paper):
    class StopNow:
        reason = "cancelled"

        def stop(self):
            return True

    pool = PosturePool(CHUNK)
    s = FingerSampler(paper, *_limits(system), valid=lambda t: np.zeros(len(t), bool), max_attempts=10 ** 6)
    with pytest.raises(SamplingInterrupted, match="while filling the finger posture pool"):
        pool.take(s, 0, 5, StopNow())
    assert not pool.filled.any()
    q, _ = pool.take(_sampler(system, paper), 0, CHUNK)  # a good sampler fills it as a fresh pool would
    np.testing.assert_array_equal(q, PosturePool(CHUNK).take(_sampler(system, paper), 0, CHUNK)[0])


def _limits(system):
    m = system.model
    return m.lower[system.hand_index], m.upper[system.hand_index]


def test_a_plan_does_not_depend_on_the_plans_before_it(system, task):
    from hand_arm_planning.method.planner import HandArmPlanner

    start, goal = task
    first = HandArmPlanner(system).plan(start, goal, seed=5, max_time=60, reuse_roadmap=False)
    planner = HandArmPlanner(system)
    for seed in (1, 2):
        assert planner.plan(start, goal, seed=seed, max_time=60, reuse_roadmap=False).success
    again = planner.plan(start, goal, seed=5, max_time=60, reuse_roadmap=False)
    assert first.success and again.success
    np.testing.assert_array_equal(first.path, again.path)
    assert again.stats["finger_draws"] == 0  # the pool was filled when the planner was made
    # finger_pool 0: each plan rejects afresh, as the paper's sampler does
    fresh = planner.plan(start, goal, seed=5, max_time=60, reuse_roadmap=False, finger_pool=0)
    assert fresh.success and fresh.stats["finger_draws"] > 0
    bad = planner.plan(start, goal, finger_pool=-1)
    assert bad.failure_reason == "invalid_request" and "finger_pool" in bad.message


def test_systems_of_the_same_robot_share_a_pool_another_robot_has_its_own(system, paper):
    from hand_arm_planning.resources import data_path as path
    from hand_arm_planning.robot.system import load_system

    clutter = load_system(scene=path("config/scenes/clutter.yaml"))
    iiwa = load_system(scene=path("config/scenes/iiwa_two_cans.yaml"))
    assert clutter.model is not system.model
    mine = _sampler(system, paper, pool_size=4 * CHUNK).pool
    assert _sampler(clutter, paper, pool_size=4 * CHUNK).pool is mine  # every scene loads its own model
    iiwa_pmd = paper.reorder(iiwa.hand_joint_names)
    assert FingerSampler.from_robot(iiwa_pmd, iiwa.model, iiwa.checker, pool_size=4 * CHUNK).pool is not mine


def test_threads_filling_one_pool_get_what_one_thread_gets(system, paper):
    """Planners in several threads may share a pool: each chunk is filled once, under a lock, and
    every reader sees the same entries as a reader alone would."""
    import threading

    alone = PosturePool(6 * CHUNK)
    want, _ = alone.take(_sampler(system, paper), 0, 6 * CHUNK)
    shared, got, errors = PosturePool(6 * CHUNK), {}, []

    def read(k):
        try:
            got[k] = shared.take(_sampler(system, paper), k * 100, 3 * CHUNK)[0]
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=read, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and shared.filled[:5].all()
    for k, q in got.items():
        np.testing.assert_array_equal(q, want[(k * 100 + np.arange(3 * CHUNK)) % (6 * CHUNK)])
