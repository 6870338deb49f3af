# SPDX-License-Identifier: BSD-3-Clause
"""Every source file carries its SPDX license line (ament_copyright has no wheel on PyPI).

The license is package.xml's (BSD-3-Clause, the LICENSE file's text); a file without the
line, or with another identifier, fails here naming it.
"""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE_DIRS = ["hand_arm_planning", "test", "tools", "launch"]
SPDX = "# SPDX-License-Identifier: BSD-3-Clause"


def source_files():
    for folder in SOURCE_DIRS:
        yield from sorted((ROOT / folder).rglob("*.py")) if (ROOT / folder).is_dir() else ()
    yield ROOT / "setup.py"


def test_package_xml_and_license_file_agree():
    xml = (ROOT / "package.xml").read_text()
    assert re.findall(r"<license>([^<]*)</license>", xml) == ["BSD-3-Clause"]
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("BSD 3-Clause License") and "Copyright (c) 2026, hand_arm_planning maintainers" in text
    assert "Neither the name of the copyright holder" in text


def test_every_source_file_has_the_spdx_line():
    files = list(source_files())
    assert len(files) > 40  # the walk found the package
    missing = []
    for f in files:
        head = f.read_text(encoding="utf-8").splitlines()[:3]  # after a shebang or a coding line
        if SPDX not in head:
            missing.append(str(f.relative_to(ROOT)))
    assert not missing, f"{len(missing)} file(s) without the line {SPDX!r} in their first 3 lines: " + \
        ", ".join(missing)
