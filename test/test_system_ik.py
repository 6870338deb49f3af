"""The arm IK through the system: world palm poses, the scene's base, the URDF limits."""
import numpy as np


def test_palm_pose_round_trip_in_scene(system):
    m = system.model
    rng = np.random.default_rng(5)
    qs = rng.uniform(m.lower, m.upper, (300, m.dof))
    palms = system.palm_pose(qs)
    for q, palm in zip(qs, palms):
        sols = system.arm_solutions(palm, q)
        assert len(sols) >= 1
        assert np.abs(sols[0] - q[system.arm_index]).max() < 1e-7  # nearest first with q_ref
        full = np.tile(q, (len(sols), 1))
        full[:, system.arm_index] = sols
        assert np.abs(system.palm_pose(full) - palm).max() < 1e-9


def test_goal_palm_reachable_and_unreachable(system):
    goal = system.scene.configuration("goal")
    palm = system.palm_pose(goal)
    assert len(system.arm_solutions(palm)) >= 1
    far = palm.copy()
    far[:3, 3] += [3.0, 0, 0]
    assert system.arm_solutions(far).shape == (0, 6)
