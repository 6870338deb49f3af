# SPDX-License-Identifier: BSD-3-Clause
"""Reading the files the CLI and the node are given (YAML and JSON), safely and with errors
that name the file.

One reading path for every input file (scenes, PMD sets, glove mappings, planner
parameters, the collision config, trajectory and goal JSON), with bounds so that a hostile
or broken file gives one line of error instead of a hang, a traceback or a wrong value:

- the file size is bounded (MAX_YAML_BYTES, MAX_JSON_BYTES) and read at most one byte past
  the limit (a FIFO or /dev/zero does not hang);
- the text must be UTF-8 (an error names the file and the byte offset);
- YAML goes through libyaml's C loader when PyYAML has it (yaml.CSafeLoader: ~5x faster),
  safe tags only; the composed node graph is checked before any Python object is built:
  at most MAX_YAML_NODES nodes *after expanding aliases* (anchors that are reused a few
  times are fine, a "billion laughs" file is refused), nesting at most MAX_YAML_DEPTH deep,
  no recursive aliases;
- YAML 1.2 exponents without a dot (`1e-3`) are read as numbers, not strings;
- JSON's NaN and Infinity (not JSON) are refused where a number is expected, naming the
  field; deep nesting gives one line.

Error messages show at most a short excerpt of a value (`excerpt`), so a huge value can
never produce a huge message. `number` is the one check of a numeric field: booleans,
strings, non-finite and out-of-range values are refused naming the field.
"""
from __future__ import annotations

import json
import math
import re
import reprlib
from pathlib import Path

import numpy as np
import yaml

MAX_YAML_BYTES = 2 * 1024 * 1024  # 2 MiB: ~26,000 obstacles; libyaml reads it in ~3 s on a loaded machine
MAX_JSON_BYTES = 64 * 1024 * 1024  # trajectories hold the densified path and timed points
MAX_YAML_NODES = 1_000_000  # after alias expansion; more than a MAX_YAML_BYTES file can hold without aliases
MAX_YAML_DEPTH = 64  # the project's files nest 4 levels deep
EXCERPT_CHARS = 60  # longest value excerpt in an error message
MAX_LISTED = 5  # names listed in an error message before "... (N in all)"

_LOADER_BASE = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
HAVE_LIBYAML = _LOADER_BASE is not yaml.SafeLoader


class _Loader(_LOADER_BASE):
    """PyYAML's safe loader (C when available) that also reads YAML 1.2 exponents (1e-3)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))

_repr = reprlib.Repr()
_repr.maxlevel = 2
_repr.maxlist = _repr.maxtuple = _repr.maxdict = _repr.maxset = 4
_repr.maxstring = _repr.maxother = EXCERPT_CHARS
_repr.maxlong = 30


def excerpt(value, limit: int = EXCERPT_CHARS) -> str:
    """A short repr of any value (at most ~limit characters, nested containers elided)."""
    try:
        text = _repr.repr(value)
    except Exception:  # a repr that fails must not hide the real error
        text = f"<{type(value).__name__}>"
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def one_line_name(text, limit: int = 40) -> str:
    """A name or path for a message: str(text) on one line, cut to `limit` characters."""
    return one_line(text, limit)


def listing(names, limit: int = MAX_LISTED) -> str:
    """At most `limit` names (each shortened), and the count when there are more."""
    names = list(names)
    shown = ", ".join(excerpt(str(n), 40) for n in names[:limit])
    return f"[{shown}]" if len(names) <= limit else f"[{shown}, ...] ({len(names)} in all)"


def duplicates(names) -> list:
    """The names that occur more than once, in first-seen order (linear time)."""
    seen, dup = set(), {}
    for n in names:
        if n in seen:
            dup[n] = None
        seen.add(n)
    return list(dup)


def one_line(text, limit: int = 600) -> str:
    """Whitespace collapsed to single spaces, at most `limit` characters."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def number(value, where: str, *, integer: bool = False, low=None, high=None,
           positive: bool = False) -> float:
    """A finite number (int or float, not bool, not str) for field `where`; ValueError otherwise."""
    kind = "an integer" if integer else "a positive number" if positive else "a number"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{where}: expected {kind}, got {excerpt(value)}")
    if integer:
        if isinstance(value, (float, np.floating)) and not (math.isfinite(value) and float(value).is_integer()):
            raise ValueError(f"{where}: expected an integer, got {excerpt(value)}")
        out = int(value)
    else:
        try:
            out = float(value)
        except OverflowError:
            raise ValueError(f"{where}: number out of range: {excerpt(value)}") from None
        if not math.isfinite(out):
            raise ValueError(f"{where}: not finite: {excerpt(value)}")
    if positive and not out > 0:
        raise ValueError(f"{where}: expected a positive number, got {excerpt(value)}")
    if (low is not None and out < low) or (high is not None and out > high):
        raise ValueError(f"{where}: {excerpt(value)} is outside [{low}, {high}]")
    return out


