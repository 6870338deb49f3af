# SPDX-License-Identifier: BSD-3-Clause
"""Glove recordings -> hand postures, through a mapping file (paper Sec. III-A, Table I).

CSV: a header row of column names, then one posture per row (plain or .gz). Only the
columns the mapping names are read; others (subject, sample, unused sensors) are ignored.

Missing values: a row with an empty cell or NaN in a column the mapping uses is DROPPED and
counted (GloveStats.nan_rows_dropped), unless nan_policy="refuse" (then ValueError naming the
row and column). Any other cell that is not a number ("abc", "inf") is refused: ValueError
naming the file, line, column and value.

Mapping YAML (format hand_arm_planning/glove-mapping-v1), one entry per target joint:
    joints:
      sah_index_proximal: {column: index_mcp, sign: -1, from: [lo, hi], to: [lo, hi]}
      sah_middle_base: {constant: 0.0}
value = to_lo + (sign * x * unit - from_lo) * (to_hi - to_lo) / (from_hi - from_lo), where
`unit` converts the glove's units (`units: rad` or `deg`) to radians; `from` is in radians
after the sign. The mapped value is then clipped to `clip` (default: the `to` interval, i.e.
the robot joint's limits) and the clipped values are counted per joint: the mapping squeezes
the human range onto the robot's, which is not the sampler's business (the sampler rejects).
"""
from __future__ import annotations

import csv
import gzip
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hand_arm_planning.yamlio import duplicates, excerpt, listing, number, one_line, read_yaml_mapping, one_line_name

MAPPING_FORMAT = "hand_arm_planning/glove-mapping-v1"
_MISSING = {"", "nan", "NaN", "NAN", "na", "NA", "N/A", "null", "None"}


@dataclass
class JointMap:
    joint: str
    column: str | None = None
    sign: float = 1.0
    src: tuple = (0.0, 1.0)
    dst: tuple = (0.0, 1.0)
    clip: tuple | None = None
    constant: float | None = None

    def apply(self, x: np.ndarray) -> np.ndarray:
        if self.constant is not None:
            return np.full(x.shape[0] if x.ndim else 1, self.constant)
        t = (self.sign * x - self.src[0]) / (self.src[1] - self.src[0])
        return self.dst[0] + t * (self.dst[1] - self.dst[0])


@dataclass
class GloveMapping:
    name: str
    joint_names: list
    joints: list  # JointMap, in joint_names order
    unit: float = 1.0  # glove units -> rad
    path: str = ""

    @property
    def columns(self) -> list:
        out = []
        for j in self.joints:
            if j.column is not None and j.column not in out:
                out.append(j.column)
        return out


@dataclass
class GloveStats:
    file: str
    rows_read: int = 0
    nan_rows_dropped: int = 0
    rows_used: int = 0
    clipped: dict = field(default_factory=dict)  # joint -> number of values clipped

    def summary(self) -> str:
        clipped = sum(self.clipped.values())
        per = ", ".join(f"{j} {n}" for j, n in self.clipped.items() if n)
        return (f"{self.file}: {self.rows_read} rows read, {self.nan_rows_dropped} dropped for "
                f"missing/NaN values, {self.rows_used} used; {clipped} mapped values clipped to "
                f"the joint limits" + (f" ({per})" if per else ""))


