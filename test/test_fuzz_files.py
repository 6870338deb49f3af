# SPDX-License-Identifier: BSD-3-Clause
"""Hostile input files and arguments for `hand-arm-plan` (issue 13, items 6-12).

Malformed scenes, PMD files, planner parameter files and command lines, generated with
hypothesis (bounded: max_examples per test, derandomized, no deadline) and run through the
real CLI: in-process `main()` for most, and the installed `hand-arm-plan` executable as a
process for a few (no traceback on stderr). Each bad input must give exit 1 or 2 and one
line naming the field; never a traceback, a hang or a wrong success. Explicit cases
follow for each item of the issue.

FUZZ_EXAMPLES=N in the environment runs N examples per fuzz test instead of 40 (deeper
local runs; still derandomized).
"""
import copy
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

from hand_arm_planning.cli.main import main
from hand_arm_planning.resources import data_path
from hand_arm_planning import yamlio

FUZZ = settings(max_examples=int(os.environ.get("FUZZ_EXAMPLES", 40)), deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

SCENE = yaml.safe_load(data_path("config/scenes/two_cans.yaml").read_text())
PMD = yaml.safe_load(data_path("config/pmd_sah_paper.yaml").read_text())
PARAMS = yaml.safe_load(data_path("config/planner.yaml").read_text())
GOAL = SCENE["configurations"]["goal"]
MAX_ERROR_CHARS = 1200  # one line of error, with a path or two and short excerpts


def run(argv, capsys):
    """main(argv) in-process -> (exit code, stdout, stderr); argparse's exits are caught."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, err, *needles, codes=(1, 2)):
    """Exit 1 or 2 with one line of error (after argparse's usage lines) naming each needle."""
    assert code in codes, f"exit {code}, stderr: {err[:500]}"
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert lines, "no error message"
    if lines[0].startswith("usage:"):  # argparse: usage, then one 'error:' line
        lines = [ln for ln in lines if "error:" in ln]
    assert len(lines) == 1, f"{len(lines)} lines: {err[:500]}"
    assert len(lines[0]) <= MAX_ERROR_CHARS, f"{len(lines[0])} characters: {lines[0][:200]}..."
    for n in needles:
        assert n in lines[0], f"{n!r} not in {lines[0]!r}"
    return lines[0]


def write_yaml(path, data):
    path.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True))
    return path


def set_at(data, keys, value):
    d = data
    for k in keys[:-1]:
        d = d[k]
    d[keys[-1]] = value


# ---------------------------------------------------------------------------- strategies
def _reals():
    return st.floats(allow_nan=False, allow_infinity=False, width=64)


# Scalars that are never a valid number field: not numbers, or not finite, or overflowing.
BAD_SCALAR = st.one_of(
    st.booleans(), st.none(), st.text(max_size=20),
    st.sampled_from([math.nan, math.inf, -math.inf, 10 ** 400, -10 ** 400]),
    st.lists(_reals(), max_size=3), st.dictionaries(st.text(max_size=5), _reals(), max_size=2))
NON_POSITIVE = st.one_of(st.floats(max_value=0.0, allow_nan=False, allow_infinity=False), st.integers(-10, 0))
BAD_POSITIVE = st.one_of(BAD_SCALAR, NON_POSITIVE)


def bad_vector(n, element=BAD_SCALAR):
    """A value that is not a list of n finite numbers."""
    good = _reals()
    wrong_length = st.lists(good, max_size=n + 3).filter(lambda v: len(v) != n)
    one_bad = st.tuples(st.lists(good, min_size=n - 1, max_size=n - 1), element, st.integers(0, n - 1)).map(
        lambda t: t[0][:t[2]] + [t[1]] + t[0][t[2]:])
    return st.one_of(BAD_SCALAR.filter(lambda v: not isinstance(v, list)), wrong_length, one_bad)


SCENE_FIELDS = [  # (keys in the scene dict, strategy of bad values, text the error must contain)
    (["robot_base", "xyz"], bad_vector(3), "robot_base.xyz"),
    (["robot_base", "rpy"], bad_vector(3), "robot_base.rpy"),
    (["obstacles", 1, "size"], bad_vector(3, BAD_POSITIVE), "(table).size"),
    (["obstacles", 1, "xyz"], bad_vector(3), "(table).xyz"),
    (["obstacles", 2, "radius"], BAD_POSITIVE, "(goal_can).radius"),
    (["obstacles", 2, "length"], BAD_POSITIVE, "(goal_can).length"),
    (["obstacles", 2, "rpy"], bad_vector(3), "(goal_can).rpy"),
    (["configurations", "goal", "joint_2"], BAD_SCALAR, "joint_2"),
    (["configurations", "start", "sah_index_base"], BAD_SCALAR, "sah_index_base"),
    (["target_point"], bad_vector(3).filter(lambda v: v is not None), "target_point"),  # None: not set
    (["obstacles", 0, "type"], st.one_of(st.text(max_size=10).filter(
        lambda t: t not in ("box", "cylinder", "sphere", "mesh")), BAD_SCALAR), "type"),
    (["obstacles", 0, "name"], st.one_of(st.just(""), st.integers(), st.booleans(), st.lists(st.integers())), "name"),
    (["name"], st.one_of(st.just(""), st.integers(), st.booleans(), st.lists(st.integers()), st.none()), "name"),
    (["obstacles"], st.one_of(st.integers(), st.text(min_size=1),
                              st.dictionaries(st.text(), st.integers(), min_size=1)),
     "obstacles"),
    (["configurations"], st.one_of(st.integers(), st.text(min_size=1), st.lists(st.integers(), min_size=1)),
     "configurations"),
]


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