def numbers(value, where: str, length: int | None = None, **kw) -> np.ndarray:
    """A list of `length` finite numbers (see `number`) as a float array."""
    if not isinstance(value, (list, tuple)):
        what = f"a list of {length} numbers" if length is not None else "a list of numbers"
        raise ValueError(f"{where}: expected {what}, got {excerpt(value)}")
    if length is not None and len(value) != length:
        raise ValueError(f"{where}: expected a list of {length} numbers, got {len(value)}: {excerpt(value)}")
    return np.array([number(v, f"{where}[{i}]", **kw) for i, v in enumerate(value)], float)


# ---------------------------------------------------------------------------- files
def read_text(path, what: str, max_bytes: int = MAX_YAML_BYTES) -> str:
    """The UTF-8 text of a file of at most max_bytes; ValueError '<what> <path>: ...' otherwise."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            raw = f.read(max_bytes + 1)
    except OSError as exc:
        raise ValueError(f"{what} {path}: cannot be read: {exc.strerror or exc}") from None
    if len(raw) > max_bytes:
        raise ValueError(f"{what} {path}: larger than the limit of {_size(max_bytes)}")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what} {path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
                         f"{exc.start})") from None


def _size(n: int) -> str:
    return f"{n // (1024 * 1024)} MiB ({n:,} bytes)" if n >= 1024 * 1024 else f"{n:,} bytes"


def _check_depth(root, where: str) -> None:
    """Nesting depth of a composed YAML tree (no aliases: every node has one parent)."""
    stack = [(root, 1)]
    seq, mapping = yaml.SequenceNode, yaml.MappingNode
    while stack:
        node, depth = stack.pop()
        if depth > MAX_YAML_DEPTH:
            raise ValueError(f"{where}: nested more than {MAX_YAML_DEPTH} levels deep")
        if isinstance(node, seq):  # a scalar counts as a level, as in _check_graph
            stack.extend((c, depth + 1) for c in node.value)
        elif isinstance(node, mapping):
            stack.extend((c, depth + 1) for pair in node.value for c in pair)


def _check_graph(root, where: str) -> None:
    """Expanded node count, depth and recursion of a composed YAML graph, without expanding it."""
    size: dict[int, int] = {}  # id(node) -> expanded node count of its subtree
    depth: dict[int, int] = {}
    on_path: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        children = []
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [n for pair in node.value for n in pair]
        if done:
            on_path.discard(key)
            size[key] = 1 + sum(size[id(c)] for c in children)
            depth[key] = 1 + max((depth[id(c)] for c in children), default=0)
            if size[key] > MAX_YAML_NODES:
                raise ValueError(f"{where}: more than {MAX_YAML_NODES:,} values once aliases are expanded "
                                 "(YAML anchors reused too often?)")
            if depth[key] > MAX_YAML_DEPTH:
                raise ValueError(f"{where}: nested more than {MAX_YAML_DEPTH} levels deep")
            continue
        if key in size:
            continue
        if key in on_path:
            raise ValueError(f"{where}: recursive YAML alias (a value that contains itself)")
        on_path.add(key)
        stack.append((node, True))
        for c in children:
            if id(c) in on_path:
                raise ValueError(f"{where}: recursive YAML alias (a value that contains itself)")
            if id(c) not in size:
                stack.append((c, False))


def _yaml_problem(exc) -> str:
    if isinstance(exc, yaml.MarkedYAMLError):
        text = exc.problem or exc.context or "syntax error"
        mark = exc.problem_mark or exc.context_mark
        if mark is not None:
            text += f" (line {mark.line + 1}, column {mark.column + 1})"
        return one_line(text, 300)
    return one_line(exc, 300)


def parse_yaml(text: str, where: str):
    """Parse YAML text with the bounds above; `where` starts every error message."""
    loader = _Loader(text)
    try:
        try:
            node = loader.get_single_node()
        except yaml.YAMLError as exc:
            raise ValueError(f"{where}: not valid YAML: {_yaml_problem(exc)}") from None
        except RecursionError:  # the pure-Python composer, without libyaml
            raise ValueError(f"{where}: nested too deeply") from None
        if node is None:
            return None
        if "&" in text:  # anchors, so maybe aliases: count the values as if expanded
            _check_graph(node, where)
        else:  # no anchor, no alias: a tree of at most MAX_YAML_BYTES, only its depth to check
            _check_depth(node, where)
        try:
            return loader.construct_document(node)
        except yaml.YAMLError as exc:
            raise ValueError(f"{where}: not valid YAML: {_yaml_problem(exc)}") from None
        except (ValueError, OverflowError, TypeError) as exc:  # e.g. an integer of 5,000 digits
            raise ValueError(f"{where}: bad YAML value: {one_line(exc, 200)}") from None
        except RecursionError:
            raise ValueError(f"{where}: nested too deeply") from None
    finally:
        loader.dispose()


def load_yaml(path, what: str, max_bytes: int = MAX_YAML_BYTES):
    """The parsed content of a YAML file (any top level); ValueError '<what> <path>: ...'."""
    path = Path(path)
    return parse_yaml(read_text(path, what, max_bytes), f"{what} {path}")


def read_yaml_mapping(path, what: str, max_bytes: int = MAX_YAML_BYTES) -> dict:
    """The top-level mapping of a YAML file; ValueError '<what> <path>: ...' otherwise."""
    data = load_yaml(path, what, max_bytes)
    if not isinstance(data, dict):
        raise ValueError(f"{what} {path}: expected a mapping at the top level, got "
                         f"{'an empty file' if data is None else type(data).__name__}")
    return data


class JsonConstant:
    """NaN, Infinity or -Infinity in a JSON text (not JSON, though Python writes them): kept as
    this marker, which no number check accepts, so that the error names the field."""

    def __init__(self, name: str):
        self.name = name

    def __repr__(self):
        return self.name


def parse_json(text: str, where: str):
    """Parse JSON text; bad syntax and deep nesting give one line naming `where`. NaN and
    Infinity become JsonConstant markers, refused by `number` naming the field."""
    try:
        return json.loads(text, parse_constant=JsonConstant)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where}: not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})") from None
    except RecursionError:
        raise ValueError(f"{where}: JSON nested too deeply") from None
    except ValueError as exc:  # an integer of more than 4,300 digits
        raise ValueError(f"{where}: {one_line(exc, 200)}") from None


def read_json(path, what: str, max_bytes: int = MAX_JSON_BYTES):
    """The parsed content of a JSON file; ValueError '<what> <path>: ...'."""
    path = Path(path)
    return parse_json(read_text(path, what, max_bytes), f"{what} {path}")
