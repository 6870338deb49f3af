# SPDX-License-Identifier: BSD-3-Clause
"""Safety margins [m] of each robot primitive against each obstacle (docs/safety.md).

`padding` between every moving primitive and every obstacle; `target_padding` between the
hand's primitives and the target object (the one being grasped); for the target, a goal that
sits closer than its margin relaxes that margin to half the goal's distance, per primitive
(the goal must be contact-free, never inside the margin of another obstacle). Primitives no
joint moves (the fixed base) keep margin 0: the scene puts them where they are.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.yamlio import excerpt


@dataclass
class Margins:
    """Safety margins [m] of each robot primitive against each obstacle.

    matrix: (G, O) the margins used (goal relaxation applied); target: the target obstacle's
    name (None: no target); padding / target_padding: the requested values."""

    padding: float
    target_padding: float
    target: str | None
    matrix: np.ndarray
    relaxed: list = field(default_factory=list)  # (link, obstacle, margin) relaxed at the goal
    target_source: str = "none"  # where `target` came from: 'target_object', 'goal hand', 'target_point', 'none'

    def describe(self) -> str:
        t = f", target {self.target!r} {self.target_padding * 1000:g} mm for the hand" if self.target else ""
        return f"padding {self.padding * 1000:g} mm{t}"


def static_geometries(checker) -> np.ndarray:
    """(G,) True for the primitives that no joint moves (the robot's fixed base)."""
    return checker.geometry_is_static


def nearest_obstacle(checker, point) -> str | None:
    """The name of the obstacle nearest to a point (distance 0 inside it; ties: the first)."""
    d = checker.point_distances(point)
    return checker.obstacle_names[int(np.argmin(d))] if len(d) else None


GRASP_REACH = 0.02  # [m] a hand farther than this from every obstacle grasps none


def grasped_obstacle(checker, goal, reach: float = GRASP_REACH) -> str | None:
    """The obstacle the hand grasps at the goal configuration: of the obstacles nearest to
    some hand primitive, the one the hand's primitives are nearest to on average (distances
    clipped at 0: touched counts as enclosed). Fingers closed around a can are all within a
    few mm of it, while the table under it is near the fingertips only. None without obstacles
    or when no hand primitive comes within `reach` [m] of one (a hand in free space grasps
    nothing; the nearest obstacle 30 cm away is not a guess worth making)."""
    return _grasped(checker, goal, reach)[0]


def _grasped(checker, goal, reach: float = GRASP_REACH):
    """(grasped_obstacle, every primitive's distance (G,) to it alone; None without one)."""
    names = checker.obstacle_names
    if not names:
        return None, None
    q = np.asarray(goal, float)[None]
    hand = checker.geometry_is_hand
    clearance, nearest = checker.geometry_clearance(q, 0.0)
    if not float(clearance[0][hand].min()) <= reach:
        return None, None
    best, best_d, best_score = None, None, np.inf
    for o in dict.fromkeys(int(i) for i in nearest[0][hand]):  # first-seen order: ties keep the first
        d = checker.geometry_clearance(q, checker.padding_only(names[o]))[0][0]
        score = float(np.clip(d[hand], 0.0, None).mean())
        if score < best_score:
            best, best_d, best_score = names[o], d, score
    return best, best_d


def margins_for(checker, padding: float, target_padding: float = 0.0, target_object: str | None = None,
                target_point=None, goal=None) -> Margins:
    """The margins of a planning problem (see the module docstring).

    target_object: the obstacle being grasped (an explicit choice); None: the one the goal's
    hand grasps (`grasped_obstacle`) when a goal is given, else the one nearest to
    target_point (if given), else no target. goal: the goal configuration, whose distance to
    the target relaxes the target's margin where it is smaller. Margins.target_source says
    which rule chose the target. ValueError names a bad value."""
    values = {}
    for name, v in (("padding", padding), ("target_padding", target_padding)):
        try:
            fv = float(v)
        except (TypeError, ValueError):
            fv = np.nan
        if isinstance(v, bool) or not np.isfinite(fv) or fv < 0:
            raise ValueError(f"{name} must be a number >= 0 (m), got {excerpt(v)}")
        values[name] = fv
    padding, target_padding = values["padding"], values["target_padding"]
    names = checker.obstacle_names
    if target_object is not None and target_object not in names:
        raise ValueError(f"target_object {target_object!r} is not an obstacle of the scene; "
                         f"its obstacles are {names}")
    target, source, target_d = target_object, "target_object", None
    if target is None and goal is not None:
        (target, target_d), source = _grasped(checker, goal), "goal hand"
    elif target is None and target_point is not None:
        target, source = nearest_obstacle(checker, target_point), "target_point"
    if target is None:
        source = "none"
    pad = np.full((len(checker.geometry_links), len(names)), padding)
    relaxed = []
    if target is not None:
        t = names.index(target)
        pad[checker.geometry_is_hand, t] = target_padding
        if goal is not None:  # the goal's distances to the target (the grasp test's, when it chose it)
            d = target_d if target_d is not None else \
                checker.geometry_clearance(np.asarray(goal, float)[None], checker.padding_only(target))[0][0]
            for g in np.nonzero(d < pad[:, t])[0]:
                pad[g, t] = 0.5 * max(float(d[g]), 0.0)
                relaxed.append((checker.geometry_links[g], target, float(pad[g, t])))
    pad[static_geometries(checker)] = 0.0
    return Margins(padding, target_padding, target, pad, relaxed, source)
