# SPDX-License-Identifier: BSD-3-Clause
"""The stop condition shared by every loop of a planning run."""
import threading

from hand_arm_planning.planning.stop import StopCondition


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_deadline_latches_timeout_and_remaining():
    clock = Clock()
    s = StopCondition(2.0, clock=clock)
    assert not s.stop() and s.reason is None and s.remaining() == 2.0
    clock.t += 1.5
    assert not s() and abs(s.remaining() - 0.5) < 1e-12 and abs(s.elapsed() - 1.5) < 1e-12
    clock.t += 1.0
    assert s.stop() and s.reason == "timeout" and s.remaining() == 0.0
    clock.t -= 10  # once stopped, it stays stopped
    assert s.stop() and s.reason == "timeout"


def test_cancel_wins_and_children_share_it():
    clock, cancel = Clock(), threading.Event()
    s = StopCondition(10.0, cancel, clock=clock)
    part = s.child(3.0)
    assert part.remaining() == 3.0 and s.child(50.0).remaining() == 10.0  # never past the parent
    clock.t += 3.5
    assert part.stop() and part.reason == "timeout" and not s.stop()
    cancel.set()
    assert s.stop() and s.reason == "cancelled"
    assert StopCondition(None).remaining() == float("inf") and not StopCondition(None).stop()
