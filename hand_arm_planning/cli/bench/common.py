# SPDX-License-Identifier: BSD-3-Clause
"""What the benchmark commands share: the scene files, a progress line, the commit."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from hand_arm_planning.resources import data_path


def show_progress(done, total, label, width=30):
    """A progress bar on stderr, redrawn in place: done of total, then label."""
    filled = int(width * done / total)
    print(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {label:<28}", end="",
          file=sys.stderr, flush=True)


def add_seeded_command(bsub, name, runs, runs_what, help, description, per="run", scene=False):
    """A `bench` subcommand of seeded runs: its parser, --runs (default `runs`; the help:
    `runs_what`) and --max-time (10 s a `per`) its first options, then with `scene` --scene
    (one scene's start and goal)."""
    p = bsub.add_parser(name, help=help, description=description)
    p.add_argument("--runs", type=int, default=runs, help=f"{runs_what} (default {runs})")
    p.add_argument("--max-time", type=float, default=10.0, help=f"time limit per {per} in s (default 10)")
    if scene:
        p.add_argument("--scene", help="scene YAML (default: two_cans)")
    return p


def scene_files(names=None) -> list:
    """The scene files of config/scenes/ (installed share directory), sorted; names: a subset
    by file stem or paths to other scene files."""
    folder = data_path("config/scenes")
    available = {p.stem: p for p in sorted(Path(folder).glob("*.yaml"))}
    if not names:
        return list(available.values())
    out = []
    for n in names:
        if n in available:
            out.append(available[n])
        elif Path(n).is_file():
            out.append(Path(n))
        else:
            raise ValueError(f"--scenes: no scene {n!r} in {folder} (there: {sorted(available)}) and no such file")
    return out


def git_commit() -> str | None:
    """The checkout's short commit (+dirty with uncommitted changes to tracked files), or None."""
    try:
        r = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).resolve().parent,
                           capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=Path(__file__).resolve().parent, capture_output=True, text=True, timeout=5)
        return (r.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")) if r.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def print_report(report: dict, groups: str, rows: str, as_json: bool, keep_rows: bool, markdown) -> None:
    """A bench report on stdout: JSON (without each group's per-run `rows` unless `keep_rows`)
    or markdown(report)."""
    import json

    if not as_json:
        print(markdown(report))
        return
    if not keep_rows:
        for group in report[groups].values():
            group.pop(rows, None)
    print(json.dumps(report, indent=1))


def report_header(**fields) -> dict:
    """A bench report's first keys: the machine, the commit, `fields`, the load average now."""
    import os
    import platform

    return {"machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
            "commit": git_commit(), **fields, "load_average_start": [round(x, 2) for x in os.getloadavg()]}


def percentile(values, q):
    """The q-th percentile of `values` (None for none)."""
    import numpy as np

    return float(np.percentile(np.asarray(values, float), q)) if len(values) else None