# ---------------------------------------------------------------------------- fuzz: scenes
@FUZZ
@given(field=st.sampled_from(range(len(SCENE_FIELDS))), data=st.data())
def test_fuzz_scene_field_gives_one_line_naming_it(work, capsys, field, data):
    keys, values, needle = SCENE_FIELDS[field]
    value = data.draw(values, label=".".join(map(str, keys)))
    scene = copy.deepcopy(SCENE)
    set_at(scene, keys, value)
    path = write_yaml(work / "scene.yaml", scene)
    code, _, err = run(["info", "--scene", path], capsys)
    assert_one_line_error(code, err, needle, str(path), codes=(2,))


def _containers(inner):
    return st.one_of(st.lists(inner, min_size=1, max_size=4),
                     st.dictionaries(st.text(max_size=8), inner, min_size=1, max_size=3))


ANY_VALUE = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=30), st.just([]), st.just({})),
    _containers, max_leaves=12)


@FUZZ
@given(field=st.sampled_from(range(len(SCENE_FIELDS))), value=ANY_VALUE)
def test_fuzz_scene_any_value_never_crashes(work, capsys, field, value):
    """Any value anywhere (finite numbers included): exit 0, 1 (a configuration now invalid) or 2."""
    scene = copy.deepcopy(SCENE)
    set_at(scene, SCENE_FIELDS[field][0], value)
    path = write_yaml(work / "scene_any.yaml", scene)
    code, out, err = run(["info", "--scene", path], capsys)
    if code == 2:
        assert_one_line_error(code, err, str(path), codes=(2,))
    else:
        assert code in (0, 1) and "Traceback" not in err, err[:500]
        assert "configuration goal:" in out


@FUZZ
@given(text=st.one_of(st.text(max_size=200),
                      st.lists(st.sampled_from(["[", "]", "{", "}", ":", "-", "&a", "*a", "!!python/object:os.system",
                                                "? ", "\n", "  ", "name: x", "'", '"', "|", ">", "%YAML 1.1", "---",
                                                ",", "#", "\t", "@", "`", "!!binary", "<<: *a"]),
                               max_size=40).map("".join)))
def test_fuzz_scene_text_is_refused_in_one_line(work, capsys, text):
    path = work / "scene_text.yaml"
    path.write_bytes(text.encode("utf-8"))
    code, _, err = run(["info", "--scene", path], capsys)
    assert_one_line_error(code, err, str(path), codes=(2,))


# ---------------------------------------------------------------------------- fuzz: PMD files
PMD_FIELDS = [
    (["mean"], bad_vector(13), "'mean'"),
    (["lambdas"], bad_vector(5, BAD_POSITIVE), "'lambdas'"),
    (["directions"], st.one_of(BAD_SCALAR.filter(lambda v: not isinstance(v, list)), st.just([])), "'directions'"),
    (["directions", 0], bad_vector(13), "'directions"),
    (["joint_names"], st.one_of(BAD_SCALAR.filter(lambda v: not isinstance(v, list)), st.just([]),
                                st.lists(st.integers(), min_size=1, max_size=3)), "'joint_names'"),
    (["format"], st.one_of(st.text(max_size=10), BAD_SCALAR), "format"),
    (["box_fraction"], st.one_of(BAD_SCALAR, st.floats(min_value=1.01, max_value=1e9), st.floats(-1e9, -0.01)),
     "'box_fraction'"),
    (["n_samples"], st.one_of(BAD_SCALAR, st.just(2.5), st.integers(max_value=-1)), "'n_samples'"),
]


@FUZZ
@given(field=st.sampled_from(range(len(PMD_FIELDS))), data=st.data())
def test_fuzz_pmd_field_gives_one_line_naming_it(work, capsys, field, data):
    keys, values, needle = PMD_FIELDS[field]
    pmd = copy.deepcopy(PMD)
    set_at(pmd, keys, data.draw(values, label=".".join(map(str, keys))))
    path = write_yaml(work / "pmd.yaml", pmd)
    (work / "pmd.png").unlink(missing_ok=True)
    code, _, err = run(["pmd", "show", path, "--out", work / "pmd.png"], capsys)
    assert_one_line_error(code, err, needle, str(path), codes=(2,))
    assert not (work / "pmd.png").exists()


@FUZZ
@given(field=st.sampled_from(range(len(PMD_FIELDS))), value=ANY_VALUE)
def test_fuzz_pmd_any_value_never_crashes(work, capsys, field, value):
    """Any value in a PMD field: loaded (0) or refused in one line (2), never a traceback."""
    from hand_arm_planning.hand.pmd import load_pmd

    pmd = copy.deepcopy(PMD)
    set_at(pmd, PMD_FIELDS[field][0], value)
    path = write_yaml(work / "pmd_any.yaml", pmd)
    try:
        load_pmd(path)
    except ValueError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc) and len(str(exc)) < MAX_ERROR_CHARS


