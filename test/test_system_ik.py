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


def test_a_urdf_with_another_arm_is_refused(tmp_path):
    import pytest

    from hand_arm_planning.resources import data_path
    from hand_arm_planning.robot.system import load_system

    text = data_path("urdf/tx90_sah.urdf").read_text()
    assert 'xyz="0 0 0.425"' in text  # joint_5's origin: the forearm length
    other = tmp_path / "long_forearm.urdf"
    other.write_text(text.replace('xyz="0 0 0.425"', 'xyz="0 0 0.45"', 1))
    with pytest.raises(ValueError, match="is not the Staubli TX90"):
        load_system(urdf=other)
