# SPDX-License-Identifier: BSD-3-Clause
"""Post-processing of a path's edges (after OMPL's PathSimplifier: the path is found, then
improved): `refine_ends` grades each edge's first and last segment so that at the path's
corners (waypoints) consecutive points are close and a controller's cubic or quintic
interpolation strays little from the certified segments (docs/safety.md). The paper's
shortcut smoothing is planning/prm.py's (smooth_path, smooth_path_lazy)."""
from __future__ import annotations

import numpy as np

from hand_arm_planning.method.state_space import Edge


def refine_ends(edges, validate_many, levels: int = 4) -> list[bool]:
    """Grade valid edges' first and last segments: insert points at 1/2, 1/4, ...,
    1/2^levels of them (on each edge's interpolation, `Edge.refine`). Only the two refined
    segments are certified again, by validate_many(list of Edge) -> list of bool (the rest of
    an edge already is), all edges' in one batch; an edge whose refined segments fail keeps
    its points. An edge graded before (a kept roadmap's, `Edge.ends_refined`) is left as it
    is. Returns, per edge, whether points were added."""
    pieces, plans = [], []
    for edge in edges:
        plans.append(None)
        if edge.status != "valid" or edge.refine is None or len(edge.points) < 2 or levels < 1 \
                or getattr(edge, "ends_refined", 0) >= levels:
            continue
        q, t = edge.points, edge.params
        frac = 0.5 ** np.arange(1, levels + 1)
        t_lo = t[0] + frac[::-1] * (t[1] - t[0])
        t_hi = t[-1] - frac * (t[-1] - t[-2])
        new_lo = edge.refine(t_lo, np.repeat(q[:1], levels, 0), np.repeat(q[1:2], levels, 0))
        new_hi = edge.refine(t_hi, np.repeat(q[-2:-1], levels, 0), np.repeat(q[-1:], levels, 0))
        if new_lo is None or new_hi is None:
            continue
        if len(q) == 2:  # one segment: both gradings in it, in order
            pts = np.concatenate([q[:1], new_lo, new_hi, q[-1:]])
            params = np.concatenate([t[:1], t_lo, t_hi, t[-1:]])
            keep = np.concatenate([[True], np.diff(params) > 0])
            parts = [(pts[keep], params[keep])]
        else:
            parts = [(np.concatenate([q[:1], new_lo, q[1:2]]), np.concatenate([t[:1], t_lo, t[1:2]])),
                     (np.concatenate([q[-2:-1], new_hi, q[-1:]]), np.concatenate([t[-2:-1], t_hi, t[-1:]]))]
        plans[-1] = (edge, len(pieces), len(parts))
        pieces += [Edge(p, 0.0, edge.constrained, params=pt, refine=edge.refine) for p, pt in parts]
    ok = validate_many(pieces) if pieces else []
    added = []
    for plan in plans:
        if plan is None or not all(ok[plan[1]:plan[1] + plan[2]]):
            added.append(False)
            continue
        edge, first, count = plan
        if count == 1:
            edge.points, edge.params = pieces[first].points, pieces[first].params
        else:
            lo, hi = pieces[first], pieces[first + 1]
            edge.points = np.concatenate([lo.points[:-1], edge.points[1:-1], hi.points[1:]])
            edge.params = np.concatenate([lo.params[:-1], edge.params[1:-1], hi.params[1:]])
        edge.ends_refined = levels
        added.append(True)
    return added
