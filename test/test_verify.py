# SPDX-License-Identifier: BSD-3-Clause
"""The independent verifier (method/verify.py) on failed and broken plans."""
import pytest

from hand_arm_planning.method.planner import HandArmPlanner
from hand_arm_planning.method.verify import verify_plan


@pytest.fixture(scope="module")
def planner(system):
    return HandArmPlanner(system)


def test_failed_plan_with_a_bad_pmd_file_is_reported_not_raised(planner, system, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: nonsense\n")
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    r = planner.plan(start, goal, pmd_file=str(bad))
    assert not r.success and r.failure_reason == "invalid_request"
    assert verify_plan(system, r, start, goal) == [f"plan failed: invalid_request: {r.message}"]
    # A successful result whose pmd_file cannot be read: a problem naming the file, no crash.
    ok = planner.plan(start, goal, seed=3, max_time=60)
    assert ok.success
    ok.config = dict(ok.config, pmd_file=str(bad))
    problems = verify_plan(system, ok, start, goal)
    assert len(problems) == 1 and "bad.yaml" in problems[0] and "cannot be loaded" in problems[0]
