# SPDX-License-Identifier: BSD-3-Clause
"""OMPL baselines (optional dependency): result structure and honesty of the reported fields."""
import numpy as np
import pytest

pytest.importorskip("ompl")

from hand_arm_planning.method.constraint import SIGHT_DISTANCE, PalmConstraint  # noqa: E402
from hand_arm_planning.cli.ompl_baselines import (PLANNERS, SightResidual, densify, ompl_available,  # noqa: E402
                                                  path_length, pointing_error, pointing_target, run_ompl)

KEYS = {"planner", "success", "time", "path_length", "n_states", "max_pointing_error", "message", "path"}


def _independent_pointing_error(system, goal, Q):
    sight = system.sight_pose(goal)
    target = sight[:3, 3] + SIGHT_DISTANCE * sight[:3, 0]
    return PalmConstraint(target, np.eye(4), sight).pointing_error(system.sight_pose(Q))


def test_available():
    assert ompl_available()


@pytest.mark.parametrize("kwargs, match", [
    ({"planner": "RRT*"}, "RRTConnect, PRM, ProjectedRRTConnect"),
    ({"max_time": 0}, "max_time"),
    ({"max_time": -1.0}, "max_time"),
    ({"max_time": float("nan")}, "max_time"),
    ({"seed": 0}, "seed"),
    ({"resolution": 0.0}, "resolution"),
])
def test_bad_arguments(system, task, kwargs, match):
    args = {"planner": "RRTConnect", "max_time": 1.0, "seed": 1, **kwargs}
    with pytest.raises(ValueError, match=match):
        run_ompl(system, task[0], task[1], **args)


def test_bad_configuration_shape(system, task):
    with pytest.raises(ValueError, match="start"):
        run_ompl(system, task[0][:5], task[1], "PRM", 1.0, 1)


def test_invalid_start_is_a_reported_failure(system, task):
    q = task[0].copy()
    q[0] = system.model.upper[0] + 1.0  # outside the joint limits
    r = run_ompl(system, q, task[1], "RRTConnect", 1.0, 1)
    assert r["success"] is False and "start" in r["message"]


def test_the_constraint_is_the_projects_and_its_jacobian_matches_finite_differences(system):
    m = system.model
    goal = system.scene.configuration("goal")
    target = pointing_target(system, goal)
    sight = system.sight_pose(goal)
    np.testing.assert_allclose(target, sight[:3, 3] + SIGHT_DISTANCE * sight[:3, 0], atol=1e-12)
    chain = SightResidual(system, goal, target)
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(5):
        q = m.lower + rng.random(m.dof) * (m.upper - m.lower)
        f, cos, dist = chain.pointing(q)
        assert np.arcsin(min(1.0, np.linalg.norm(f))) == pytest.approx(
            pointing_error(system, target, q)[0], abs=1e-9) or cos < 0
        fd = np.empty((2, m.dof))
        for i in range(m.dof):
            e = np.zeros(m.dof)
            e[i] = h
            fd[:, i] = (chain.pointing(q + e)[0] - chain.pointing(q - e)[0]) / (2 * h)
        np.testing.assert_allclose(chain.jacobian(q), fd, atol=1e-7)
    f, cos, _ = chain.pointing(goal)
    assert np.abs(f).max() < 1e-9 and cos > 0.999
    assert pointing_error(system, target, goal)[0] < 1e-9


def test_densify_and_length():
    P = np.array([[0.0, 0.0], [0.1, 0.0], [0.1, -0.035]])
    D = densify(P, 0.01)
    assert np.abs(np.diff(D, axis=0)).max() <= 0.01 + 1e-12
    assert np.allclose(D[0], P[0]) and np.allclose(D[-1], P[-1]) and len(D) == 1 + 10 + 4
    assert path_length(P) == pytest.approx(0.135)


@pytest.mark.parametrize("planner", PLANNERS)
def test_planner_result_is_honest(system, task, planner):
    start, goal = task
    # ProjectedRRTConnect finds no path on this problem in 15 s either (0 % in docs/benchmarks.md):
    # 3 s check its honest failure and the deadline guard as well as 15 did. RRTConnect and PRM
    # find theirs in 0.5-2 s on an idle machine; OMPL's PRM grows its roadmap in a thread of its
    # own until the limit when it has not, so 15 s cost 15 s of CPU under load for no more checks.
    max_time = 3.0 if planner == "ProjectedRRTConnect" else 6.0
    r = run_ompl(system, start, goal, planner, max_time=max_time, seed=1)
    assert KEYS <= set(r) and r["planner"] == planner
    assert isinstance(r["success"], bool) and r["time"] > 0
    assert r["time"] < max_time + 5.0  # the deadline guard keeps OMPL near the limit
    if not r["success"]:
        assert isinstance(r["message"], str) and r["message"]
        return
    P = r["path"]
    assert P.shape[1] == system.model.dof and r["n_states"] == len(P)
    assert np.abs(P[0] - start).max() <= 1e-6 and np.abs(P[-1] - goal).max() <= 1e-6
    assert r["path_length"] == pytest.approx(path_length(P))
    dense = densify(P)
    assert np.abs(np.diff(dense, axis=0)).max() <= 0.01 + 1e-12
    assert system.checker.valid(dense).all()
    if planner == "ProjectedRRTConnect":
        # Everything after the unconstrained first edge (start -> projected start) points at P_W.
        rest = densify(P[1:])
        err = _independent_pointing_error(system, goal, rest)
        assert err.max() <= 1e-3
        assert r["max_pointing_error"] == pytest.approx(err.max(), abs=1e-9)
        assert r["first_edge_length"] == pytest.approx(np.linalg.norm(P[1] - P[0]))