# ---------------------------------------------------------------------------- fuzz: parameter files
PARAM_FIELDS = [  # planner keys whose bad values are refused when the file is read
    ("cloudsize", st.one_of(BAD_SCALAR, st.integers(max_value=0), st.integers(min_value=1001), st.just(2.5))),
    ("k_neighbors", st.one_of(BAD_SCALAR, st.integers(max_value=0), st.just(1.5))),
    ("max_time", st.one_of(BAD_SCALAR, NON_POSITIVE, st.floats(min_value=3600.5, max_value=1e300))),
    ("resolution", st.one_of(BAD_SCALAR, NON_POSITIVE)),
    ("seed", st.one_of(BAD_SCALAR, st.integers(max_value=-1), st.integers(min_value=2 ** 63), st.just(0.5))),
    ("rho_x", bad_vector(2)),
    ("goal_sample_fraction", st.one_of(BAD_SCALAR, st.floats(min_value=1.01, max_value=1e9))),
    ("smoothing", st.one_of(st.integers(), st.text(max_size=5), st.none(), st.floats())),
    ("pmd_file", st.one_of(st.integers(), st.booleans(), st.lists(st.integers(), max_size=2))),
]


@FUZZ
@given(field=st.sampled_from(range(len(PARAM_FIELDS))), data=st.data())
def test_fuzz_params_field_gives_one_line_naming_it(work, capsys, field, data):
    key, values = PARAM_FIELDS[field]
    params = copy.deepcopy(PARAMS)
    params["/**/hand_arm_planner"]["ros__parameters"][key] = data.draw(values, label=key)
    path = write_yaml(work / "params.yaml", params)
    (work / "params_plan.json").unlink(missing_ok=True)
    code, out, err = run(["plan", "--config", path, "--out", work / "params_plan.json"], capsys)
    assert_one_line_error(code, err, key, codes=(2,))
    assert not (work / "params_plan.json").exists()


@FUZZ
@given(key=st.sampled_from([k for k, _ in PARAM_FIELDS] + ["target_point", "rho_alpha", "hand_weight", "frame_id",
                                                           "velocity_scaling", "unknown_key"]), value=ANY_VALUE)
def test_fuzz_params_any_value_never_crashes(work, capsys, key, value):
    """Any value for a parameter: read (and the file's other keys kept) or refused in one line naming the key."""
    from hand_arm_planning.method.planner import PlannerConfig

    params = copy.deepcopy(PARAMS)
    params["/**/hand_arm_planner"]["ros__parameters"][key] = value
    path = write_yaml(work / "params_any.yaml", params)
    try:
        PlannerConfig.from_yaml(path)
    except ValueError as exc:
        assert key in str(exc) and "\n" not in str(exc) and len(str(exc)) < MAX_ERROR_CHARS


# ---------------------------------------------------------------------------- fuzz: arguments
JOINTS = list(GOAL)


@FUZZ
@given(joint=st.sampled_from(JOINTS), value=st.one_of(
    st.booleans(), st.none(), st.text(max_size=10), st.lists(st.floats(allow_nan=False), max_size=2),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2)))
def test_fuzz_inline_goal_value(work, capsys, joint, value):
    goal = dict(GOAL, **{joint: value})
    code, _, err = run(["plan", "--goal", json.dumps(goal), "--out", work / "goal_plan.json"], capsys)
    assert_one_line_error(code, err, "--goal", joint, codes=(2,))


@FUZZ
@given(text=st.one_of(st.text(max_size=60), st.text(max_size=60).map(lambda t: "{" + t),
                      st.lists(st.sampled_from(['{', '}', '"joint_1"', ':', '1', ',', 'NaN', '[', ']', 'true', ' ',
                                                '-Infinity', '1e999', '"x"', '\\u0000', 'null']),
                               max_size=30).map("".join)))
def test_fuzz_goal_text(work, capsys, text):
    """Any --goal text: refused in one line (exit 2) unless it is a scene configuration name."""
    code, out, err = run(["plan", "--goal", text, "--max-time", "0.5", "--out", work / "text_plan.json"], capsys)
    if text in ("goal", "start"):
        assert code in (0, 1)
    else:
        assert_one_line_error(code, err, "--goal", codes=(2,))


NUMBER_ARGS = [  # (flag, values that must be refused: by argparse or as an invalid request)
    ("--seed", st.one_of(st.integers(max_value=-1), st.integers(min_value=2 ** 63, max_value=2 ** 200),
                         st.text(max_size=8).filter(lambda t: not t.strip().lstrip("+-").isdigit()))),
    ("--max-time", st.one_of(st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e400", "3601", "x", ""]),
                             st.floats(max_value=0, allow_nan=False).map(repr))),
    ("--cloudsize", st.one_of(st.integers(max_value=0), st.integers(min_value=1001), st.sampled_from(["1.5", "a"]))),
    ("--k-neighbors", st.one_of(st.integers(max_value=0), st.sampled_from(["2.0", "", "ten"]))),
]


@FUZZ
@given(which=st.sampled_from(range(len(NUMBER_ARGS))), data=st.data())
def test_fuzz_numeric_arguments(work, capsys, which, data):
    flag, values = NUMBER_ARGS[which]
    value = str(data.draw(values, label=flag))
    code, out, err = run(["plan", f"{flag}={value}", "--out", work / "num_plan.json"], capsys)
    line = assert_one_line_error(code, err)
    assert flag in line or flag.lstrip("-").replace("-", "_") in line


