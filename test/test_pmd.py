# SPDX-License-Identifier: BSD-3-Clause
"""Tests for hand_arm_planning.hand.pmd (PMD fit, files, Eq. (1), projection, samplers) and the
`pmd fit` / `pmd show` commands."""

import argparse

import numpy as np
import pytest

from hand_arm_planning.cli import pmd_commands as pmd_cli
from hand_arm_planning.hand.pmd import (FingerSampler, PmdSet, SamplingError,
                                        UniformFingerSampler, box_coverage, choose_k, fit_pmds,
                                        load_pmd, save_pmd)
from hand_arm_planning.resources import data_path
from hand_arm_planning.robot.robot_file import load_robot_file

from glove_data import GLOVE_CSV, needs_glove

# The SAH's 13 independent joints in the paper's Table I order (the robot file's hand.joints).
SAH_JOINTS = list(load_robot_file(data_path("config/robots/tx90_sah.yaml")).hand_joints)


def _orthonormal(rng, d, k):
    q, _ = np.linalg.qr(rng.normal(size=(d, k)))
    return q


def _synthetic(rng, n=20000, sig=(0.3, 0.2, 0.1), noise=1e-3, d=13):
    dirs = _orthonormal(rng, d, len(sig))
    mean = rng.uniform(0.2, 0.8, d)
    coef = rng.normal(size=(n, len(sig))) * np.asarray(sig)
    x = mean + coef @ dirs.T + noise * rng.normal(size=(n, d))
    return x, dirs, mean


@pytest.fixture(scope="module")
def system():
    from hand_arm_planning.robot.system import load_system
    return load_system()


@pytest.fixture(scope="module")
def paper():
    return load_pmd(data_path("config/pmd_sah_paper.yaml"))


# ------------------------------------------------------------------------- fitting
def test_pca_recovers_known_directions_up_to_sign():
    rng = np.random.default_rng(1)
    x, dirs, mean = _synthetic(rng)
    p = fit_pmds(x, [f"j{i}" for i in range(13)], k=3)
    assert p.k == 3
    np.testing.assert_allclose(p.mean, mean, atol=0.01)
    for j in range(3):  # sorted by variance: fitted j matches true j
        assert abs(p.directions[:, j] @ dirs[:, j]) > 0.999
    # unit, orthogonal, sorted
    np.testing.assert_allclose(p.directions.T @ p.directions, np.eye(3), atol=1e-9)
    r = p.explained_variance_ratio
    assert np.all(np.diff(r) <= 1e-15)
    expected = np.array([0.09, 0.04, 0.01]) / (0.14 + 13e-6)
    np.testing.assert_allclose(r[:3], expected, rtol=0.05)


def test_variance_threshold_picks_k():
    rng = np.random.default_rng(2)
    x, _, _ = _synthetic(rng)  # ratios about 0.64, 0.29, 0.07, then ~1e-4 each
    names = [f"j{i}" for i in range(13)]
    assert fit_pmds(x, names, variance=0.5).k == 1
    assert fit_pmds(x, names, variance=0.9).k == 2
    assert fit_pmds(x, names, variance=0.95).k == 3
    assert fit_pmds(x, names).k == 3  # default 95 %
    assert fit_pmds(x, names, variance=1.0).k == 13
    assert choose_k([0.5, 0.3, 0.15, 0.05], variance=0.95) == 3  # reached exactly
    assert choose_k([0.5, 0.3, 0.15, 0.05], variance=0.951) == 4


@pytest.mark.parametrize("fraction", [0.95, 0.8, 0.5])
def test_box_coverage_matches_request(fraction):
    rng = np.random.default_rng(3)
    x, _, _ = _synthetic(rng)
    p = fit_pmds(x, [f"j{i}" for i in range(13)], k=3, box_fraction=fraction)
    assert abs(p.box_coverage - fraction) < 0.02
    assert abs(box_coverage(p, x) - fraction) < 0.02  # measured again by projection
    # held-out samples from the same distribution (same seed: same directions and mean;
    # the second half of a longer draw was not used for the fit)
    x3, _, _ = _synthetic(np.random.default_rng(3), n=40000)
    assert abs(box_coverage(p, x3[20000:]) - fraction) < 0.02
    # half-widths proportional to the standard deviations
    ratio = p.lambdas / np.asarray(p.extra["stddev"])
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)
    assert fraction < 0.9 or ratio[0] > 1.5  # a 95 % box is wider than 1.5 sigma


