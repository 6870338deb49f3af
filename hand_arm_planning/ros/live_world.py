# SPDX-License-Identifier: BSD-3-Clause
"""The node's live world: `~/obstacles` markers applied to the planning scene.

The planning scene (robot/planning_scene.py, as moveit_py's planning scene monitor) owns the
world and it has two writers: this module, for each MarkerArray, and the node's executed
pick-and-place plans, whose placed object goes into the next plan's world once the trajectory
is published (`PlanningScene.apply`). A message is applied as RViz applies markers
(conversions.apply_markers) inside `PlanningScene.update_obstacles`: one read-modify-write
under the scene's lock, so the markers act on the world as it is at that moment and neither
writer's change is lost. A plan that is running keeps the world it started with; the next plan
uses the new one. A message that changes nothing, or whose world cannot be built (e.g. a mesh
python-fcl refuses), leaves the world as it was.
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
    """The planning scene's obstacles, changed by ~/obstacles markers in `frame` (the world
    frame). The scene file's own obstacles (`planner.scene.obstacles` at the start) stay
    unless a marker in ns 'scene' names one."""

    def __init__(self, planner):
        self.planner = planner
        self.scene_names = [o.name for o in planner.scene.obstacles]

    def apply(self, msg, frame: str) -> WorldUpdate:
        """Apply a MarkerArray to the world as it is now (one read-modify-write under the scene's lock); the good
        markers are applied, the bad ones named (ns/id) in `errors` and skipped."""
        seen = {}  # what the markers did, filled in under the scene's lock

        def change(current):
            try:
                new, errors, counts = conv.apply_markers(current, msg, frame, self.scene_names)
            except ValueError as exc:  # more markers than allowed: nothing applied
                new, errors, counts = None, [str(exc)], {}
            seen.update(errors=errors, counts=counts, size=len(current), built_from=time.perf_counter())
            return new if new is not None and any(counts.values()) else None

        try:
            world = self.planner.scene.update_obstacles(change)
        except Exception as exc:  # noqa: BLE001 - e.g. a mesh fcl cannot use: the world stays as it was
            if not seen:  # raised before the markers were applied: the guarded callback reports it
                raise
            world = None
            seen["errors"].append(f"the new world could not be built: {type(exc).__name__}: {one_line(exc, 300)}")
        if world is None:
            return WorldUpdate(None, seen["errors"], seen["counts"], seen["size"])
        ms = (time.perf_counter() - seen["built_from"]) * 1e3
        return WorldUpdate(list(world.obstacles), seen["errors"], seen["counts"], len(world.obstacles), ms)
