# SPDX-License-Identifier: BSD-3-Clause
"""Tests for hand_arm_planning.hand.glove (glove CSV -> SAH postures via a mapping YAML)."""

import gzip

import numpy as np
import pytest
import yaml

from hand_arm_planning.hand.glove import load_glove_postures, load_mapping, read_columns
from hand_arm_planning.resources import data_path
from hand_arm_planning.robot.robot_file import load_robot_file

from glove_data import GLOVE_CSV, needs_glove

# The SAH's 13 independent joints in the paper's Table I order (the robot file's hand.joints).
SAH_JOINTS = list(load_robot_file(data_path("config/robots/tx90_sah.yaml")).hand_joints)

MAPPING = data_path("config/glove_mapping_cyberglove.yaml")
COLUMNS = ["thumb_rot", "thumb_mcp", "thumb_ip", "thumb_abd", "index_mcp", "index_pip", "index_dip",
           "index_abd", "middle_mcp", "middle_pip", "middle_dip", "middle_abd", "ring_mcp",
           "ring_pip", "ring_dip", "ring_abd", "little_mcp", "little_pip", "little_dip",
           "little_abd", "palm_arch", "wrist_pitch", "wrist_yaw"]


def _csv(path, rows, header=None, gz=False):
    header = header or ["subject", "sample"] + COLUMNS
    text = ",".join(header) + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n"
    if gz:
        path.write_bytes(gzip.compress(text.encode()))
    else:
        path.write_text(text)
    return path


def _rows(n=50, seed=0):
    rng = np.random.default_rng(seed)
    vals = rng.uniform(-1.5, 0.3, size=(n, len(COLUMNS)))
    return [[1, i] + [f"{v:.6f}" for v in r] for i, r in enumerate(vals)], vals


@pytest.fixture(scope="module")
def mapping():
    return load_mapping(MAPPING, SAH_JOINTS)


@pytest.fixture(scope="module")
def limits():
    from hand_arm_planning.robot.model import RobotModel
    m = RobotModel.from_urdf(data_path("urdf/tx90_sah.urdf"))
    idx = [m.joint_index(j) for j in SAH_JOINTS]
    return m.lower[idx], m.upper[idx]


def test_shipped_mapping_follows_table_1(mapping, limits):
    by = {j.joint: j for j in mapping.joints}
    assert mapping.joint_names == SAH_JOINTS
    # one thumb-roll sensor drives both thumb joints; the middle abduction is fixed
    assert by["sah_thumb_roll"].column == by["sah_thumb_base"].column == "thumb_rot"
    assert by["sah_middle_base"].constant == 0.0
    expected = {"sah_thumb_proximal": "thumb_mcp", "sah_thumb_medium": "thumb_ip",
                "sah_index_base": "index_abd", "sah_index_proximal": "index_mcp",
                "sah_index_medium": "index_pip", "sah_middle_proximal": "middle_mcp",
                "sah_middle_medium": "middle_pip", "sah_ring_base": "ring_abd",
                "sah_ring_proximal": "ring_mcp", "sah_ring_medium": "ring_pip"}
    for joint, col in expected.items():
        assert by[joint].column == col
    # flexion negative in the glove -> positive on the SAH
    for joint in expected:
        if not joint.endswith("_base"):
            assert by[joint].sign == -1
    # every mapped range lies on the URDF limits
    lo, hi = limits
    for k, jm in enumerate(mapping.joints):
        if jm.constant is None:
            assert min(jm.dst) == pytest.approx(lo[k]) and max(jm.dst) == pytest.approx(hi[k])