def test_fit_bad_input():
    names = [f"j{i}" for i in range(13)]
    rng = np.random.default_rng(4)
    x, _, _ = _synthetic(rng, n=200)
    with pytest.raises(ValueError, match="larger than|1 .. 13"):
        fit_pmds(x, names, k=14)
    with pytest.raises(ValueError, match="too few"):
        fit_pmds(x[:13], names, k=2)
    with pytest.raises(ValueError, match="either k or variance"):
        fit_pmds(x, names, k=2, variance=0.9)
    with pytest.raises(ValueError, match="13 columns but 12"):
        fit_pmds(x, names[:12])
    bad = x.copy()
    bad[7, 3] = np.nan
    with pytest.raises(ValueError, match=r"row\(s\) \[7\]"):
        fit_pmds(bad, names)
    with pytest.raises(ValueError, match="box fraction"):
        fit_pmds(x, names, k=2, box_fraction=1.5)


# ------------------------------------------------------------------------- files
def test_paper_file_loads(paper):
    assert paper.joint_names == SAH_JOINTS
    assert paper.k == 5
    assert paper.lambdas.shape == (5,)
    np.testing.assert_allclose(np.linalg.norm(paper.directions, axis=0), 1, atol=1e-6)
    assert "kautham_eigenvalues" in paper.extra
    # not orthonormal: the reason projection uses the pseudo-inverse
    off = paper.directions.T @ paper.directions - np.eye(5)
    assert np.max(np.abs(off)) > 0.05


def test_save_load_round_trip(tmp_path):
    x, _, _ = _synthetic(np.random.default_rng(5), n=2000)
    p = fit_pmds(x, [f"j{i}" for i in range(13)], k=4, name="synthetic", source="unit test")
    out = save_pmd(p, tmp_path / "p.yaml", header="line one\nline two")
    text = out.read_text()
    assert text.startswith("# line one\n# line two\n")
    q = load_pmd(out)
    assert q.name == "synthetic" and q.source == "unit test" and q.k == 4
    np.testing.assert_allclose(q.mean, p.mean, atol=1e-9)
    np.testing.assert_allclose(q.directions, p.directions, atol=1e-9)
    np.testing.assert_allclose(q.lambdas, p.lambdas, atol=1e-9)
    np.testing.assert_allclose(q.explained_variance_ratio, p.explained_variance_ratio, atol=1e-6)
    assert q.box_coverage == pytest.approx(p.box_coverage, abs=1e-6)


def _write(tmp_path, body, name="bad.yaml"):
    f = tmp_path / name
    f.write_text(body)
    return f


GOOD = """format: hand_arm_planning/pmd-v1
name: two
joint_names: [a, b, c]
mean: [0.1, 0.2, 0.3]
directions:
  - [1.0, 0.0, 0.0]
  - [0.0, 0.6, 0.8]
lambdas: [0.5, 0.25]
"""


def test_user_written_file_for_another_hand(tmp_path):
    p = load_pmd(_write(tmp_path, GOOD, "good.yaml"))
    assert p.joint_names == ["a", "b", "c"] and p.k == 2
    np.testing.assert_allclose(p.postures_from_coordinates([0.5, 0.25]), [0.6, 0.35, 0.5])


@pytest.mark.parametrize("old,new,msg", [
    ("format: hand_arm_planning/pmd-v1", "format: pmd-v9", "unknown format"),
    ("mean: [0.1, 0.2, 0.3]", "mean: [0.1, 0.2]", "'mean' has 2 values, expected 3"),
    ("  - [0.0, 0.6, 0.8]", "  - [0.0, x, 0.8]", r"'directions\[1\]'\[1\] = 'x' is not a number"),
    ("  - [0.0, 0.6, 0.8]", "  - [0.0, 0.6]", r"'directions\[1\]' has 2 values, expected 3"),
    ("lambdas: [0.5, 0.25]", "lambdas: [0.5]", "'lambdas' has 1 values, expected 2"),
    ("lambdas: [0.5, 0.25]", "lambdas: [0.5, -1]", "lambdas' must be > 0"),
    ("lambdas: [0.5, 0.25]", "", "missing field 'lambdas'"),
    ("  - [0.0, 0.6, 0.8]", "  - [2.0, 0.0, 0.0]", "linearly dependent"),
])
def test_bad_pmd_files(tmp_path, old, new, msg):
    f = _write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(ValueError, match=msg) as exc:
        load_pmd(f)
    assert str(f) in str(exc.value)


def test_missing_pmd_file(tmp_path):
    with pytest.raises(ValueError, match="cannot be read"):
        load_pmd(tmp_path / "nope.yaml")


