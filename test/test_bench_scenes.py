# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan bench scenes`: seeded runs per scene, verified successes, clear errors."""
import json

from hand_arm_planning.cli.bench import parse_set_options, scene_files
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
