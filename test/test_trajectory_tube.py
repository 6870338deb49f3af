# SPDX-License-Identifier: BSD-3-Clause
"""The timed trajectory stays in the certified tube when a controller interpolates it (issue 10).

The planner certifies the straight joint-space segments between consecutive path points; a
controller interpolating linearly follows them, a cubic (Hermite) one strays from them by at
most trajectory.interpolation_deviation. Sampled at 10x the point rate, both must keep clear
of every obstacle, and of every non-target obstacle by at least padding - eps_max.
"""
import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.execution.trajectory import (default_acceleration_limits, interpolation_deviation,
                                                    time_parameterize)
from hand_arm_planning.method.verify import margins_of_result
from hand_arm_planning.robot.edges import EdgeCertifier


@pytest.fixture(scope="module")
def timed(system):
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    r = HandArmPlanner(system).plan(start, goal, seed=1, max_time=60)
    assert r.success, r.message
    m = system.model
    traj = time_parameterize(r.path, m.velocity_limits, default_acceleration_limits(m), joint_names=m.joint_names)
    assert traj.method == "toppra" and len(traj) == len(r.path)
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
    dev = interpolation_deviation(traj)
    check = cert.interpolation_check(r.path, dev)
    eps = check["eps_max"]
    assert 0 < eps < padding  # the points are close enough for the tube to mean something
    t = traj.time_from_start
    tt = np.linspace(t[0], t[-1], 10 * len(t))
    linear = np.stack([np.interp(tt, t, traj.positions[:, j]) for j in range(traj.positions.shape[1])], axis=1)
    cubic = CubicHermiteSpline(t, traj.positions, traj.velocities)(tt)
    for name, q in (("linear", linear), ("cubic", cubic)):
        assert not np.any(system.checker.in_collision(q)), name
        c = cert.path_clearance(q)
        assert c["target_clearance"] > 0, name
        assert c["min_clearance"] >= padding - (eps if name == "cubic" else 0.0) - 1e-9, (name, c)
    # Linear interpolation is the certified motion itself.
    assert cert.path_clearance(linear)["min_clearance"] >= padding
