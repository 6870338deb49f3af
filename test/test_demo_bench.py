# SPDX-License-Identifier: BSD-3-Clause
"""The main job and the Table II benchmark at a tiny size: the files exist and hold what they claim."""
import csv
import json
import re

import matplotlib.image as mpimg
import numpy as np

from hand_arm_planning.cli.main import main


def test_demo_writes_trajectory_snapshots_and_result(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--max-time", "60"]) == 0
    printed = capsys.readouterr().out
    for word in ("success", "nodes", "sampling", "total", "max pointing error", "trajectory"):
        assert word in printed
    traj = json.loads((out / "trajectory.json").read_text())
    assert traj["success"] and len(traj["joint_names"]) == 19
    times = [p["time_from_start"] for p in traj["points"]]
    assert len(times) == len(traj["path"]) and np.all(np.diff(times) > 0)
    assert traj["points"][0]["positions"] == traj["path"][0]
    result = json.loads((out / "result.json").read_text())
    assert result["success"] and result["nodes"] >= 2 and result["trajectory_duration"] == traj["duration"]
    img = mpimg.imread(out / "snapshots.png")
    assert img.ndim == 3 and img.shape[1] > 5 * 100
    profile = mpimg.imread(out / "profile.png")  # issue 19: positions, velocities, accelerations vs time
    assert profile.ndim == 3 and profile.shape[0] > 400 and "profile.png" in printed


def test_render_and_gif(tmp_path):
    out = tmp_path / "plan.json"
    assert main(["plan", "--out", str(out), "--max-time", "60"]) == 0
    png, gif = tmp_path / "r.png", tmp_path / "r.gif"
    assert main(["render", str(out), "--out", str(png), "--count", "5", "--gif", str(gif)]) == 0
    assert mpimg.imread(png).shape[0] > 100
    assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"success": False}))
    assert main(["render", str(bad), "--out", str(png)]) == 2


def test_table2_tiny(tmp_path, capsys):
    out = tmp_path / "t2"
    assert main(["bench", "table2", "--runs", "2", "--max-time", "2", "--no-ompl", "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "runs.csv")))
    assert len(rows) == 2 * 4
    assert {r["variant"] for r in rows} == {"with", "without", "no_pmd", "lazy"}
    table = (out / "table2.md").read_text()
    assert "paper: with constraints" in table
    # The table's success column matches the CSV.
    for variant, label in (("with", "the paper's method"), ("without", "no palm constraint"),
                           ("no_pmd", "no PMDs"), ("lazy", "lazy PRM")):
        ok = [int(r["success"]) for r in rows if r["variant"] == variant]
        line = next(row for row in table.splitlines() if label in row)
        assert re.search(rf"\| {sum(ok) / len(ok) * 100:.0f} % \|", line)
        good = [r for r in rows if r["variant"] == variant and int(r["success"])]
        if good:
            times = np.array([float(r["total_time"]) for r in good])
            nodes = np.array([float(r["nodes"]) for r in good])
            samp = np.array([float(r["sampling_time"]) for r in good])
            assert f"{np.median(times):.2f}" in line
            assert f"{times.mean():.2f} ± {times.std():.2f}" in line
            assert f"{nodes.mean():.0f} ± {nodes.std():.0f}" in line
            assert f"{samp.mean():.2f} ± {samp.std():.2f}" in line
    assert mpimg.imread(out / "table2.png").ndim == 3


def test_table2_with_ompl_rows(tmp_path):
    import pytest

    pytest.importorskip("ompl")
    out = tmp_path / "t2o"
    assert main(["bench", "table2", "--runs", "1", "--max-time", "2", "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "runs.csv")))
    variants = [r["variant"] for r in rows]
    assert variants.count("ompl_RRTConnect") == 1 and "ompl_ProjectedRRTConnect" in variants
    for r in rows:
        if r["variant"].startswith("ompl_") and not int(r["success"]):
            assert r["failure_reason"]  # a failed OMPL run says why
    assert "OMPL ProjectedRRTConnect" in (out / "table2.md").read_text()
