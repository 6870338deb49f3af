# SPDX-License-Identifier: BSD-3-Clause
"""PMDs of any hand from its own joints: the postures CSV (hand/postures.py), `pmd fit --robot
--postures`, the default subspace from the joint limits (default_pmds_from_limits, `pmd
default`) and where a robot's hand joints come from (pmd_commands.hand_of_robot)."""

import argparse
import itertools

import numpy as np
import pytest

from hand_arm_planning.cli import pmd_commands as pmd_cli
from hand_arm_planning.hand.pmd import (FingerSampler, PmdSet, default_pmds_from_limits,
                                        fit_pmds, load_pmd, save_pmd)
from hand_arm_planning.hand.postures import load_posture_csv
from hand_arm_planning.resources import data_path
from hand_arm_planning.robot.robot_file import load_robot_file

# The SAH's 13 independent joints in the paper's Table I order (the robot file's hand.joints).
SAH_JOINTS = list(load_robot_file(data_path("config/robots/tx90_sah.yaml")).hand_joints)

URDF = data_path("urdf/tx90_sah.urdf")


def _run(argv):
    parser = argparse.ArgumentParser(prog="hand-arm-plan")
    sub = parser.add_subparsers(dest="command", required=True)
    pmd_cli.add_pmd_commands(sub)
    args = parser.parse_args(argv)
    return args.func(args)