@pytest.mark.parametrize("gz", [False, True])
def test_read_and_map_23_column_layout(tmp_path, mapping, limits, gz):
    rows, vals = _rows()
    f = _csv(tmp_path / ("g.csv.gz" if gz else "g.csv"), rows, gz=gz)
    post, stats = load_glove_postures(f, mapping)
    assert post.shape == (50, 13)
    assert stats.rows_read == 50 and stats.nan_rows_dropped == 0 and stats.rows_used == 50
    lo, hi = limits
    assert np.all(post >= lo - 1e-12) and np.all(post <= hi + 1e-12)  # clipped, counted
    by = {j.joint: (k, j) for k, j in enumerate(mapping.joints)}
    x = vals[:, COLUMNS.index("index_mcp")]
    k, jm = by["sah_index_proximal"]
    raw = jm.dst[0] + (-x - jm.src[0]) * (jm.dst[1] - jm.dst[0]) / (jm.src[1] - jm.src[0])
    np.testing.assert_allclose(post[:, k], np.clip(raw, lo[k], hi[k]), atol=1e-6)
    assert stats.clipped["sah_index_proximal"] == int(np.sum((raw < lo[k]) | (raw > hi[k])))
    assert np.all(post[:, by["sah_middle_base"][0]] == 0.0)
    # thumb roll and thumb base move together (opposite directions, one sensor)
    r, b = post[:, by["sah_thumb_roll"][0]], post[:, by["sah_thumb_base"][0]]
    inside = (r > lo[0] + 1e-9) & (r < hi[0] - 1e-9)
    assert inside.sum() > 10
    assert np.corrcoef(r[inside], b[inside])[0, 1] < -0.999


def test_linear_map_endpoints_and_sign(tmp_path, mapping):
    by = {j.joint: j for j in mapping.joints}
    jm = by["sah_ring_proximal"]
    # glove value -from[0] (flexion negative) -> to[0]; -from[1] -> to[1]
    np.testing.assert_allclose(jm.apply(np.array([-jm.src[0], -jm.src[1]])), jm.dst, atol=1e-12)
    # more glove flexion (more negative) -> more SAH flexion
    assert jm.apply(np.array([-1.0]))[0] > jm.apply(np.array([-0.5]))[0]


def test_other_column_names(tmp_path):
    f = _csv(tmp_path / "mine.csv", [[0.1, 10, "x"], [0.3, 20, "y"]], header=["IndexMCP", "Deg2", "label"])
    m = tmp_path / "m.yaml"
    m.write_text("format: hand_arm_planning/glove-mapping-v1\nunits: deg\njoints:\n"
                 "  a: {column: IndexMCP, sign: -1, from: [-1, 1], to: [0, 2]}\n"
                 "  b: {column: Deg2, from: [0, 0.5], to: [0, 1], clip: [-5, 5]}\n"
                 "  c: {constant: 0.25}\n")
    post, stats = load_glove_postures(f, m)
    # units: deg -> both columns in degrees
    np.testing.assert_allclose(post[:, 0], 1 - np.radians([0.1, 0.3]), atol=1e-12)
    np.testing.assert_allclose(post[:, 1], np.radians([10, 20]) / 0.5, atol=1e-12)
    np.testing.assert_allclose(post[:, 2], 0.25)
    assert sum(stats.clipped.values()) == 0


def test_missing_columns_named(tmp_path, mapping):
    rows, _ = _rows(5)
    header = ["subject", "sample"] + [c if c not in ("ring_mcp", "thumb_ip") else c.upper()
                                      for c in COLUMNS]
    f = _csv(tmp_path / "g.csv", rows, header=header)
    with pytest.raises(ValueError, match=r"missing column\(s\) \['thumb_ip', 'ring_mcp'\]") as exc:
        load_glove_postures(f, mapping)
    assert str(f) in str(exc.value)


def test_non_numeric_cell_refused(tmp_path, mapping):
    rows, _ = _rows(5)
    rows[3][2 + COLUMNS.index("index_pip")] = "abc"
    f = _csv(tmp_path / "g.csv", rows)
    with pytest.raises(ValueError, match=r"line 5, column 'index_pip': value 'abc' is not a number") as exc:
        load_glove_postures(f, mapping)
    assert str(f) in str(exc.value)
    rows[3][2 + COLUMNS.index("index_pip")] = "inf"
    with pytest.raises(ValueError, match="line 5, column 'index_pip': value 'inf' is not finite"):
        load_glove_postures(_csv(tmp_path / "g2.csv", rows), mapping)


def test_unused_column_is_not_checked(tmp_path, mapping):
    rows, _ = _rows(5)
    rows[1][2 + COLUMNS.index("wrist_yaw")] = "n/a?"
    post, stats = load_glove_postures(_csv(tmp_path / "g.csv", rows), mapping)
    assert post.shape == (5, 13)