# ------------------------------------------------------------------------- Eq. (1), projection
def test_projection_inverts_eq1_with_non_orthonormal_directions(paper):
    rng = np.random.default_rng(6)
    e = paper.sample_coordinates(rng, 200)
    assert np.all(paper.in_box(e))
    theta = paper.postures_from_coordinates(e)
    np.testing.assert_allclose(theta, e @ paper.directions.T + paper.mean)
    e2, res = paper.project(theta)
    np.testing.assert_allclose(e2, e, atol=1e-10)
    assert np.all(res < 1e-10)
    # E'^T would be wrong for these directions
    naive = (theta - paper.mean) @ paper.directions
    assert np.max(np.abs(naive - e)) > 0.01
    # single posture
    e1, r1 = paper.project(theta[0])
    assert e1.shape == (5,) and float(r1) < 1e-10
    np.testing.assert_allclose(paper.coordinates(theta[0]), e[0], atol=1e-10)


def test_off_subspace_posture_is_reported(paper):
    theta = paper.postures_from_coordinates(np.zeros(5)).copy()
    theta[7] += 0.2  # the middle base is 0 in every paper PMD: off the subspace
    e, res = paper.project(theta)
    assert res == pytest.approx(0.2, abs=1e-9)
    assert not paper.on_subspace(theta)
    with pytest.raises(ValueError, match="off the PMD subspace"):
        paper.coordinates(theta, what="goal fingers")
    with pytest.raises(ValueError, match="expected 13"):
        paper.project(np.zeros(12))


# ------------------------------------------------------------------------- samplers
def _independent_check(system, theta):
    m = system.model
    q = np.tile(np.clip(np.zeros(m.dof), m.lower, m.upper), (len(theta), 1))
    q[:, system.hand_index] = theta
    return m.within_limits(q), system.checker.in_collision(q, categories={"hand"})


@pytest.mark.parametrize("pmd_file", ["config/pmd_sah_paper.yaml", "config/pmd_sah_glove.yaml"])
def test_finger_sampler_valid_and_on_subspace(system, pmd_file):
    p = load_pmd(data_path(pmd_file)).reorder(system.hand_joint_names)
    s = FingerSampler.from_robot(p, system.model, system.checker, batch_size=128)
    theta, e = s.sample_with_coordinates(np.random.default_rng(7), 300)
    assert theta.shape == (300, 13) and e.shape == (300, p.k)
    within, colliding = _independent_check(system, theta)
    assert np.all(within) and not np.any(colliding)
    assert np.all(p.in_box(e))
    np.testing.assert_allclose(p.postures_from_coordinates(e), theta, atol=1e-12)
    assert np.all(p.project(theta)[1] < 1e-9)
    # rejection happened (so the checks above mean something) and was counted
    assert s.rejected_limits + s.rejected_collision > 0
    assert s.attempts >= 300 + s.rejected_limits + s.rejected_collision
    # seedable
    s2 = FingerSampler.from_robot(p, system.model, system.checker, batch_size=128)
    np.testing.assert_array_equal(s2.sample(np.random.default_rng(7), 300), theta)
    np.testing.assert_array_equal(s2.last_coordinates, e)


def test_rejection_not_clipping():
    p = PmdSet(["a", "b"], [0.0, 0.0], [[1.0], [0.0]], [1.0])
    s = FingerSampler(p, [-0.5, -1], [0.5, 1], batch_size=64)
    theta = s.sample(np.random.default_rng(8), 2000)
    assert np.all(np.abs(theta[:, 0]) <= 0.5)
    assert np.sum(np.isclose(np.abs(theta[:, 0]), 0.5, atol=1e-9)) == 0  # clipping piles here
    # uniform on [-0.5, 0.5]: a quarter in each half-half
    assert abs(np.mean(theta[:, 0] > 0.25) - 0.25) < 0.04
    assert abs(s.rejected_limits / s.attempts - 0.5) < 0.05


def test_validity_callable_rejects():
    p = PmdSet(["a", "b"], [0.0, 0.0], [[1.0], [1.0]], [1.0])
    s = FingerSampler(p, [-1, -1], [1, 1], valid=lambda t: t[:, 0] > 0, batch_size=50)
    theta = s.sample(np.random.default_rng(9), 100)
    assert np.all(theta[:, 0] > 0)
    assert s.rejected_collision > 0


