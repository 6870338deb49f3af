# SPDX-License-Identifier: BSD-3-Clause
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
    # An obstacle excluded is not checked, with or without padding; an unknown name is named.
    assert not checker.in_collision(q[None], exclude_obstacles=["cube"])[0]
    assert checker.valid(q[None], padding=0.01, exclude_obstacles=("cube",))[0]
    assert bool(checker.valid(q[None], padding=0.01)[0]) is False
    with pytest.raises(ValueError, match="exclude_obstacles: unknown obstacle 'ball'"):
        checker.valid(q[None], exclude_obstacles=("ball",))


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


# ---------------------------------------------------------------- compiled kernels vs fcl
from scipy.spatial.transform import Rotation  # noqa: E402

from hand_arm_planning.robot.kernels.fk import sincos_array  # noqa: E402
from hand_arm_planning.robot.kernels.geometry import BOX, CAPSULE, CYLINDER, SPHERE  # noqa: E402
from hand_arm_planning.robot.kernels.queries import pair_collide, pair_distance  # noqa: E402

KINDS = ("box", "cylinder", "sphere", "capsule")
PAIR_KINDS = [(a, b) for i, a in enumerate(KINDS) for b in KINDS[i:]]
# fcl's GJK-based distance (pairs without a closed form in fcl) stops early and reports the
# distance of its witness points: an upper bound that was up to 0.45 mm above the exact
# value in these tests. Ours converges to 1e-10 m (checked against independent references
# below); against fcl those pairs are compared one-sided with this slack.
FCL_GJK_PAIRS = {("box", "box"), ("box", "cylinder"), ("box", "capsule"), ("cylinder", "cylinder"),
                 ("cylinder", "capsule")}
FCL_GJK_SLACK = 1e-3
TOUCH_BAND = 1e-6  # m: boolean agreement with fcl.collide is required outside |distance| < this


def _random_shape(kind, rng):
    """(kernel code, kernel params, fcl geometry, size for the checker)."""
    if kind == "box":
        h = rng.uniform(0.005, 0.2, 3)
        return BOX, h, fcl.Box(*(2 * h))
    r, h = rng.uniform(0.005, 0.1), rng.uniform(0.005, 0.2)
    if kind == "cylinder":
        return CYLINDER, np.array([r, h, 0.0]), fcl.Cylinder(r, 2 * h)
    if kind == "capsule":
        return CAPSULE, np.array([r, h, 0.0]), fcl.Capsule(r, 2 * h)
    r = rng.uniform(0.005, 0.15)
    return SPHERE, np.array([r, 0.0, 0.0]), fcl.Sphere(r)


