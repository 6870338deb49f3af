# SPDX-License-Identifier: BSD-3-Clause
"""The KUKA LBR iiwa 14 R820 + SAH URDF (tools/generate_iiwa_urdf.py): the committed file,
the arm's kinematics against KUKA's published figures, the hand as on the TX90 and the
collision geometry (python-fcl and the package's checker)."""
import subprocess
import sys
from pathlib import Path

import fcl
import numpy as np
import pytest

from hand_arm_planning.robot.collision import CollisionChecker
from hand_arm_planning.robot.model import RobotModel

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "urdf" / "iiwa14_sah.urdf"
ARM = [f"iiwa_joint_{i}" for i in range(1, 8)]
# KUKA's specification of the LBR iiwa 14 R820, written out here rather than read from the
# script: mounting face to A2, A2 to A4, A4 to A6, A6 to the flange face [m]; per axis the
# range +- [deg], the speed [deg/s] and the maximum torque [N m].
D_A2, D_A4, D_A6, D_FLANGE = 0.360, 0.420, 0.400, 0.126
RANGES = [170, 120, 170, 120, 170, 120, 175]
SPEEDS = [85, 85, 100, 75, 130, 135, 135]
TORQUES = [320, 320, 176, 176, 110, 40, 40]


@pytest.fixture(scope="module")
def iiwa():
    return RobotModel.from_urdf(URDF)


@pytest.fixture(scope="module")
def tx90():
    return RobotModel.from_urdf(ROOT / "urdf" / "tx90_sah.urdf")


@pytest.fixture(scope="module")
def checker(iiwa):
    return CollisionChecker(iiwa, None, allowed_pairs=[])


def test_committed_urdf_matches_generator(tmp_path):
    out = tmp_path / "gen.urdf"
    subprocess.run([sys.executable, str(ROOT / "tools" / "generate_iiwa_urdf.py"), str(out)], check=True,
                   capture_output=True, timeout=120)
    assert out.read_text() == URDF.read_text()


def test_joints_and_limits_from_the_spec_sheet(iiwa, tx90):
    assert iiwa.joint_names == ARM + tx90.joint_names[6:]
    assert iiwa.dof == 7 + 13
    assert iiwa.root == "iiwa_link_0"
    assert {f"iiwa_link_{i}" for i in range(8)} | {"iiwa_link_ee", "sah_palm", "sah_sight"} <= set(iiwa.link_names)
    mimics = {j.name: j.mimic for j in iiwa.joints if j.mimic}
    assert mimics == {f"sah_{f}_distal": f"sah_{f}_medium" for f in ("thumb", "index", "middle", "ring")}
    deg = np.degrees
    assert deg(iiwa.lower[:7]) == pytest.approx([-r for r in RANGES])
    assert deg(iiwa.upper[:7]) == pytest.approx(RANGES)
    assert deg(iiwa.velocity_limits[:7]) == pytest.approx(SPEEDS)
    joints = {j.name: j for j in iiwa.joints}
    assert [joints[n].effort for n in ARM] == TORQUES
    assert joints["iiwa_joint_ee"].type == "fixed" and joints["iiwa_joint_ee"].child == "iiwa_link_ee"
    # The hand's joints are the TX90 model's, limits and all.
    k = tx90.dof - 13
    assert np.array_equal(iiwa.lower[7:], tx90.lower[k:]) and np.array_equal(iiwa.upper[7:], tx90.upper[k:])


def _screw_exp(axis, point, theta):
    """exp([S] theta) of a revolute screw: rotation `theta` about the line through `point` along unit `axis`."""
    w = np.asarray(axis, float)
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    r = np.eye(3) + np.sin(theta) * k + (1 - np.cos(theta)) * (k @ k)
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = (np.eye(3) - r) @ np.asarray(point, float)
    return t


# Product of exponentials from the published figures: at q = 0 the arm stands straight up;
# A1, A3, A5, A7 are the vertical line through the base's origin, A2, A6 about +y and A4 about
# -y through the points at D_A2, D_A2 + D_A4 and D_A2 + D_A4 + D_A6 above the mounting face.
Z_A2, Z_A4, Z_A6 = D_A2, D_A2 + D_A4, D_A2 + D_A4 + D_A6
Z_FLANGE = Z_A6 + D_FLANGE
SCREWS = [((0, 0, 1), (0, 0, 0)), ((0, 1, 0), (0, 0, Z_A2)), ((0, 0, 1), (0, 0, 0)), ((0, -1, 0), (0, 0, Z_A4)),
          ((0, 0, 1), (0, 0, 0)), ((0, 1, 0), (0, 0, Z_A6)), ((0, 0, 1), (0, 0, 0))]
# The frames these fix (their pose at q = 0 a translation) and the joints that move them.
POE_FRAMES = {"iiwa_link_2": (Z_A2, 2), "iiwa_link_4": (Z_A4, 4), "iiwa_link_6": (Z_A6, 6),
              "iiwa_link_ee": (Z_FLANGE, 7)}


