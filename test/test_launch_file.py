# SPDX-License-Identifier: BSD-3-Clause
"""launch/planner.launch.py cannot be executed here (no launch / launch_ros wheels): check what
can be checked without them: it parses, starts executables the package installs, passes the
installed params file, and setup.py installs it under share/<package>/launch."""
import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "launch" / "planner.launch.py"


def test_launch_file_names_installed_executables_and_is_installed():
    tree = ast.parse(LAUNCH.read_text())
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
    executables = {kw.value.value for n in ast.walk(tree) if isinstance(n, ast.Call)
                   for kw in n.keywords if kw.arg == "executable"}
    setup = (ROOT / "setup.py").read_text()
    scripts = set(re.findall(r'"([\w-]+) = hand_arm_planning\.', setup))
    assert executables == {"planner_node", "fake_controller"} and executables <= scripts
    text = LAUNCH.read_text()
    assert '"config", "planner.yaml"' in text and "publish_robot_description" in text
    assert '"launch"' in setup  # data_files: share/hand_arm_planning/launch
    xml = (ROOT / "package.xml").read_text()
    assert "<exec_depend>launch_ros</exec_depend>" in xml
