# SPDX-License-Identifier: BSD-3-Clause
"""The allowed collision pairs generated as MoveIt's Setup Assistant does (robot/collision_pairs.py)."""
import math
from pathlib import Path

import numpy as np
import pytest

from hand_arm_planning.robot.collision import CollisionChecker, load_allowed_pairs
from hand_arm_planning.robot.collision_pairs import (DEFAULT_SAMPLES, PairReport, PairResult, generate_allowed_pairs,
                                                     write_allowed_pairs)
from hand_arm_planning.robot.model import RobotModel

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = 10000  # the TX90+SAH report of these tests: ~0.6 s
SELF = ("arm", "hand", "hand_arm")


@pytest.fixture(scope="module")
def tx90():
    return RobotModel.from_urdf(ROOT / "urdf" / "tx90_sah.urdf")


@pytest.fixture(scope="module")
def report(tx90):
    return generate_allowed_pairs(tx90, samples=SAMPLES, seed=0)


def test_every_pair_of_links_with_geometry_once(tx90, report):
    links = {g.link for g in tx90.geometries}
    assert len(report.pairs) == len(links) * (len(links) - 1) // 2
    assert len(report.by_pair) == len(report.pairs)
    assert all(p.first != p.second and {p.first, p.second} <= links for p in report.pairs)
    assert report.samples == report.requested_samples == SAMPLES and not report.stopped
    # The non-adjacent pairs are exactly the link pairs the checker checks.
    checker = CollisionChecker(tx90)
    assert {frozenset(p[:2]) for p in checker.self_pairs} == \
        {k for k, p in report.by_pair.items() if p.reason != "adjacent"}
    counts = report.counts()
    assert sum(counts.values()) == len(report.pairs) and counts["adjacent"] == 20


def test_hand_written_wrist_pair_is_not_found_by_sampling(tx90, report):
    """config/collision.yaml allows (link_4, link_6) for the real parts; the boxes collide (link_4's
    box holds the flange over part of joint_5's range) in ~60% of the samples: neither always
    nor never, so the generator leaves it checked and the pair stays a hand-written one."""
    assert ("link_4", "link_6") in load_allowed_pairs(ROOT / "config" / "collision.yaml")
    pair = report.pair("link_6", "link_4")
    assert (pair.first, pair.second) == ("link_4", "link_6")
    assert pair.reason == "checked" and not pair.allowed
    assert 0.5 < pair.share < 0.7
    # The share is the checker's own answer: joint_5 alone moves the flange into link_4's box.
    home = np.clip(np.zeros(tx90.dof), tx90.lower, tx90.upper)
    q = home.copy()
    q[tx90.joint_index("joint_5")] = -1.4
    assert "link_4 <-> link_6" in [str(p) for p in CollisionChecker(tx90).colliding_pairs(q, SELF)]
    assert "link_4 <-> link_6" not in [str(p) for p in CollisionChecker(tx90).colliding_pairs(home, SELF)]


def test_adjacent_phalanges_and_palm(report):
    for finger in ("thumb", "index", "middle", "ring"):
        assert report.pair(f"sah_{finger}_proximal_link", f"sah_{finger}_medium_link").reason == "adjacent"
        assert report.pair(f"sah_{finger}_medium_link", f"sah_{finger}_distal_link").reason == "adjacent"
        # Proximal and distal are not joined by a joint: never in collision with these boxes.
        assert report.pair(f"sah_{finger}_proximal_link", f"sah_{finger}_distal_link").reason == "never"
    for finger in ("index", "middle", "ring"):  # through the geometry-less knuckle links
        assert report.pair("sah_palm", f"sah_{finger}_proximal_link").reason == "adjacent"
    assert report.pair("link_6", "sah_palm").reason == "adjacent"
    assert report.pair("link_5", "link_6").reason == "adjacent"
    for p in report.with_reason("adjacent"):
        assert math.isnan(p.share) and p.collisions == 0