def _pair(entry, key, where):
    v = entry.get(key)
    if (not isinstance(v, (list, tuple)) or len(v) != 2
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
        raise ValueError(f"{where}: {key!r} must be two numbers [lo, hi], got {excerpt(v)}")
    a, b = (number(x, f"{where}: {key!r}[{i}]") for i, x in enumerate(v))
    return a, b


def load_mapping(path, joint_names=None) -> GloveMapping:
    """Read a glove mapping YAML. joint_names: the required target joints and their order
    (default: the file's own `joint_names`, or its `joints` keys in file order)."""
    path = Path(path)
    data = read_yaml_mapping(path, "glove mapping")
    if data.get("format") != MAPPING_FORMAT:
        raise ValueError(f"glove mapping {path}: unknown format {excerpt(data.get('format'))} "
                         f"(expected {MAPPING_FORMAT!r})")
    units = data.get("units", "rad")
    if units not in ("rad", "deg"):
        raise ValueError(f"glove mapping {path}: units must be 'rad' or 'deg', got {excerpt(units)}")
    joints = data.get("joints")
    if not isinstance(joints, dict) or not joints:
        raise ValueError(f"glove mapping {path}: 'joints' must map joint names to entries")
    if joint_names is None:
        joint_names = data.get("joint_names") or list(joints)
        if not isinstance(joint_names, list) or not all(isinstance(j, str) for j in joint_names):
            raise ValueError(f"glove mapping {path}: 'joint_names' must be a list of names, "
                             f"got {excerpt(joint_names)}")
    joint_names = list(joint_names)
    dup = duplicates(joint_names)
    if dup:
        raise ValueError(f"glove mapping {path}: 'joint_names' has duplicates: {listing(dup)}")
    missing = [j for j in joint_names if j not in joints]
    if missing:
        raise ValueError(f"glove mapping {path}: no entry for joint(s) {listing(missing)}")
    unknown = [j for j in joints if j not in joint_names]
    if unknown:
        raise ValueError(f"glove mapping {path}: entries for unknown joint(s) {listing(unknown)}; "
                         f"expected {listing(joint_names, 20)}")
    maps = []
    for j in joint_names:
        e = joints[j]
        where = f"glove mapping {path}: joint {one_line_name(j)}"
        if not isinstance(e, dict):
            raise ValueError(f"{where}: entry must be a mapping, got {excerpt(e)}")
        if "constant" in e:
            c = number(e["constant"], f"{where}: 'constant'")
            if "column" in e:
                raise ValueError(f"{where}: give either 'constant' or 'column', not both")
            maps.append(JointMap(j, constant=float(c)))
            continue
        col = e.get("column")
        if not isinstance(col, str) or not col:
            raise ValueError(f"{where}: needs 'column' (a CSV column name) or 'constant'")
        sign = e.get("sign", 1)
        if isinstance(sign, bool) or sign not in (1, -1):
            raise ValueError(f"{where}: 'sign' must be 1 or -1, got {excerpt(sign)}")
        src = _pair(e, "from", where)
        dst = _pair(e, "to", where)
        if src[0] == src[1]:
            raise ValueError(f"{where}: 'from' range is empty: {list(src)}")
        clip = _pair(e, "clip", where) if "clip" in e else (min(dst), max(dst))
        if clip[0] > clip[1]:
            raise ValueError(f"{where}: 'clip' must be [lo, hi] with lo <= hi, got {list(clip)}")
        maps.append(JointMap(j, column=col, sign=float(sign), src=src, dst=dst, clip=clip))
    return GloveMapping(str(data.get("name", path.stem)), joint_names, maps,
                        math.pi / 180 if units == "deg" else 1.0, str(path))


MAX_GLOVE_BYTES = 512 * 1024 * 1024  # a glove CSV, after gunzip (the recordings here: ~10 MB)


def _open_text(path: Path):
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_GLOVE_BYTES + 1)
    except OSError as exc:
        raise ValueError(f"glove file {path}: cannot be read: {exc.strerror or exc}") from None
    if raw[:2] == b"\x1f\x8b":
        try:
            with gzip.GzipFile(fileobj=io.BytesIO(raw)) as z:
                raw = z.read(MAX_GLOVE_BYTES + 1)  # bounded: a small gzip can expand to gigabytes
        except (OSError, EOFError) as exc:
            raise ValueError(f"glove file {path}: broken gzip data: {one_line(exc, 200)}") from None
    if len(raw) > MAX_GLOVE_BYTES:
        raise ValueError(f"glove file {path}: larger than the limit of {MAX_GLOVE_BYTES // 2 ** 20} MiB")
    try:
        return io.StringIO(raw.decode("utf-8-sig"))
    except UnicodeDecodeError as exc:
        raise ValueError(f"glove file {path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
                         f"{exc.start})") from None


