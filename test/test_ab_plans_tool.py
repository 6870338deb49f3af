# SPDX-License-Identifier: BSD-3-Clause
"""tools/ab_plans.py's copy of an older commit imports itself, never the checkout."""
import importlib.util
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("ab_plans", ROOT / "tools" / "ab_plans.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_base_copy_imports_only_itself(tmp_path):
    if subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True).returncode != 0:
        pytest.skip("not a git checkout")
    tool = _tool()
    copy = tool.copy_package("HEAD", tmp_path)
    assert copy == tmp_path / tool.BASE_PACKAGE and (copy / "method" / "planner.py").is_file()
    sources = list(copy.rglob("*.py"))
    assert len(sources) > 50
    leaks = [p for p in sources if re.search(r"\b(from|import) hand_arm_planning\b|[\"']hand_arm_planning\.",
                                             p.read_text())]
    assert leaks == []
    planner = (copy / "method" / "planner.py").read_text()
    assert f"from {tool.BASE_PACKAGE}." in planner
    assert tool.copy_package("HEAD", tmp_path) == copy  # an existing copy is reused as it is
    # its data files are its commit's own (config/, urdf/ beside it), looked up first
    assert (tmp_path / "config" / "planner.yaml").is_file() and (tmp_path / "urdf").is_dir()
    resources = (copy / "resources.py").read_text()
    assert "yield Path(__file__).resolve().parents[1]  # ab_plans" in resources
