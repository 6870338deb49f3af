# SPDX-License-Identifier: BSD-3-Clause
"""Giving memory back to the system after large messages and long plans (issue 31).

A long-running process keeps its peak: memory freed after a 50 MB message or a plan's roadmap
of 58,000 edges stays in the C allocator's free lists (glibc keeps freed chunks in its arenas,
one per thread that allocated) and is still counted in the resident set. `release()` collects
Python's cyclic garbage (optional) and then asks glibc to return every free page it holds
(`malloc_trim(0)`: the top of each arena and, since glibc 2.8, the free pages inside them). Where
libc has no malloc_trim (musl, macOS, Windows) it is a no-op. Nothing here imports ROS.

    keeper = MemoryKeeper()
    keeper.after_message(msg)   # trims when the message was large (>= LARGE_MESSAGE_BYTES)
    keeper.after_plan()         # collects young garbage and trims: a plan's temporaries are gone

`approx_size(msg)` is a cheap estimate of a message's size in bytes (strings, byte strings and
sequences of ROS-style messages with __slots__); it never walks more than a few thousand values.
"""
from __future__ import annotations

import array
import ctypes
import ctypes.util
import gc
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

LARGE_MESSAGE_BYTES = 1 << 20  # a message at least this large is followed by a trim
EXACT_ITEMS = 4096  # sequences up to this long are summed item by item, longer ones sampled
SAMPLED_ITEMS = 64  # items looked at in a longer sequence (their mean size times its length)
MAX_DEPTH = 8  # nesting followed (a MarkerArray's markers' points are at depth 3)

_trim = None  # libc's malloc_trim once looked up; False where there is none


def _malloc_trim():
    global _trim
    if _trim is None:
        _trim = False
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            fn = libc.malloc_trim  # AttributeError where libc has none (musl, macOS)
            fn.argtypes, fn.restype = [ctypes.c_size_t], ctypes.c_int
            _trim = fn
        except (OSError, AttributeError):
            pass
    return _trim


def can_trim() -> bool:
    """True where libc has malloc_trim (glibc), so that `trim` gives memory back."""
    return bool(_malloc_trim())


def trim() -> bool:
    """glibc's malloc_trim(0): free memory of every arena back to the system. True when it
    released something; False when it released nothing or libc has no malloc_trim."""
    fn = _malloc_trim()
    return bool(fn(0)) if fn else False


def rss_mb(pid: int | str = "self") -> float | None:
    """Resident set size of a process in MB (VmRSS in /proc/<pid>/status); None without /proc."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        return None
    return None


def approx_size(obj, depth: int = 0) -> int:
    """About how many bytes `obj` holds: str / bytes by length, numbers 8, array.array and numpy
    arrays by their buffer, lists and tuples by their items (sampled when long), objects with
    __slots__ (ROS messages) by their fields. Cheap: at most EXACT_ITEMS items per sequence."""
    if isinstance(obj, (str, bytes, bytearray)):
        return len(obj)
    if obj is None or isinstance(obj, (bool, int, float)):
        return 8
    if isinstance(obj, array.array):
        return len(obj) * obj.itemsize
    nbytes = getattr(obj, "nbytes", None)  # numpy arrays (a ROS message's fixed-size arrays)
    if isinstance(nbytes, int):
        return nbytes
    if depth >= MAX_DEPTH:
        return 8
    if isinstance(obj, (list, tuple)):
        n = len(obj)
        if n <= EXACT_ITEMS:
            return sum(approx_size(x, depth + 1) for x in obj)
        step = n // SAMPLED_ITEMS
        sample = [approx_size(obj[i * step], depth + 1) for i in range(SAMPLED_ITEMS)]
        return n * sum(sample) // SAMPLED_ITEMS
    slots = getattr(type(obj), "__slots__", None)
    if slots:
        return sum(approx_size(getattr(obj, s, None), depth + 1) for s in slots)
    return 8


@dataclass
class Release:
    """What one `MemoryKeeper` release did (RSS in MB, None without /proc)."""

    why: str
    before_mb: float | None
    after_mb: float | None
    ms: float

    @property
    def freed_mb(self) -> float:
        if self.before_mb is None or self.after_mb is None:
            return 0.0
        return self.before_mb - self.after_mb


class MemoryKeeper:
    """Gives memory back after large messages and after plans. Thread-safe: the executor
    (messages) and the planning thread (plans) may both call it; one release runs at a time,
    a call meanwhile does not wait for it. `log(text)` hears of releases of at least
    `log_mb` MB. With `enabled=False` (or no malloc_trim) nothing is trimmed."""

    def __init__(self, threshold: int = LARGE_MESSAGE_BYTES, log: Callable[[str], None] | None = None,
                 log_mb: float = 8.0, enabled: bool = True):
        self.threshold = int(threshold)
        self.log = log
        self.log_mb = log_mb
        self.enabled = enabled and can_trim()
        self._lock = threading.Lock()
        self.releases = 0  # how many times memory was given back
        self.freed_mb = 0.0  # in all, as RSS fell during the releases
        self.last: Release | None = None

    def after_message(self, msg) -> Release | None:
        """Trim when `msg` was large (a refused one's copy is gone once its callback returned)."""
        if not self.enabled:
            return None
        size = approx_size(msg)
        if size < self.threshold:
            return None
        return self.release(f"a message of about {size / 1e6:.1f} MB", collect=None)

    def after_plan(self, job=None) -> Release | None:
        """Collect the young generations and trim after a plan (usable as a job's on_done
        callback: `job` is ignored). Not a full collection: in the node's heap of ~150,000
        objects that takes 0.1-0.4 s with the GIL held, for 0-4 MB; trimming takes ~1 ms."""
        if not self.enabled:
            return None
        return self.release("a plan", collect=1)

    def release(self, why: str, collect: int | None = 1) -> Release | None:
        """gc.collect(collect) (generations up to it; None: none), then malloc_trim(0); None
        when another release runs."""
        if not self._lock.acquire(blocking=False):
            return None
        try:
            t0, before = time.perf_counter(), rss_mb()
            if collect is not None:
                gc.collect(collect)
            trim()
            done = Release(why, before, rss_mb(), (time.perf_counter() - t0) * 1e3)
            self.releases += 1
            self.freed_mb += max(done.freed_mb, 0.0)
            self.last = done
        finally:
            self._lock.release()
        if self.log is not None and done.freed_mb >= self.log_mb:
            self.log(f"memory: {done.freed_mb:.0f} MB given back after {why} "
                     f"(RSS {done.after_mb:.0f} MB, {done.ms:.0f} ms)")
        return done
