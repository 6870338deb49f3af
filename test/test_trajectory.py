# SPDX-License-Identifier: BSD-3-Clause
"""Time parameterization of planned paths (hand_arm_planning.execution.trajectory)."""
import json

import numpy as np
import pytest

from hand_arm_planning.execution import trajectory as trajmod
from hand_arm_planning.method.constraint import PalmConstraint
from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.execution.trajectory import default_acceleration_limits, time_parameterize

ACC_TOL = 1e-6


@pytest.fixture(scope="module")
def planner(system):
    return HandArmPlanner(system)


@pytest.fixture(scope="module")
def plans(planner, system):
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    out = {}
    # The eager unconstrained baseline with seed 0: 14 nodes (seed 1 needs over a thousand).
    for name, seed, variant in (("constrained", 1, {}),
                                ("baseline", 0, {"constrained": False, "lazy": False, "padding": 0.0})):
        r = planner.plan(start, goal, seed=seed, max_time=60, **variant)
        assert r.success, r.message
        out[name] = r
    return out


@pytest.fixture(scope="module")
def limits(model):
    return model.velocity_limits, default_acceleration_limits(model)


def check_trajectory(traj, path, vlim, alim, vs=1.0, acs=1.0):
    assert np.array_equal(traj.positions, path)
    t = traj.time_from_start
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert traj.duration == t[-1] > 0
    assert np.all(traj.velocities[0] == 0) and np.all(traj.velocities[-1] == 0)
    assert np.all(np.abs(traj.velocities) <= vlim * vs + 1e-6)
    assert np.all(np.abs(traj.accelerations) <= alim * acs + ACC_TOL)
    for a in (traj.velocities, traj.accelerations):
        assert a.shape == path.shape and np.all(np.isfinite(a))


def test_default_acceleration_limits(model):
    a = default_acceleration_limits(model)
    assert a.shape == (len(model.joint_names),) and np.all(a > 0)
    arm = [i for i, n in enumerate(model.joint_names) if n.startswith("joint_")]
    # The robot file's controller limits (config/robots/tx90_sah.yaml).
    assert np.all(a[arm] == 5.0) and np.all(np.delete(a, arm) == 10.0)
    bare = type(model).from_urdf(model.urdf_path)  # a URDF alone has none: refused, not guessed
    with pytest.raises(ValueError, match="no acceleration limits"):
        default_acceleration_limits(bare)


@pytest.mark.parametrize("which", ["constrained", "baseline"])
def test_real_plans(plans, limits, model, which):
    r = plans[which]
    vlim, alim = limits
    assert not np.any(np.all(np.diff(r.path, axis=0) == 0, axis=1))  # no duplicates to drop
    traj = time_parameterize(r.path, vlim, alim, joint_names=model.joint_names)
    assert traj.method == "toppra", traj.note
    check_trajectory(traj, r.path, vlim, alim)
    slow = time_parameterize(r.path, vlim, alim, 0.5, 0.5, joint_names=model.joint_names)
    check_trajectory(slow, r.path, vlim, alim, 0.5, 0.5)
    assert slow.duration > traj.duration
    # velocity scaling alone also slows it down (or leaves it, if never velocity-bound)
    vslow = time_parameterize(r.path, vlim, alim, velocity_scaling=0.1)
    check_trajectory(vslow, r.path, vlim, alim, 0.1, 1.0)
    assert vslow.duration > traj.duration


def test_pointing_constraint_holds_at_every_point(plans, limits, system):
    r = plans["constrained"]
    traj = time_parameterize(r.path, *limits, joint_names=system.model.joint_names)
    constraint = PalmConstraint(r.target_point, np.eye(4), np.eye(4))
    err = constraint.pointing_error(system.sight_pose(traj.positions))
    assert np.all(err[r.waypoint_index[1]:] <= 1e-4), err.max()


def test_json_dict(plans, limits, model):
    r = plans["constrained"]
    traj = time_parameterize(r.path, *limits, joint_names=model.joint_names)
    d = json.loads(json.dumps(traj.to_json_dict()))
    assert d["joint_names"] == list(model.joint_names)
    assert len(d["points"]) == len(r.path)
    p = d["points"][-1]
    assert set(p) == {"positions", "velocities", "accelerations", "time_from_start"}
    assert p["time_from_start"] == pytest.approx(d["duration"]) and d["method"] == "toppra"
    assert np.allclose(p["positions"], r.path[-1])


