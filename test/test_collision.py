"""Collision checking against known answers and against brute-force fcl."""
import fcl
import numpy as np
import pytest

from hand_arm_planning.robot.collision import CollisionChecker
from hand_arm_planning.robot.scene import Obstacle, Scene
from hand_arm_planning.robot.transforms import pose_matrix


def _home(model):
    """All joints at 0 where allowed (the medium joints' range starts at 4 deg)."""
    return np.clip(np.zeros(model.dof), model.lower, model.upper)


def _scene_with(obstacles, base=None):
    return Scene(name="test", robot_base=np.eye(4) if base is None else base, obstacles=obstacles)


def _link_box_world(checker, q, link):
    """World pose and half extents of a link's (box) collision primitive."""
    g = checker._geom_names.index(link)
    return checker.geometry_poses(q[None])[0, g], checker._geom_half[g]


@pytest.mark.parametrize("gap, expected", [(-0.001, True), (0.001, False)])
def test_box_obstacle_next_to_forearm(model, gap, expected):
    q = _home(model)
    q[model.joint_index("sah_thumb_roll")] = 0.5
    empty = CollisionChecker(model, _scene_with([]))
    pose, half = _link_box_world(empty, q, "link_4")
    # An axis-aligned 0.1 m cube beside link_4's box along +x, `gap` away from its face.
    centre = pose[:3, 3] + pose[:3, 0] * (half[0] + 0.05 + gap)
    box = Obstacle("cube", "box", pose_matrix(centre), (0.1, 0.1, 0.1))
    checker = CollisionChecker(model, _scene_with([box]))
    assert bool(checker.in_collision(q[None])[0]) is expected
    pairs = checker.colliding_pairs(q)
    assert ([str(p) for p in pairs] == ["link_4 <-> cube"]) is expected


@pytest.mark.parametrize("gap, expected", [(-0.0005, True), (0.0005, False)])
def test_sphere_at_fingertip(model, gap, expected):
    q = _home(model)
    empty = CollisionChecker(model, _scene_with([]))
    g = empty._geom_names.index("sah_middle_distal_link")
    pose = empty.geometry_poses(q[None])[0, g]
    half_len = empty._geom_half[g][2]  # cylinder: axis is its local z
    centre = pose[:3, 3] + pose[:3, 2] * (half_len + 0.02 + gap)
    ball = Obstacle("ball", "sphere", pose_matrix(centre), (0.02,))
    checker = CollisionChecker(model, _scene_with([ball]))
    assert checker.is_valid(q) is (not expected)


def test_robot_base_pose_moves_the_robot(model):
    box = Obstacle("pillar", "box", pose_matrix((0, 0, 0.5)), (0.2, 0.2, 1.0))
    q = _home(model)
    assert not CollisionChecker(model, _scene_with([box])).is_valid(q)
    moved = pose_matrix((2.0, 0, 0))
    assert CollisionChecker(model, _scene_with([box], moved)).is_valid(q)


def test_hand_self_collision_known(model):
    checker = CollisionChecker(model)
    q = _home(model)
    assert checker.is_valid(q)
    # Index abducted towards the middle finger and middle towards the index: they cross.
    crossed = q.copy()
    crossed[model.joint_index("sah_index_base")] = np.radians(-15)
    crossed[model.joint_index("sah_middle_base")] = np.radians(15)
    pairs = checker.colliding_pairs(crossed)
    cats = {p.category for p in pairs}
    names = {frozenset((p.first, p.second)) for p in pairs}
    if not pairs:  # abduction alone may leave a gap: flex the index over the middle finger
        crossed[model.joint_index("sah_thumb_roll")] = np.radians(90)
        crossed[model.joint_index("sah_thumb_proximal")] = np.radians(75)
        crossed[model.joint_index("sah_thumb_medium")] = np.radians(75)
        pairs = checker.colliding_pairs(crossed)
        cats = {p.category for p in pairs}
        names = {frozenset((p.first, p.second)) for p in pairs}
    assert cats == {"hand"}
    assert all(all(n.startswith("sah_") for n in pair) for pair in names)
    assert not checker.in_collision(crossed[None], categories={"environment", "arm"})[0]
    assert checker.in_collision(crossed[None], categories={"hand"})[0]


def test_allowed_pairs_are_not_checked(model):
    q = _home(model)
    q[model.joint_index("joint_5")] = np.radians(130)  # the palm folds back onto the forearm
    plain = CollisionChecker(model)
    pairs = {frozenset((p.first, p.second)) for p in plain.colliding_pairs(q)}
    assert pairs, "expected the folded wrist to collide"
    allowed = [tuple(p) for p in pairs]
    assert CollisionChecker(model, allowed_pairs=allowed).colliding_pairs(q) == []
    with pytest.raises(ValueError, match="unknown link 'wrist'"):
        CollisionChecker(model, allowed_pairs=[("wrist", "link_1")])


def _brute_force(checker, q):
    """Every non-allowed pair through fcl with no culling at all."""
    gp = checker.geometry_poses(q[None])[0]
    objs = []
    for g, o in enumerate(checker._geom_fcl):
        o.setTransform(fcl.Transform(gp[g, :3, :3], gp[g, :3, 3]))
        objs.append(o)
    req = fcl.CollisionRequest()
    for a, b in zip(checker._self_i, checker._self_j):
        if fcl.collide(objs[a], objs[b], req, fcl.CollisionResult()):
            return True
    for o in objs:
        for ob in checker._obs_fcl:
            if fcl.collide(o, ob, req, fcl.CollisionResult()):
                return True
    return False


def test_culling_agrees_with_brute_force(system):
    m, checker = system.model, system.checker
    rng = np.random.default_rng(11)
    # Near the goal, where hand-can contacts are frequent, and all over the joint box.
    goal = system.scene.configuration("goal")
    near = goal + rng.normal(0, 0.08, (300, m.dof))
    anywhere = rng.uniform(m.lower, m.upper, (300, m.dof))
    qs = np.clip(np.concatenate([near, anywhere]), m.lower, m.upper)
    fast = checker.in_collision(qs)
    slow = np.array([_brute_force(checker, q) for q in qs])
    assert 0.05 < slow.mean() < 0.95  # both outcomes are exercised
    assert np.array_equal(fast, slow)


def test_batch_equals_single_and_bad_input(system):
    m, checker = system.model, system.checker
    rng = np.random.default_rng(12)
    qs = rng.uniform(m.lower, m.upper, (40, m.dof))
    batch = checker.valid(qs)
    assert [checker.is_valid(q) for q in qs] == list(batch)
    outside = system.scene.configuration("goal")
    outside[0] = 4.0
    assert not checker.is_valid(outside)
    assert "joint_1=4 outside" in checker.describe(outside)
    with pytest.raises(ValueError, match="expected 19"):
        checker.is_valid(np.zeros(5))
    with pytest.raises(ValueError, match="not finite at joint"):
        checker.valid(np.full((2, 19), np.inf))
    with pytest.raises(ValueError, match="unknown collision categories"):
        checker.in_collision(qs, categories={"fingers"})
