# SPDX-License-Identifier: BSD-3-Clause
"""Checks of the command line's file and folder arguments (shared by `main` and `pmd_commands`):
a bad path costs one line and exit 2 before any work."""
from __future__ import annotations

import os
from pathlib import Path

from hand_arm_planning.yamlio import one_line_name

__all__ = ["is_file", "check_output_file", "check_output_folder"]


def is_file(path) -> bool:
    """Path(path).is_file(), False for a name the file system cannot take (too long, a NUL byte)."""
    try:
        return Path(path).is_file()
    except (OSError, ValueError):  # a name too long for the file system, a NUL byte
        return False


def check_output_file(value, flag: str) -> Path:
    """An output file path that can be written: not a directory, no file in the way of its folder.

    Checked before any work, so that a bad --out costs one line and exit 2, not a plan."""
    out = Path(value)
    try:
        if out.is_dir():
            raise ValueError(f"{flag} {one_line_name(value, 200)}: is a directory (give a file name)")
        _check_folder(out.parent, flag, value)
        if out.exists() and not os.access(out, os.W_OK):
            raise ValueError(f"{flag} {one_line_name(value, 200)}: not writable")
    except OSError as exc:
        raise ValueError(f"{flag} {one_line_name(value, 200)}: {exc.strerror or exc}") from None
    return out


def check_output_folder(value, flag: str) -> Path:
    """An output folder that exists or can be made (no file in its place or in its path)."""
    out = Path(value)
    try:
        if out.exists() and not out.is_dir():
            raise ValueError(f"{flag} {one_line_name(value, 200)}: exists and is not a directory")
        _check_folder(out, flag, value)
    except OSError as exc:
        raise ValueError(f"{flag} {one_line_name(value, 200)}: {exc.strerror or exc}") from None
    return out


def _check_folder(folder: Path, flag: str, value) -> None:
    """The nearest existing ancestor of `folder` must be a writable directory."""
    probe = folder if str(folder) else Path(".")
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if not probe.is_dir():
        raise ValueError(f"{flag} {one_line_name(value, 200)}: {one_line_name(probe, 200)} is a file, not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {one_line_name(value, 200)}: directory {one_line_name(probe, 200)} is not writable")
