# SPDX-License-Identifier: BSD-3-Clause
"""Hand postures in the hand's own joints, from a CSV file: the input of `pmd fit --postures`.

The file: a header row of joint names, then one posture per row, radians (metres for a
prismatic joint), the URDF's sign convention. For example

    # three postures of a two-finger hand
    f1_flex, f2_flex
    0.10, 0.20
    0.35, 0.41
    0.80, 0.77

- The header names every hand joint exactly once, in any order. Extra columns are REFUSED
  (a misspelt joint name would otherwise be read as an unknown column plus a missing joint;
  write a file per hand instead of keeping other data in it).
- Every cell is a finite number: an empty cell, "nan", "inf" or text is refused (no row is
  dropped silently: the postures are the hand's, not a glove's, and a gap is a mistake).
- Blank lines and lines starting with '#' are skipped (line numbers in errors still count
  them); cells may be quoted, whitespace around them is ignored; a UTF-8 byte order mark is
  accepted. Plain text only (no gzip).
- With joint limits, a value beyond a limit by more than `limit_tol` (default 1e-6 rad: the
  rounding of a file written with 6 decimals) is refused.

Every problem is a ValueError naming the file and, where there is one, the line and the
column (1-based, with the joint name).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from hand_arm_planning.yamlio import excerpt, listing, one_line, read_text

__all__ = ["load_posture_csv", "MAX_POSTURE_BYTES", "POSTURE_LIMIT_TOL"]

MAX_POSTURE_BYTES = 256 * 1024 * 1024  # about 2 million postures of a 13-joint hand
POSTURE_LIMIT_TOL = 1e-6  # rad: how far beyond a joint limit a posture value may lie


def _where(path, line=None, column=None, name=None) -> str:
    out = f"postures file {path}"
    if line is not None:
        out += f": line {line}"
    if column is not None:
        out += f", column {column}" + (f" ({name})" if name is not None else "")
    return out


def load_posture_csv(path, joint_names, lower=None, upper=None, *, min_postures=None,
                     limit_tol: float = POSTURE_LIMIT_TOL) -> np.ndarray:
    """The postures of CSV file `path` as an (N, len(joint_names)) array in `joint_names` order.

    lower, upper: the joints' limits (both or neither; same order as joint_names) to check
    every value against, with tolerance `limit_tol`. min_postures: the fewest postures
    accepted; default len(joint_names) + 1, what the PCA of fit_pmds needs (more postures
    than joints). ValueError for a missing, unreadable or empty file, a missing, unknown or
    repeated joint column, a cell that is not a finite number, a row with another number of
    cells than the header, too few postures and values outside the limits; see the module
    docstring for the format.
    """
    path = Path(path)
    joint_names = [str(j) for j in joint_names]
    n = len(joint_names)
    if n == 0 or len(set(joint_names)) != n:
        raise ValueError(f"load_posture_csv: joint_names must be distinct names, got {listing(joint_names)}")
    if (lower is None) != (upper is None):
        raise ValueError("load_posture_csv: give both lower and upper limits or neither")
    if min_postures is None:
        min_postures = n + 1
    if not path.is_file():
        raise ValueError(f"{_where(path)}: no such file" if not path.exists() else
                         f"{_where(path)}: not a file")
    text = read_text(path, "postures file", MAX_POSTURE_BYTES)
    # Comment lines become empty lines, so that the reader's line numbers stay the file's.
    lines = ("" if line.lstrip().startswith("#") else line for line in text.splitlines())
    reader = csv.reader(lines)
    try:
        header = None
        for header in reader:
            if any(c.strip() for c in header):
                break
        else:
            header = None
        if header is None:
            raise ValueError(f"{_where(path)}: empty (expected a header row of the joint names "
                             f"{listing(joint_names, 3)})")
        header_line = reader.line_num
        columns = _header_columns(path, header_line, [c.strip() for c in header], joint_names)
        rows, line_numbers = [], []
        for row in reader:
            if not any(c.strip() for c in row):
                continue
            line = reader.line_num
            if len(row) != len(header):
                raise ValueError(f"{_where(path, line)}: {len(row)} cell{'' if len(row) == 1 else 's'}, "
                                 f"expected {len(header)} "
                                 f"(one per column of the header on line {header_line})")
            values = [0.0] * n
            for col, cell in enumerate(row):
                values[columns[col]] = _cell(path, line, col, joint_names[columns[col]], cell)
            rows.append(values)
            line_numbers.append(line)
    except csv.Error as exc:
        raise ValueError(f"{_where(path, reader.line_num)}: bad CSV: {one_line(exc, 200)}") from None
    if len(rows) < min_postures:
        raise ValueError(f"{_where(path)}: {len(rows)} posture(s), at least {min_postures} needed "
                         f"(the PCA of {n} joints needs more postures than joints)")
    postures = np.array(rows, float)
    if lower is not None:
        _check_limits(path, postures, line_numbers, columns, joint_names, lower, upper, limit_tol)
    return postures


def _header_columns(path, line, header, joint_names) -> list[int]:
    """For each header column, the index of its joint in joint_names."""
    index = {name: i for i, name in enumerate(joint_names)}
    seen = {}
    columns = []
    for col, name in enumerate(header, start=1):
        if name not in index:
            what = "a column without a name" if not name else f"unknown joint {excerpt(name)}"
            raise ValueError(f"{_where(path, line, col)}: {what}; the columns must be the hand's "
                             f"joints {listing(joint_names, len(joint_names))} (no other columns)")
        if name in seen:
            raise ValueError(f"{_where(path, line, col)}: joint {excerpt(name)} repeated "
                             f"(also column {seen[name]})")
        seen[name] = col
        columns.append(index[name])
    missing = [j for j in joint_names if j not in seen]
    if missing:
        raise ValueError(f"{_where(path, line)}: no column for joint(s) {listing(missing, len(missing))}; "
                         f"every hand joint needs one")
    return columns


def _cell(path, line, col, name, cell) -> float:
    text = cell.strip()
    try:
        value = float(text)
    except ValueError:
        what = "empty" if not text else f"{excerpt(text)} is not a number"
        raise ValueError(f"{_where(path, line, col + 1, name)}: {what}") from None
    if not math.isfinite(value):
        raise ValueError(f"{_where(path, line, col + 1, name)}: {excerpt(text)} is not finite")
    return value


def _check_limits(path, postures, line_numbers, columns, joint_names, lower, upper, tol):
    n = len(joint_names)
    lower = np.asarray(lower, float).reshape(-1)
    upper = np.asarray(upper, float).reshape(-1)
    if lower.shape != (n,) or upper.shape != (n,):
        raise ValueError(f"load_posture_csv: limits have {lower.size} and {upper.size} values for {n} joints")
    below = postures < lower - tol
    above = postures > upper + tol
    bad = below | above
    if not np.any(bad):
        return
    # The first bad value in the file's order: row by row, column by column.
    r, c_file = np.argwhere(bad[:, columns])[0]
    j = columns[c_file]
    v = postures[r, j]
    side, limit = ("below the lower", lower[j]) if below[r, j] else ("above the upper", upper[j])
    total = int(np.sum(bad))
    more = f"; {total} values outside the limits in all" if total > 1 else ""
    raise ValueError(f"{_where(path, line_numbers[r], c_file + 1, joint_names[j])}: {v:.6g} is {side} "
                     f"limit {limit:.6g} of joint {joint_names[j]} (posture {r + 1}, tolerance {tol:g}{more})")