def test_pairs_seen_colliding_are_checked(tx90, report):
    """A pair that collides at one of the random configurations is never allowed; link_1 and
    link_5 (the wrist folded back onto the shoulder) do, found here by brute force."""
    checker = CollisionChecker(tx90)
    q = np.random.default_rng(123).uniform(tx90.lower, tx90.upper, (3000, tx90.dof))
    hit = next(k for k in range(len(q)) if "link_1 <-> link_5" in [str(p) for p in checker.colliding_pairs(q[k], SELF)])
    assert checker.in_collision(q[hit][None])[0]
    pair = report.pair("link_1", "link_5")
    assert pair.reason == "checked" and not pair.allowed and 0 < pair.collisions < 0.95 * SAMPLES
    for p in report.pairs:
        if p.reason == "never":
            assert p.collisions == 0 and p.share == 0.0
        elif p.reason == "checked":
            assert 0 < p.collisions < 0.95 * SAMPLES
    # Nothing of this robot collides at its default or in nearly every configuration.
    assert report.counts()["default"] == report.counts()["always"] == 0


def test_share_matches_the_checker_on_the_same_samples(tx90):
    """The counts are the checker's colliding_pairs answers on the configurations drawn with
    the seed (uniform within the limits, drawn at once)."""
    rep = generate_allowed_pairs(tx90, samples=300, seed=4)
    q = np.random.default_rng(4).uniform(tx90.lower, tx90.upper, (300, tx90.dof))
    checker = CollisionChecker(tx90)
    count = {}
    for k in range(len(q)):
        for p in checker.colliding_pairs(q[k], SELF):
            key = frozenset((p.first, p.second))
            count[key] = count.get(key, 0) + 1
    for key, p in rep.by_pair.items():
        if p.reason != "adjacent":
            assert p.collisions == count.get(key, 0), key
            assert p.share == p.collisions / 300


def test_written_file_round_trips_and_the_checker_agrees(tx90, report, tmp_path):
    out = write_allowed_pairs(report, tmp_path / "sub" / "pairs.yaml", "tx90_sah",
                              ["hand-arm-plan", "robot", "pairs", "--robot", "urdf/tx90_sah.urdf"])
    text = out.read_text()
    assert "# Command: hand-arm-plan robot pairs --robot urdf/tx90_sah.urdf" in text
    assert f"none of the {SAMPLES} samples" in text and "CAVEAT" in text
    assert "# adjacent (not listed" in text
    assert not list(out.parent.glob(".*tmp"))
    loaded = load_allowed_pairs(out)
    assert loaded == report.allowed_pairs()
    assert len(loaded) == report.counts()["never"] and all(report.pair(a, b).allowed for a, b in loaded)
    for a, b in loaded:  # each entry carries its reason and share
        p = report.pair(a, b)
        assert f"- [{a}, {b}]  # {p.reason}, in collision in {p.collisions}/{SAMPLES} samples" in text
    checker = CollisionChecker(tx90, allowed_pairs=loaded)
    checked = {frozenset((p.first, p.second)) for p in report.with_reason("checked")}
    assert {frozenset(p[:2]) for p in checker.self_pairs} == checked
    # The checker with the file and the full checker agree wherever the full one sees only
    # checked pairs: in_collision, colliding_pairs and the pairs' own answers.
    full = CollisionChecker(tx90)
    q = np.random.default_rng(7).uniform(tx90.lower, tx90.upper, (400, tx90.dof))
    pruned = checker.in_collision(q, SELF)
    for k in range(len(q)):
        seen = [str(p) for p in full.colliding_pairs(q[k], SELF) if frozenset((p.first, p.second)) in checked]
        assert [str(p) for p in checker.colliding_pairs(q[k], SELF)] == seen
        assert bool(pruned[k]) == bool(seen)
    assert 0 < pruned.mean() < full.in_collision(q, SELF).mean() + 1e-12


def test_deterministic_for_a_seed(tx90):
    a = generate_allowed_pairs(tx90, samples=500, seed=3)
    b = generate_allowed_pairs(tx90, samples=500, seed=3)
    c = generate_allowed_pairs(tx90, samples=500, seed=4)
    assert a.pairs == b.pairs
    assert [p.collisions for p in a.pairs] != [p.collisions for p in c.pairs]


def test_stop_and_progress(tx90):
    seen = []
    rep = generate_allowed_pairs(tx90, samples=1200, seed=0, progress=lambda d, t: seen.append((d, t)))
    assert seen == [(500, 1200), (1000, 1200), (1200, 1200)]
    calls = []
    part = generate_allowed_pairs(tx90, samples=1200, seed=0, stop=lambda: calls.append(1) or len(calls) > 2)
    assert part.stopped and part.samples == 1000 and part.requested_samples == 1200
    # The first 1000 samples are the full run's first 1000: never counts can only grow.
    assert all(p.collisions <= rep.pair(p.first, p.second).collisions for p in part.pairs)
    none = generate_allowed_pairs(tx90, samples=10, stop=lambda: True)
    assert none.samples == 0 and none.counts()["never"] == none.counts()["always"] == 0