def read_columns(path, columns, nan_policy="drop"):
    """Read the named columns of a CSV (plain or gzip) -> (array (N, len(columns)), rows
    read, NaN rows dropped). ValueError names the file, line, column and value."""
    path = Path(path)
    if nan_policy not in ("drop", "refuse"):
        raise ValueError(f"nan_policy must be 'drop' or 'refuse', got {nan_policy!r}")
    if not path.is_file():
        raise ValueError(f"glove file {path}: no such file")
    reader = csv.reader(_open_text(path))
    try:
        header = next(reader)
    except StopIteration:
        raise ValueError(f"glove file {path}: empty (no header row)") from None
    except csv.Error as exc:
        raise ValueError(f"glove file {path}: bad CSV header: {one_line(exc, 200)}") from None
    header = [h.strip() for h in header]
    missing = [c for c in columns if c not in header]
    if missing:
        raise ValueError(f"glove file {path}: missing column(s) {listing(missing)}; the file has "
                         f"{listing(header, 30)}")
    idx = [header.index(c) for c in columns]
    rows, n_read, dropped = [], 0, 0
    try:
        for line_no, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue  # blank line
            n_read += 1
            if len(row) != len(header):
                raise ValueError(f"glove file {path}: line {line_no} has {len(row)} cells, "
                                 f"the header has {len(header)}")
            vals, missing_here = [], None
            for c, i in zip(columns, idx):
                cell = row[i].strip()
                if cell in _MISSING:
                    missing_here = missing_here or c
                    vals.append(math.nan)
                    continue
                try:
                    v = float(cell)
                except ValueError:
                    raise ValueError(f"glove file {path}: line {line_no}, column {c!r}: "
                                     f"value {excerpt(cell)} is not a number") from None
                if math.isnan(v):
                    missing_here = missing_here or c
                elif not math.isfinite(v):
                    raise ValueError(f"glove file {path}: line {line_no}, column {c!r}: "
                                     f"value {excerpt(cell)} is not finite")
                vals.append(v)
            if missing_here is not None:
                if nan_policy == "refuse":
                    raise ValueError(f"glove file {path}: line {line_no}, column {missing_here!r}: "
                                     f"missing/NaN value (nan_policy='refuse')")
                dropped += 1
                continue
            rows.append(vals)
    except csv.Error as exc:
        raise ValueError(f"glove file {path}: bad CSV near line {reader.line_num}: {one_line(exc, 200)}") from None
    arr = np.array(rows, float).reshape(-1, len(columns))
    return arr, n_read, dropped


def apply_mapping(mapping: GloveMapping, table: np.ndarray, columns, stats: GloveStats | None = None):
    """Glove values (N, len(columns)) -> postures (N, n_joints), clipped to each joint's
    `clip` range; clipped counts go to stats.clipped."""
    n = table.shape[0]
    out = np.empty((n, len(mapping.joints)))
    for k, jm in enumerate(mapping.joints):
        if jm.constant is not None:
            out[:, k] = jm.constant
            clipped = 0
        else:
            v = jm.apply(table[:, columns.index(jm.column)] * mapping.unit)
            lo, hi = jm.clip
            clipped = int(np.sum((v < lo) | (v > hi)))
            out[:, k] = np.clip(v, lo, hi)
        if stats is not None:
            stats.clipped[jm.joint] = clipped
    return out


def load_glove_postures(csv_path, mapping, joint_names=None, nan_policy="drop"):
    """CSV + mapping (a GloveMapping or a YAML path) -> (postures (N, n_joints), GloveStats)."""
    if not isinstance(mapping, GloveMapping):
        mapping = load_mapping(mapping, joint_names)
    cols = mapping.columns
    table, n_read, dropped = read_columns(csv_path, cols, nan_policy)
    stats = GloveStats(str(csv_path), rows_read=n_read, nan_rows_dropped=dropped, rows_used=table.shape[0])
    postures = apply_mapping(mapping, table, cols, stats)
    return postures, stats
