# SPDX-License-Identifier: BSD-3-Clause
"""planner_soak (ros/soak.py): the installed executable against a planner_node it starts, over
real DDS (2 plans, about 15 s), its failure report, and the hostile goals it sends."""
import math
import os
import random
import re
import subprocess

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("diagnostic_msgs.msg")  # common_interfaces

import ros_helpers as rh  # noqa: E402  (test/ is on sys.path under pytest)

rh.isolate_dds()

from hand_arm_planning.ros.conversions import MAX_JOINTS  # noqa: E402
from hand_arm_planning.ros.soak import hostile_goals  # noqa: E402


def _soak(*args, timeout=300):
    return subprocess.run([str(rh.find_executable("planner_soak")), *args], capture_output=True, text=True,
                          timeout=timeout)


def test_soak_plans_with_hostile_input_between_and_prints_the_figures():
    out = _soak("--plans", "2", "--every", "1", "--joint-states-hz", "50")
    assert out.returncode == 0, out.stdout + out.stderr
    lines = out.stdout.splitlines()
    assert re.match(r"soak: 2 plans against /soak_\w{8}/hand_arm_planner \(pid \d+\), hostile input between "
                    r"them; joint_states at 50 Hz$", lines[0])
    assert lines[1].split() == ["plans", "RSS", "MB", "threads", "fds", "CPU", "%", "plan", "s", "s"]
    rows = [line.split() for line in lines[2:4]]
    assert [r[0] for r in rows] == ["1", "2"] and all(float(r[1]) > 0 and int(r[2]) > 0 for r in rows)
    # the node worked (CPU > 0) and each valid goal was answered after its plan (> 0 s)
    assert all(float(r[5]) > 0 and 0 < float(r[6]) < 60 for r in rows), rows
    assert lines[4].startswith("after plan 1 -> 2: RSS ") and "FAIL" not in out.stderr


def test_soak_reports_a_missing_node_and_bad_arguments():
    out = _soak("--plans", "1", "--ns", rh.fresh_namespace(), "--pid", str(os.getpid()), "--timeout", "2")
    assert out.returncode == 1
    assert "FAIL: TimeoutError: no planner node in namespace /test_" in out.stderr and "1 failure(s)" in out.stderr
    out = _soak("--ns", "/x")
    assert out.returncode == 2 and "--ns and --pid go together" in out.stderr
    out = _soak("--plans", "0")
    assert out.returncode == 2 and "--plans and --every must be >= 1" in out.stderr
    out = _soak("--joint-states-hz", "nan")
    assert out.returncode == 2 and "--joint-states-hz must be in [0, 2000]" in out.stderr


def test_hostile_goals_are_what_they_say(system):
    names = list(system.model.joint_names)
    goal = [float(v) for v in system.scene.configuration("goal")]
    goals = dict((needle, msg) for msg, needle in hostile_goals(names, goal, random.Random(0)))
    assert set(goals) == {"limit", "unknown joint", "non-finite", "more than once", "collision"}
    assert len(goals["limit"].name) > MAX_JOINTS
    assert not set(goals["unknown joint"].name) & set(names)
    assert sum(math.isnan(v) for v in goals["non-finite"].position) == 1
    assert len(goals["more than once"].name) == len(names) + 3
    q = goals["collision"].position
    assert list(goals["collision"].name) == names and not system.checker.valid([q])[0]
