# SPDX-License-Identifier: BSD-3-Clause
"""The planning scene: the live world's obstacles, apart from any planner (as MoveIt's
planning scene monitor).

    scene = PlanningScene(load_system())
    world = scene.snapshot()                     # a HandArmSystem: what one plan works on
    scene.add_obstacles([...]); scene.update_obstacles(change)
    scene.apply(result)                          # a place's world after, once it is executed

Every write is one step under the scene's lock and builds the new world before the swap: a plan
that takes a snapshot sees all of a change or none of it, and a write that fails leaves the
world as it was. A plan never writes the scene: a pick-and-place result carries the obstacles
it moved (`PlanResult.moved_obstacles`), and whoever executes the plan applies them (the node, once
the trajectory is published), so a plan whose trajectory is dropped leaves the world as it was.
"""
from __future__ import annotations

import threading

from hand_arm_planning.robot.scene import Obstacle, parse_obstacle
from hand_arm_planning.robot.system import HandArmSystem
from hand_arm_planning.yamlio import duplicates, listing


class PlanningScene:
    """The current world (a HandArmSystem) and its writers."""

    def __init__(self, system: HandArmSystem):
        self._system = system
        self._lock = threading.Lock()

    def snapshot(self) -> HandArmSystem:
        """The world as it is now (immutable: later writes make new systems)."""
        return self._system

    @property
    def obstacles(self) -> list[Obstacle]:
        """The current world's obstacles (the scene file's, as changed since)."""
        return self._system.obstacles

    def add_obstacles(self, obstacles) -> None:
        """Add obstacles (scene.Obstacle, or dicts in the scene file's obstacle format); a name
        already in the world is a ValueError naming it (use replace_obstacles)."""
        new = as_obstacles(obstacles, "add_obstacles")
        with self._lock:
            clash = sorted({o.name for o in new} & {o.name for o in self._system.obstacles})
            if clash:
                raise ValueError(f"add_obstacles: obstacle name(s) {listing(clash)} already in the world "
                                 "(replace_obstacles changes them)")
            self._system = self._system.with_obstacles(self._system.obstacles + new)

    def remove_obstacles(self, names) -> None:
        """Remove obstacles by name; unknown names are a ValueError naming them (nothing removed)."""
        names = [names] if isinstance(names, str) else list(names)
        with self._lock:
            have = [o.name for o in self._system.obstacles]
            unknown = sorted(set(names) - set(have))
            if unknown:
                raise ValueError(f"remove_obstacles: unknown obstacle name(s) {listing(unknown)}; the world has "
                                 f"{listing(have)}")
            self._system = self._system.with_obstacles([o for o in self._system.obstacles if o.name not in set(names)])

    def replace_obstacles(self, obstacles) -> None:
        """Replace obstacles by name (in place), adding those whose name is new."""
        new = as_obstacles(obstacles, "replace_obstacles")
        with self._lock:
            self._system = self._system.with_obstacles(_replaced(self._system.obstacles, new))

    def set_obstacles(self, obstacles) -> HandArmSystem:
        """The world's obstacles become exactly `obstacles` (scene.Obstacle or dicts; unique
        names); returns the new world."""
        new = as_obstacles(obstacles, "set_obstacles")
        with self._lock:
            self._system = self._system.with_obstacles(new)
            return self._system

    def update_obstacles(self, change) -> HandArmSystem | None:
        """One atomic read-modify-write of the world: `change(obstacles)` gets a copy of the
        current obstacles and returns the new list (scene.Obstacle or dicts; unique names), or
        None to leave the world as it is. It runs under the lock, so no other write comes
        between its read and the swap. An exception in `change`, or a list that cannot be
        built, leaves the world as it was and propagates. `change` must not call this scene's
        writers (the lock is not reentrant). Returns the new world, or None when `change`
        returned None."""
        with self._lock:
            new = change(list(self._system.obstacles))
            if new is None:
                return None
            self._system = self._system.with_obstacles(as_obstacles(new, "update_obstacles"))
            return self._system

    def apply(self, result) -> bool:
        """The world after an executed plan: the obstacles it moved (`result.moved_obstacles`, a
        place's object at its place pose) replace theirs by name, whatever else changed since
        the plan took its snapshot. False (nothing done) for a plan that moved nothing."""
        moved = list(getattr(result, "moved_obstacles", None) or [])
        if not moved:
            return False
        self.replace_obstacles(moved)
        return True


def _replaced(current, new) -> list[Obstacle]:
    by_name = {o.name: o for o in new}
    kept = [by_name.pop(o.name, o) for o in current]
    return kept + [o for o in new if o.name in by_name]


def as_obstacles(items, where) -> list[Obstacle]:
    """scene.Obstacle objects from Obstacles or obstacle dicts (the scene file's format); a
    ValueError names the bad item (`where`[i]) or the duplicate names."""
    if isinstance(items, (Obstacle, dict)):
        items = [items]
    out = []
    for i, o in enumerate(items):
        out.append(o if isinstance(o, Obstacle) else parse_obstacle(o, f"{where}[{i}]"))
    dup = duplicates(o.name for o in out)  # linear: a perception pipeline may send thousands
    if dup:
        raise ValueError(f"{where}: duplicate obstacle name(s) {listing(dup)}")
    return out
