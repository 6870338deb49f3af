# SPDX-License-Identifier: BSD-3-Clause
"""Trajectories a joint trajectory controller can follow (issue 19).

The controller interpolates between consecutive points with a cubic (positions, velocities) or
a quintic (and accelerations). The splines are computed here independently (spline_reference,
numpy.linalg.solve on each segment's boundary conditions) and sampled; the velocities,
accelerations (and jerks, with max_jerk) must stay within the limits on sharp-cornered paths.
"""
import numpy as np
import pytest

from spline_reference import sampled_derivatives, worst_ratios

from hand_arm_planning.execution import controller_splines as cs
from hand_arm_planning.execution.trajectory import (TimedTrajectory, interpolation_deviation,
                                                    pointwise_time_parameterize, time_parameterize)

VLIM = np.array([1.0, 2.0, 1.5])
ALIM = np.array([5.0, 10.0, 4.0])
TOL = 1e-6


def polyline(corners, step=0.005, graded=True):
    """A densified piecewise-linear path through `corners`, steps of `step`; graded: the first
    and last step of every edge subdivided at 1/2, 1/4, 1/8, 1/16 (as the planner does)."""
    pts, corner_rows = [np.asarray(corners[0], float)], [0]
    for a, b in zip(corners[:-1], corners[1:]):
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)))
        s = np.linspace(0, 1, n + 1)
        if graded:
            h = s[1]
            s = np.unique(np.concatenate([s, h * 2.0 ** -np.arange(1, 5), 1 - h * 2.0 ** -np.arange(1, 5)]))
        pts.extend(a + np.outer(s[1:], b - a))
        corner_rows.append(len(pts) - 1)
    return np.array(pts), corner_rows


SHARP = {"right_angle": [[0, 0, 0], [0.4, 0, 0], [0.4, 0.4, 0.1]],
         "hairpin": [[0, 0, 0], [0.5, 0.05, 0], [0.0, 0.1, 0.02]],  # turns by ~170 degrees
         "zigzag": [[0, 0, 0], [0.2, 0.2, 0], [0.4, 0, 0.1], [0.6, 0.2, -0.1], [0.8, 0.0, 0.0]]}


@pytest.mark.parametrize("name", sorted(SHARP))
def test_sharp_corners_within_limits_under_both_interpolations(name):
    path, corners = polyline(SHARP[name])
    traj = time_parameterize(path, VLIM, ALIM, stops=corners[1:-1])
    t, q, v, a = traj.time_from_start, traj.positions, traj.velocities, traj.accelerations
    assert np.array_equal(q, path)  # the points are the path's: the certified motion
    for c in corners:  # at rest at every corner
        assert np.all(v[c] == 0) and np.all(a[c] == 0)
    for interp, (vr, ar, _) in worst_ratios(t, q, v, a, VLIM, ALIM).items():
        assert vr <= 1 + TOL and ar <= 1 + TOL, (interp, vr, ar)
    # the same path timed as before (limits at the points only, no stop) breaks them between
    # the points: the check above can fail
    old = pointwise_time_parameterize(path, VLIM, ALIM)
    assert np.all(np.abs(old.accelerations) <= ALIM + 1e-6)  # fine AT the points ...
    old_r = worst_ratios(old.time_from_start, old.positions, old.velocities, old.accelerations, VLIM, ALIM)
    assert max(old_r["cubic"][1], old_r["quintic"][1]) > 1.2  # ... but not between them


def test_jerk_limit():
    path, corners = polyline(SHARP["right_angle"])
    jlim = np.array([40.0, 60.0, 30.0])
    free = time_parameterize(path, VLIM, ALIM, stops=corners[1:-1])
    traj = time_parameterize(path, VLIM, ALIM, stops=corners[1:-1], max_jerk=jlim)
    r = worst_ratios(traj.time_from_start, traj.positions, traj.velocities, traj.accelerations, VLIM, ALIM, jlim)
    for interp, (vr, ar, jr) in r.items():
        assert vr <= 1 + TOL and ar <= 1 + TOL and jr <= 1 + TOL, (interp, vr, ar, jr)
    r_free = worst_ratios(free.time_from_start, free.positions, free.velocities, free.accelerations, VLIM, ALIM, jlim)
    assert max(x[2] for x in r_free.values()) > 1  # the limit was binding
    assert traj.duration > free.duration
    scalar = time_parameterize(path, VLIM, ALIM, stops=corners[1:-1], max_jerk=30.0)
    assert scalar.duration >= traj.duration - 1e-9  # 30 everywhere is at least as strict
    off = time_parameterize(path, VLIM, ALIM, stops=corners[1:-1], max_jerk=0)
    np.testing.assert_array_equal(off.time_from_start, free.time_from_start)