def _write_csv(path, names, rows, comment=None):
    lines = ([f"# {comment}"] if comment else []) + [",".join(names)]
    lines += [",".join(f"{v:.6f}" for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def _two_direction_postures(lower, upper, n=400, seed=0):
    """Postures mid + a d1 + b d2 + noise with |a| <= 0.15, |b| <= 0.08, |noise| <= 0.003: inside
    limits whose half-ranges exceed 0.233 (the SAH's smallest is 0.262)."""
    rng = np.random.default_rng(seed)
    d = len(lower)
    dirs, _ = np.linalg.qr(rng.normal(size=(d, 2)))
    mid = (np.asarray(lower) + np.asarray(upper)) / 2
    coef = np.column_stack([rng.uniform(-0.15, 0.15, n), rng.uniform(-0.08, 0.08, n)])
    x = mid + coef @ dirs.T + rng.uniform(-0.003, 0.003, (n, d))
    return x, dirs, mid


# ------------------------------------------------------------------------- the hand of a robot
def test_hand_of_the_sah_urdf():
    names, lower, upper, fingers = pmd_cli.hand_of_robot(URDF)
    assert names == SAH_JOINTS  # URDF order happens to be Table I's; no mimic (distal) joints
    assert [len(f) for f in fingers] == [4, 3, 3, 3]
    assert fingers[0][0] == "sah_thumb_roll" and fingers[3][-1] == "sah_ring_medium"
    assert sum(fingers, []) == names
    assert lower[0] == 0 and upper[0] == pytest.approx(np.pi / 2)
    assert pmd_cli.hand_joints_of_robot(URDF)[0] == names


TOY_URDF = """<robot name="toy">
  <link name="base"/><link name="arm"/><link name="palm"/><link name="mount"/>
  <link name="f1a"/><link name="f1b"/><link name="f1c"/><link name="f2a"/><link name="cam"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="arm"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="wrist" type="fixed"><parent link="arm"/><child link="palm"/></joint>
  <joint name="f2_flex" type="revolute"><parent link="palm"/><child link="f2a"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="f1_mount" type="fixed"><parent link="palm"/><child link="mount"/></joint>
  <joint name="f1_spread" type="revolute"><parent link="mount"/><child link="f1a"/>
    <axis xyz="1 0 0"/><limit lower="-0.3" upper="0.3" effort="1" velocity="1"/></joint>
  <joint name="f1_flex" type="revolute"><parent link="f1a"/><child link="f1b"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="1.2" effort="1" velocity="1"/></joint>
  <joint name="f1_tip" type="revolute"><parent link="f1b"/><child link="f1c"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="1.2" effort="1" velocity="1"/>
    <mimic joint="f1_flex"/></joint>
  <joint name="camera" type="fixed"><parent link="palm"/><child link="cam"/></joint>
</robot>
"""


def test_hand_of_a_toy_urdf(tmp_path):
    """Joints above the palm are not the hand's, mimic joints are not, a fixed joint between the
    palm and a finger still starts that finger, a palm child without actuated joints is no finger."""
    urdf = tmp_path / "toy.urdf"
    urdf.write_text(TOY_URDF)
    names, lower, upper, fingers = pmd_cli.hand_of_robot(urdf, "palm")
    assert names == ["f2_flex", "f1_spread", "f1_flex"]  # URDF order
    assert fingers == [["f2_flex"], ["f1_spread", "f1_flex"]]
    np.testing.assert_allclose(lower, [0, -0.3, 0])
    np.testing.assert_allclose(upper, [1.5, 0.3, 1.2])
    with pytest.raises(ValueError, match="no link 'sah_palm'.*'palm'"):
        pmd_cli.hand_of_robot(urdf)
    with pytest.raises(ValueError, match="no actuated joints below link 'cam'"):
        pmd_cli.hand_of_robot(urdf, "cam")
    with pytest.raises(ValueError, match="robot.yaml: file not found"):
        pmd_cli.hand_of_robot(tmp_path / "robot.yaml")
    with pytest.raises(ValueError, match=r"expected a robot file \(.yaml\) or a URDF \(.urdf\)"):
        pmd_cli.hand_of_robot(tmp_path / "robot.xml")
    with pytest.raises(ValueError, match="not found"):
        pmd_cli.hand_of_robot(tmp_path / "none.urdf")


# ------------------------------------------------------------------------- the postures CSV
def test_csv_postures_recover_two_known_directions(tmp_path):
    names, lower, upper = pmd_cli.hand_joints_of_robot(URDF)
    x, dirs, mid = _two_direction_postures(lower, upper)
    order = np.random.default_rng(1).permutation(len(names))  # columns in any order
    f = tmp_path / "postures.csv"
    lines = ["# recorded by hand", "", "  " + ", ".join(names[i] for i in order)]
    lines += [", ".join(f'"{r[i]:.6f}"' if i == order[0] else f"{r[i]:.6f}" for i in order) for r in x]
    f.write_text("\ufeff" + "\n".join(lines) + "\n\n")
    got = load_posture_csv(f, names, lower, upper)
    np.testing.assert_allclose(got, x, atol=6e-7)  # back in the hand's joint order
    p = fit_pmds(got, names, k=2)
    for j in range(2):
        assert abs(p.directions[:, j] @ dirs[:, j]) > 0.99
    np.testing.assert_allclose(p.mean, mid, atol=0.01)


def _abc(tmp_path, text):
    f = tmp_path / "postures.csv"
    f.write_text(text)
    return f


GOOD_ROWS = "0.1,0.2,0.3\n0.2,0.1,0.0\n-0.5,0.5,0.9\n0.0,0.0,0.0\n0.3,-0.2,0.4\n"


@pytest.mark.parametrize("text,msg", [
    ("", "empty"),
    ("# only a comment\n\n  \n", "empty"),
    ("a,b\n" + GOOD_ROWS.replace(",0.3\n", "\n"), r"line 1: no column for joint\(s\) \['c'\]"),
    ("a,b,c,x\n", r"line 1, column 4: unknown joint 'x'; the columns must be the hand's joints"),
    ("a,b,a\n", r"line 1, column 3: joint 'a' repeated \(also column 1\)"),
    ("a,b,,c\n", "line 1, column 3: a column without a name"),
    ("# comment\nb,a,c\n0.1,0.2,0.3\n0.1,abc,0.3\n", r"line 4, column 2 \(a\): 'abc' is not a number"),
    ("a,b,c\n0.1,,0.3\n", r"line 2, column 2 \(b\): empty"),
    ("a,b,c\n0.1,0.2,nan\n", r"line 2, column 3 \(c\): 'nan' is not finite"),
    ("a,b,c\n0.1,0.2,0.3\n-inf,0.2,0.3\n", r"line 3, column 1 \(a\): '-inf' is not finite"),
    ("a,b,c\n0.1,0.2,0.3\n\n0.1,0.2\n", "line 4: 2 cells, expected 3 \\(one per column of the header on line 1\\)"),
    ("a,b,c\n0.1,0.2,0.3,0.4\n", "line 2: 4 cells, expected 3"),
    ("a,b,c\n0.1,0.2,0.3\n0.3,0.2,0.1\n0,0,0\n",
     r"3 posture\(s\), at least 4 needed \(the PCA of 3 joints needs more postures than joints\)"),
    ("a,b,c\n", r"0 posture\(s\), at least 4 needed"),
    ("c,b,a\n" + GOOD_ROWS.replace("-0.5,0.5,0.9", "-0.5,1.5,0.9"),
     r"line 4, column 2 \(b\): 1.5 is above the upper limit 1 of joint b \(posture 3"),
    ("a,b,c\n" + GOOD_ROWS.replace("0.3,-0.2", "-1.25,-0.2").replace("0.0,0.0,0.0", "0.0,-2,0.0"),
     r"line 5, column 2 \(b\): -2 is below the lower limit -1 of joint b \(posture 4, tolerance 1e-06; "
     r"2 values outside the limits in all\)"),
])
def test_bad_posture_csv(tmp_path, text, msg):
    f = _abc(tmp_path, text)
    with pytest.raises(ValueError, match=msg) as exc:
        load_posture_csv(f, ["a", "b", "c"], [-1, -1, -1], [1, 1, 1])
    assert f"postures file {f}" in str(exc.value)


def test_posture_csv_files_that_are_not_there(tmp_path):
    with pytest.raises(ValueError, match=f"postures file {tmp_path / 'none.csv'}: no such file"):
        load_posture_csv(tmp_path / "none.csv", ["a"])
    with pytest.raises(ValueError, match="not a file"):
        load_posture_csv(tmp_path, ["a"])
    (tmp_path / "latin1.csv").write_bytes(b"a\n0.1\xe9\n")
    with pytest.raises(ValueError, match="not UTF-8"):
        load_posture_csv(tmp_path / "latin1.csv", ["a"])


def test_posture_csv_limits_tolerance_and_options(tmp_path):
    f = _abc(tmp_path, "a,b,c\n" + GOOD_ROWS.replace("0.5,0.9", "1.0000005,0.9"))
    x = load_posture_csv(f, ["a", "b", "c"], [-1] * 3, [1] * 3)  # within the 1e-6 tolerance
    assert x.shape == (5, 3) and x[2, 1] == 1.0000005
    with pytest.raises(ValueError, match="above the upper limit"):
        load_posture_csv(f, ["a", "b", "c"], [-1] * 3, [1] * 3, limit_tol=1e-9)
    assert load_posture_csv(f, ["c", "a", "b"]).shape == (5, 3)  # no limits: not checked
    np.testing.assert_array_equal(load_posture_csv(f, ["c", "a", "b"])[:, 0], x[:, 2])
    with pytest.raises(ValueError, match=r"5 posture\(s\), at least 6 needed"):
        load_posture_csv(f, ["a", "b", "c"], min_postures=6)
    with pytest.raises(ValueError, match="both lower and upper"):
        load_posture_csv(f, ["a", "b", "c"], lower=[-1] * 3)


# ------------------------------------------------------------------------- the default subspace
def test_default_subspace_sweeps_each_group_between_its_limits(tmp_path):
    names = ["a", "b", "c", "d"]
    lower, upper = np.array([0.0, -0.3, 0.1, -1.0]), np.array([1.5, 0.3, 1.3, 1.0])
    p = default_pmds_from_limits(names, lower, upper, groups=[[0, 1], [2]], name="toy")
    assert p.k == 2 and p.explained_variance_ratio is None
    np.testing.assert_allclose(p.mean, (lower + upper) / 2)
    np.testing.assert_allclose(np.linalg.norm(p.directions, axis=0), 1)
    assert np.all(p.directions >= 0)
    assert p.extra == {"kind": "default_from_limits", "groups": [["a", "b"], ["c"]]}
    open_, closed = p.postures_from_coordinates(-p.lambdas), p.postures_from_coordinates(p.lambdas)
    np.testing.assert_allclose(open_[:3], lower[:3], atol=1e-12)
    np.testing.assert_allclose(closed[:3], upper[:3], atol=1e-12)
    assert open_[3] == closed[3] == 0.0  # in no group: held at the middle
    # one group of every joint by default
    q = default_pmds_from_limits(names, lower, upper)
    assert q.k == 1 and q.lambdas[0] == pytest.approx(np.linalg.norm(upper - lower) / 2)
    np.testing.assert_allclose(q.postures_from_coordinates(q.lambdas), upper)
    # a file like any other: save, load, the same set
    r = load_pmd(save_pmd(p, tmp_path / "toy.yaml"))
    for a in ("mean", "directions", "lambdas"):
        np.testing.assert_allclose(getattr(r, a), getattr(p, a), atol=1e-9)
    assert r.extra == p.extra and r.name == "toy"
    PmdSet(r.joint_names, r.mean, r.directions, r.lambdas)  # PmdSet's own checks


@pytest.mark.parametrize("groups,lower,upper,msg", [
    ([[0, 1], [1, 2]], None, None, "joint b is in group 1 and group 2"),
    ([[0], []], None, None, "group 2 is empty"),
    ([[0, 3]], None, None, r"group 1: 3 is not a joint index in 0 \.\. 2"),
    ([[0, True]], None, None, "True is not a joint index"),
    ([], None, None, "no groups"),
    ([[0], [1]], [0, 0.5, 0], [1, 0.5, 1], r"group 2 \(\['b'\]\) has no range"),
    (None, [0, -np.inf, 0], [1, 1, 1], r"joint\(s\) \['b'\] have no finite limits"),
    (None, [0, 2, 0], [1, 1, 1], r"joint\(s\) \['b'\] have a lower limit above the upper"),
    (None, [0, 0], [1, 1], "2 lower and 2 upper limits for 3 joints"),
])
def test_default_subspace_bad_input(groups, lower, upper, msg):
    lower = [0, 0, 0] if lower is None else lower
    upper = [1, 1, 1] if upper is None else upper
    with pytest.raises(ValueError, match=msg):
        default_pmds_from_limits(["a", "b", "c"], lower, upper, groups)


# ------------------------------------------------------------------------- commands
def test_fit_command_from_hand_postures(tmp_path, capsys, system):
    names, lower, upper = pmd_cli.hand_joints_of_robot(URDF)
    x, dirs, _ = _two_direction_postures(lower, upper, n=300, seed=2)
    csv = _write_csv(tmp_path / "postures.csv", names, x)
    out = tmp_path / "pmd_sah_postures.yaml"
    assert _run(["pmd", "fit", "--robot", str(URDF), "--postures", str(csv), "--variance", "0.99",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "300 postures of the 13 joints below sah_palm" in printed and "kept k = 2" in printed
    p = load_pmd(out)
    assert p.joint_names == SAH_JOINTS and p.k == 2 and p.n_samples == 300 and p.name == "sah_postures"
    assert abs(p.directions[:, 0] @ dirs[:, 0]) > 0.99
    text = out.read_text()
    assert "# command: hand-arm-plan pmd fit --robot" in text and "--postures" in text
    assert "postures.csv" in p.source and "tx90_sah.urdf" in p.source
    # the planner's finger sampler takes it: postures within the limits, no self-collision
    sampler = FingerSampler(p, lower, upper, batch_size=64)
    theta = sampler.sample(np.random.default_rng(3), 200)
    assert np.all((theta >= lower - 1e-9) & (theta <= upper + 1e-9))
    robot_sampler = FingerSampler.from_robot(p.reorder(system.hand_joint_names), system.model, system.checker)
    theta = robot_sampler.sample(np.random.default_rng(4), 20)
    assert theta.shape == (20, 13) and robot_sampler.rejected_limits == 0


def test_fit_command_refuses_postures_outside_the_limits(tmp_path, capsys):
    names, lower, upper = pmd_cli.hand_joints_of_robot(URDF)
    x, _, _ = _two_direction_postures(lower, upper, n=50)
    x[9, 1] = 0.5  # sah_thumb_base: +-0.2618
    csv = _write_csv(tmp_path / "postures.csv", names, x, comment="one bad value")
    out = tmp_path / "o.yaml"
    assert _run(["pmd", "fit", "--robot", str(URDF), "--postures", str(csv), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "line 12, column 2 (sah_thumb_base): 0.5 is above the upper limit 0.261799" in err
    assert not out.exists()


def test_fit_command_needs_exactly_one_way(tmp_path, capsys):
    names, lower, upper = pmd_cli.hand_joints_of_robot(URDF)
    csv = _write_csv(tmp_path / "postures.csv", names, _two_direction_postures(lower, upper, n=50)[0])
    out = str(tmp_path / "o.yaml")
    cases = [
        ([], "no postures to fit: give glove data (DATA --mapping MAP) or hand postures"),
        (["glove.csv", "--mapping", "map.yaml", "--robot", str(URDF), "--postures", str(csv)], "not both"),
        (["glove.csv", "--postures", str(csv)], "not both"),
        (["glove.csv"], "glove data needs both DATA"),
        (["--mapping", "map.yaml"], "glove data needs both DATA"),
        (["--robot", str(URDF)], "hand postures need both --robot URDF and --postures CSV"),
        (["--postures", str(csv)], "hand postures need both"),
        (["--robot", str(tmp_path / "robot.yaml"), "--postures", str(csv)], "robot.yaml: file not found"),
        (["--robot", str(URDF), "--palm-link", "hand", "--postures", str(csv)], "no link 'hand'"),
        (["--robot", str(URDF), "--palm-link", "sah_index_knuckle_link", "--postures", str(csv)],
         "line 1, column 1: unknown joint 'sah_thumb_roll'"),
    ]
    for argv, msg in cases:
        assert _run(["pmd", "fit"] + argv + ["--out", out]) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("error: ") and msg in err, (argv, err)
    assert not (tmp_path / "o.yaml").exists()


def test_default_command_writes_the_limits_box(tmp_path, capsys, system):
    out = tmp_path / "pmd_sah_default.yaml"
    assert _run(["pmd", "default", "--robot", str(URDF), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "4 PMDs (one per finger below sah_palm)" in printed and "wrote" in printed
    p = load_pmd(out)
    names, lower, upper, fingers = pmd_cli.hand_of_robot(URDF)
    assert p.joint_names == SAH_JOINTS and p.k == 4 and p.name == "sah_default"
    assert p.extra["kind"] == "default_from_limits" and p.extra["groups"] == fingers
    assert "# command: hand-arm-plan pmd default --robot" in out.read_text()
    tol = 1e-8  # the file's 9 decimals
    for signs in itertools.product((-1, 1), repeat=p.k):  # every box corner
        theta = p.postures_from_coordinates(np.array(signs) * p.lambdas)
        assert np.all((theta >= lower - tol) & (theta <= upper + tol)), signs
        for f, s in zip(fingers, signs):  # each finger at one end of its range
            idx = [names.index(j) for j in f]
            np.testing.assert_allclose(theta[idx], (lower if s < 0 else upper)[idx], atol=tol)
    np.testing.assert_allclose(p.postures_from_coordinates(-p.lambdas), lower, atol=tol)  # open
    np.testing.assert_allclose(p.postures_from_coordinates(p.lambdas), upper, atol=tol)  # closed
    np.testing.assert_allclose(p.mean, (lower + upper) / 2, atol=tol)
    sampler = FingerSampler.from_robot(p.reorder(system.hand_joint_names), system.model, system.checker)
    theta = sampler.sample(np.random.default_rng(5), 50)
    assert theta.shape == (50, 13) and sampler.rejected_limits == 0  # the box is inside the limits
    # errors: exit 2 and one line
    assert _run(["pmd", "default", "--robot", str(URDF), "--palm-link", "sah_sight",
                 "--out", str(tmp_path / "x.yaml")]) == 2
    assert "no actuated joints below link 'sah_sight'" in capsys.readouterr().err
    assert not (tmp_path / "x.yaml").exists()


@pytest.mark.parametrize("argv", [["pmd", "default", "--help"], ["pmd", "fit", "--help"]])
def test_help(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        _run(argv)
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "--robot" in out and "--palm-link" in out


def test_hand_of_a_robot_file_is_its_hand_joints():
    """A robot file gives its own hand: the same 13 SAH joints and 4 fingers as the bare URDF
    below sah_palm, and a --palm-link that contradicts the file is refused."""
    robot = data_path("config/robots/tx90_sah.yaml")
    names, lower, upper, fingers = pmd_cli.hand_of_robot(robot)
    bare = pmd_cli.hand_of_robot(URDF)
    assert names == bare[0] and len(names) == 13 and fingers == bare[3] and len(fingers) == 4
    np.testing.assert_array_equal(lower, bare[1])
    with pytest.raises(ValueError, match="names its palm sah_palm"):
        pmd_cli.hand_of_robot(robot, "link_6")
