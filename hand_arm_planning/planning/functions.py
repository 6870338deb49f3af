# SPDX-License-Identifier: BSD-3-Clause
"""The local-planner protocol of the planners in this package (after caelan/motion-planners:
a planner is a short function over injected callables, testable on a 2-D toy).

Nothing here knows about hands or arms: nodes are any objects, edges any objects with a
`.cost`. A planner reads the callables it needs and ignores the others:
- `sample()`: a list of new valid nodes (PRM), or one target node or None (RRT-Connect);
- `distance(keys (M, d), key (d,)) -> (M,)`, over `key(node)`: a 1-D numpy vector;
- `connect(a, b)`: an edge checked for collision, or None (the eager PRM, its smoothing);
- `interpolate(a, b)`: an unchecked edge or None (interpolation failed); `validate(edge) ->
  bool` its check, `validate_many(edges) -> list of bool` many at once (optional),
  `probe_many(pairs of nodes) -> list of bool` False where an edge not yet interpolated is
  certainly invalid (optional): the lazy PRM and RRT-Connect;
- `steer(a, target)` and `valid(node)`: RRT-Connect's step towards a target and node test;
- `label(node)`: optional hashable (or None): only nodes with equal labels (or None) are
  neighbours;
- `should_stop()`: True when the time budget is spent or the run is cancelled (e.g. a
  planning.stop.StopCondition).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable


def never() -> bool:
    """A should_stop that never stops."""
    return False


def identity(node):
    """The key of a node that is its own key (a numpy vector)."""
    return node


@dataclass(frozen=True)
class PlannerFunctions:
    """The callables a planner is given (module docstring); None: not provided."""

    distance: Callable | None = None
    sample: Callable | None = None
    should_stop: Callable[[], bool] = never
    key: Callable = identity
    connect: Callable | None = None
    interpolate: Callable | None = None
    validate: Callable | None = None
    validate_many: Callable | None = None
    probe_many: Callable | None = None
    steer: Callable | None = None
    valid: Callable | None = None
    label: Callable | None = None

    def updated(self, **changes) -> "PlannerFunctions":
        """A copy with some callables replaced."""
        return replace(self, **changes)
