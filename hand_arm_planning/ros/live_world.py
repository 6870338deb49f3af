# SPDX-License-Identifier: BSD-3-Clause
"""The node's live world: `~/obstacles` markers applied to the planner's obstacles.

`LiveWorld` is the one writer of the world the node plans in (as moveit_py's planning scene
monitor): a MarkerArray is applied as RViz applies markers (conversions.apply_markers) and the
result goes through HandArmPlanner's world API (`set_obstacles`: one swap under the planner's
world lock, built before the swap). A plan that is running keeps the world it started with;
the next plan uses the new one. A message that changes nothing, or whose world cannot be built
(e.g. a mesh python-fcl refuses), leaves the world as it was.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

from hand_arm_planning.ros import conversions as conv
from hand_arm_planning.yamlio import one_line


@dataclass
class WorldUpdate:
    """What one ~/obstacles message did."""

    obstacles: list | None  # the new world's obstacles; None when the world did not change
    errors: list[str] = field(default_factory=list)  # one per marker refused (or the whole message)
    counts: dict = field(default_factory=dict)  # {'added', 'replaced', 'removed'}; {} when nothing was applied
    size: int = 0  # obstacles in the world now
    build_ms: float = 0.0  # time to build the new world

    @property
    def changed(self) -> bool:
        return self.obstacles is not None


class LiveWorld:
    """The planner's obstacles, changed by ~/obstacles markers in `frame` (the world frame).
    The scene's own obstacles (`planner.obstacles` at the start) stay unless a marker in ns
    'scene' names one."""

    def __init__(self, planner):
        self.planner = planner
        self.scene_names = [o.name for o in planner.obstacles]

    def apply(self, msg, frame: str) -> WorldUpdate:
        """Apply a MarkerArray; the good markers are applied, the bad ones named in `errors`."""
        try:
            new, errors, counts = conv.apply_markers(self.planner.obstacles, msg, frame, self.scene_names)
        except ValueError as exc:  # more markers than allowed: nothing applied
            new, errors, counts = None, [str(exc)], {}
        changed = bool(new is not None and any(counts.values()))
        ms = 0.0
        if changed:
            t0 = time.perf_counter()
            try:  # the planner owns the live world: one locked swap, all or nothing
                self.planner.set_obstacles(new)
            except Exception as exc:  # noqa: BLE001 - e.g. a mesh fcl cannot use: the world stays as it was
                errors.append(f"the new world could not be built: {type(exc).__name__}: {one_line(exc, 300)}")
                changed = False
            ms = (time.perf_counter() - t0) * 1e3
        return WorldUpdate(new if changed else None, errors, counts, len(self.planner.obstacles), ms)