def poe(q, frame):
    height, joints = POE_FRAMES[frame]
    t = np.eye(4)
    for (axis, point), theta in zip(SCREWS[:joints], q[:joints]):
        t = t @ _screw_exp(axis, point, theta)
    home = np.eye(4)
    home[2, 3] = height
    return t @ home


def test_flange_at_1306_mm_at_zero(iiwa):
    poses = iiwa.fk(np.zeros(iiwa.dof))
    flange = poses[iiwa.link_index["iiwa_link_ee"]]
    assert flange[:3, 3] == pytest.approx([0, 0, 0.36 + 0.42 + 0.40 + 0.126], abs=1e-12)
    assert np.allclose(flange[:3, :3], np.eye(3), atol=1e-15)
    assert poses[iiwa.link_index["iiwa_link_0"]] == pytest.approx(np.eye(4))


@pytest.mark.parametrize("arm_deg, flange_xyz", [
    ((0, 90, 0, 0, 0, 0, 0), (D_A4 + D_A6 + D_FLANGE, 0, D_A2)),  # A2 > 0 tilts the arm to +x
    ((0, 0, 0, 90, 0, 0, 0), (-(D_A6 + D_FLANGE), 0, Z_A4)),  # A4 > 0 tilts the forearm to -x
    ((0, 0, 0, 0, 0, 90, 0), (D_FLANGE, 0, Z_A6)),  # A6 > 0 tilts the flange to +x
    ((90, 90, 0, 0, 0, 0, 0), (0, D_A4 + D_A6 + D_FLANGE, D_A2)),  # A1 > 0 turns about +z
    ((0, 90, 90, 90, 0, 0, 0), (D_A4, -(D_A6 + D_FLANGE), D_A2)),
])
def test_fk_of_chosen_configurations(iiwa, arm_deg, flange_xyz):
    q = np.zeros(iiwa.dof)
    q[:7] = np.radians(arm_deg)
    flange = iiwa.link_pose(q, "iiwa_link_ee")
    assert flange[:3, 3] == pytest.approx(flange_xyz, abs=1e-12)
    assert np.abs(flange - poe(q, "iiwa_link_ee")).max() < 1e-12


def test_fk_matches_product_of_exponentials(iiwa):
    rng = np.random.default_rng(11)
    qs = rng.uniform(iiwa.lower, iiwa.upper, (40, iiwa.dof))
    poses = iiwa.fk(qs)
    worst = 0.0
    for q, p in zip(qs, poses):
        for frame in POE_FRAMES:
            worst = max(worst, np.abs(p[iiwa.link_index[frame]] - poe(q, frame)).max())
    assert worst < 1e-12


def test_yourdfpy_reads_the_file_and_agrees(iiwa):
    """The browser viewer reads visuals with yourdfpy: it reads this file, its FK is ours, and
    each link's visuals are its collision shapes."""
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(URDF), load_meshes=False)
    rng = np.random.default_rng(12)
    worst = 0.0
    for q in rng.uniform(iiwa.lower, iiwa.upper, (10, iiwa.dof)):
        urdf.update_cfg(dict(zip(iiwa.joint_names, q)))
        poses = iiwa.fk(q)
        for link in iiwa.link_names:
            worst = max(worst, np.abs(poses[iiwa.link_index[link]] - urdf.get_transform(link, iiwa.root)).max())
    assert worst < 1e-9
    for link in urdf.robot.links:
        assert len(link.visuals) == len(link.collisions)
        for v, c in zip(link.visuals, link.collisions):
            assert np.array_equal(v.origin, c.origin) and repr(v.geometry) == repr(c.geometry), link.name


def test_the_hand_is_the_tx90_hand_on_the_flange(iiwa, tx90):
    """The palm frame is the flange frame, and from the palm on everything (frames at any hand
    configuration, collision primitives) is the TX90 model's."""
    rng = np.random.default_rng(13)
    hand_i = rng.uniform(iiwa.lower, iiwa.upper, (20, iiwa.dof))
    hand_t = rng.uniform(tx90.lower, tx90.upper, (20, tx90.dof))
    hand_t[:, 6:] = hand_i[:, 7:]
    pi, pt = iiwa.fk(hand_i), tx90.fk(hand_t)
    sah = [n for n in tx90.link_names if n.startswith("sah_")]
    assert sah == [n for n in iiwa.link_names if n.startswith("sah_")]
    palm_i, palm_t = pi[:, iiwa.link_index["sah_palm"]], pt[:, tx90.link_index["sah_palm"]]
    assert np.abs(palm_i - pi[:, iiwa.link_index["iiwa_link_ee"]]).max() < 1e-15
    assert np.abs(palm_t - pt[:, tx90.link_index["link_6"]]).max() < 1e-15
    for link in sah:
        rel_i = np.linalg.inv(palm_i) @ pi[:, iiwa.link_index[link]]
        rel_t = np.linalg.inv(palm_t) @ pt[:, tx90.link_index[link]]
        assert np.abs(rel_i - rel_t).max() < 1e-12, link

    def hand_geometry(model):
        return [(g.link, g.type, g.size, g.origin.tolist()) for g in model.geometries if g.link.startswith("sah_")]

    assert hand_geometry(iiwa) == hand_geometry(tx90)
    assert {g.link for g in iiwa.geometries if g.link.startswith("sah_")} == \
        {g.link for g in tx90.geometries if g.link.startswith("sah_")}
    # The arm: primitives of the URDF specification only (urdfdom and yourdfpy read no capsule).
    assert {g.type for g in iiwa.geometries} <= {"box", "cylinder", "sphere"}
    assert {g.link for g in iiwa.geometries if not g.link.startswith("sah_")} == {f"iiwa_link_{i}" for i in range(8)}