def _random_pose(rng, spread=0.2):
    pose = np.eye(4)
    pose[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    pose[:3, 3] = rng.uniform(-spread, spread, 3)
    return pose


def _fcl_pair(ga, pa, gb, pb):
    oa = fcl.CollisionObject(ga, fcl.Transform(pa[:3, :3], pa[:3, 3]))
    ob = fcl.CollisionObject(gb, fcl.Transform(pb[:3, :3], pb[:3, 3]))
    hit = fcl.collide(oa, ob, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
    dist = fcl.distance(oa, ob, fcl.DistanceRequest(), fcl.DistanceResult())
    return hit, dist


@pytest.mark.parametrize("kind_a, kind_b", PAIR_KINDS)
def test_primitive_pairs_agree_with_fcl(kind_a, kind_b):
    rng = np.random.default_rng(100 + PAIR_KINDS.index((kind_a, kind_b)))
    separated = touching = 0
    for _ in range(1500):
        ta, pa, ga = _random_shape(kind_a, rng)
        tb, pb, gb = _random_shape(kind_b, rng)
        Pa, Pb = _random_pose(rng), _random_pose(rng)
        hit, dist = _fcl_pair(ga, Pa, gb, Pb)
        ours = pair_distance(ta, pa, Pa, tb, pb, Pb)
        collide = pair_collide(ta, pa, Pa, tb, pb, Pb)
        # The boolean test and the distance agree with each other, and with fcl.collide.
        assert collide == (ours <= 0.0) or abs(ours) < TOUCH_BAND, (ours, collide)
        if abs(ours) >= TOUCH_BAND:
            assert collide == hit, (kind_a, kind_b, ours, dist)
        if dist > 0:
            separated += 1
            if (kind_a, kind_b) in FCL_GJK_PAIRS:
                assert ours <= dist + 1e-9 and dist - ours < FCL_GJK_SLACK, (ours, dist)
            else:
                assert abs(ours - dist) < 1e-6, (ours, dist)
        else:
            touching += 1
            assert ours <= TOUCH_BAND
        # Swapping the shapes changes nothing.
        assert pair_distance(tb, pb, Pb, ta, pa, Pa) == pytest.approx(ours, abs=1e-9)
    assert separated > 150 and touching > 150  # both outcomes exercised


def _reference_distance(kind_a, pa, Pa, kind_b, pb, Pb):
    """Independent exact distances: a convex program over points of both shapes (SLSQP with the
    exact gradients: the squared distance between two points each linear in its local coordinates),
    solved in each shape's local coordinates (cylinder and capsule axes along z)."""
    from scipy.optimize import minimize

    def cons(kind, par, sl):
        if kind == "box":
            return [], [(-par[0], par[0]), (-par[1], par[1]), (-par[2], par[2])]
        if kind == "cylinder":
            def jac(x):
                g = np.zeros(6)
                g[sl.start], g[sl.start + 1] = -2 * x[sl][0], -2 * x[sl][1]
                return g
            return [{"type": "ineq", "fun": lambda x: par[0] ** 2 - x[sl][0] ** 2 - x[sl][1] ** 2, "jac": jac}], \
                [(-par[0], par[0]), (-par[0], par[0]), (-par[1], par[1])]
        if kind == "capsule":  # the axis segment; the radius is subtracted after
            return [], [(0, 0), (0, 0), (-par[1], par[1])]
        return [], [(0, 0)] * 3

    ca, ba = cons(kind_a, pa, slice(0, 3))
    cb, bb = cons(kind_b, pb, slice(3, 6))
    Ra, Rb = Pa[:3, :3], Pb[:3, :3]

    def gap(x):
        return Ra @ x[:3] + Pa[:3, 3] - Rb @ x[3:] - Pb[:3, 3]

    def f(x):
        d = gap(x)
        return d @ d

    def grad(x):
        d = gap(x)
        return np.r_[2 * Ra.T @ d, -2 * Rb.T @ d]

    best = np.inf
    for x0 in (np.zeros(6), np.r_[np.array(ba)[:, 1] * 0.5, np.array(bb)[:, 0] * 0.5]):
        r = minimize(f, x0, jac=grad, method="SLSQP", bounds=ba + bb, constraints=ca + cb,
                     options={"ftol": 1e-16, "maxiter": 500})
        best = min(best, np.sqrt(max(r.fun, 0.0)))
    margin = (pa[0] if kind_a in ("sphere", "capsule") else 0) + (pb[0] if kind_b in ("sphere", "capsule") else 0)
    return best - margin


@pytest.mark.parametrize("kind_a, kind_b", sorted(FCL_GJK_PAIRS))
def test_gjk_distances_are_exact(kind_a, kind_b):
    """Where fcl's distance is approximate, ours against an independent convex program."""
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 150:
        ta, pa, _ = _random_shape(kind_a, rng)
        tb, pb, _ = _random_shape(kind_b, rng)
        Pa, Pb = _random_pose(rng, 0.25), _random_pose(rng, 0.25)
        ours = pair_distance(ta, pa, Pa, tb, pb, Pb)
        if ours <= 1e-4:
            continue
        ref = _reference_distance(kind_a, pa, Pa, kind_b, pb, Pb)
        assert abs(ours - ref) < 1e-6, (kind_a, kind_b, ours, ref)
        checked += 1


def test_sincos_matches_libm():
    x = np.concatenate([np.linspace(-20, 20, 200001), [0.0, np.pi / 4, np.pi / 2, -np.pi, 1e6, -3e5]])
    s, c = np.empty_like(x), np.empty_like(x)
    sincos_array(x, s, c)
    assert np.abs(s - np.sin(x)).max() < 1e-15 and np.abs(c - np.cos(x)).max() < 1e-15


def test_warm_up_compiles_every_public_kernel_of_the_kernel_modules():
    """`kernels.warmup.warm_up` reaches each module's public compiled kernels (a new process, so
    nothing else compiled them first): a kernel added to a module must be added to the warm-up,
    or the first plan compiles it. sincos_array is exposed for its test only."""
    import subprocess
    import sys

    code = """
from numba.core.registry import CPUDispatcher
from hand_arm_planning.robot.kernels import fk, geometry, grouped, motion, path_profile, queries, splines, warmup
warmup.warm_up()
modules = (fk, geometry, grouped, motion, queries, splines, path_profile)
cold = [f"{m.__name__}.{n}" for m in modules for n, k in vars(m).items()
        if isinstance(k, CPUDispatcher) and not n.startswith("_") and k.__module__ == m.__name__
        and not k.signatures and n != "sincos_array"]
public = [n for m in (fk, grouped, motion, queries) for n, k in vars(m).items()
          if isinstance(k, CPUDispatcher) and not n.startswith("_") and k.__module__ == m.__name__]
print(len(public), cold)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    count, cold = out.stdout.strip().split(" ", 1)
    assert int(count) >= 10 and cold == "[]", out.stdout


# ---------------------------------------------------------------- clearance and padding
def _probe_checker(model, obstacles):
    return CollisionChecker(model, _scene_with(obstacles))


def test_clearance_known_answer_and_names(model):
    q = _home(model)
    empty = CollisionChecker(model, _scene_with([]))
    pose, half = _link_box_world(empty, q, "link_4")
    out = []
    for gap in (0.0301, 0.05):
        centre = pose[:3, 3] + pose[:3, 0] * (half[0] + 0.05 + gap)
        out.append(Obstacle(f"cube_{gap}", "box", pose_matrix(centre, rpy=_rpy_of(pose)), (0.1, 0.1, 0.1)))
    checker = _probe_checker(model, out)
    res = checker.clearance(q)
    assert res.distance.shape == (1,)
    assert res.distance[0] == pytest.approx(0.0301, abs=2e-9)
    assert (res.link[0], res.other[0]) == ("link_4", "cube_0.0301")
    # Excluding the nearer cube finds the other; the per-primitive view agrees.
    res2 = checker.clearance(q[None], exclude_obstacles=["cube_0.0301"])
    assert res2.distance[0] == pytest.approx(0.05, abs=2e-9) and res2.other == ["cube_0.05"]
    per, nearest = checker.geometry_clearance(q[None])
    g = checker.geometry_links.index("link_4")
    assert per.shape == (1, len(checker.geometry_links)) and per[0, g] == pytest.approx(0.0301, abs=2e-9)
    assert per[0].min() == pytest.approx(res.distance[0], abs=2e-9)
    assert checker.obstacle_names[nearest[0, g]] == "cube_0.0301"
    # With a cutoff below the answer the value is only a lower bound, but at least the cutoff.
    cheap, _ = checker.geometry_clearance(q[None], cutoff=0.001)
    assert np.all(cheap[0] >= 0.001 - 2e-9) and np.all(cheap[0] <= per[0] + 1e-12)
    # Padding per (primitive, obstacle), and obstacles left out with +inf.
    padded, _ = checker.geometry_clearance(q[None], padding=checker.padding_matrix(0.01, ["cube_0.05"]))
    assert padded[0, g] == pytest.approx(0.0201, abs=2e-9)
    # Padding: the cube 30.1 mm away is hit with 31 mm of padding, not with 30 mm.
    assert not checker.in_collision(q[None], padding=0.030)[0]
    assert checker.in_collision(q[None], padding=0.031)[0]
    assert not checker.in_collision(q[None], padding=0.031, obstacle_padding={"cube_0.0301": 0.0})[0]
    with pytest.raises(ValueError, match="unknown obstacle 'nope'"):
        checker.clearance(q, exclude_obstacles=["nope"])
    with pytest.raises(ValueError, match="padding"):
        checker.in_collision(q[None], padding=-1.0)


def _rpy_of(pose):
    return Rotation.from_matrix(pose[:3, :3]).as_euler("xyz")


def test_clearance_agrees_with_fcl_on_the_scene(system):
    """Minimum distance to the environment over random configurations against brute-force
    fcl.distance over every primitive-obstacle pair (fcl's slack on curved pairs)."""
    m, checker = system.model, system.checker
    rng = np.random.default_rng(5)
    goal = system.scene.configuration("goal")
    qs = np.clip(np.concatenate([goal + rng.normal(0, 0.05, (60, m.dof)), rng.uniform(m.lower, m.upper, (60, m.dof))]),
                 m.lower, m.upper)
    res = checker.clearance(qs)
    gps = checker.geometry_poses(qs)
    per = checker.geometry_clearance(qs)[0]
    for k in range(len(qs)):
        ref, where = np.inf, None
        for g, obj in enumerate(checker._geom_fcl):
            obj.setTransform(fcl.Transform(gps[k, g, :3, :3], gps[k, g, :3, 3]))
            for o, ob in enumerate(checker._obs_fcl):
                d = fcl.distance(obj, ob, fcl.DistanceRequest(), fcl.DistanceResult())
                if d < ref:
                    ref, where = d, (checker._geom_names[g], checker.obstacle_names[o])
        if ref > 0:
            assert res.distance[k] <= ref + 1e-9 and ref - res.distance[k] < FCL_GJK_SLACK
            # fcl's value comes from witness points, so it is never below the exact distance.
            if ref - res.distance[k] < 1e-9:
                assert (res.link[k], res.other[k]) == where
        else:
            assert res.distance[k] <= TOUCH_BAND
        assert per[k].min() == pytest.approx(res.distance[k], abs=2e-9)
    assert (res.distance > 0).any() and (res.distance <= 0).any()


def test_self_clearance_matches_pairs(system):
    m, checker = system.model, system.checker
    rng = np.random.default_rng(8)
    qs = rng.uniform(m.lower, m.upper, (200, m.dof))
    res = checker.clearance(qs, categories=("arm", "hand", "hand_arm"))
    colliding = checker.in_collision(qs, categories=("arm", "hand", "hand_arm"))
    agree = (res.distance <= 0) == colliding
    assert agree[np.abs(res.distance) >= TOUCH_BAND].all()
    assert colliding.any() and (~colliding).any()
    k = int(np.argmax(res.distance <= 0))
    pair = {res.link[k], res.other[k]}
    assert pair in [{p.first, p.second} for p in checker.colliding_pairs(qs[k])]
    # The per-pair view: its minimum is the clearance.
    per_pair = checker.self_clearance(qs)
    assert per_pair.shape == (len(qs), len(checker.self_pairs))
    assert np.allclose(per_pair.min(axis=1), res.distance, atol=2e-9)


def test_fixed_base_distances_are_computed_once_and_agree_with_every_configuration(system):
    """A base no joint moves keeps its distance to each obstacle in every configuration: the
    checker computes it once (`_fixed_distances`), and the clearances it gives are those of
    computing it at each configuration; a world with the floor moved gets its own."""
    from hand_arm_planning.robot.kernels.queries import env_clearance_batch

    checker, m = system.checker, system.model
    fixed = checker._fixed_distances()
    static = np.flatnonzero(checker.geometry_is_static)
    assert len(static) and np.all(fixed[static] >= 0) and np.all(np.delete(fixed, static, axis=0) == -1)
    rng = np.random.default_rng(12)
    qs = rng.uniform(m.lower, m.upper, (60, m.dof))
    gp = checker.geometry_poses(qs)
    pad = checker.padding_matrix(0.005)
    for cutoff in (np.inf, 0.003, 1e-9):
        cut = np.full((len(qs), gp.shape[1]), cutoff)
        env, nearest = checker.geometry_clearance(geometry_poses=gp, padding=pad, cutoff=cut)
        ref, ref_nearest = np.empty_like(env), np.empty_like(nearest)
        env_clearance_batch(gp, checker._geom_type, checker._geom_par, checker._geom_radius, checker._obs_type,
                            checker._obs_par, checker._obs_pose, checker._obs_radius, pad, cut,
                            np.full_like(fixed, -1.0), ref, ref_nearest)
        ref -= checker.DISTANCE_TOLERANCE
        moving = ~checker.geometry_is_static
        assert np.array_equal(env[:, moving], ref[:, moving])
        exact = ref < cut - checker.DISTANCE_TOLERANCE  # below the cutoff both are exact
        assert np.allclose(env[exact], ref[exact], atol=1e-12)
        assert np.all(env[~exact] >= cut[~exact] - checker.DISTANCE_TOLERANCE - 1e-12)  # above: bounds >= it
    floor = next(o for o in system.scene.obstacles if o.name == "floor")
    lower = Obstacle("floor", floor.type, floor.pose @ pose_matrix((0.0, 0.0, -0.05)), floor.size)
    moved = checker.with_obstacles([lower if o.name == "floor" else o for o in system.scene.obstacles])
    o = moved.obstacle_names.index("floor")
    assert np.allclose(moved._fixed_distances()[static, o], fixed[static, o] + 0.05, atol=1e-9)


def test_margins_kept_agrees_with_the_clearances(system, task):
    """The compiled point test (`margins_kept`: forward kinematics, margins and self pairs in
    one pass) says what the clearances at the contact cutoff say, for configurations near
    the grasp (inside and outside the margins) and anywhere in the limits."""
    from hand_arm_planning.robot.edges import CONTACT
    from hand_arm_planning.robot.margins import margins_for

    checker, m = system.checker, system.model
    _, goal = task
    rng = np.random.default_rng(13)
    near = np.clip(goal + rng.normal(0.0, 0.02, (300, m.dof)), m.lower, m.upper)
    anywhere = rng.uniform(m.lower, m.upper, (200, m.dof))
    for padding in (0.0, 0.005, 0.03):
        pad = margins_for(checker, padding, 0.0, None, goal=goal).matrix
        for qs in (near, anywhere):
            env = checker.geometry_clearance(qs, padding=pad, cutoff=CONTACT)[0]
            slf = checker.self_clearance(qs, cutoff=CONTACT)
            expected = (env > 0).all(axis=1) & (slf > 0).all(axis=1)
            kept = checker.margins_kept(qs, pad, CONTACT)
            assert np.array_equal(kept, expected)
            assert expected.any() and (~expected).any()
            for categories in (("environment", "arm", "hand_arm"), ("hand",), ("environment",)):
                both = checker.margins_kept(qs, pad, CONTACT, collision_categories=categories)
                assert np.array_equal(both, ~checker.in_collision(qs, categories) & expected)
    with pytest.raises(ValueError, match="padding"):
        checker.margins_kept(near, np.zeros(3), CONTACT)


# ---------------------------------------------------------------- world updates and meshes
def test_with_obstacles_shares_the_robot(system):
    checker = system.checker
    goal = system.scene.configuration("goal")
    table = next(o for o in system.scene.obstacles if o.name == "table")
    only_table = checker.with_obstacles([table])
    assert only_table.obstacle_names == ["table"]
    assert only_table._geom_fcl is checker._geom_fcl and only_table._fcl_lock is checker._fcl_lock
    assert checker.obstacle_names == [o.name for o in system.scene.obstacles]  # unchanged
    rng = np.random.default_rng(9)
    many = [Obstacle(f"ball_{i}", "sphere", pose_matrix(rng.uniform(-1, 1, 3) + (0, 0, 2.5)), (0.05,))
            for i in range(100)]
    crowded = checker.with_obstacles(list(system.scene.obstacles) + many)
    qs = np.clip(goal + rng.normal(0, 0.1, (50, system.model.dof)), system.model.lower, system.model.upper)
    assert np.array_equal(crowded.in_collision(qs), checker.in_collision(qs))  # the balls are far above
    with pytest.raises(ValueError, match="unique"):
        checker.with_obstacles([table, table])


def test_mesh_obstacle_goes_through_fcl(model, tmp_path):
    import trimesh

    q = _home(model)
    empty = CollisionChecker(model, _scene_with([]))
    pose, half = _link_box_world(empty, q, "link_4")
    path = tmp_path / "cube.stl"
    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(path)
    results = {}
    for gap in (-0.002, 0.002):
        centre = pose[:3, 3] + pose[:3, 0] * (half[0] + 0.05 + gap)
        mesh = Obstacle("mesh_cube", "mesh", pose_matrix(centre, rpy=_rpy_of(pose)), (), str(path))
        checker = CollisionChecker(model, _scene_with([mesh]))
        results[gap] = (checker.is_valid(q), checker.colliding_pairs(q), checker.clearance(q).distance[0])
    assert results[0.002][0] and results[0.002][1] == []
    assert results[0.002][2] == pytest.approx(0.002, abs=1e-6)
    assert not results[-0.002][0] and [str(p) for p in results[-0.002][1]] == ["link_4 <-> mesh_cube"]
    assert results[-0.002][2] <= 0


def test_concurrent_checks_agree(system):
    """The kernels keep no shared state: threads checking at once get the serial answers."""
    from concurrent.futures import ThreadPoolExecutor

    m, checker = system.model, system.checker
    rng = np.random.default_rng(13)
    batches = [rng.uniform(m.lower, m.upper, (200, m.dof)) for _ in range(8)]
    serial = [(checker.in_collision(b), checker.clearance(b).distance) for b in batches]
    with ThreadPoolExecutor(4) as pool:
        parallel = list(pool.map(lambda b: (checker.in_collision(b), checker.clearance(b).distance), batches))
    for (c0, d0), (c1, d1) in zip(serial, parallel):
        assert np.array_equal(c0, c1) and np.array_equal(d0, d1)


def test_geometry_poses_from_links_equals_geometry_poses(system):
    m, checker = system.model, system.checker
    q = np.random.default_rng(14).uniform(m.lower, m.upper, (30, m.dof))
    lp = checker.link_poses(q)
    ref = lp[:, checker._geom_link] @ checker._geom_box_origin
    assert np.abs(checker.geometry_poses_from_links(lp) - ref).max() < 1e-14
    assert np.array_equal(checker.geometry_poses_from_links(lp), checker.geometry_poses(q))
    with pytest.raises(ValueError, match="link_poses must have shape"):
        checker.geometry_poses_from_links(lp[:, :3])


def test_compiled_motion_bounds_match_numpy(system):
    """edges.MotionBound.bounds (compiled) against its numpy reference on random paths."""
    from hand_arm_planning.robot.edges import MotionBound

    m, checker = system.model, system.checker
    bound = MotionBound(checker)
    rng = np.random.default_rng(15)
    for scale in (0.01, 0.3):
        a, b = rng.uniform(m.lower, m.upper, (2, m.dof))
        q = a + np.linspace(0, 1, 40)[:, None] * (b - a) * scale
        lp = checker.link_poses(q)
        gp = checker.geometry_poses_from_links(lp)
        world, rel = bound.bounds(q, lp, gp)
        ref_world, ref_rel = bound.bounds_reference(q, lp, gp)
        assert world.shape == ref_world.shape and rel.shape == ref_rel.shape
        assert np.abs(world - ref_world).max() < 1e-10 and np.abs(rel - ref_rel).max() < 1e-10  # sqrt round-off
        assert world.max() > 0
    one = bound.bounds(q[:1], lp[:1], gp[:1])
    assert one[0].shape == (0, len(checker.geometry_links))


def test_primitive_pairs_over_scales():
    """Sizes and distances from 0.1 mm to 10 m (every type pair mixed): the boolean test
    agrees with fcl.collide and with the sign of our distance. (Beyond aspect ratios of about
    1e8, e.g. a 1 nm thin 1 km wide box, GJK's distance may stop early: not supported.)"""
    rng = np.random.default_rng(21)
    fcl_geom = (lambda p: fcl.Box(*(2 * p)), lambda p: fcl.Cylinder(p[0], 2 * p[1]),
                lambda p: fcl.Sphere(p[0]), lambda p: fcl.Capsule(p[0], 2 * p[1]))
    for i in range(2000):
        ta, tb = (int(t) for t in rng.integers(0, 4, 2))
        pa, pb = 10.0 ** rng.uniform(-4, 1, 3), 10.0 ** rng.uniform(-4, 1, 3)
        spread = 10.0 ** rng.uniform(-4, 1)
        Pa, Pb = _random_pose(rng, spread), _random_pose(rng, spread)
        ours = pair_distance(ta, pa, Pa, tb, pb, Pb)
        collide = pair_collide(ta, pa, Pa, tb, pb, Pb)
        oa = fcl.CollisionObject(fcl_geom[ta](pa), fcl.Transform(Pa[:3, :3], Pa[:3, 3]))
        ob = fcl.CollisionObject(fcl_geom[tb](pb), fcl.Transform(Pb[:3, :3], Pb[:3, 3]))
        if abs(ours) >= TOUCH_BAND:
            assert collide == (ours <= 0.0), (ta, tb, ours)
            assert collide == (fcl.collide(oa, ob, fcl.CollisionRequest(), fcl.CollisionResult()) > 0), (ta, tb, ours)


def test_compiled_displacement_bound_matches_numpy(system):
    """displacement_bound (compiled) against the formula in numpy, on a random walk."""
    ch, m = system.checker, system.model
    rng = np.random.default_rng(5)
    q = np.clip(system.scene.configuration("goal") + np.cumsum(rng.normal(0, 0.05, (40, m.dof)), axis=0),
                m.lower, m.upper)
    gp = ch.geometry_poses(q)
    dc = np.linalg.norm(np.diff(gp[:, :, :3, 3], axis=0), axis=-1)
    rel = np.einsum("ngji,ngjk->ngik", gp[:-1, :, :3, :3], gp[1:, :, :3, :3])
    angle = np.arccos(np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1) / 2, -1, 1))
    want = (dc + angle * ch.geometry_radius).max(axis=1)
    assert np.allclose(ch.displacement_bound(q), want, atol=1e-12)
    assert np.allclose(ch.displacement_bound(geometry_poses=gp), want, atol=1e-12)
    assert ch.displacement_bound(q[:1]).shape == (0,)
    with pytest.raises(ValueError, match="geometry_poses must have shape"):
        ch.displacement_bound(geometry_poses=gp[:, :3])


def test_motion_bound_is_shared_by_worlds_and_does_not_keep_them_alive(system):
    """One MotionBound per robot: the checkers with_obstacles makes share it; a world that is
    dropped is freed (a cache keyed by checker once kept every world of a node alive)."""
    import gc
    import weakref

    from hand_arm_planning.robot.edges import EdgeCertifier, motion_bound_for

    ch = system.checker
    bound = ch.motion_bound
    world = ch.with_obstacles(list(system.scene.obstacles)[:1])
    assert world.motion_bound is bound and motion_bound_for(world) is bound
    assert EdgeCertifier(world).bound is bound
    ref = weakref.ref(world)
    del world
    gc.collect()
    assert ref() is None


def test_min_clearance_over_a_path_matches_the_per_configuration_minimum(system):
    """min_clearance (one branch and bound over the whole sequence) gives the minimum, the
    pair and the first index of `clearance`'s per-configuration values."""
    m, checker = system.model, system.checker
    rng = np.random.default_rng(31)
    names = checker.obstacle_names
    for trial in range(6):
        a, b = rng.uniform(m.lower, m.upper, (2, m.dof))
        q = a + np.linspace(0, 1, 60)[:, None] * (b - a)
        for kw in ({}, {"exclude_obstacles": [names[0]]}, {"exclude_obstacles": names[1:]},
                   {"categories": ("environment", "hand", "arm", "hand_arm")}):
            ref = checker.clearance(q, **kw)
            d, link, other, k = checker.min_clearance(q, **kw)
            i = int(np.argmin(ref.distance))
            assert abs(d - ref.distance[i]) < 1e-12 and k == i  # the same exact distances
            assert (link, other) == (ref.link[i], ref.other[i]) and link != ""
    assert checker.min_clearance(q, exclude_obstacles=names) == (np.inf, "", "", -1)


def test_mesh_clearance_is_exact_below_the_cutoff_and_a_bound_above(system, tmp_path):
    """A mesh obstacle's distances come from fcl only where its bounding box may be nearer than
    the cutoff: below the cutoff the values equal the exact ones (no cutoff), above it they are
    lower bounds at least the cutoff."""
    import trimesh

    from hand_arm_planning.robot.margins import margins_for

    stl = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=1, radius=0.05).export(stl)
    goal = system.scene.configuration("goal")
    palm = system.kinematics.palm_pose(goal[None])[0]
    ball = Obstacle("ball", "mesh", pose_matrix(palm[:3, 3] + palm[:3, 0] * 0.12), (), str(stl))
    world = system.with_obstacles([ball])
    rng = np.random.default_rng(3)
    m = system.model
    qs = np.clip(goal + rng.normal(0, 0.08, (40, m.dof)), m.lower, m.upper)
    exact = world.checker.geometry_clearance(qs)[0]
    assert np.isfinite(exact).all() and (exact < 0.02).any() and (exact > 0.05).any()
    for cutoff in (0.005, 0.02, 0.05):
        fast = world.checker.geometry_clearance(qs, cutoff=cutoff)[0]
        below = exact < cutoff
        np.testing.assert_allclose(fast[below], exact[below], atol=1e-12)
        assert np.all(fast[~below] >= cutoff - 1e-9) and np.all(fast[~below] <= exact[~below] + 1e-12)
    # The compiled point test leaves meshes to fcl: the motion validator's point test then
    # asks the clearances, and a margin around the ball refutes what it should.
    pad = world.checker.padding_matrix(0.03)
    assert world.checker.margins_kept(qs, pad, 1e-9) is None
    ok = world.checker.motion_validator(margins_for(world.checker, 0.03)).points_ok(qs)
    touching = (world.checker.self_clearance(qs, cutoff=1e-9) <= 0).any(axis=1)
    assert np.array_equal(ok, (exact > 0.03).all(axis=1) & ~touching)
    assert ok.any() and (~ok).any()


