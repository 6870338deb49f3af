# SPDX-License-Identifier: BSD-3-Clause
"""The state validity checker (robot/validity.py): joint limits, collisions, safety margins."""
import numpy as np

from hand_arm_planning.robot.edges import margins_for
from hand_arm_planning.robot.validity import StateValidityChecker


def _colliding(system):
    """A configuration within the joint limits that is in collision (seeded search)."""
    m, rng = system.model, np.random.default_rng(3)
    q = rng.uniform(m.lower, m.upper, (400, m.dof))
    hit = system.checker.in_collision(q)
    assert hit.any()
    return q[np.argmax(hit)]


def test_each_reason_refused_and_named(system):
    """Limits, a collision and a broken margin are refused, and describe names which."""
    m, qs = system.model, system.scene.configuration("start")
    free = StateValidityChecker(system.checker)
    assert free.valid(qs[None]).tolist() == [True] and free.describe(qs) == ""

    out = qs.copy()
    out[0] = m.upper[0] + 0.5
    assert free.valid(out[None]).tolist() == [False]
    assert f"{m.joint_names[0]}=" in free.describe(out) and "outside" in free.describe(out)
    assert free.describe(out) == free.limit_problem(out)

    bad = _colliding(system)
    first = str(system.checker.colliding_pairs(bad)[0])
    assert free.valid(bad[None]).tolist() == [False]
    assert free.describe(bad) == f"in collision: {free.collision_problem(bad)}" and first in free.describe(bad)
    assert free.describe(bad) == system.checker.describe(bad)  # the start and goal checks' message

    padded = StateValidityChecker(system.checker, margins_for(system.checker, 0.3))
    assert padded.valid(qs[None], margins=False).tolist() == [True]
    assert padded.valid(qs[None]).tolist() == [False] and padded.clear(qs).tolist() == [False]
    text = padded.describe(qs)
    assert text.startswith("inside the safety margin (") and "mm from" in text
    assert padded.describe(qs, margins=False) == ""
    assert padded.valid(np.stack([qs, out, bad]), margins=False).tolist() == [True, False, False]
    assert len(padded.valid(np.zeros((0, m.dof)))) == 0 and len(padded.clear(np.zeros((0, m.dof)))) == 0


def test_categories_restrict_the_collision_test(system):
    """A configuration colliding only in categories left out is valid for that caller."""
    bad = _colliding(system)
    validity = StateValidityChecker(system.checker)
    cats = {p.category for p in system.checker.colliding_pairs(bad)}
    rest = tuple(c for c in system.checker.categories if c not in cats)
    if rest:
        assert validity.valid(bad[None], categories=rest, margins=False).tolist() == [True]
        assert validity.describe(bad, categories=rest, margins=False) == ""
