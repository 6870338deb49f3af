# SPDX-License-Identifier: BSD-3-Clause
"""The hand-arm motion validator (OMPL's MotionValidator): is the motion along an edge of the
state space (method/state_space.py) safe? Certification is the collision checker's
(`CollisionChecker.motion_validator(margins).certify_edges`, robot/edges.py): an edge is valid
only when every straight joint-space segment between its points is certified to keep the
safety margins (distance queries at the points and a bound on how far any point of each link
moves along the segment, conservative advancement), the failing segments split on the edge's
interpolation until they pass or a point breaks a margin. This module adds what the planners
need around it: the verdict cached on the edge (`edge.status`, its points gaining the inserted
ones), many edges in one batch, a cheap probe before an edge is even interpolated, and counts.
"""
from __future__ import annotations

import numpy as np

from hand_arm_planning.method.state_space import EDGE_STATUSES, Edge, HandArmStateSpace
from hand_arm_planning.robot.edges import bisection_order
from hand_arm_planning.robot.margins import Margins
from hand_arm_planning.robot.validity import StateValidityChecker

# Where `probe_many` looks along an edge before it is interpolated, coarse to fine (the middle,
# the quarters, the eighths): 7 points catch 97 % of the edges certification refutes (3
# points: 90 %; two-can task).
PROBE_FRACTIONS = tuple(float(f) for f in (bisection_order(7) + 1) / 8)
_PROBE_T = np.array(PROBE_FRACTIONS)
_PROBE_T.setflags(write=False)


class HandArmMotionValidator:
    """validate / validate_many / probe_many with given margins; `validity` is the state
    validity checker with the same margins (robot/validity.py: the node test).

    collision_checks: configurations whose clearance was queried (certification and probes);
    validations: edges certified (cached answers not counted)."""

    def __init__(self, space: HandArmStateSpace, margins: Margins | None = None):
        self.space = space
        # The margins kept along every edge (None: no padding, contact-free only).
        self.certifier = space.checker.motion_validator(margins)
        self.margins = self.certifier.margins
        self.validity = StateValidityChecker(space.checker, certifier=self.certifier)
        self.probes = 0  # configurations the probes queried
        self.validations = 0

    @property
    def collision_checks(self) -> int:
        return self.certifier.checked + self.probes

    def validate(self, edge: Edge) -> bool:
        """Certify an edge; the answer is cached in edge.status."""
        return self.validate_many([edge])[0]

    def validate_many(self, edges) -> list[bool]:
        """validate() of many edges in one batch (`MotionValidator.certify_edges`: one forward
        kinematics and one distance query per stage for all of them). Cached answers are
        reused; a valid edge's points and params become the certified ones; the link poses an
        edge carried are dropped."""
        todo = []
        for e in edges:
            if e.status not in EDGE_STATUSES:
                raise ValueError(f"edge status must be one of {EDGE_STATUSES}, got {e.status!r}")
            if e.status == "unchecked":
                todo.append(e)
        self.validations += len(todo)
        if todo:
            verdicts = self.certifier.certify_edges(todo, self.space.max_points)
            for e, v in zip(todo, verdicts):
                e.link_poses = None
                e.status = "valid" if v.valid else "invalid"
                if v.valid:
                    e.points, e.params = v.points, v.params
        return [e.status == "valid" for e in edges]

    def probe_many(self, pairs, fractions=None) -> list[bool]:
        """A cheap test of edges not yet interpolated: per node pair (a, b), False when the
        interpolation a-b certainly passes through a configuration that breaks a margin or
        self-collides (at the parameters `fractions`, default PROBE_FRACTIONS); True otherwise
        (no evidence: the edge still has to be interpolated and certified). All pairs in one
        batch: one IK, one forward kinematics and one distance query.

        A probe that fails is a point of the edge's curve (`configurations_between`). The
        densified edge is the polyline through points of that curve; it could only be
        certified where a margin is broken by less than the polyline's deviation from the curve
        (refuting it then is conservative)."""
        pairs = list(pairs)
        if not pairs:
            return []
        t = _PROBE_T if fractions is None else np.asarray(fractions, float)
        q, known = self.space.configurations_between(pairs, t)
        n_known = int(known.sum())
        self.probes += n_known * len(t)
        if n_known == len(pairs):  # the common case: no boolean-index copy
            return self.validity.clear(q.reshape(-1, q.shape[2])).reshape(-1, len(t)).all(axis=1).tolist()
        clear = np.ones(len(pairs), bool)
        if n_known:
            ok = self.validity.clear(q[known].reshape(-1, q.shape[2])).reshape(-1, len(t))
            clear[known] = ok.all(axis=1)
        return clear.tolist()