@pytest.mark.parametrize("kind", ["sphere", "mesh"])
def test_environment_geometries_limit_the_primitives_checked_against_the_obstacles(system, tmp_path, kind):
    """in_collision / valid with environment_geometries: an obstacle touching only the hand is a
    collision for the whole robot and none for the arm alone (primitives and meshes alike)."""
    import trimesh

    goal = system.scene.configuration("goal")
    palm = system.kinematics.palm_pose(goal[None])[0]
    at = (palm @ np.array([0.073, -0.033, 0.17, 1.0]))[:3]  # where the goal's fingers hold the can
    if kind == "mesh":
        stl = tmp_path / "ball.stl"
        trimesh.creation.icosphere(subdivisions=1, radius=0.045).export(stl)
        ball = Obstacle("ball", "mesh", pose_matrix(at), (), str(stl))
    else:
        ball = Obstacle("ball", "sphere", pose_matrix(at), (0.045,))
    checker = system.with_obstacles([ball]).checker
    arm = ~checker.geometry_is_hand
    assert checker.in_collision(goal[None])[0]
    assert not checker.in_collision(goal[None], environment_geometries=arm)[0]
    assert not checker.valid(goal[None])[0] and checker.valid(goal[None], environment_geometries=arm)[0]
    # The arm alone is still checked: an obstacle on the forearm is a collision for it.
    elbow = checker.geometry_poses(goal[None])[0, checker.geometry_links.index("link_4"), :3, 3]
    other = system.with_obstacles([Obstacle("block", "sphere", pose_matrix(elbow), (0.03,))]).checker
    assert other.in_collision(goal[None], environment_geometries=arm)[0]


