# SPDX-License-Identifier: BSD-3-Clause
"""The timed trajectory stays in the certified tube when a controller interpolates it (issue 10).

The planner certifies the straight joint-space segments between consecutive path points; a
controller interpolating linearly follows them, a cubic (Hermite) one strays from them by at
most trajectory.interpolation_deviation, a quintic one (with the accelerations) by at most
interpolation_deviation(traj, 'quintic'). Sampled at 10x the point rate, each must keep clear
of every obstacle, and of every non-target obstacle by at least padding - eps_max.
"""
import numpy as np
import pytest
from scipy.interpolate import BPoly, CubicHermiteSpline

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.execution.trajectory import interpolation_deviation
from hand_arm_planning.method.timed_plan import time_result
from hand_arm_planning.method.verify import margins_of_result
from hand_arm_planning.robot.edges import EdgeCertifier


@pytest.fixture(scope="module")
def timed(system):
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    r = HandArmPlanner(system).plan(start, goal, seed=1, max_time=60)
    assert r.success, r.message
    traj = time_result(system.model, r).trajectory  # at rest at the corners (issue 19)
    assert traj.method == "toppra" and len(traj) == len(r.path)
    np.testing.assert_array_equal(traj.positions, r.path)
    return r, traj, EdgeCertifier(system.checker, margins_of_result(system, r, goal))


def test_deviation_bound_is_zero_for_straight_motion():
    from hand_arm_planning.execution.trajectory import TimedTrajectory

    q = np.outer(np.linspace(0, 1, 5) ** 2, [1.0, -2.0])  # on a line, accelerating
    t = np.linspace(0, 1, 5)
    v = np.gradient(q, t, axis=0)
    traj = TimedTrajectory(["a", "b"], t, q, v, np.zeros_like(q), "test")
    assert np.abs(interpolation_deviation(traj)).max() < 1e-12
    bent = TimedTrajectory(["a", "b"], t, q, v + [0.0, 0.4], np.zeros_like(q), "test")
    dev = interpolation_deviation(bent)
    # Off the line: the cubic's worst sideways offset is within the bound.
    spline = CubicHermiteSpline(t, q, bent.velocities)
    for i in range(4):
        s = np.linspace(t[i], t[i + 1], 201)
        p, a, b = spline(s), q[i], q[i + 1]
        d = b - a
        off = p - a - np.outer((p - a) @ d / (d @ d), d)
        assert np.all(np.abs(off) <= dev[i] + 1e-12)


def test_interpolated_trajectory_keeps_clear(system, timed):
    r, traj, cert = timed
    padding = r.config["padding"]
    eps = {}
    for interp in ("cubic", "quintic"):
        check = cert.interpolation_check(r.path, interpolation_deviation(traj, interp))
        eps[interp] = check["eps_max"]
        assert 0 < eps[interp] < padding  # the points are close enough for the tube to mean something
        assert check["worst_ratio"] < 1 and not check["segments_outside"], (interp, check)
    eps["linear"] = 0.0
    t, q, v, a = traj.time_from_start, traj.positions, traj.velocities, traj.accelerations
    tt = np.linspace(t[0], t[-1], 10 * len(t))
    linear = np.stack([np.interp(tt, t, q[:, j]) for j in range(q.shape[1])], axis=1)
    cubic = CubicHermiteSpline(t, q, v)(tt)
    quintic = np.stack([BPoly.from_derivatives(t, np.stack([q[:, j], v[:, j], a[:, j]], axis=1))(tt)
                        for j in range(q.shape[1])], axis=1)
    for name, qs in (("linear", linear), ("cubic", cubic), ("quintic", quintic)):
        assert not np.any(system.checker.in_collision(qs)), name
        c = cert.path_clearance(qs)
        assert c["target_clearance"] > 0, name
        assert c["min_clearance"] >= padding - eps[name] - 1e-9, (name, c)
    # Linear interpolation is the certified motion itself.
    assert cert.path_clearance(linear)["min_clearance"] >= padding