def test_nan_rows_dropped_and_counted_or_refused(tmp_path, mapping):
    rows, _ = _rows(10)
    rows[2][2 + COLUMNS.index("middle_mcp")] = "nan"
    rows[6][2 + COLUMNS.index("thumb_rot")] = ""
    f = _csv(tmp_path / "g.csv", rows)
    post, stats = load_glove_postures(f, mapping)
    assert stats.rows_read == 10 and stats.nan_rows_dropped == 2 and post.shape == (8, 13)
    assert "2 dropped" in stats.summary()
    with pytest.raises(ValueError, match=r"line 4, column 'middle_mcp': missing/NaN"):
        load_glove_postures(f, mapping, nan_policy="refuse")


def test_ragged_row_refused(tmp_path, mapping):
    rows, _ = _rows(4)
    rows[1] = rows[1][:-3]
    with pytest.raises(ValueError, match="line 3 has 22 cells, the header has 25"):
        load_glove_postures(_csv(tmp_path / "g.csv", rows), mapping)


def test_empty_file(tmp_path, mapping):
    f = tmp_path / "e.csv"
    f.write_text("")
    with pytest.raises(ValueError, match="empty"):
        load_glove_postures(f, mapping)


@pytest.mark.parametrize("edit,msg", [
    (lambda d: d.update(format="other"), "unknown format"),
    (lambda d: d["joints"].pop("sah_ring_medium"), r"no entry for joint\(s\) \['sah_ring_medium'\]"),
    (lambda d: d["joints"]["sah_index_base"].update(sign=2), "joint sah_index_base: 'sign' must be 1 or -1"),
    (lambda d: d["joints"]["sah_index_base"].update({"from": [1, "a"]}),
     "joint sah_index_base: 'from' must be two numbers"),
    (lambda d: d["joints"]["sah_index_base"].update({"from": [1, 1]}), "'from' range is empty"),
    (lambda d: d["joints"]["sah_index_base"].pop("column"), "needs 'column'"),
    (lambda d: d["joints"].update(sah_little_base={"constant": 0}), "unknown joint"),
    (lambda d: d.update(units="furlong"), "units must be"),
])
def test_bad_mapping_files(tmp_path, edit, msg):
    data = yaml.safe_load(MAPPING.read_text())
    edit(data)
    f = tmp_path / "m.yaml"
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match=msg) as exc:
        load_mapping(f, SAH_JOINTS)
    assert str(f) in str(exc.value)


# ------------------------------------------------------------------------- the real recordings
@needs_glove
def test_real_recordings(mapping, limits):
    table, n, dropped = read_columns(GLOVE_CSV, COLUMNS)
    assert table.shape == (28000, 23) and n == 28000 and dropped == 0
    post, stats = load_glove_postures(GLOVE_CSV, mapping)
    assert post.shape == (28000, 13) and stats.rows_used == 28000
    lo, hi = limits
    assert np.all(post >= lo - 1e-12) and np.all(post <= hi + 1e-12)
    # clipping stays small: about 1 % at each end of each joint's range
    for joint, count in stats.clipped.items():
        assert count < 0.03 * 28000, (joint, count)
    # the recorded human ranges are the data's percentiles (1st/99th, or symmetric for abduction)
    for jm in mapping.joints:
        if jm.constant is not None:
            continue
        x = jm.sign * table[:, COLUMNS.index(jm.column)]
        p1, p99 = np.percentile(x, [1, 99])
        if jm.joint.endswith("_base") and jm.joint != "sah_thumb_base":
            m = max(abs(p1), abs(p99))
            assert jm.src == pytest.approx((-m, m), abs=1e-3)
        else:
            assert jm.src == pytest.approx((p1, p99), abs=1e-3)
    # flexion positive after the mapping: a grasping data set has its fingers bent on average
    by = {j.joint: k for k, j in enumerate(mapping.joints)}
    for f in ("index", "middle", "ring"):
        assert post[:, by[f"sah_{f}_proximal"]].mean() > 0.3