def test_sampler_gives_up_with_clear_error():
    p = PmdSet(["a"], [5.0], [[1.0]], [0.1])  # the whole box is outside the limits
    s = FingerSampler(p, [-1], [1], batch_size=10, max_attempts=500)
    with pytest.raises(SamplingError, match="0 of 3 valid postures after 500 draws"):
        s.sample(np.random.default_rng(0), 3)


def test_uniform_sampler_baseline(system):
    u = UniformFingerSampler.from_robot(system.hand_joint_names, system.model, system.checker)
    theta = u.sample(np.random.default_rng(10), 400)
    within, colliding = _independent_check(system, theta)
    assert np.all(within) and not np.any(colliding)
    assert u.rejected_collision > 0  # the hand does collide with itself when uniform
    lo, hi = system.model.lower[system.hand_index], system.model.upper[system.hand_index]
    span = (theta.max(0) - theta.min(0)) / (hi - lo)
    assert np.all(span > 0.8)  # fills the joint ranges
    np.testing.assert_array_equal(u.last_coordinates, theta)


# ------------------------------------------------------------------------- commands
def _parser():
    parser = argparse.ArgumentParser(prog="hand-arm-plan")
    sub = parser.add_subparsers(dest="command", required=True)
    pmd_cli.add_pmd_commands(sub)
    return parser


def _run(argv):
    args = _parser().parse_args(argv)
    return args.func(args)