def _fcl_geometry(g):
    if g.type == "box":
        return fcl.Box(*g.size)
    if g.type == "cylinder":
        return fcl.Cylinder(*g.size)
    assert g.type == "sphere"
    return fcl.Sphere(*g.size)


def _adjacent(model):
    """Pairs of links with geometry joined by a joint or a chain of links without geometry
    (the pairs the checker ignores), computed here from the joints."""
    with_geometry = {g.link for g in model.geometries}
    parent = {j.child: j.parent for j in model.joints}
    pairs = set()
    for link in with_geometry:
        p = parent.get(link)
        while p is not None and p not in with_geometry:
            p = parent.get(p)
        if p is not None:
            pairs.add(frozenset((link, p)))
    return pairs


def fcl_self_contacts(model, q, distances=False):
    """python-fcl's verdict on every pair of primitives of non-adjacent links at q: the
    colliding link pairs and (with `distances`) the smallest distance between the others."""
    poses = model.fk(q)
    objects = []
    for g in model.geometries:
        pose = poses[model.link_index[g.link]] @ g.origin
        objects.append((g.link, fcl.CollisionObject(_fcl_geometry(g), fcl.Transform(pose[:3, :3], pose[:3, 3]))))
    adjacent = _adjacent(model)
    hits, nearest = set(), (np.inf, None)
    for a in range(len(objects)):
        for b in range(a + 1, len(objects)):
            (la, oa), (lb, ob) = objects[a], objects[b]
            if la == lb or frozenset((la, lb)) in adjacent:
                continue
            if fcl.collide(oa, ob, fcl.CollisionRequest(), fcl.CollisionResult()):
                hits.add((la, lb))
            elif distances:
                d = fcl.distance(oa, ob, fcl.DistanceRequest(), fcl.DistanceResult())
                nearest = min(nearest, (d, (la, lb)))
    return hits, nearest


def test_no_self_collision_at_zero(iiwa, checker):
    """At q = 0 (the arm straight up, the hand's joints at 0) no two primitives of non-adjacent
    links touch, by python-fcl and by the package's checker; the closest such pair is link 5's
    A6 housing and link 7, 81 - 70 mm apart."""
    q = np.zeros(iiwa.dof)
    # The checker ignores exactly the adjacent pairs (nothing allowed in addition) ...
    assert checker.allowed_pairs == _adjacent(iiwa)
    checked = {frozenset(p[:2]) for p in checker.self_pairs}
    assert {frozenset(p) for p in [("iiwa_link_5", "iiwa_link_7"), ("iiwa_link_6", "sah_palm"),
                                   ("iiwa_link_0", "iiwa_link_2"), ("iiwa_link_7", "sah_thumb_module_link")]} <= checked
    # ... and finds nothing at q = 0, nor does fcl.
    assert not checker.in_collision(q[None])[0]
    assert checker.colliding_pairs(q) == []
    hits, (gap, pair) = fcl_self_contacts(iiwa, q, distances=True)
    print(f"q = 0: the closest non-adjacent pair {pair}, {gap * 1e3:.1f} mm apart")
    assert hits == set()
    assert gap == pytest.approx(0.081 - 0.070, abs=1e-6) and set(pair) == {"iiwa_link_5", "iiwa_link_7"}


def test_random_configurations_are_mostly_free(iiwa, checker):
    """At 200 random configurations within the limits most are free of self-collision (the
    hand's fingers and thumb meet each other in many of them, as on the TX90); the arm's joints
    random with the hand's at its home, nearly all. The checker and python-fcl agree."""
    rng = np.random.default_rng(14)
    qs = rng.uniform(iiwa.lower, iiwa.upper, (200, iiwa.dof))
    free = checker.valid(qs)
    arm_only = qs.copy()
    arm_only[:, 7:] = np.clip(0.0, iiwa.lower[7:], iiwa.upper[7:])
    arm_free = checker.valid(arm_only)
    print(f"self-collision free: {free.mean():.0%} of 200 random configurations; "
          f"{arm_free.mean():.0%} with the hand at home")
    assert free.mean() >= 0.3
    assert arm_free.mean() >= 0.6
    by_fcl = np.array([not fcl_self_contacts(iiwa, q)[0] for q in qs])
    assert np.count_nonzero(by_fcl != free) <= 2, np.flatnonzero(by_fcl != free)
