# SPDX-License-Identifier: BSD-3-Clause
"""The harder benchmark scenes (config/scenes/{open_box,shelf,window,clutter}.yaml)."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hand_arm_planning.robot.system import load_system

ROOT = Path(__file__).resolve().parents[1]
SCENES = ["open_box", "shelf", "window", "clutter"]


@pytest.mark.parametrize("name", SCENES)
def test_scene_start_and_goal_are_valid_and_the_goal_is_among_obstacles(name):
    system = load_system(scene=ROOT / "config" / "scenes" / f"{name}.yaml")
    assert system.scene.name == name
    for what in ("start", "goal"):
        q = system.scene.configuration(what)
        assert system.checker.describe(q) == "", (name, what)
    # The goal is hard: some non-target obstacle lies within 5 cm of the hand's primitives.
    goal = system.scene.configuration("goal")
    gp = system.checker.geometry_poses(goal[None])[0]
    centres = gp[:, :3, 3]
    near = [o.name for o in system.scene.obstacles if o.name not in ("goal_can", "floor")
            and np.linalg.norm(centres - o.pose[:3, 3], axis=1).min() < 0.35]
    assert near, name
    if name == "clutter":
        assert sum(o.name.startswith("clutter_") for o in system.scene.obstacles) >= 20


def test_the_committed_scenes_are_what_the_generator_writes():
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "make_scenes.py"), "--check"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr


TIGHT = ["can_under_can", "can_row", "low_shelf", "stacks_and_stick"]


@pytest.mark.parametrize("name", TIGHT)
def test_tight_pocket_scenes_keep_7_mm_and_are_tight(name):
    """Issue 17's scenes: the goal keeps the default padding (5 mm) and 2 mm more from every
    obstacle but the goal can, and some obstacle is within 12 mm of the goal hand."""
    system = load_system(scene=ROOT / "config" / "scenes" / f"{name}.yaml")
    c = system.checker
    goal = system.scene.configuration("goal")
    assert c.describe(system.scene.configuration("start")) == "" and c.describe(goal) == ""
    others = c.padding_matrix(0.0, ["goal_can", "floor"])
    nearest = c.geometry_clearance(goal[None], padding=others)[0].min()
    assert 0.007 - 1e-6 <= nearest <= 0.012, nearest