def test_fallback_when_toppra_fails(plans, limits, monkeypatch):
    r = plans["constrained"]
    vlim, alim = limits
    fast = time_parameterize(r.path, vlim, alim)

    def broken(*args, **kwargs):
        raise RuntimeError("simulated toppra failure")

    monkeypatch.setattr(trajmod, "_toppra_profile", broken)
    traj = time_parameterize(r.path, vlim, alim)
    assert traj.method == "fallback_conservative" and "simulated" in traj.note
    check_trajectory(traj, r.path, vlim, alim)
    assert traj.duration >= fast.duration


def test_degenerate_paths(limits, plans):
    vlim, alim = limits
    q0 = plans["constrained"].path[0]
    # nearly coincident configurations: toppra may fail, the result must still be valid
    tiny = np.stack([q0, q0 + 1e-15, q0 + 2e-15])
    traj = time_parameterize(tiny, vlim, alim)
    check_trajectory(traj, tiny, vlim, alim)
    # exact duplicates are dropped
    dup = np.stack([q0, q0, q0 + 0.1, q0 + 0.1, q0 + 0.2])
    traj = time_parameterize(dup, vlim, alim)
    check_trajectory(traj, dup[[0, 2, 4]], vlim, alim)


def test_two_and_one_point_paths(limits, plans, model):
    vlim, alim = limits
    path = plans["constrained"].path
    two = path[[0, -1]]
    traj = time_parameterize(two, vlim, alim, joint_names=model.joint_names)
    check_trajectory(traj, two, vlim, alim)
    assert traj.method == "rest_to_rest"
    # long enough for a quintic between the two rest states to respect the limits
    d = np.abs(two[1] - two[0])
    assert np.all(1.875 * d / traj.duration <= vlim + 1e-9)
    assert np.all(5.774 * d / traj.duration ** 2 <= alim + 1e-9)
    for one in (path[:1], np.stack([path[0], path[0]])):
        traj = time_parameterize(one, vlim, alim, joint_names=model.joint_names)
        assert traj.method == "single_point" and traj.duration == 0.0
        assert np.array_equal(traj.positions, path[:1])
        assert np.all(traj.velocities == 0) and np.all(traj.accelerations == 0)
        assert len(traj.to_json_dict()["points"]) == 1


@pytest.mark.parametrize("kwargs, field", [
    ({"velocity_scaling": 0.0}, "velocity_scaling"),
    ({"velocity_scaling": 1.5}, "velocity_scaling"),
    ({"velocity_scaling": float("nan")}, "velocity_scaling"),
    ({"velocity_scaling": "fast"}, "velocity_scaling"),
    ({"acceleration_scaling": -0.1}, "acceleration_scaling"),
    ({"acceleration_scaling": True}, "acceleration_scaling"),
    ({"velocity_limits": "v"}, "velocity_limits"),
    ({"velocity_limits": np.zeros(19)}, "velocity_limits"),
    ({"velocity_limits": np.full(19, np.inf)}, "velocity_limits"),
    ({"acceleration_limits": np.ones(18)}, "acceleration_limits"),
    ({"acceleration_limits": -np.ones(19)}, "acceleration_limits"),
    ({"path": np.zeros((5, 18))}, "path"),
    ({"path": np.zeros((0, 19))}, "path"),
    ({"path": np.zeros(19)}, "path"),
    ({"path": np.full((3, 19), np.nan)}, "path"),
    ({"path": None}, "path"),
    ({"joint_names": ["a", "b"]}, "joint_names"),
])
def test_bad_inputs(limits, kwargs, field):
    vlim, alim = limits
    args = {"path": np.zeros((3, 19)) + np.arange(3)[:, None] * 0.01, "velocity_limits": vlim,
            "acceleration_limits": alim}
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        time_parameterize(**args)


def test_toppra_is_imported_without_pyplot_and_pyplot_still_works_after():
    """A new process times a path: toppra is loaded, matplotlib.pyplot is not (the placeholder
    is gone from sys.modules); a later `import matplotlib.pyplot` gives the real module, and
    toppra's own reference to it reads through to the real one."""
    import subprocess
    import sys

    code = """
import sys
import numpy as np
from hand_arm_planning.execution.trajectory import time_parameterize
q = np.array([[0.0, 0.0], [0.5, -0.2], [1.0, 0.3]])
traj = time_parameterize(q, np.array([1.0, 1.0]), np.array([2.0, 2.0]), joint_names=["a", "b"])
assert "toppra" in sys.modules and "matplotlib.pyplot" not in sys.modules, sorted(sys.modules)[:5]
assert traj.duration > 0
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import toppra.parametrizer
assert type(plt).__name__ == "module" and callable(plt.figure)
assert toppra.parametrizer.plt.figure is plt.figure
print("ok")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stdout + r.stderr
