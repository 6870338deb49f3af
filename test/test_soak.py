# SPDX-License-Identifier: BSD-3-Clause
"""planner_soak (ros/soak.py): the installed executable against a planner_node it starts, over
real DDS (2 plans, about 15 s; --mix: 4 rounds of picks, world changes and large messages, with
the RSS summary), its failure report, and the hostile goals and pipeline input it sends."""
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


def test_soak_mix_of_picks_world_changes_and_large_messages_reports_the_rss():
    out = _soak("--plans", "4", "--every", "2", "--mix", "--large-every", "2", "--warmup", "2")
    assert out.returncode == 0, out.stdout + out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].endswith("; picks, world changes and hostile pipeline input; large messages every 2"), lines[0]
    assert [line.split()[0] for line in lines[2:5]] == ["1", "2", "4"]
    m = re.match(r"RSS MB: start ([\d.]+), after warm-up \(plan 2\) ([\d.]+), max ([\d.]+) \(plan (\d)\), "
                 r"end ([\d.]+) \(([+-][\d.]+) over the warm-up\)$", lines[6])
    assert m, lines[5:]
    start, warm, peak, at, end, grown = (float(v) for v in m.groups())
    assert all(v > 0 for v in (start, warm, peak, end)) and peak >= max(start, warm, end) and 1 <= at <= 4
    assert grown == pytest.approx(end - warm, abs=0.11) and "FAIL" not in out.stderr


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
    out = _soak("--large-every", "5")
    assert out.returncode == 2 and "--large-every goes with --mix" in out.stderr
    out = _soak("--mix", "--warmup", "-1")
    assert out.returncode == 2 and "--large-every and --warmup must be >= 0" in out.stderr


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


def test_mix_input_is_what_it_says(tmp_path):
    import numpy as np

    from hand_arm_planning.ros.soak import LARGE_BYTES, hostile_pipeline, large_messages, world_change
    from hand_arm_planning.ros.soak import write_claiming_stl

    rng = random.Random(0)
    for _ in range(20):
        (t1, pose, n1), (t2, markers, n2) = hostile_pipeline(np.eye(4), rng)
        assert (t1, t2, n2) == ("grasp_pose", "obstacles", "refused")
        p, q = pose.pose.position, pose.pose.orientation
        values = [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
        assert (n1 == "header.frame_id") == (pose.header.frame_id != "world")
        assert (n1 == "non-finite") == (not all(map(math.isfinite, values)))
        assert not markers.markers[0].scale.x > 0  # zero, negative or NaN: refused
    steps = [world_change(i) for i in (1, 2, 3, 4)]
    assert [n for _, n in steps] == ["1 added", "1 replaced", "1 removed", "1 added"]
    assert steps[2][0].markers[0].action == 2 and steps[1][0].markers[0].pose.position.x > 2.5
    stl = write_claiming_stl(tmp_path / "claim.stl")
    assert int.from_bytes(open(stl, "rb").read()[80:84], "little") == 0xFFFFFFFF
    (_, huge, _), (_, claim, _) = large_messages(stl)
    assert len(huge.markers[0].mesh_resource) > LARGE_BYTES and claim.markers[0].mesh_resource == "file://" + stl
