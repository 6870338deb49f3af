# SPDX-License-Identifier: BSD-3-Clause
"""The one parameter schema: PlannerConfig, config/planner.yaml and the help come from it."""
import math

import pytest
import yaml

from hand_arm_planning.method.parameters import (NODE_PARAMETERS, PARAMETERS, PLANNER_PARAMETERS, SEED_MAX,
                                                 PlannerConfig, describe_parameters, read_parameters_file)
from hand_arm_planning.resources import data_path


def test_planner_config_fields_and_defaults_are_the_schema():
    cfg = PlannerConfig()
    assert list(cfg.__dataclass_fields__) == [p.name for p in PLANNER_PARAMETERS]
    for p in PLANNER_PARAMETERS:
        assert getattr(cfg, p.name) == p.default, p.name
    assert not {p.name for p in PLANNER_PARAMETERS} & {p.name for p in NODE_PARAMETERS}
    assert all(p.node_only for p in NODE_PARAMETERS) and not any(p.node_only for p in PLANNER_PARAMETERS)


def test_the_shipped_yaml_holds_exactly_the_schema_defaults():
    data = yaml.safe_load(data_path("config/planner.yaml").read_text())
    (section,) = data.values()
    values = section["ros__parameters"]
    expected = {p.name: p.default for p in PLANNER_PARAMETERS + NODE_PARAMETERS if p.default is not None}
    assert set(values) == set(expected)
    for name, default in expected.items():
        got = values[name]
        if isinstance(default, tuple):
            assert tuple(got) == pytest.approx(default), name
        else:
            assert got == default and type(got) is type(default), name


def test_seed_range_is_one_range():
    assert PARAMETERS["seed"].low == 0 and PARAMETERS["seed"].high == SEED_MAX == 2 ** 63 - 1
    assert PlannerConfig().updated(seed=SEED_MAX).seed == SEED_MAX
    for bad in (-1, 2 ** 63, 1.5, True):
        with pytest.raises(ValueError, match="planner parameter seed"):
            PlannerConfig().updated(seed=bad)


@pytest.mark.parametrize("key, value, text", [
    ("cloudsize", 0, r"cloudsize must be in \[1, 1000\]"), ("max_time", 0, r"max_time must be in \(0, 3600\]"),
    ("max_time", math.nan, "max_time must be finite"), ("resolution", "fine", "resolution must be a number"),
    ("rho_x", [0.1], "rho_x must be 2 numbers"), ("rho_x", [0.0, 0.1], "rho_x must be .base > 0"),
    ("rho_alpha", [0.1, -1], "rho_alpha must be in"), ("smoothing", 1, "smoothing must be true or false"),
    ("target_point", [0, 1], "target_point must be 3 numbers"), ("pmd_file", 3, "pmd_file must be a string"),
    ("k_neighbors", 2.5, "k_neighbors must be an integer"),
])
def test_every_value_is_checked_by_the_schema(key, value, text):
    with pytest.raises(ValueError, match=text):
        PlannerConfig().updated(**{key: value})
    with pytest.raises(ValueError, match=text):
        PlannerConfig(**{key: value})


def test_values_are_normalised():
    c = PlannerConfig().updated(rho_x=[0.1, 0.2], cloudsize=4.0, target_point=[1, 2, 3])
    assert c.rho_x == (0.1, 0.2) and c.cloudsize == 4 and isinstance(c.cloudsize, int)
    assert c.target_point == (1.0, 2.0, 3.0)
    assert c.as_dict()["rho_x"] == [0.1, 0.2]


def _write(tmp_path, text):
    f = tmp_path / "params.yaml"
    f.write_text(text)
    return f


def test_unknown_or_out_of_range_key_in_a_file_names_file_and_key(tmp_path):
    f = _write(tmp_path, "/**/hand_arm_planner:\n  ros__parameters:\n    cloud_size: 3\n")
    with pytest.raises(ValueError, match=r"params.yaml: unknown parameter 'cloud_size'"):
        PlannerConfig.from_yaml(f)
    f = _write(tmp_path, "/**/hand_arm_planner:\n  ros__parameters:\n    k_neighbors: 5000\n")
    with pytest.raises(ValueError, match=r"params.yaml: planner parameter k_neighbors must be in \[1, 1000\]"):
        PlannerConfig.from_yaml(f)
    f = _write(tmp_path, "/**/hand_arm_planner:\n  ros__parameters:\n    velocity_scaling: 0.0\n")
    with pytest.raises(ValueError, match=r"params.yaml: node parameter velocity_scaling must be in \(0, 1\]"):
        PlannerConfig.from_yaml(f)
    # /** applies to every node: keys of other nodes are not ours to refuse, ours are checked.
    f = _write(tmp_path, "/**:\n  ros__parameters:\n    use_sim_time: false\n    other_nodes_key: 1\n"
                         "    cloudsize: 5\n")
    assert PlannerConfig.from_yaml(f).cloudsize == 5
    f = _write(tmp_path, "/other_node:\n  ros__parameters:\n    cloudsize: 5\n")
    with pytest.raises(ValueError, match="no section for node /hand_arm_planner"):
        PlannerConfig.from_yaml(f)