POSE_LABELS = ("X", "Y", "Z", "QX", "QY", "QZ", "QW")
BAD_POSE_TEXT = st.sampled_from(["nan", "inf", "-inf", "NaN", "1e400", "x", "", "0x1p3", "1,5", "--"])


@FUZZ
@given(pose=st.lists(st.floats(-2, 2, allow_nan=False).map(repr), min_size=7, max_size=7),
       bad=st.lists(st.tuples(st.integers(0, 6), BAD_POSE_TEXT), min_size=1, max_size=3),
       zero_quaternion=st.booleans())
def test_fuzz_goal_pose(work, capsys, pose, bad, zero_quaternion):
    """Seven values of which some are not finite numbers, or whose quaternion is zero."""
    if zero_quaternion:
        pose[3:] = ["0", "-0.0", "0e5", "0"]
        bad = []
    for i, text in bad:
        pose[i] = text
    code, _, err = run(["plan", "--goal-pose", *pose, "--out", work / "pose_plan.json"], capsys)
    line = assert_one_line_error(code, err, codes=(2,))
    assert "--goal-pose" in line or "argument" in line
    if zero_quaternion:
        assert "is zero" in line
    elif "argument" not in line:  # argparse takes "--" and "-inf" for options
        assert any(f"--goal-pose {POSE_LABELS[i]}:" in line for i, _ in bad)
    assert not (work / "pose_plan.json").exists()


OBSTACLE = {"name": "extra", "type": "box", "size": [0.1, 0.1, 0.1], "xyz": [3.0, 3.0, 0.05], "rpy": [0, 0, 0]}
OBSTACLE_FIELDS = [("size", bad_vector(3, BAD_POSITIVE)), ("xyz", bad_vector(3)), ("rpy", bad_vector(3)),
                   ("type", st.one_of(st.text(max_size=8).filter(lambda t: t not in ("box", "cylinder", "sphere",
                                                                                     "mesh")), BAD_SCALAR)),
                   ("name", st.one_of(st.just(""), st.integers(), st.booleans(), st.none())),
                   ("colour", st.text(max_size=5))]


@FUZZ
@given(field=st.sampled_from(range(len(OBSTACLE_FIELDS))), data=st.data())
def test_fuzz_obstacles_file(work, capsys, field, data):
    key, values = OBSTACLE_FIELDS[field]
    entry = dict(OBSTACLE, **{key: data.draw(values, label=key)})
    path = write_yaml(work / "obstacles.yaml", [entry])
    (work / "obst_plan.json").unlink(missing_ok=True)
    code, _, err = run(["plan", "--obstacles", path, "--out", work / "obst_plan.json"], capsys)
    assert_one_line_error(code, err, "--obstacles file", key, codes=(2,))
    assert not (work / "obst_plan.json").exists()


MAPPING = yaml.safe_load(data_path("config/glove_mapping_cyberglove.yaml").read_text())
MAPPING_FIELDS = [
    (["joints", "sah_index_proximal", "from"], bad_vector(2), "'from'"),
    (["joints", "sah_index_proximal", "to"], bad_vector(2), "'to'"),
    (["joints", "sah_index_proximal", "sign"], st.one_of(BAD_SCALAR, st.integers().filter(lambda i: i not in (1, -1))),
     "'sign'"),
    (["joints", "sah_index_proximal", "column"], st.one_of(st.integers(), st.booleans(), st.just("")), "column"),
    (["joints", "sah_middle_base", "constant"], BAD_SCALAR, "'constant'"),
    (["joints", "sah_ring_medium"], st.one_of(st.integers(), st.text(max_size=5), st.lists(st.integers())), "entry"),
    (["units"], st.one_of(st.text(max_size=5).filter(lambda t: t not in ("rad", "deg")), BAD_SCALAR), "units"),
    (["format"], st.one_of(st.text(max_size=10), BAD_SCALAR), "format"),
]


@FUZZ
@given(field=st.sampled_from(range(len(MAPPING_FIELDS))), data=st.data())
def test_fuzz_glove_mapping_field(work, capsys, field, data):
    keys, values, needle = MAPPING_FIELDS[field]
    mapping = copy.deepcopy(MAPPING)
    set_at(mapping, keys, data.draw(values, label=".".join(keys)))
    path = write_yaml(work / "mapping.yaml", mapping)
    code, _, err = run(["pmd", "fit", work / "no_data.csv", "--mapping", path, "--out", work / "fit.yaml"], capsys)
    assert_one_line_error(code, err, needle, str(path), codes=(2,))
    assert not (work / "fit.yaml").exists()


@FUZZ
@given(pairs=st.one_of(BAD_SCALAR.filter(lambda v: not isinstance(v, list) and v is not None),
                       st.lists(st.one_of(st.lists(st.text(max_size=6), max_size=3).filter(lambda p: len(p) != 2),
                                          BAD_SCALAR), min_size=1, max_size=3)))
def test_fuzz_collision_config(work, capsys, pairs):
    path = write_yaml(work / "collision.yaml", {"allowed_pairs": pairs})
    code, _, err = run(["info", "--collision-config", path], capsys)
    assert_one_line_error(code, err, "allowed_pairs", str(path), codes=(2,))


