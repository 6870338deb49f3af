# SPDX-License-Identifier: BSD-3-Clause
"""docs/cli.md stays true to the argument parser: its generated reference is current, and every
command and subcommand of `hand-arm-plan` has its section (a new command fails here until
`python tools/cli_reference.py --write` is run)."""
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

from hand_arm_planning.cli.main import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
TOOL = ROOT / "tools" / "cli_reference.py"


def _tool():
    spec = importlib.util.spec_from_file_location("cli_reference", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_reference_is_current():
    out = subprocess.run([sys.executable, str(TOOL), "--check"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr


def test_every_subcommand_has_its_section():
    names = _tool().subcommand_names(build_parser())
    assert {"plan", "demo", "view", "check-trajectory", "warmup", "bench scenes", "bench kernels",
            "pmd fit", "pmd default", "pmd show"} <= set(names)
    headings = set(re.findall(r"^### hand-arm-plan (.+)$", DOC, re.M))
    missing = [n for n in names if n not in headings]
    assert not missing, f"docs/cli.md has no section for {missing} (run tools/cli_reference.py --write)"


def test_every_flag_is_documented():
    tool = _tool()
    for path, parser in tool.commands(build_parser()):
        start = DOC.index(f"### {' '.join(('hand-arm-plan',) + path)}\n")
        end = DOC.find("\n### ", start + 1)
        text = DOC[start:end if end > 0 else len(DOC)]
        for action in parser._actions:
            for flag in action.option_strings:
                if flag not in ("-h", "--help"):
                    assert f"`{flag}`" in text, f"{flag} of {' '.join(path) or 'the top level'} not in docs/cli.md"


def test_write_restores_a_stale_reference(tmp_path):
    tool = _tool()
    stale = DOC.replace("### hand-arm-plan bench scenes", "### hand-arm-plan bench scenes (old)")
    assert tool.rewrite(stale) == DOC  # what --write would put back
    assert tool.rewrite(DOC) == DOC


def test_plan_json_fields_are_documented():
    from hand_arm_planning.method.planner import PlanResult

    fields = set(PlanResult(success=False, joint_names=[]).to_json_dict())
    timed = (ROOT / "hand_arm_planning" / "method" / "timed_plan.py").read_text(encoding="utf-8")
    added = set(re.findall(r'data\["(\w+)"\] =', timed))  # what TimedPlan.to_json_dict adds
    assert {"points", "duration", "stop_points"} <= added
    fields |= added
    section = DOC[DOC.index("## The plan JSON"):DOC.index("## Input files")]
    missing = [f for f in sorted(fields) if f"`{f}`" not in section]
    assert not missing, f"plan JSON fields not in docs/cli.md: {missing}"
