# SPDX-License-Identifier: BSD-3-Clause
"""flake8 over the package, as the ament_python template's test_flake8.py does.

ament_flake8 runs with the [flake8] section of setup.cfg (a documented subset of ament's
settings: pycodestyle and pyflakes, 120 columns) instead of its own ament_flake8.ini.
"""
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATHS = ["hand_arm_planning", "test", "tools", "launch", "setup.py"]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch):
    main_with_errors = pytest.importorskip("ament_flake8.main").main_with_errors
    monkeypatch.chdir(ROOT)  # ament_flake8 excludes the cwd's hidden folders (.venv)
    paths = [p for p in PATHS if (ROOT / p).exists()]
    rc, errors = main_with_errors(argv=["--config", str(ROOT / "setup.cfg"), *paths])
    assert rc == 0, f"Found {len(errors)} code style errors / warnings:\n" + "\n".join(errors)