GLOVE_COLUMNS = sorted({e["column"] for e in MAPPING["joints"].values() if "column" in e})


@FUZZ
@given(header=st.booleans(), cells=st.lists(st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e999", "x", "", '"', "1,2", "0.1", "\x00", "NA"]),
    st.text(max_size=8)), min_size=1, max_size=40), gz=st.booleans())
def test_fuzz_glove_csv(work, capsys, header, cells, gz):
    """A CSV with (or without) the mapping's columns and hostile cells: one line naming the file."""
    import gzip

    head = ",".join(GLOVE_COLUMNS) if header else ",".join(cells[:3])
    rows = [",".join(cells[i:i + len(GLOVE_COLUMNS)]) for i in range(0, len(cells), len(GLOVE_COLUMNS))]
    rows.append(",".join(["oops"] * len(GLOVE_COLUMNS)))  # at least one bad row: never a valid file
    raw = ("\n".join([head] + rows) + "\n").encode("utf-8")
    path = work / ("glove.csv.gz" if gz else "glove.csv")
    path.write_bytes(gzip.compress(raw) if gz else raw)
    code, _, err = run(["pmd", "fit", path, "--mapping", data_path("config/glove_mapping_cyberglove.yaml"),
                        "--out", work / "glove_fit.yaml"], capsys)
    assert_one_line_error(code, err, str(path), codes=(2,))
    assert not (work / "glove_fit.yaml").exists()


SAH_JOINT_NAMES = PMD["joint_names"]


@FUZZ
@given(header=st.booleans(), cells=st.lists(st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e999", "x", "", '"', "1,2", "0.1", "\x00", "9", "#"]),
    st.text(max_size=8)), min_size=1, max_size=60))
def test_fuzz_postures_csv(work, capsys, header, cells):
    """`pmd fit --robot --postures` on a CSV with (or without) the hand's joints and hostile cells:
    one line naming the file."""
    head = ",".join(SAH_JOINT_NAMES) if header else ",".join(cells[:3])
    n = len(SAH_JOINT_NAMES)
    rows = [",".join(cells[i:i + n]) for i in range(0, len(cells), n)]
    rows.append(",".join(["oops"] * n))  # at least one bad row: never a valid file
    path = work / "postures.csv"
    path.write_bytes(("\n".join([head] + rows) + "\n").encode("utf-8"))
    code, _, err = run(["pmd", "fit", "--robot", data_path("urdf/tx90_sah.urdf"), "--postures", path,
                        "--out", work / "postures_fit.yaml"], capsys)
    assert_one_line_error(code, err, str(path), codes=(2,))
    assert not (work / "postures_fit.yaml").exists()


# ---------------------------------------------------------------------------- item 6: aliases
def _bomb(levels=9):
    """A billion-laughs anchor chain: 10^levels values once expanded, 1 KB as text."""
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i in range(1, levels + 1):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    return "\n".join(lines) + "\n"


SCENE_TEXT = data_path("config/scenes/two_cans.yaml").read_text()


@pytest.mark.parametrize("where, replace", [
    ("robot_base.xyz", ("robot_base: {xyz: [-0.2005, 0.2301, 0.0]", "robot_base: {xyz: *a9")),
    ("obstacles", ("obstacles:", "obstacles: *a9\nunused:")),
    ("size", ("size: [0.5, 0.5, 0.5]", "size: *a9")),
    ("target_point", (None, "target_point: *a9\n")),
    ("configuration value", ("    joint_2: ", "    joint_2: *a9\n    unused_2: ")),
])
def test_billion_laughs_is_refused(work, capsys, where, replace):
    old, new = replace
    text = _bomb() + (SCENE_TEXT.replace(old, new, 1) if old else SCENE_TEXT + new)
    assert old is None or old in SCENE_TEXT, old
    text = text.replace("a0: &a0", "x0: &a0").replace("\na", "\nx")  # anchors under unknown keys
    path = work / "bomb.yaml"
    path.write_text(text)
    code, _, err = run(["info", "--scene", path], capsys)
    assert_one_line_error(code, err, "aliases are expanded", str(path), codes=(2,))


def test_anchors_used_a_few_times_still_work(work, model):
    """The bound is on the expanded size, not on anchors: a shared hand posture is fine."""
    from hand_arm_planning.robot.scene import load_scene

    text = SCENE_TEXT.replace("robot_base: {xyz: [-0.2005, 0.2301, 0.0]",
                              "robot_base: {xyz: &base [-0.2005, 0.2301, 0.0]", 1)
    text = text.replace("configurations:", "  - {name: extra, type: box, size: [0.1, 0.1, 0.1], xyz: *base}\n"
                        "configurations:", 1)
    path = work / "anchors.yaml"
    path.write_text(text)
    scene = load_scene(path, model)
    assert scene.obstacles[-1].name == "extra"
    assert scene.obstacles[-1].pose[:3, 3].tolist() == [-0.2005, 0.2301, 0.0]


