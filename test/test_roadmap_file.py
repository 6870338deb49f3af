# SPDX-License-Identifier: BSD-3-Clause
"""Roadmaps saved and loaded (method/roadmap_file.py): a static cell's roadmap serves a new
process where robot, world, P_W, margins and parameters match, every path certified as ever;
anything else, or a truncated or corrupt file, is refused naming what differs, and the planner
builds afresh."""
from __future__ import annotations

import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.roadmap_file import RoadmapFileError, load_roadmap
from hand_arm_planning.method.verify import verify_plan
from hand_arm_planning.resources import data_path
from hand_arm_planning.robot.system import load_system


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A roadmap file of the two-can task, and the planner that made it."""
    planner = HandArmPlanner(load_system())
    start, goal = planner.system.scene.configuration("start"), planner.system.scene.configuration("goal")
    assert planner.plan(start, goal, seed=1).success
    path = tmp_path_factory.mktemp("roadmap") / "two_cans.npz"
    assert planner.roadmaps.save(path) == path
    return path, planner


def test_a_saved_roadmap_serves_a_new_planner(saved):
    path, first = saved
    planner = HandArmPlanner(load_system())
    loaded = planner.roadmaps.load(path, planner.system)
    kept = first.roadmaps._kept[2]
    assert len(loaded.roadmap.nodes) == len(kept.nodes) > 0
    for a, b in zip(loaded.roadmap.nodes, kept.nodes):
        np.testing.assert_array_equal(a.q, b.q)
    assert loaded.roadmap.certified == kept.certified
    for e in kept.edges:
        np.testing.assert_array_equal(loaded.roadmap.edges[e].points, kept.edges[e].points)
    start, goal = planner.system.scene.configuration("start"), planner.system.scene.configuration("goal")
    r = planner.plan(start, goal, seed=5)
    assert r.success and r.stats["roadmap"] == "reused" and r.stats["roadmap_file"] == f"loaded {path}"
    assert verify_plan(planner.system, r, start, goal) == []


def test_a_query_with_other_margins_or_parameters_builds_afresh_saying_why(saved):
    path, _ = saved
    planner = HandArmPlanner(load_system())
    planner.roadmaps.load(path, planner.system)
    start, goal = planner.system.scene.configuration("start"), planner.system.scene.configuration("goal")
    r = planner.plan(start, goal, seed=5, padding=0.01)
    assert r.success and r.stats["roadmap"] == "built"
    assert "refused" in r.stats["roadmap_file"] and "padding: the file's 0.005, now 0.01" in r.stats["roadmap_file"]
    planner.roadmaps.load(path, planner.system)
    r = planner.plan(start, goal, seed=5, rho_x=[0.06, 0.2])
    assert r.stats["roadmap"] == "built" and "parameters.rho_x" in r.stats["roadmap_file"]


def test_another_robot_or_world_is_refused_at_load(saved):
    path, _ = saved
    iiwa = load_system(scene=data_path("config/scenes/iiwa_two_cans.yaml"))
    with pytest.raises(RoadmapFileError,
                       match=r"made for another robot: robot\.allowed_pairs_sha256.*robot\.ik: the file.s \"tx90\", "
                             r"now \"numeric\""):
        load_roadmap(path, iiwa)
    system = load_system()
    moved = [o if o.name != "can_low" else type(o)(o.name, o.type, o.pose @ _shift(0.02), o.size)
             for o in system.scene.obstacles]
    with pytest.raises(RoadmapFileError, match=r"made for another world: world\.can_low"):
        load_roadmap(path, system.with_obstacles(moved))
    with pytest.raises(RoadmapFileError, match=r"world\.goal_can: the file's .*now \"<none>\""):
        load_roadmap(path, system.with_obstacles([o for o in system.scene.obstacles if o.name != "goal_can"]))


def _shift(dx):
    T = np.eye(4)
    T[0, 3] = dx
    return T


def test_truncated_corrupt_or_foreign_files_are_refused(saved, tmp_path):
    path, _ = saved
    system = load_system()
    data = path.read_bytes()
    cases = {"truncated.npz": data[: len(data) // 2], "empty.npz": b"", "json.npz": b'{"success": true}'}
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(RoadmapFileError, match=rf"roadmap file .*{name}: not a roadmap file, or truncated"):
            load_roadmap(tmp_path / name, system)
    # A zip of arrays whose header is not ours.
    np.savez(tmp_path / "other.npz", header=np.frombuffer(json.dumps({"format": "x"}).encode(), np.uint8))
    with pytest.raises(RoadmapFileError, match=r"format 'x', expected hand_arm_planning/roadmap-v2") as refused:
        load_roadmap(tmp_path / "other.npz", system)
    assert not refused.value.mismatch  # not ours: a planner never overwrites it
    # Another version's roadmap file: refused, and a planner may replace it.
    v1 = json.dumps({"format": "hand_arm_planning/roadmap-v1"}).encode()
    np.savez(tmp_path / "v1.npz", header=np.frombuffer(v1, np.uint8))
    with pytest.raises(RoadmapFileError, match=r"format 'hand_arm_planning/roadmap-v1', expected "
                       r"hand_arm_planning/roadmap-v2 \(made by another version\)") as older:
        load_roadmap(tmp_path / "v1.npz", system)
    assert older.value.mismatch
    # A member's bytes flipped: the zip's CRC catches it.
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    broken = bytearray(data)
    offset = data.find(b"points.npy") + 200
    broken[offset:offset + 16] = bytes(16)
    (tmp_path / "flipped.npz").write_bytes(bytes(broken))
    assert "points.npy" in names
    with pytest.raises(RoadmapFileError, match=r"flipped\.npz: (truncated or corrupt|corrupt)"):
        load_roadmap(tmp_path / "flipped.npz", system)
    with pytest.raises(RoadmapFileError, match="cannot be read"):
        load_roadmap(tmp_path / "nowhere.npz", system)


def test_plan_roadmap_file_on_the_command_line(tmp_path):
    """--roadmap FILE: the first run builds and saves, the second starts from the file; a file
    that is not a roadmap is left as it is."""
    roadmap = tmp_path / "cell.npz"

    def plan(seed, file=roadmap):
        out = tmp_path / f"plan{seed}.json"
        r = subprocess.run([sys.executable, "-m", "hand_arm_planning", "plan", "--roadmap", str(file), "--seed",
                            str(seed), "--out", str(out)], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        return json.loads(out.read_text())["stats"], r.stderr

    stats, err = plan(1)
    assert stats["roadmap"] == "built" and roadmap.is_file() and "saved to" in err
    stats, err = plan(2)
    assert stats["roadmap"] == "reused" and stats["roadmap_file"] == f"loaded {roadmap}"
    other = tmp_path / "notes.txt"
    other.write_text("my notes")
    stats, err = plan(3, other)
    assert "not a roadmap file" in err and "is not overwritten" in err and stats["roadmap"] == "built"
    assert other.read_text() == "my notes"


def test_a_world_changed_after_the_load_refuses_the_file(saved):
    """A world that changed after the file was loaded (the node's ~/obstacles): the first plan
    refuses the file for the world it is planned in."""
    path, _ = saved
    planner = HandArmPlanner(load_system())
    planner.roadmaps.load(path, planner.system)
    planner.scene.remove_obstacles(["can_high"])
    start, goal = planner.system.scene.configuration("start"), planner.system.scene.configuration("goal")
    r = planner.plan(start, goal, seed=5)
    assert r.success and r.stats["roadmap"] == "built" and "world.can_high" in r.stats["roadmap_file"]