def test_path_point_index_and_stops_with_duplicates():
    path, corners = polyline(SHARP["zigzag"], graded=False)
    dup = np.insert(path, [3, 3, 10], path[[3, 3, 10]], axis=0)  # rows 3 and 10 repeated
    traj = time_parameterize(dup, VLIM, ALIM, stops=[5])
    assert len(traj) == len(path)
    idx = traj.path_point_index
    assert len(idx) == len(dup)
    np.testing.assert_array_equal(traj.positions[idx], dup)  # every input row is the point it maps to
    assert traj.stop_points[0] == 0 and traj.stop_points[-1] == len(path) - 1
    assert idx[5] in traj.stop_points and np.all(traj.velocities[idx[5]] == 0)
    d = traj.to_json_dict()
    assert d["path_point_index"] == [int(i) for i in idx] and d["stop_points"] == traj.stop_points


@pytest.mark.parametrize("kwargs, field", [
    ({"stops": [0, 99999]}, "stops"), ({"stops": [1.5]}, "stops"), ({"stops": 3}, "stops"),
    ({"stops": [True]}, "stops"), ({"max_jerk": -1.0}, "max_jerk"), ({"max_jerk": [1.0, 2.0]}, "max_jerk"),
    ({"max_jerk": "fast"}, "max_jerk"), ({"max_jerk": float("inf")}, "max_jerk"),
])
def test_bad_stops_and_jerk(kwargs, field):
    path, _ = polyline(SHARP["right_angle"], graded=False)
    with pytest.raises(ValueError, match=field):
        time_parameterize(path, VLIM, ALIM, **kwargs)


def test_analytic_extremes_match_dense_sampling():
    rng = np.random.default_rng(5)
    n = 40
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.005, 0.2, n - 1))])
    q, v, a = rng.normal(size=(n, 3)) * 0.1, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 5
    for acc in (None, a):
        ext = cs.segment_extremes(t, q, v, acc)
        vel, accel, jerk = sampled_derivatives(t, q, v, acc, samples=4001)
        for key, ref in (("velocity", vel), ("acceleration", accel), ("jerk", jerk)):
            ref = np.abs(ref).reshape(n - 1, -1, 3).max(axis=1)
            assert np.all(ext[key] >= ref * (1 - 1e-9) - 1e-12), key  # never below the true maximum
            assert np.all(ext[key] <= ref * (1 + 1e-5) + 1e-9), key  # and it is the maximum


def test_quintic_deviation_bound_holds():
    rng = np.random.default_rng(2)
    n = 30
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.1, n - 1))])
    q = np.cumsum(rng.normal(size=(n, 3)) * 0.02, axis=0)
    v, a = rng.normal(size=(n, 3)) * 0.3, rng.normal(size=(n, 3)) * 3
    traj = TimedTrajectory(["a", "b", "c"], t, q, v, a, "test")
    for interp in ("cubic", "quintic"):
        dev = interpolation_deviation(traj, interp)
        _, qs, _, _ = cs.sample(t, q, v, a if interp == "quintic" else None, per_segment=400)
        qs = qs.reshape(n - 1, 401, 3)
        for i in range(n - 1):
            d = q[i + 1] - q[i]
            lam = np.clip((qs[i] - q[i]) @ d / (d @ d), 0.0, 1.0)  # nearest point of the segment
            off = qs[i] - q[i] - np.outer(lam, d)
            assert np.all(np.abs(off) <= dev[i] + 1e-12), (interp, i)
    with pytest.raises(ValueError, match="interpolation"):
        interpolation_deviation(traj, "linear")


def test_compiled_extremes_match_reference_on_random_and_degenerate_segments():
    # the compiled kernel (robot/kernels/splines.py) against spline_reference's per-segment solve,
    # on random segments and on segments where the polynomials lose degree (rests, equal ends)
    rng = np.random.default_rng(11)
    n = 60
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.001, 0.3, n - 1))])
    q, v, a = rng.normal(size=(n, 2)) * 0.2, rng.normal(size=(n, 2)), rng.normal(size=(n, 2)) * 8
    v[::3] = 0.0  # rests
    a[::4] = 0.0
    q[5:8] = q[5]  # a joint that does not move over two segments
    v[5:8] = a[5:8] = 0.0
    for acc in (None, a):
        ext = cs.segment_extremes(t, q, v, acc)
        vel, accel, jerk = sampled_derivatives(t, q, v, acc, samples=6001)
        for key, ref in (("velocity", vel), ("acceleration", accel), ("jerk", jerk)):
            ref = np.abs(ref).reshape(n - 1, -1, 2).max(axis=1)
            assert np.all(ext[key] >= ref * (1 - 1e-9) - 1e-12), key
            assert np.all(ext[key] <= ref * (1 + 1e-5) + 1e-9), key


