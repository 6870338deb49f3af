# SPDX-License-Identifier: BSD-3-Clause
"""docs/ros.md stays true to the code: every parameter of the schema is in its tables (with the
schema's default), every topic the node subscribes or publishes is in the interface table, and
the message limits quoted are the code's."""
import re
from pathlib import Path

from hand_arm_planning.method.parameters import NODE_PARAMETERS, PLANNER_PARAMETERS, _shown

DOC = (Path(__file__).resolve().parents[1] / "docs" / "ros.md").read_text()
NODE = (Path(__file__).resolve().parents[1] / "hand_arm_planning" / "ros" / "planner_node.py").read_text()


def test_every_parameter_is_documented_with_its_default():
    for p in PLANNER_PARAMETERS + NODE_PARAMETERS:
        row = re.search(rf"^\| `{p.name}` \| [^|]+ \| ([^|]+) \|", DOC, re.M)
        assert row, f"{p.name} missing from docs/ros.md"
        default = "not set" if p.default is None else _shown(p.default)
        if p.name != "rho_alpha":  # written as [pi/4, pi/4]
            assert row.group(1).strip() == default, (p.name, row.group(1), default)


def test_every_topic_and_service_is_documented():
    names = set(re.findall(r'create_(?:subscription|publisher|service)\(\w+, "([~\w/]+)"', NODE))
    assert {"~/grasp_goal", "~/grasp_pose", "~/grasp_poses", "~/hand_preshape", "~/obstacles", "joint_states",
            "~/plan", "~/cancel", "~/trajectory", "~/result", "~/markers", "robot_description"} <= names
    for n in names:
        assert f"| `{n}` |" in DOC, f"{n} missing from the interface table"


def test_limits_quoted_are_the_codes():
    from hand_arm_planning.ros import conversions as conv

    assert f"at most {conv.MAX_JOINTS} names/positions" in " ".join(DOC.replace(",", "").split())
    assert f"{conv.MAX_MARKERS} markers" in DOC.replace(",", "") and f"{conv.MAX_POSES} poses" in DOC
    assert f"at most {conv.MAX_NAME_LENGTH} characters" in " ".join(DOC.split())


def test_parameter_tables_are_current():
    import subprocess
    import sys

    tool = Path(__file__).resolve().parents[1] / "tools" / "ros_param_tables.py"
    out = subprocess.run([sys.executable, str(tool), "--check"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
