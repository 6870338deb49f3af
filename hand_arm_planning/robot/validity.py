# SPDX-License-Identifier: BSD-3-Clause
"""The state validity checker (OMPL's StateValidityChecker): is a configuration a valid state?

Valid means three things, tested in this order (cheapest first) and named in this order by
`describe`:
- within the joint limits (`RobotModel.within_limits`);
- collision-free (`CollisionChecker.valid`, with the collision categories the caller asks,
  e.g. without the hand's own pairs for finger samples that the finger sampler already
  checked);
- keeping the safety margins (`MotionValidator.points_ok`, robot/edges.py: the padded
  clearance to every obstacle above zero, no checked self pair touching).

The planners' samplers, the pocket escape, the start and goal checks and the verifier ask this
one checker; edges are the motion validator's (robot/edges.py).
"""
from __future__ import annotations

import numpy as np

from hand_arm_planning.robot.collision import CATEGORIES
from hand_arm_planning.robot.edges import CONTACT


class StateValidityChecker:
    """Joint limits, collisions and the safety margins of configurations.

    checker: the CollisionChecker; margins (robot.margins.Margins, None: margin 0, contact-free
    only) or certifier (the checker's MotionValidator, whose margins are then the ones kept).
    """

    def __init__(self, checker, margins=None, certifier=None):
        self.checker, self.model = checker, checker.model
        self._margins, self._certifier = margins, certifier

    @property
    def certifier(self):
        """The motion validator whose point test gives the margins (built when first asked)."""
        if self._certifier is None:
            self._certifier = self.checker.motion_validator(self._margins)
        return self._certifier

    @property
    def margins(self):
        """The safety margins kept (robot.margins.Margins)."""
        return self.certifier.margins

    # ------------------------------------------------------------------ batches
    def valid(self, q, categories=CATEGORIES, margins: bool = True) -> np.ndarray:
        """(n,) True where a configuration of q (n, dof) is within the joint limits, free of
        collision in `categories` and (margins=True) keeps every safety margin."""
        if margins:  # both tests from one forward kinematics where it can (no meshes)
            q = self.model.check_configuration(q, batch=True)
            both = self.checker.margins_kept(q, self.certifier.pad, CONTACT, collision_categories=categories)
            if both is not None:
                return self.model.within_limits(q) & both
        ok = self.checker.valid(q, categories=categories)
        if margins and ok.any():
            ok[ok] = self.clear(np.asarray(q, float)[ok])
        return ok

    def clear(self, q) -> np.ndarray:
        """(n,) True where a configuration of q (n, dof) keeps every safety margin and no
        checked self pair touches (the margins alone: joint limits not tested)."""
        q = np.atleast_2d(np.asarray(q, float))
        if len(q) == 0:
            return np.zeros(0, bool)
        return self.certifier.points_ok(q)

    # ------------------------------------------------------------------ one configuration
    def describe(self, q, categories=CATEGORIES, margins: bool = True) -> str:
        """'' for a valid configuration (dof,), else why not: the joints outside their
        limits and the colliding pairs ('...; in collision: a <-> b'), else (margins=True)
        the margin broken ('inside the safety margin (<margins>): <link> is ... from ...')."""
        problems = self.model.limit_violations(q)
        pairs = self.collision_problem(q, categories)
        if pairs:
            problems.append(f"in collision: {pairs}")
        if problems or not margins:
            return "; ".join(problems)
        broken = self.margin_problem(q)
        return f"inside the safety margin ({self.margins.describe()}): {broken}" if broken else ""

    def limit_problem(self, q) -> str:
        """'' or the joints of q (dof,) outside their limits."""
        return "; ".join(self.model.limit_violations(q))

    def collision_problem(self, q, categories=CATEGORIES) -> str:
        """'' or the colliding pairs of q (dof,) in `categories` ('a <-> b, c <-> d')."""
        q = self.model.check_configuration(q)
        if not self.checker.in_collision(q[None], categories)[0]:
            return ""  # the boolean test first (a plan checks its start and goal): naming pairs costs more
        return ", ".join(str(p) for p in self.checker.colliding_pairs(q, categories))

    def margin_problem(self, q) -> str:
        """'' or which primitive of q (dof,) is how close to what (the closest offence
        first): the margins' part of `describe`."""
        if self.certifier.points_ok(np.asarray(q, float)[None])[0]:
            return ""  # the boolean test first: naming every primitive's distance costs more
        return self.certifier.describe_point(q)
