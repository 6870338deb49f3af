# SPDX-License-Identifier: BSD-3-Clause
"""The command line: --help everywhere, info, bench kernels."""
import json
import subprocess
import sys

import pytest

from hand_arm_planning.cli.main import build_parser, main

SUBCOMMANDS = [[], ["info"], ["demo"], ["render"], ["plan"], ["bench"], ["bench", "kernels"],
               ["bench", "plan"], ["bench", "table2"], ["bench", "padding"], ["bench", "scenes"],
               ["pmd"], ["pmd", "fit"], ["pmd", "show"]]


@pytest.mark.parametrize("words", SUBCOMMANDS, ids=lambda w: " ".join(w) or "top")
def test_help_on_every_subcommand(words, capsys):
    with pytest.raises(SystemExit) as info:
        main(words + ["--help"])
    assert info.value.code == 0
    assert "usage: hand-arm-plan" in capsys.readouterr().out


def test_every_subcommand_is_listed_above():
    parser = build_parser()
    found = []

    def walk(p, prefix):
        for action in p._actions:
            if hasattr(action, "choices") and isinstance(action.choices, dict):
                for name, sub in action.choices.items():
                    found.append(prefix + [name])
                    walk(sub, prefix + [name])
    walk(parser, [])
    assert sorted(found) == sorted(w for w in SUBCOMMANDS if w)


def test_info_checks_the_scene(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "19 actuated joints" in out and "configuration goal: valid" in out


def test_info_reports_bad_scene(tmp_path, capsys):
    bad = tmp_path / "s.yaml"
    bad.write_text("name: x\nobstacles: [{name: a, type: cone}]\n")
    assert main(["info", "--scene", str(bad)]) == 2
    assert "unknown obstacle type 'cone'" in capsys.readouterr().err


def test_module_entry_point_and_bench_kernels_json():
    out = subprocess.run([sys.executable, "-m", "hand_arm_planning", "bench", "kernels", "--json", "--repeats", "1"],
                         capture_output=True, text=True, check=True).stdout
    figures = json.loads(out)
    for key in ("fk_configs_per_s", "ik_us_per_pose", "collision_us_per_config"):
        assert figures[key] > 0