def test_error_messages_show_only_an_excerpt(work, capsys):
    """A bad value of a million elements is shown as a few elements."""
    path = work / "long.yaml"
    path.write_text(SCENE_TEXT + "target_point: [" + ", ".join(["0.5"] * 50_000) + "]\n")
    code, _, err = run(["info", "--scene", path], capsys)
    line = assert_one_line_error(code, err, "target_point", "50000", codes=(2,))
    assert len(line) < 300 + len(str(path))
    assert len(yamlio.excerpt(list(range(10 ** 6)))) <= yamlio.EXCERPT_CHARS
    assert len(yamlio.excerpt("x" * 10 ** 6)) <= yamlio.EXCERPT_CHARS


def test_recursive_alias_is_refused(work, capsys):
    path = work / "recursive.yaml"
    path.write_text(SCENE_TEXT + "target_point: &t [1, *t, 2]\n")
    code, _, err = run(["info", "--scene", path], capsys)
    assert_one_line_error(code, err, "recursive YAML alias", codes=(2,))


# ---------------------------------------------------------------------------- item 7: big files, many names
def test_file_larger_than_the_limit_is_refused_saying_the_limit(work, capsys):
    path = work / "huge.yaml"
    with open(path, "w") as f:
        f.write(SCENE_TEXT)
        f.write(("# padding " + "x" * 89 + "\n") * (yamlio.MAX_YAML_BYTES // 100 + 1))
    assert path.stat().st_size > yamlio.MAX_YAML_BYTES
    code, _, err = run(["info", "--scene", path], capsys)
    assert_one_line_error(code, err, str(path), "larger than the limit of 2 MiB", codes=(2,))


def test_the_c_loader_is_used_when_pyyaml_has_it():
    if not yaml.__with_libyaml__:
        pytest.skip("PyYAML without libyaml here")
    assert yamlio.HAVE_LIBYAML and issubclass(yamlio._Loader, yaml.CSafeLoader)


def test_many_obstacles_with_duplicates_are_named_briefly(work, capsys):
    """5,000 obstacles (1,500 duplicated names): a linear check, a short list and the count."""
    boxes = "".join(f"  - {{name: b{i % 3500}, type: box, size: [0.01, 0.01, 0.01], xyz: [3, 3, {i % 100}]}}\n"
                    for i in range(5_000))
    path = work / "many.yaml"
    path.write_text(SCENE_TEXT.replace("obstacles:\n", "obstacles:\n" + boxes, 1))
    code, _, err = run(["info", "--scene", path], capsys)
    assert_one_line_error(code, err, "duplicate obstacle name(s) ['b0', 'b1', 'b2', 'b3', 'b4', ...] (1500 in all)",
                          codes=(2,))


def test_parse_obstacles_is_the_one_schema():
    from hand_arm_planning.robot.scene import SceneError, parse_obstacles

    obs = parse_obstacles([{"name": "a", "type": "sphere", "radius": 0.1, "xyz": [1, 2, 3]},
                           {"name": "b", "type": "box", "size": [1, 2, 3]}], "--obstacles x.yaml")
    assert [(o.name, o.type, o.size) for o in obs] == [("a", "sphere", (0.1,)), ("b", "box", (1.0, 2.0, 3.0))]
    assert obs[0].pose[:3, 3].tolist() == [1.0, 2.0, 3.0]
    with pytest.raises(SceneError, match=r"^--obstacles x.yaml\[1\] \(a\).radius: expected a positive number"):
        parse_obstacles([{"name": "b", "type": "sphere", "radius": 1}, {"name": "a", "type": "sphere", "radius": 0}],
                        "--obstacles x.yaml")
    with pytest.raises(SceneError, match=r"duplicate obstacle name\(s\) \['a'\]"):
        parse_obstacles([{"name": "a", "type": "sphere", "radius": 1}] * 2, "markers")
    with pytest.raises(SceneError, match="expected a list of obstacles"):
        parse_obstacles({"name": "a"}, "markers")


# ---------------------------------------------------------------------------- item 8: deep nesting
@pytest.mark.parametrize("text", [
    "target_point: " + "[" * 1000 + "]" * 1000 + "\n",  # 1,000 levels in 2 KB
    "target_point:\n" + "".join("  " * i + "-\n" for i in range(1, 200)),  # block style
    "name: " + "{a: " * 300 + "1" + "}" * 300 + "\n",
])
def test_deep_nesting_is_one_line(work, capsys, text):
    path = work / "deep.yaml"
    path.write_text(text)
    code, _, err = run(["info", "--scene", path], capsys)
    line = assert_one_line_error(code, err, str(path), codes=(2,))
    assert "nest" in line


def test_deep_json_goal_is_one_line(work, capsys):
    code, _, err = run(["plan", "--goal", '{"joint_1": ' + "[" * 100_000 + "]" * 100_000 + "}",
                        "--out", work / "deep.json"], capsys)
    assert_one_line_error(code, err, "--goal", "nested too deeply", codes=(2,))


# ---------------------------------------------------------------------------- item 9: inline JSON goals
def test_inline_json_goal_of_all_19_joints_plans(work, capsys):
    out = work / "inline.json"
    code, stdout, err = run(["plan", "--goal", json.dumps(GOAL), "--max-time", "30", "--out", out], capsys)
    assert code == 0, err
    data = json.loads(out.read_text())
    assert data["success"] and len(GOAL) == 19
    names = data["joint_names"]
    assert data["waypoints"][-1] == pytest.approx([GOAL[n] for n in names], abs=1e-12)


@pytest.mark.parametrize("value, needle", [("NaN", "joint_1: expected a number, got NaN"),
                                           ("-Infinity", "joint_1: expected a number, got -Infinity"),
                                           ('"0.5"', "joint_1: expected a number"),
                                           ("true", "joint_1: expected a number, got True"),
                                           ("1e999", "non-finite value(s) joint_1=inf")])
def test_inline_json_goal_bad_values(work, capsys, value, needle):
    text = json.dumps(dict(GOAL, joint_1=0.0)).replace('"joint_1": 0.0', f'"joint_1": {value}')
    code, _, err = run(["plan", "--goal", text, "--out", work / "bad_inline.json"], capsys)
    assert_one_line_error(code, err, "--goal", needle, codes=(2,))


def test_goal_json_file_and_unknown_names(work, capsys):
    f = work / "goal.json"
    f.write_text(json.dumps(dict(GOAL, elbow=1.0, **{f"x{i}": 0 for i in range(1000)})))
    code, _, err = run(["plan", "--goal", f, "--out", work / "g.json"], capsys)
    assert_one_line_error(code, err, str(f), "unknown joint(s) ['elbow', 'x0'", "(1001 in all)", codes=(2,))
    code, _, err = run(["plan", "--goal", "x" * 5000, "--out", work / "g.json"], capsys)
    assert_one_line_error(code, err, "--goal", "is neither a configuration", codes=(2,))


# ---------------------------------------------------------------------------- item 10: scale, booleans
@pytest.fixture(scope="module")
def mesh_file(work):
    import trimesh

    path = work / "part.stl"
    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(path)
    return path


@pytest.mark.parametrize("scale, needle", [(".nan", "scale: not finite"), ("0", "scale: expected a positive"),
                                           ("[1, -1, 1]", "scale[1]: expected a positive"),
                                           ("[1, 1]", "scale: expected a number or a list of 3"),
                                           ("true", "scale: expected a positive number, got True"),
                                           ("[1, .inf, 1]", "scale[1]: not finite")])
def test_mesh_scale_must_be_positive_and_finite(work, capsys, mesh_file, scale, needle):
    text = SCENE_TEXT.replace("obstacles:", f"obstacles:\n  - {{name: part, type: mesh, file: {mesh_file}, "
                                            f"scale: {scale}, xyz: [0.4, -0.6, 0.8]}}", 1)
    path = work / "mesh.yaml"
    path.write_text(text)
    code, _, err = run(["info", "--scene", path], capsys)
    assert_one_line_error(code, err, "(part).", needle, codes=(2,))


def test_mesh_obstacle_with_a_good_scale_loads(work, capsys, mesh_file):
    text = SCENE_TEXT.replace("obstacles:", f"obstacles:\n  - {{name: part, type: mesh, file: {mesh_file}, "
                                            "scale: 0.5, xyz: [3.0, 3.0, 0.0]}", 1)
    path = work / "mesh_ok.yaml"
    path.write_text(text)
    code, out, err = run(["info", "--scene", path], capsys)
    assert code == 0, err
    assert "part" in out


@pytest.mark.parametrize("kind, mutate, needle", [
    ("scene", lambda d: d["configurations"]["goal"].update(joint_2=True), "joint joint_2: expected a number, got True"),
    ("scene", lambda d: d["obstacles"][1].update(size=[True, 1.0, 1.0]),
     "(table).size[0]: expected a number, got True"),
    ("scene", lambda d: d["obstacles"][2].update(radius=True), "(goal_can).radius: expected a positive number"),
    ("scene", lambda d: d.update(target_point=[0.1, False, 0.2]), "target_point[1]: expected a number, got False"),
    ("pmd", lambda d: d.update(lambdas=[True, 0.5, 0.5, 0.5, 0.5]), "'lambdas'[0] = True is not a number"),
    ("pmd", lambda d: d.update(n_samples=True), "'n_samples': expected an integer, got True"),
    ("params", lambda d: d["/**/hand_arm_planner"]["ros__parameters"].update(max_time=True), "max_time"),
    ("params", lambda d: d["/**/hand_arm_planner"]["ros__parameters"].update(cloudsize=True), "cloudsize"),
])
def test_booleans_are_not_numbers(work, capsys, kind, mutate, needle):
    data = copy.deepcopy({"scene": SCENE, "pmd": PMD, "params": PARAMS}[kind])
    mutate(data)
    path = write_yaml(work / f"bool_{kind}.yaml", data)
    argv = {"scene": ["info", "--scene", path], "pmd": ["pmd", "show", path, "--out", work / "b.png"],
            "params": ["plan", "--config", path, "--out", work / "b.json"]}[kind]
    code, _, err = run(argv, capsys)
    assert_one_line_error(code, err, needle, codes=(2,))


# ---------------------------------------------------------------------------- item 11: output paths
@pytest.mark.parametrize("argv", [
    ["plan", "--out", "{dir}"],
    ["plan", "--out", "{file}/x.json"],
    ["plan", "--out", "{file}/a/b/x.json"],
    ["demo", "--out", "{file}"],
    ["demo", "--out", "{file}/sub"],
    ["pmd", "show", str(data_path("config/pmd_sah_paper.yaml")), "--out", "{dir}"],
])
def test_bad_output_paths_are_refused_before_planning(work, capsys, argv):
    (work / "outdir").mkdir(exist_ok=True)
    (work / "afile").write_text("x")
    argv = [a.format(dir=work / "outdir", file=work / "afile") for a in argv]
    code, out, err = run(argv + (["--goal", "no_such_configuration"] if argv[0] == "plan" else []), capsys)
    # --out is checked first: the bad goal name is not reached, nothing is planned or drawn.
    assert_one_line_error(code, err, "--out", codes=(2,))
    assert "planning" not in out and "success" not in out
    assert (work / "afile").read_text() == "x"


def test_render_checks_its_input_and_outputs(work, capsys):
    good = work / "plan_for_render.json"
    code, _, err = run(["plan", "--max-time", "30", "--out", good], capsys)
    assert code == 0, err
    data = json.loads(good.read_text())
    (work / "outdir").mkdir(exist_ok=True)  # its own: xdist may run it on a worker the test above never ran on
    code, _, err = run(["render", good, "--out", work / "outdir"], capsys)
    assert_one_line_error(code, err, "--out", "is a directory", codes=(2,))
    data["path"][3][4] = True
    bad = work / "bad_render.json"
    bad.write_text(json.dumps(data))
    code, _, err = run(["render", bad, "--out", work / "r.png"], capsys)
    assert_one_line_error(code, err, "path[3][4]: expected a number, got True", codes=(2,))
    data["path"][3] = data["path"][3][:5]
    bad.write_text(json.dumps(data))
    code, _, err = run(["render", bad, "--out", work / "r.png"], capsys)
    assert_one_line_error(code, err, "path[3]: expected a list of 19 numbers, got 5", codes=(2,))
    code, _, err = run(["render", good, "--out", work / "r.png", "--count", "0"], capsys)
    assert_one_line_error(code, err, "--count", codes=(2,))
    assert not (work / "r.png").exists()


# ---------------------------------------------------------------------------- item 12: not UTF-8
@pytest.mark.parametrize("argv", [
    ["info", "--scene", "{f}"],
    ["info", "--collision-config", "{f}"],
    ["plan", "--config", "{f}", "--out", "{out}"],
    ["plan", "--goal", "{f}", "--out", "{out}"],
    ["pmd", "show", "{f}", "--out", "{out}.png"],
    ["render", "{f}", "--out", "{out}.png"],
    ["plan", "--pmd-file", "{f}", "--out", "{out}"],
    ["check-trajectory", "{f}"],
])
def test_not_utf8_names_the_file(work, capsys, argv):
    f = work / "latin1.json"  # the goal is read as a file because of its suffix
    f.write_bytes("name: caf\xe9\n".encode("latin-1"))
    argv = [a.format(f=f, out=work / "u8out") for a in argv]
    code, _, err = run(argv, capsys)
    assert_one_line_error(code, err, str(f), "not UTF-8 text (byte 0xe9 at offset 9)")


# ---------------------------------------------------------------------------- the installed executable
def _executable():
    exe = Path(sys.executable).parent / "hand-arm-plan"
    return str(exe) if exe.exists() else shutil.which("hand-arm-plan")


@pytest.mark.skipif(_executable() is None, reason="hand-arm-plan is not installed")
@pytest.mark.parametrize("case", ["bomb", "deep", "nan_scale", "latin1", "inline_nan"])  # the rest in-process above
def test_installed_executable_never_prints_a_traceback(work, mesh_file, case):
    f = work / f"exe_{case}.yaml"
    argv = ["info", "--scene", str(f)]
    if case == "bomb":
        f.write_text(_bomb() + "name: x\n")
    elif case == "deep":
        f.write_text("[" * 1000 + "]" * 1000)
    elif case == "nan_scale":
        f.write_text(SCENE_TEXT.replace("obstacles:", f"obstacles:\n  - {{name: p, type: mesh, file: {mesh_file}, "
                                                      "scale: .nan}", 1))
    elif case == "latin1":
        f.write_bytes(b"name: \xff\xfe\n")
    else:
        argv = ["plan", "--goal", json.dumps(dict(GOAL, joint_3=math.nan)), "--out", str(work / "x.json")]
    proc = subprocess.run([_executable()] + argv, capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, PYTHONWARNINGS="ignore"))
    assert proc.returncode == 2, proc.stderr[:500]
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr[:500]


@pytest.mark.parametrize("text", [b"<robot", b"name: caf\xe9", b'<robot name="x"><link name="a"/></robot>'])
def test_broken_urdf_is_one_line(work, capsys, text):
    f = work / "broken.urdf"
    f.write_bytes(text)
    code, _, err = run(["info", "--urdf", f], capsys)
    assert_one_line_error(code, err, "URDF", str(f), codes=(2,))


@pytest.mark.parametrize("anchor", [False, True])
def test_depth_limit_is_the_same_with_and_without_anchors(anchor):
    """The alias-free fast path and the full graph check refuse the same depth."""
    limit = yamlio.MAX_YAML_DEPTH
    prefix = "&x " if anchor else ""
    ok = prefix + "[" * (limit - 1) + "1" + "]" * (limit - 1)
    deep = prefix + "[" * limit + "1" + "]" * limit
    assert yamlio.parse_yaml(ok, "t") is not None
    with pytest.raises(ValueError, match=f"nested more than {limit} levels deep"):
        yamlio.parse_yaml(deep, "t")
