# SPDX-License-Identifier: BSD-3-Clause
"""One stop condition for a planning run: a deadline and a cancel event (OMPL's ptc).

Every loop that can run long (samplers, the roadmap, smoothing) asks `stop()` between
iterations; the first True latches `reason` ('timeout' or 'cancelled'), so the caller can
tell why the loop ended. A StopCondition is also callable (`stop_condition()` = `stop()`)
for code that takes a `should_stop` callable.
"""
from __future__ import annotations

import math
import time


class StopCondition:
    """Deadline `max_time` seconds after `start` (default: now; None: no deadline) and an
    optional `cancel` object with `is_set()` (a threading.Event)."""

    def __init__(self, max_time: float | None = None, cancel=None, start: float | None = None,
                 clock=time.perf_counter):
        self.clock = clock
        self.start = clock() if start is None else float(start)
        self.max_time = None if max_time is None else float(max_time)
        self.deadline = math.inf if max_time is None else self.start + float(max_time)
        self.cancel = cancel
        self.reason: str | None = None  # 'timeout' | 'cancelled' | None (not stopped)
        self.checks = 0

    def stop(self) -> bool:
        """True once the deadline has passed or the cancel event is set (then `reason` says which)."""
        self.checks += 1
        if self.reason is not None:
            return True
        if self.cancel is not None and self.cancel.is_set():
            self.reason = "cancelled"
        elif self.clock() > self.deadline:
            self.reason = "timeout"
        return self.reason is not None

    __call__ = stop

    def remaining(self) -> float:
        """Seconds to the deadline (0 when passed, inf without one)."""
        return max(0.0, self.deadline - self.clock())

    def elapsed(self) -> float:
        return self.clock() - self.start

    def child(self, max_time: float) -> "StopCondition":
        """A stop condition for a part of the run: the same cancel event, a deadline at most
        `max_time` from now and never later than this one's."""
        c = StopCondition(None, self.cancel, clock=self.clock)
        c.deadline = min(self.deadline, c.start + max(0.0, float(max_time)))
        c.max_time = c.deadline - c.start
        return c

    def __repr__(self):
        return f"StopCondition(remaining={self.remaining():.3f} s, reason={self.reason!r})"