def test_default_samples_and_time(tx90):
    """The default count runs in a few seconds (generous bound: a shared machine)."""
    assert DEFAULT_SAMPLES == 50000
    rep = generate_allowed_pairs(tx90)
    assert rep.samples == DEFAULT_SAMPLES and rep.seconds < 30


@pytest.mark.parametrize("kwargs, match", [
    ({"samples": 0}, "samples must be an integer >= 1, got 0"),
    ({"samples": -5}, "samples must be an integer >= 1, got -5"),
    ({"samples": 10.5}, "samples must be an integer >= 1, got 10.5"),
    ({"samples": True}, "samples must be an integer >= 1, got True"),
    ({"always_fraction": 0.0}, r"always_fraction must be a number in \(0, 1\], got 0.0"),
    ({"always_fraction": 1.5}, r"always_fraction must be a number in \(0, 1\], got 1.5"),
    ({"always_fraction": -0.1}, r"always_fraction must be a number in \(0, 1\], got -0.1"),
    ({"always_fraction": float("nan")}, r"always_fraction must be a number in \(0, 1\], got nan"),
    ({"always_fraction": "0.9"}, r"always_fraction must be a number in \(0, 1\], got '0.9'"),
    ({"seed": -1}, "seed must be an integer >= 0, got -1"),
    ({"default_q": [0.0, 1.0]}, "default_q has 2 values, expected 19"),
    ({"default_q": {"joint_1": 9.0}}, "default_q: joint.*outside their limits"),
    ({"default_q": {"nope": 0.0}}, "default_q: unknown joint"),
    ({"stop": 3}, "stop must be callable or None, got 3"),
])
def test_bad_arguments(tx90, kwargs, match):
    with pytest.raises(ValueError, match=match):
        generate_allowed_pairs(tx90, **{"samples": 10, **kwargs})


@pytest.mark.parametrize("model", [None, "urdf/tx90_sah.urdf", object()])
def test_unknown_model_types(model):
    with pytest.raises(ValueError, match="model must be a RobotModel, got"):
        generate_allowed_pairs(model)


def test_written_names_round_trip_whatever_they_hold(tmp_path):
    """Link names YAML would misread or break over lines (a URDF may hold any) come back as written."""
    names = ["a\nb", "#x", "x: y", "'q", "- z", "[", "null", "1", "caf\u00e9", " sp ", "t\tb"]
    pairs = [PairResult(n, "other", "never", 0, 0.0) for n in names]
    rep = PairReport("weird\nrobot", pairs, 5, 5, 0, 0.95, np.zeros(0), [])
    out = write_allowed_pairs(rep, tmp_path / "weird.yaml", command="run\nit")
    assert load_allowed_pairs(out) == [(n, "other") for n in names]
    assert "# Command: run it" in out.read_text() and "robot weird robot," in out.read_text()


def test_write_refuses_what_is_not_a_report(tmp_path):
    with pytest.raises(ValueError, match="report must be a PairReport, got dict"):
        write_allowed_pairs({}, tmp_path / "x.yaml")


# Three boxes on links hung from a root without geometry (so no pair is adjacent): a fixed rod
# along x from 0.05 to 2 m; b, a 2 cm cube, slides along x in [0, 1] (apart from a below
# 0.04, touching from there on: 96% of the range); c stands 5 m away from both.
THREE_BOXES = """<robot name="three_boxes">
  <link name="world"/>
  <link name="a"><collision><origin xyz="1.025 0 0"/><geometry><box size="1.95 0.1 0.1"/></geometry></collision>
  </link>
  <link name="b"><collision><geometry><box size="0.02 0.02 0.02"/></geometry></collision></link>
  <link name="c"><collision><geometry><box size="0.2 0.2 0.2"/></geometry></collision></link>
  <joint name="fix_a" type="fixed"><parent link="world"/><child link="a"/></joint>
  <joint name="slide" type="prismatic"><parent link="world"/><child link="b"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1" effort="1" velocity="1"/></joint>
  <joint name="fix_c" type="fixed"><parent link="world"/><child link="c"/><origin xyz="0 5 0"/></joint>
</robot>"""

