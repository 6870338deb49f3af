# SPDX-License-Identifier: BSD-3-Clause
"""Rewrite the two parameter tables of docs/ros.md and config/planner_sections.yaml from the schema
(method/parameters.py).

    python tools/ros_param_tables.py          # rewrites both in place
    python tools/ros_param_tables.py --check  # exit 1 when either is out of date

test/test_ros_docs.py checks the same thing (every key with its default).
"""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hand_arm_planning.method.parameters import (NODE_PARAMETERS, PLANNER_PARAMETERS, SECTION_OF,  # noqa: E402
                                                 _shown, sectioned_yaml)

HEAD = "| parameter | type | default | range | description | section |"
EXTRA_RANGES = {"pmd_file": "an existing file", "start_configuration": "a scene configuration",
                "frame_id": "non-empty", "viewer_host": "non-empty"}


def table(group) -> str:
    out = [HEAD, "|---|---|---|---|---|---|"]
    for p in group:
        default = "[pi/4, pi/4]" if p.name == "rho_alpha" else ("not set" if p.default is None else _shown(p.default))
        rng = p.range_text().replace("9223372036854775807", "2^63-1").replace("3.14159", "pi")
        if p.type == "float_list" and rng:
            rng += " each"
        rng = EXTRA_RANGES.get(p.name, rng)
        if p.read_only:
            rng = (rng + " " if rng else "") + "read-only"
        kind = p.type + (f"[{p.length}]" if p.length else "")
        out.append(f"| `{p.name}` | {kind} | {default} | {rng} | {p.description} | {SECTION_OF[p.name]} |")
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
    doc, sections = ROOT / "docs" / "ros.md", ROOT / "config" / "planner_sections.yaml"
    outputs = {doc: rewrite(doc.read_text()), sections: sectioned_yaml()}
    if "--check" in argv:
        stale = [str(p.relative_to(ROOT)) for p, text in outputs.items() if not p.is_file() or p.read_text() != text]
        for name in stale:
            print(f"{name}: out of date with the schema (run tools/ros_param_tables.py)")
        return 1 if stale else 0
    for p, text in outputs.items():
        p.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