@pytest.mark.parametrize("argv", [["pmd", "--help"], ["pmd", "fit", "--help"], ["pmd", "show", "--help"]])
def test_help(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        _parser().parse_args(argv)
    assert exc.value.code == 0
    assert "usage:" in capsys.readouterr().out


def _synthetic_csv(tmp_path, n=400):
    rng = np.random.default_rng(11)
    x, _, _ = _synthetic(rng, n=n, sig=(0.3, 0.2, 0.1), d=4)
    cols = ["f1", "f2", "f3", "f4"]
    f = tmp_path / "data.csv"
    f.write_text(",".join(["subject"] + cols) + "\n"
                 + "\n".join(",".join(["1"] + [f"{v:.6f}" for v in r]) for r in x) + "\n")
    mapping = tmp_path / "map.yaml"
    mapping.write_text("format: hand_arm_planning/glove-mapping-v1\njoints:\n" + "".join(
        f"  q{i}: {{column: f{i}, sign: 1, from: [-10, 10], to: [-10, 10]}}\n" for i in range(1, 5))
        + "  q5: {constant: 0.0}\n")
    return f, mapping


def test_fit_command_synthetic(tmp_path, capsys):
    data, mapping = _synthetic_csv(tmp_path)
    out = tmp_path / "pmd_syn.yaml"
    assert _run(["pmd", "fit", str(data), "--mapping", str(mapping), "--variance", "0.9",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "cumulative" in printed and "kept k = 2" in printed
    p = load_pmd(out)
    assert p.joint_names == ["q1", "q2", "q3", "q4", "q5"] and p.k == 2
    assert "command: hand-arm-plan pmd fit" in out.read_text()
    assert abs(p.box_coverage - 0.95) < 0.02
    assert _run(["pmd", "fit", str(data), "--mapping", str(mapping), "--k", "4",
                 "--out", str(out)]) == 0
    assert load_pmd(out).k == 4
    # q5 is a constant: a 5th direction would have no variance
    assert _run(["pmd", "fit", str(data), "--mapping", str(mapping), "--k", "5",
                 "--out", str(out)]) == 2
    assert "without variance" in capsys.readouterr().err


def test_fit_command_errors(tmp_path, capsys):
    data, mapping = _synthetic_csv(tmp_path)
    assert _run(["pmd", "fit", str(data), "--mapping", str(mapping), "--k", "6",
                 "--out", str(tmp_path / "o.yaml")]) == 2
    assert "error:" in capsys.readouterr().err
    small = tmp_path / "small.csv"
    small.write_text("\n".join(data.read_text().splitlines()[:4]) + "\n")
    assert _run(["pmd", "fit", str(small), "--mapping", str(mapping),
                 "--out", str(tmp_path / "o.yaml")]) == 2
    assert "too few" in capsys.readouterr().err
    assert _run(["pmd", "fit", str(tmp_path / "none.csv"), "--mapping", str(mapping),
                 "--out", str(tmp_path / "o.yaml")]) == 2
    assert "none.csv" in capsys.readouterr().err
    assert not (tmp_path / "o.yaml").exists()


def test_show_command(tmp_path, capsys):
    out = tmp_path / "paper.png"
    assert _run(["pmd", "show", str(data_path("config/pmd_sah_paper.yaml")), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10000
    other = _write(tmp_path, GOOD, "other_hand.yaml")
    assert _run(["pmd", "show", str(other), "--out", str(tmp_path / "x.png")]) == 2
    assert "does not fit the robot" in capsys.readouterr().err


def test_mean_postures_bend_towards_palm(system, paper):
    """The pictures' check in numbers: flexing from the mean moves the fingertips to +x."""
    glove_set = load_pmd(data_path("config/pmd_sah_glove.yaml"))
    from hand_arm_planning.robot.transforms import invert
    m = system.model
    for p in (paper, glove_set):
        q = np.clip(np.zeros(m.dof), m.lower, m.upper)
        q[system.hand_index] = p.reorder(system.hand_joint_names).mean
        poses = m.fk(q)
        palm_inv = invert(poses[m.link_index["sah_palm"]])
        for f in ("index", "middle", "ring"):
            tip = (palm_inv @ poses[m.link_index[f"sah_{f}_distal_link"]])[:3, 3]
            assert tip[0] > 0.02, (p.name, f, tip)  # in front of the palm, not bent back


# ------------------------------------------------------------------------- the real recordings
@needs_glove
def test_glove_fit_matches_shipped_file(tmp_path, capsys):
    out = tmp_path / "pmd_sah_glove.yaml"
    mapping = data_path("config/glove_mapping_cyberglove.yaml")
    assert _run(["pmd", "fit", str(GLOVE_CSV), "--mapping", str(mapping), "--variance", "0.95",
                 "--out", str(out)]) == 0
    fresh, shipped = load_pmd(out), load_pmd(data_path("config/pmd_sah_glove.yaml"))
    assert fresh.k == shipped.k
    assert fresh.n_samples == shipped.n_samples == 28000
    np.testing.assert_allclose(fresh.mean, shipped.mean, atol=1e-8)
    np.testing.assert_allclose(fresh.directions, shipped.directions, atol=1e-8)
    np.testing.assert_allclose(fresh.lambdas, shipped.lambdas, atol=1e-8)
    np.testing.assert_allclose(fresh.explained_variance_ratio, shipped.explained_variance_ratio,
                               atol=1e-6)
    assert fresh.box_coverage == pytest.approx(shipped.box_coverage, abs=1e-6)
    assert abs(shipped.box_coverage - 0.95) < 0.02
    assert np.cumsum(shipped.explained_variance_ratio)[shipped.k - 1] >= 0.95
    assert np.cumsum(shipped.explained_variance_ratio)[shipped.k - 2] < 0.95
    header = data_path("config/pmd_sah_glove.yaml").read_text()
    assert "# command: hand-arm-plan pmd fit" in header
    assert "cyberglove_reach_to_grasp.csv.gz" in header and "cumulative" in header


def test_prefetch_pool_hands_out_valid_postures_in_order():
    """prefetch: postures come from a pool drawn many at a time; each request gets valid ones
    with their own coordinates, the pool refills when short, and the errors stay the same."""
    p = PmdSet(["a", "b"], [0.0, 0.0], [[1.0], [0.5]], [1.0])
    calls = []

    def valid(t):
        calls.append(len(t))
        return t[:, 0] > -0.5

    s = FingerSampler(p, [-1, -1], [1, 1], valid=valid, prefetch=20)
    rng = np.random.default_rng(3)
    got = []
    for _ in range(12):
        q, e = s.sample_with_coordinates(rng, 3)
        assert q.shape == (3, 2) and e.shape == (3, 1)
        assert np.allclose(p.postures_from_coordinates(e), q) and np.array_equal(s.last_coordinates, e)
        assert np.all(q[:, 0] > -0.5) and np.all(np.abs(q) <= 1)
        got.append(q)
    got = np.concatenate(got)
    assert len(np.unique(got[:, 0])) == len(got)  # no posture handed out twice
    assert len(calls) < 12 / 2  # far fewer validity calls than requests (36 postures, pools of 20)
    # A request larger than the pool is drawn directly; errors name the request's count.
    assert s.sample(rng, 25).shape == (25, 2)
    bad = FingerSampler(PmdSet(["a"], [5.0], [[1.0]], [0.1]), [-1], [1], batch_size=10, max_attempts=500,
                        prefetch=20)
    with pytest.raises(SamplingError, match="0 of 3 valid postures after 500 draws"):
        bad.sample(np.random.default_rng(0), 3)
    with pytest.raises(ValueError, match="prefetch"):
        FingerSampler(p, [-1, -1], [1, 1], prefetch=-1)