# A box d sliding along x through a fixed link a of two overlapping boxes (one link: no pair),
# and a sphere e high above on a child of d (adjacent to d).
SLIDER = """<robot name="slider">
  <link name="world"/>
  <link name="a">
    <collision><geometry><box size="0.2 0.2 0.2"/></geometry></collision>
    <collision><origin xyz="0.05 0 0"/><geometry><box size="0.2 0.2 0.2"/></geometry></collision>
  </link>
  <link name="d"><collision><geometry><box size="0.2 0.2 0.2"/></geometry></collision></link>
  <link name="e"><collision><origin xyz="0 0 3"/><geometry><sphere radius="0.1"/></geometry></collision></link>
  <joint name="fix" type="fixed"><parent link="world"/><child link="a"/></joint>
  <joint name="slide" type="prismatic"><parent link="world"/><child link="d"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="spin" type="continuous"><parent link="d"/><child link="e"/><axis xyz="0 1 0"/></joint>
</robot>"""


def _model(tmp_path, text, name):
    f = tmp_path / f"{name}.urdf"
    f.write_text(text)
    return RobotModel.from_urdf(f)


def test_three_boxes_always_and_never_exactly(tmp_path):
    model = _model(tmp_path, THREE_BOXES, "three")
    n = 400
    x = np.random.default_rng(1).uniform(0.0, 1.0, (n, 1))[:, 0]  # the samples' slide values
    touching = int(np.sum(x >= 0.04))
    assert 0.95 * n <= touching < n
    rep = generate_allowed_pairs(model, samples=n, seed=1)
    assert [(p.first, p.second, p.reason, p.collisions) for p in rep.pairs] == [
        ("a", "b", "always", touching), ("a", "c", "never", 0), ("b", "c", "never", 0)]
    assert rep.pair("a", "b").share == touching / n
    # The threshold is "at least always_fraction of the samples", exactly.
    assert generate_allowed_pairs(model, samples=n, seed=1, always_fraction=touching / n).pair("a", "b").reason \
        == "always"
    assert generate_allowed_pairs(model, samples=n, seed=1, always_fraction=(touching + 1) / n).pair("a", "b").reason \
        == "checked"
    # In collision at the default configuration given: 'default' comes before 'always'.
    assert generate_allowed_pairs(model, samples=n, seed=1, default_q=[0.5]).pair("a", "b").reason == "default"
    out = write_allowed_pairs(rep, tmp_path / "three.yaml", "three_boxes", "by hand")
    text = out.read_text()
    assert f"  - [a, b]  # always, in collision in {touching}/{n} samples" in text
    assert "  - [a, c]  # never, in collision in 0/400 samples (0%)" in text
    assert load_allowed_pairs(out) == [("a", "b"), ("a", "c"), ("b", "c")]
    assert CollisionChecker(model, allowed_pairs=load_allowed_pairs(out)).self_pairs == []


def test_slider_default_checked_adjacent_and_one_link(tmp_path):
    model = _model(tmp_path, SLIDER, "slider")
    n = 2000
    q = np.random.default_rng(0).uniform([-1.0, -math.pi], [1.0, math.pi], (n, 2))
    overlap = int(np.sum((q[:, 0] >= -0.2) & (q[:, 0] <= 0.25)))  # a spans [-0.1, 0.15] in x
    rep = generate_allowed_pairs(model, samples=n, seed=0)
    assert [(p.first, p.second, p.reason, p.collisions) for p in rep.pairs] == [
        ("a", "d", "default", overlap), ("a", "e", "never", 0), ("d", "e", "adjacent", 0)]
    np.testing.assert_array_equal(rep.default_q, [0.0, 0.0])
    # Away from a at the default: checked, with its share.
    rep = generate_allowed_pairs(model, samples=n, seed=0, default_q={"slide": 0.9})
    assert rep.pair("a", "d").reason == "checked" and rep.pair("a", "d").share == overlap / n
    out = write_allowed_pairs(rep, tmp_path / "slider.yaml", "slider")
    assert load_allowed_pairs(out) == [("a", "e")]
    text = out.read_text()
    assert "#   [d, e]" in text and "#   [a, d]  " in text and "robot slider" in text
    assert CollisionChecker(model, allowed_pairs=load_allowed_pairs(out)).self_pairs == [("a", "d", "arm")] * 2


def test_unbounded_prismatic_joint_is_refused(tmp_path):
    model = _model(tmp_path, SLIDER.replace('<limit lower="-1" upper="1" effort="1" velocity="1"/>', ""), "free")
    with pytest.raises(ValueError, match="joint slide has no finite limits"):
        generate_allowed_pairs(model, samples=10)