def test_the_nodes_own_section_is_taken_not_a_merge_of_namespaces(tmp_path):
    f = _write(tmp_path, """
/**:
  ros__parameters: {cloudsize: 7, max_time: 2.0}
/**/hand_arm_planner:
  ros__parameters: {cloudsize: 5, k_neighbors: 4}
/r1/hand_arm_planner:
  ros__parameters: {seed: 11, k_neighbors: 6}
/r2/hand_arm_planner:
  ros__parameters: {seed: 22}
""")
    r1 = PlannerConfig.from_yaml(f, namespace="/r1")
    r2 = PlannerConfig.from_yaml(f, namespace="r2/")
    root = PlannerConfig.from_yaml(f)
    assert (r1.seed, r1.k_neighbors, r1.cloudsize, r1.max_time) == (11, 6, 5, 2.0)
    assert (r2.seed, r2.k_neighbors, r2.cloudsize) == (22, 4, 5)
    assert (root.seed, root.k_neighbors) == (0, 4)
    other = PlannerConfig.from_yaml(f, node_name="planner2", namespace="/r1")
    assert (other.cloudsize, other.seed, other.k_neighbors) == (7, 0, 10)
    node = read_parameters_file(f, namespace="/r1")
    assert node["seed"] == 11


def test_describe_parameters_lists_every_key_with_default_and_range():
    text = describe_parameters()
    for p in PLANNER_PARAMETERS + NODE_PARAMETERS:
        assert f"  {p.name} (" in text
    assert "seed (int, default 0, range [0, 9223372036854775807])" in text
    assert "velocity_scaling" not in describe_parameters(node=False)


def test_cli_plan_help_lists_the_schema(capsys):
    from hand_arm_planning.cli.main import main

    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    out = capsys.readouterr().out
    assert "k_neighbors (int, default 10, range [1, 1000])" in out and "target_point (float_list[3]" in out


def test_sections_hold_every_key_once_and_serve_the_python_api():
    from hand_arm_planning.method.parameters import PARAMETERS, PLANNER_SECTIONS, SECTION_OF, SECTIONS

    assert sorted(SECTION_OF) == sorted(PARAMETERS)
    assert sum(len(keys) for _, keys in SECTIONS.values()) == len(PARAMETERS)
    cfg = PlannerConfig()
    assert set(PLANNER_SECTIONS) == {"roadmap", "margins", "pocket", "approach", "grasp", "place"}
    assert cfg.grasp.lift_distance == cfg.lift_distance and cfg.section("roadmap").k_neighbors == cfg.k_neighbors
    assert cfg.grasp.as_dict() == {k: getattr(cfg, k) for k in SECTIONS["grasp"][1]}
    new = cfg.updated(grasp={"close": True, "lift_distance": 0.05}, seed=3)
    assert new.close is True and new.lift_distance == 0.05 and new.seed == 3 and cfg.close is False
    assert new.as_sections()["grasp"]["lift_distance"] == 0.05
    with pytest.raises(AttributeError, match="read-only"):
        cfg.grasp.lift_distance = 1.0
    with pytest.raises(ValueError, match="'k_neighbors' is not a parameter of section 'grasp'"):
        cfg.updated(grasp={"k_neighbors": 3})
    with pytest.raises(ValueError, match="'seed' is given twice"):
        cfg.updated(seed=1, roadmap={"seed": 2})
    with pytest.raises(ValueError, match="unknown planner parameter.*'gasp'"):
        cfg.updated(gasp={"close": True})
    with pytest.raises(ValueError, match="unknown planner section 'node'"):
        cfg.section("node")


def test_a_sectioned_file_is_read_and_a_bad_one_named(tmp_path):
    good = tmp_path / "mine.yaml"
    good.write_text("planner:\n  roadmap:\n    k_neighbors: 15\n  grasp:\n    close: true\n")
    cfg = PlannerConfig.from_yaml(good)
    assert cfg.k_neighbors == 15 and cfg.close is True and cfg.cloudsize == PlannerConfig().cloudsize
    shipped = PlannerConfig.from_yaml(data_path("config/planner_sections.yaml"))
    assert shipped == PlannerConfig.from_yaml()  # every default, in sections
    for text, needle in [("planner:\n  roadmp:\n    seed: 1\n", "unknown section planner.'roadmp'"),
                         ("planner:\n  grasp:\n    seed: 1\n", "'seed' is not a parameter of section 'grasp'"),
                         ("planner:\n  grasp: 3\n", "section planner.grasp must be a mapping"),
                         ("planner:\n  margins:\n    padding: -1\n", "padding"),
                         ("planner:\n  grasp: {}\nextra: 1\n", "also found ['extra']")]:
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(ValueError) as info:
            PlannerConfig.from_yaml(bad)
        assert str(bad) in str(info.value) and needle in str(info.value), str(info.value)


def test_a_plan_takes_section_overrides(system):
    from hand_arm_planning.method.planner import HandArmPlanner

    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    r = HandArmPlanner(system).plan(start, goal, margins={"padding": -1.0})
    assert r.failure_reason == "invalid_request" and "padding" in r.message
    r = HandArmPlanner(system).plan(start, goal, roadmap={"seed": 1})
    assert r.success and r.config["seed"] == 1
