# SPDX-License-Identifier: BSD-3-Clause
"""Rewrite the two parameter tables of docs/ros.md from the schema (method/parameters.py).

    python tools/ros_param_tables.py          # rewrites docs/ros.md in place
    python tools/ros_param_tables.py --check  # exit 1 when the tables are out of date

test/test_ros_docs.py checks the same thing (every key with its default).
"""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hand_arm_planning.method.parameters import NODE_PARAMETERS, PLANNER_PARAMETERS, _shown  # noqa: E402

HEAD = "| parameter | type | default | range | description |"
EXTRA_RANGES = {"pmd_file": "an existing file", "start_configuration": "a scene configuration",
                "frame_id": "non-empty", "viewer_host": "non-empty"}


def table(group) -> str:
    out = [HEAD, "|---|---|---|---|---|"]
    for p in group:
        default = "[pi/4, pi/4]" if p.name == "rho_alpha" else ("not set" if p.default is None else _shown(p.default))
        rng = p.range_text().replace("9223372036854775807", "2^63-1").replace("3.14159", "pi")
        if p.type == "float_list" and rng:
            rng += " each"
        rng = EXTRA_RANGES.get(p.name, rng)
        if p.read_only:
            rng = (rng + " " if rng else "") + "read-only"
        kind = p.type + (f"[{p.length}]" if p.length else "")
        out.append(f"| `{p.name}` | {kind} | {default} | {rng} | {p.description} |")
    return "\n".join(out) + "\n"


def rewrite(text: str) -> str:
    first = text.index(HEAD)
    end = text.index("\n\n", first) + 1
    planner = table(PLANNER_PARAMETERS)
    text = text[:first] + planner + text[end:]
    second = text.index(HEAD, first + len(planner))
    end = text.index("\n\n", second) + 1
    return text[:second] + table(NODE_PARAMETERS) + text[end:]


def main(argv) -> int:
    doc = ROOT / "docs" / "ros.md"
    old = doc.read_text()
    new = rewrite(old)
    if "--check" in argv:
        if new != old:
            print("docs/ros.md: the parameter tables are out of date (run tools/ros_param_tables.py)")
            return 1
        return 0
    doc.write_text(new)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