@pytest.mark.parametrize("kind, size", [("sphere", (0.035,)), ("box", (0.05, 0.06, 0.08)),
                                        ("cylinder", (0.0317, 0.12)), ("mesh", ())])
def test_group_clearance_is_the_minimum_over_each_groups_primitives(system, kind, size, tmp_path):
    """The closing's per-finger query (the hand moved by frames, each finger's clearance to one
    obstacle, the fingers a touching pair blocks; what no selected primitive needs only bounded)
    against geometry_clearance and self_clearance asked everything, on random hands around an
    object in front of the palm (a mesh goes through fcl, the others through one compiled pass)."""
    import trimesh

    from hand_arm_planning.method.pick import fingers

    kin, m = system.kinematics, system.model
    rng = np.random.default_rng(21)
    n = 300
    q = np.tile(_home(m), (n, 1))
    q[:, kin.hand_index] = rng.uniform(m.lower[kin.hand_index], m.upper[kin.hand_index], (n, len(kin.hand_index)))
    palm = kin.palm_pose(q[:1])[0]
    centre = palm[:3, 3] + 0.07 * palm[:3, 2]
    mesh = None
    if kind == "mesh":
        mesh = str(tmp_path / "ball.stl")
        trimesh.creation.icosphere(subdivisions=1, radius=0.035).export(mesh)
        n = 60  # fcl: slower
        q = q[:n]
    target = Obstacle("target", kind, pose_matrix(centre, [0.3, 0.2, 0.1]), size, mesh)
    world = system.with_obstacles([target])
    checker = world.checker
    frames = np.tile(np.eye(4), (n, 1, 1))  # small turns about the palm and shifts
    frames[:, :3, :3] = Rotation.from_rotvec(rng.uniform(-0.4, 0.4, (n, 3))).as_matrix()
    frames[:, :3, 3] = palm[:3, 3] - frames[:, :3, :3] @ palm[:3, 3] + rng.uniform(-0.03, 0.03, (n, 3))
    group = np.full(len(checker.geometry_links), -1)
    hand_fingers = fingers(world)
    for f, finger in enumerate(hand_fingers):
        group[finger.geometries] = f
    pa, pb = checker.self_pair_indices()
    pairs = np.flatnonzero((group[pa] >= 0) | (group[pb] >= 0))
    select = rng.random((n, len(group))) < 0.5
    cut = 0.008
    d1, a1 = checker.group_clearance(q, "target", group, select, cut, frames=frames, pairs=pairs)
    assert d1.shape == a1.shape == (n, len(hand_fingers))
    # The reference: every primitive's clearance and every pair's distance, exact below the cutoff.
    gp = frames[:, None] @ checker.geometry_poses(q)
    every = checker.geometry_clearance(geometry_poses=gp, padding=checker.padding_only("target"), cutoff=cut)[0]
    touching = checker.self_clearance(geometry_poses=gp, pairs=pairs, cutoff=1e-9) <= 0
    for f in range(len(hand_fingers)):
        mine = select & (group == f)
        has = mine.any(axis=1)
        best = np.where(mine, every, np.inf).min(axis=1)
        blocked = has & touching[:, (group[pa[pairs]] == f) | (group[pb[pairs]] == f)].any(axis=1)
        assert (d1[blocked, f] == -1.0).all() and (d1[~blocked & has, f] > -1.0).all()
        near = ~blocked & has & (best < cut)
        assert np.allclose(d1[near, f], best[near], atol=1e-12)
        assert (every[near, a1[near, f]] == best[near]).all() and mine[near, a1[near, f]].all()
        far = ~blocked & has & (best >= cut)
        assert (d1[far, f] >= cut - 1e-9).all()
        assert np.isinf(d1[~has, f]).all() and (a1[~has, f] == -1).all()
    # Every case is there: blocked fingers, fingers within the cutoff (touching too), beyond it.
    assert (d1 == -1.0).any() and ((d1 > -1.0) & (d1 < cut)).any() and ((d1 > -1.0) & (d1 <= 0)).any()
    assert ((d1 >= cut) & np.isfinite(d1)).any() and np.isinf(d1).any()
    with pytest.raises(ValueError, match="unknown obstacle 'nothing'"):
        checker.group_clearance(q, "nothing", group, select, cut)