def test_local_slowdown_profile_keeps_divided_limits():
    # GridProfile.slowed: toppra's profile re-solved with the limits divided locally; at every grid
    # point the joint accelerations q' u + q'' x (both ends of each interval) and velocities stay
    # within the divided limits, the profile only gets slower, and it is unchanged where not slowed
    # (away from the slowed segments' reach)
    from hand_arm_planning.execution import trajectory as trajmod

    path, _ = polyline([[0, 0, 0], [0.8, 0.3, -0.2]], graded=False)
    traj, profile = trajmod._time_piece(path, VLIM, ALIM, [f"j{i}" for i in range(3)], centred=True,
                                        keep_profile=True)
    assert profile is not None and traj.method == "toppra"
    slow = np.ones(len(path) - 1)
    slow[60:70] = 1.5
    slowed = profile.slowed(slow, path, traj.joint_names)
    assert slowed is not None and slowed.duration > traj.duration
    from hand_arm_planning.robot.kernels.path_profile import slowed_profile

    per = np.repeat(slow, profile.sub)
    factor = np.maximum(np.append(per, per[-1]), np.insert(per, 0, per[0]))
    cap = np.minimum(profile.xg, profile.velocity_cap / factor ** 2)
    cap[0] = cap[-1] = 0.0
    x = np.empty(len(cap))
    slowed_profile(profile.grid, profile.grid_qs, profile.grid_qss, ALIM, factor, cap, x)
    assert np.all(x <= profile.xg + 1e-12) and np.all(x >= 0)
    u = np.diff(x) / (2 * np.diff(profile.grid))
    for end in (0, 1):
        rows = slice(end, len(x) - 1 + end)
        acc = profile.grid_qs[rows] * u[:, None] + profile.grid_qss[rows] * x[rows, None]
        assert np.all(np.abs(acc) <= ALIM / factor[rows, None] ** 2 * (1 + 1e-9) + 1e-9)
    vel = np.abs(profile.grid_qs) * np.sqrt(x)[:, None]
    assert np.all(vel <= VLIM / factor[:, None] * (1 + 1e-9))
    slowed_knots = np.arange(58 * profile.sub, 72 * profile.sub + 1)
    assert np.all(x[slowed_knots] < profile.xg[slowed_knots])
    far = np.r_[: 20 * profile.sub, -20 * profile.sub:]
    assert np.allclose(x[far], profile.xg[far], rtol=1e-9, atol=1e-12)


def test_locally_slowed_pieces_within_limits_under_reference_splines():
    # a path whose toppra profile breaks the controller's quintic at the ends and at the switch: the
    # local slow-down rounds run, the result keeps every limit (checked by spline_reference)
    path, corners = polyline(SHARP["hairpin"])
    traj = time_parameterize(path, VLIM, ALIM, stops=corners[1:-1])
    ratios = worst_ratios(traj.time_from_start, traj.positions, traj.velocities, traj.accelerations, VLIM, ALIM)
    for name, (rv, ra, _) in ratios.items():
        assert rv <= 1 + TOL and ra <= 1 + TOL, name
    assert np.all(traj.velocities[traj.stop_points] == 0) and np.all(traj.accelerations[traj.stop_points] == 0)


def test_checking_only_changed_segments_equals_checking_all():
    # _need_where_changed re-evaluates only the segments whose duration or end states changed
    from hand_arm_planning.execution import trajectory as trajmod
    from hand_arm_planning.execution.controller_splines import limit_ratios, stretch_needed

    rng = np.random.default_rng(4)
    n = 50
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.05, n - 1))])
    q, v, a = np.cumsum(rng.normal(size=(n, 3)) * 0.01, axis=0), rng.normal(size=(n, 3)) * 0.5, rng.normal(size=(n, 3))
    old = TimedTrajectory(["a", "b", "c"], t, q, v, a, "test")
    seg = np.diff(t)
    seg[20:25] *= 1.3
    v2, a2 = v.copy(), a.copy()
    v2[21:25] /= 1.3
    a2[30] *= 2.0
    new = TimedTrajectory(["a", "b", "c"], np.concatenate([[0.0], np.cumsum(seg)]), q, v2, a2, "test")
    jmax = np.array([50.0, 60.0, 70.0])
    for jerk in (None, jmax):
        need_old = stretch_needed(limit_ratios(t, q, v, a, VLIM, ALIM, jerk))
        full = stretch_needed(limit_ratios(new.time_from_start, q, v2, a2, VLIM, ALIM, jerk))
        assert not np.array_equal(full, need_old)
        assert np.array_equal(trajmod._need_where_changed(old, new, need_old, VLIM, ALIM, jerk), full)
