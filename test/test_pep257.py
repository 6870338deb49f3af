# SPDX-License-Identifier: BSD-3-Clause
"""Docstring conventions (PEP 257), as the ament_python template's test_pep257.py does.

ament_pep257 with ament's convention (its ignore list: D100-D107 missing docstrings, D203,
D212, D404) plus a documented subset of what this code base does differently: the summary
starts on the first line and may wrap (D205, D213, D400, D415), closing quotes may end the
last line (D209), summaries describe ("The palm pose of ...") rather than command (D401)
and may start with a code name ("out: ...", "ConnectSample ...": D402, D403).
"""
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATHS = ["hand_arm_planning", "test", "tools", "launch", "setup.py"]
AMENT_IGNORE = ["D100", "D101", "D102", "D103", "D104", "D105", "D106", "D107", "D203", "D212", "D404"]
OUR_IGNORE = ["D205", "D209", "D213", "D400", "D401", "D402", "D403", "D415"]


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(monkeypatch):
    main = pytest.importorskip("ament_pep257.main").main
    monkeypatch.chdir(ROOT)
    paths = [p for p in PATHS if (ROOT / p).exists()]
    rc = main(argv=[*paths, "--ignore", *AMENT_IGNORE, *OUR_IGNORE])
    assert rc == 0, "Found code style errors / warnings"
