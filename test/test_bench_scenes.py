# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan bench scenes`: seeded runs per scene, verified successes, clear errors."""
import json

from hand_arm_planning.cli.bench.common import scene_files
from hand_arm_planning.cli.bench.scenes import parse_set_options
from hand_arm_planning.cli.main import main


def test_bench_scenes_json_on_one_scene(capsys):
    assert main(["bench", "scenes", "--runs", "2", "--max-time", "20", "--scenes", "two_cans", "--json",
                 "--per-run"]) == 0
    report = json.loads(capsys.readouterr().out)
    s = report["scenes"]["two_cans"]
    assert s["runs"] == 2 and len(s["per_run"]) == 2
    ok = [r for r in s["per_run"] if r["success"]]
    assert s["success"] == len(ok) / 2
    assert s["verified"] == (f"{len(ok)}/{len(ok)}" if ok else "-")  # verify_plan passed on every success
    assert s["max_time"] >= s["p95_time"] >= s["median_time"] > 0
    for r in ok:
        assert 1 <= r["edges_checked"] <= r["edges_created"]
    assert report["machine"] and len(report["load_average_start"]) == 3
    assert s["median_close_time"] is None and s["median_contacts"] is None  # no pick: no pick figures (not nan)


def test_bench_scenes_markdown_with_overrides(capsys):
    assert main(["bench", "scenes", "--runs", "1", "--max-time", "20", "--scenes", "two_cans",
                 "--set", "lazy=false", "--set", "same_branch_neighbors=false"]) == 0
    out = capsys.readouterr().out
    assert "| two_cans |" in out and "'lazy': False" in out


def test_every_scene_file_is_benchmarked_and_bad_input_is_named(capsys):
    names = {p.stem for p in scene_files()}
    assert {"two_cans", "open_box", "shelf", "window", "clutter"} <= names
    assert main(["bench", "scenes", "--runs", "1", "--scenes", "no_such_scene"]) == 2
    assert "no_such_scene" in capsys.readouterr().err
    assert main(["bench", "scenes", "--runs", "1", "--scenes", "two_cans", "--set", "lazy"]) == 2
    assert "KEY=VALUE" in capsys.readouterr().err
    assert main(["bench", "scenes", "--runs", "1", "--scenes", "two_cans", "--planner", "dijkstra"]) == 2
    assert "planner" in capsys.readouterr().err
    assert main(["bench", "scenes", "--runs", "0"]) == 2
    assert parse_set_options(["k_neighbors=15", "lazy=true"], "rrt_connect") == {
        "k_neighbors": 15, "lazy": True, "planner": "rrt_connect"}


def test_bench_scenes_pick_columns(capsys):
    """close: true adds the pick's columns (reach + approach, close and lift in ms, contacts,
    failures), each the median over the successes of what the runs' stats say; a reach has none."""
    assert main(["bench", "scenes", "--runs", "2", "--max-time", "20", "--scenes", "two_cans", "--json", "--per-run",
                 "--set", "close=true", "--set", "approach_distance=0.06", "--set", "lift_distance=0.03"]) == 0
    s = json.loads(capsys.readouterr().out)["scenes"]["two_cans"]
    assert s["success"] == 1.0 and s["verified"] == "2/2", s
    assert 0 < s["median_close_time"] < s["median_time"] and 0 < s["median_lift_time"] < s["median_time"]
    assert s["median_contacts"] >= 2  # the thumb and another finger
    assert 0 < s["median_reach_approach_time"] < s["median_time"]
    from hand_arm_planning.cli.bench.scenes import scenes_markdown

    report = {"runs": 2, "max_time": 20, "overrides": {}, "machine": "m", "commit": "c", "load_average_start": [0],
              "load_average_end": [0], "scenes": {"two_cans": s}}
    header, _, row = scenes_markdown(report).splitlines()[2:5]
    assert header.endswith("| reach + approach [s] | close [ms] | lift [ms] | contacts | failures |")
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[-5:] == [f"{s['median_reach_approach_time']:.2f}", f"{1000 * s['median_close_time']:.0f}",
                          f"{1000 * s['median_lift_time']:.0f}", f"{s['median_contacts']:.0f}", "-"]
    s_reach = dict(s, median_close_time=None, median_lift_time=None, median_contacts=None,
                   median_reach_approach_time=None)
    text = scenes_markdown(dict(report, scenes={"two_cans": s_reach}))
    assert "close [ms]" not in text and "nan" not in text
