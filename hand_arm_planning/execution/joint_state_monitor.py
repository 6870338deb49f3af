# SPDX-License-Identifier: BSD-3-Clause
"""The latest joint state, merged per joint, and the start configuration it gives (no ROS in
here: the node converts each sensor_msgs/JointState to a {name: position} dict and calls
`update`).

- Joints that are not the robot's (mimic joints, other robots) are ignored; several
  publishers may each send a part: positions are merged per joint with their receive time.
- `start()` is the latest state once any message has been received, else the fallback (the
  scene's start configuration). A state missing some joints ("partial"), older than
  `timeout` s by receive time ("stale"), or with NaN/inf is refused with a ValueError naming
  the joints; it is never silently replaced by the fallback.
"""
from __future__ import annotations

import math
import threading
import time
from typing import Callable

import numpy as np


def _few(names, limit: int = 5) -> str:
    """At most `limit` names and the count: a message never lists thousands of joints."""
    names = list(names)
    if len(names) <= limit:
        return str(names)
    return f"{names[:limit]} and {len(names) - limit} more ({len(names)} in all)"


class JointStateMonitor:
    def __init__(self, joint_names, fallback: Callable[[], tuple], clock: Callable[[], float] = time.monotonic):
        """fallback() -> (q, source text) while no joint state has been received."""
        self.joint_names = list(joint_names)
        self._known = set(self.joint_names)
        self._fallback = fallback
        self._clock = clock
        self._lock = threading.Lock()
        self._js: dict[str, tuple[float, float]] = {}  # joint -> (position, receive time)
        self._bad = ""  # why the latest message was discarded
        self._messages = 0  # messages received, ours or not

    @property
    def received(self) -> int:
        """How many of the robot's joints have a position."""
        with self._lock:
            return len(self._js)

    def reject(self, reason: str):
        """A message that could not be read (the node's conversion failed): remembered, so a
        plan that falls back to the scene's start says why."""
        with self._lock:
            self._bad = reason

    def update(self, values: dict, now: float | None = None) -> bool:
        """Merge one message's {name: position}; True when it is the first with our joints."""
        now = self._clock() if now is None else now
        with self._lock:
            first = not self._js
            self._bad = ""
            self._messages += 1
            for k, v in values.items():
                if k in self._known:
                    self._js[k] = (float(v), now)
            return first and bool(self._js)

    def start(self, timeout: float) -> tuple:
        """(q, source) of the start; ValueError when the joint states cannot be used."""
        with self._lock:
            js, bad, count = dict(self._js), self._bad, self._messages
        if not js and count:
            raise ValueError(f"joint_states is partial: {count} message(s) received but none has any of "
                             f"our joints {_few(self.joint_names)}; not used as the start")
        if not js:
            q, source = self._fallback()
            suffix = f" (latest joint_states ignored: {bad})" if bad else " (no joint_states received)"
            return q, source + suffix
        names = self.joint_names
        missing = [n for n in names if n not in js]
        if missing:
            raise ValueError(f"joint_states is partial: no position for joint(s) {_few(missing)} "
                             f"(has {_few(sorted(js))}); not used as the start")
        if timeout > 0:
            now = self._clock()
            stale = {n: now - js[n][1] for n in names if now - js[n][1] > timeout}
            if stale:
                worst = max(stale.values())
                raise ValueError(f"joint_states is stale: joint(s) {_few(sorted(stale))} last received "
                                 f"{worst:.2f} s ago (joint_states_timeout={timeout:g} s); not used as the start")
        q = np.array([js[n][0] for n in names])
        bad_values = [f"{n}={js[n][0]}" for n in names if not math.isfinite(js[n][0])]
        if bad_values:
            raise ValueError(f"joint_states has non-finite position(s) {', '.join(bad_values[:5])}"
                             + (f" and {len(bad_values) - 5} more" if len(bad_values) > 5 else "")
                             + "; not used as the start")
        return q, "joint_states"
