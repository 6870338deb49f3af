# SPDX-License-Identifier: BSD-3-Clause
"""Grasp candidates for an obstacle of the world: generated, closed, scored, filtered, ranked.

    gs = generate_grasps(system, "goal_can", pmd, start=q_start)
    result = HandArmPlanner(system).plan(q_start, gs.goals()[:5], close=True, ...)

- Orientations: classes of the hand relative to the object that the object's symmetries do
  not map onto each other (`ObjectShape.classes`, method/grasp_shapes.py): a cylinder's axis along the hand's wrap axis
  (the fingers' flexion axis; both signs, tilted by CYLINDER_TILTS) or across it (the palm
  over an end); a box's axes along the wrap axis, the grip across each face pair; a sphere:
  one; a mesh: wrap axes over the sphere, spun. The candidates are each class under each
  symmetry (`ObjectShape.symmetries`: a cylinder's `spins` turns about its axis, a box's half
  turns, a sphere's orientations), none whose line of sight (the sight frame's +x) rises
  more than MAX_RISE (from below), none wider than the hand's span along the grip.
- Placements (`_placements`, from the model's FK on the PMD line, `hand_grasp_frame`): the
  object's centre along the wrap axis at `slides` of the fingertips' range, along the grip
  at `grips` of the fingers' reach beyond the knuckles, and along the palm normal where the
  object, approaching the open hand from beyond its fingertips, first comes within two
  paddings of it (as GraspIt approaches to contact), plus `depths` of the fingers' reach.
- Preshape: on the PMD line (approach.open_end), the least opened of OPENINGS whose hand
  keeps `padding` from the object and is free of itself; where the world blocks it (or its
  approach), the most open one.
- Closing (method/grasp_closing.py), with the hand alone (its contacts depend on the hand
  and the object only, so each placement is closed once for all its symmetric copies, and
  kept between calls for an object of the same shape): along the PMDs (as
  method/pick.close_hand: each finger on its own until it comes within `contact_tolerance`
  of the object or another finger blocks it, then again for the fingers without contact),
  then the finger joints: a finger still without contact closes its joints below its root
  (the abduction, the thumb's roll held); a finger that touches curls the joints beyond the
  touching link until they touch too (as a hand wraps). The motion the close will follow
  (`GraspCandidate.closing`): straight from the preshape to the closed hand where that stays
  off the object and the hand's other parts, else the closing's own waypoints
  (`closing_blocked` when neither does).
- Accepted: the thumb and another finger touch, and oppose (`opposition`: their surface
  normals at least ~80 degrees apart, OPPOSITION_MIN). Scored by `grasp_quality`, the
  Ferrari-Canny epsilon of the contacts (0: not force closure under point contacts with
  friction, e.g. a thumb on a can's top and fingers on its side, as the paper authors' goal).
- Filters, each rejection with its reason (`GraspSet.rejected_counts`), in this order:
  `unreachable` (no IK solution within the joint limits; the nearest solution whose arm is
  free is taken), `preshape_blocked` (no opening clears the object), `collision_preshape`
  (the preshape hits the world or keeps less than `padding`), `approach_unreachable` /
  `approach_blocked` (the palm `approach` m back along the line of sight: no arm solution /
  the preshape not free there), `no_thumb_contact`, `too_few_contacts`, `no_opposition`,
  `closing_blocked` (the closing), `collision_closed` (the closed hand against the world, the target allowed
  down to contact).
- Ranked by quality, then opposition (both descending), the arm's joint distance to
  `start` breaking ties.

No ROS here.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hand_arm_planning.method.approach import open_end
from hand_arm_planning.method.goals import GraspGoal
from hand_arm_planning.method.grasp_closing import close_on_target, hand_target_padding, link_depth
from hand_arm_planning.method.grasp_quality import OPPOSITION_MIN, grasp_quality, opposition
from hand_arm_planning.method.grasp_shapes import ObjectShape
from hand_arm_planning.method.pick import fingers

OPENINGS = (0.3, 0.45, 0.6, 0.8, 1.0)  # preshape openings tried: share of the way closing end -> open end
DEPTHS = (0.0, 0.15, 0.3)  # the object's back in front of the palm (and 2 paddings): shares of the fingers' reach
GRIPS = (0.2, 0.4, 0.6)  # the object's centre beyond the knuckles: shares of the fingertips' reach
SLIDES = (0.1, 0.4, 0.7)  # the object's centre along the wrap axis: shares of the fingertips' range
CLOSING_STEP = 0.005  # m: a closing motion is checked where no hand primitive moves more apart
STANDOFF_STEPS = 16  # positions of the object's approach to the open hand
MAX_RISE = 0.35  # approach directions whose upward component exceeds this (from below) are not generated
QUALITY_DIGITS = 9  # qualities equal to this many digits tie (the reach cost decides)
_SPANS = {}  # id(model) -> (model, hand span)


# ---------------------------------------------------------------------------- results
@dataclass
class GraspCandidate:
    """One grasp: palm pose (4x4 world), preshape and closed hand (13, the system's hand
    order), contacts ({finger, link, point, normal, distance}), quality, reach cost, and q
    (the full configuration at the preshape)."""

    palm_pose: np.ndarray
    preshape: np.ndarray | None = None
    closed: np.ndarray | None = None
    contacts: list = field(default_factory=list)
    quality: float = 0.0
    reach_cost: float = 0.0
    q: np.ndarray | None = None
    approach: np.ndarray | None = None  # world unit vector: the line of sight
    roll: float = 0.0  # rad: the spin about the object's axis
    standoff: float = 0.0  # m: the depth (the object's centre from the grasp centre along the hand's normal)
    grasp_centre: np.ndarray | None = None  # palm frame: where the object's centre is placed
    opposition: float = 0.0  # the thumb against another finger: the largest -n_t . n_f (1: antipodal)
    closing: np.ndarray | None = None  # (K, 13) the closing motion's waypoints, preshape to closed

    def to_json(self) -> dict:
        def lst(a):
            return None if a is None else np.asarray(a, float).tolist()
        return {"palm_pose": lst(self.palm_pose), "preshape": lst(self.preshape), "closed": lst(self.closed),
                "contacts": [{k: (lst(v) if k in ("point", "normal") else v) for k, v in c.items()}
                             for c in self.contacts],
                "quality": float(self.quality), "reach_cost": float(self.reach_cost), "q": lst(self.q),
                "approach": lst(self.approach), "roll": float(self.roll), "standoff": float(self.standoff),
                "grasp_centre": lst(self.grasp_centre), "opposition": float(self.opposition),
                "closing": lst(self.closing)}


@dataclass
class GraspSet:
    """Accepted candidates (ranked, best first) and rejected ones with their reasons."""

    object: str
    hand_joint_names: list
    candidates: list = field(default_factory=list)
    span: float = 0.0
    info: dict = field(default_factory=dict)
    # The rejected ones: their reasons, and how to make their records (made when first asked:
    # thousands of records nobody reads cost a generation 15-25 ms).
    rejected_reasons: list = field(default_factory=list)
    _make_rejected: object = field(default=None, repr=False)
    _rejected: list | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.candidates)

    @property
    def rejected(self) -> list:
        """[(GraspCandidate, reason)] of the rejected candidates."""
        if self._rejected is None:
            self._rejected = self._make_rejected() if self._make_rejected is not None else []
        return self._rejected

    def rejected_counts(self) -> dict:
        """{reason: number of candidates rejected for it}."""
        out = {}
        for reason in self.rejected_reasons:
            out[reason] = out.get(reason, 0) + 1
        return out

    def goals(self) -> list:
        """The accepted candidates as method.goals.GraspGoal (palm pose, preshape by joint), in rank order."""
        names = self.hand_joint_names
        return [GraspGoal(np.array(c.palm_pose, float), {n: float(v) for n, v in zip(names, c.preshape)},
                          closing=None if c.closing is None else np.array(c.closing, float))
                for c in self.candidates]

    def to_json(self) -> dict:
        """Plain lists and numbers."""
        return {"object": self.object, "span": float(self.span), "hand_joint_names": list(self.hand_joint_names),
                "candidates": [c.to_json() for c in self.candidates],
                "rejected_counts": self.rejected_counts(),
                "rejected": [{"reason": r, "palm_pose": np.asarray(c.palm_pose, float).tolist()}
                             for c, r in self.rejected],
                "info": dict(self.info)}


def pmd_line(pmd, shares, lower, upper) -> np.ndarray:
    """(T, H) hands on the PMD line, within the joint limits: share 0 the PMD box's closing end,
    1 its open end (approach.open_end), the PMD mean half way."""
    shares = np.atleast_1d(np.asarray(shares, float))
    return np.clip(pmd.mean + ((2 * shares[:, None] - 1) * open_end(pmd)) @ pmd.directions.T, lower, upper)


_SIGNS = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)


def _box_corners(gp, half, geometries) -> np.ndarray:
    """(8 k, 3) the corners of primitives' boxes (poses gp (G, 4, 4), half extents (G, 3))."""
    return np.vstack([gp[g, :3, 3] + (_SIGNS * half[g]) @ gp[g, :3, :3].T for g in geometries])


def hand_span(system, pmd) -> float:
    """The hand's span: the widest distance between a point of the thumb and a point of another
    finger with the hand at the PMD box's open end (within the joint limits), from the model's
    FK and collision primitives (their boxes' corners). Computed once per model."""
    key = id(system.model)
    hit = _SPANS.get(key)
    if hit is not None and hit[0] is system.model:
        return hit[1]
    kin, checker = system.kinematics, system.checker
    hi = kin.hand_index
    lower, upper = system.model.lower[hi], system.model.upper[hi]
    q = kin.configuration(np.zeros(len(kin.arm_index)), pmd_line(pmd, 1.0, lower, upper))
    gp = checker.geometry_poses(q)[0]
    half = checker.geometry_half_extents
    fs = fingers(system)
    thumb = _box_corners(gp, half, [g for f in fs if f.thumb for g in f.geometries])
    others = _box_corners(gp, half, [g for f in fs if not f.thumb for g in f.geometries])
    span = float(np.linalg.norm(thumb[:, None] - others[None], axis=2).max())
    _SPANS[key] = (system.model, span)
    return span


# ---------------------------------------------------------------------------- the hand's grasp frame
@dataclass
class HandGraspFrame:
    """Where the hand can hold an object, from the model's FK on the PMD line (palm frame).

    wrap: the fingers' flexion axis (the mean rotation axis of the non-thumb fingers' joints
    below their base, sign-aligned), the axis a cylinder's axis is laid along; grip: the
    thumb's fingertip minus the other fingertips' centroid at the PMD line's closing end,
    orthogonal to `wrap` (the direction a grasp's width lies along); normal: wrap x grip.
    low, high (3,): the fingertips' coordinates along (wrap, grip, normal) over the whole PMD
    line: the box the fingers sweep; knuckles: the fingers' bases along the grip (their root
    joints, the thumb's left out); palm_front: the palm's extent along `normal` (its
    primitives' support), which an object's surface keeps in front of.
    """

    wrap: np.ndarray
    grip: np.ndarray
    normal: np.ndarray
    low: np.ndarray
    high: np.ndarray
    knuckles: float
    palm_front: float

    @property
    def basis(self) -> np.ndarray:
        """(3, 3) columns wrap, grip, normal."""
        return np.stack([self.wrap, self.grip, self.normal], axis=1)


_FRAMES = {}  # (id(model), id(pmd)) -> (model, pmd, HandGraspFrame)


def hand_grasp_frame(system, pmd, samples: int = 21) -> HandGraspFrame:
    """The hand's grasp frame (see HandGraspFrame) from the model's FK and collision primitives,
    the hand on the PMD line (`pmd_line`) at `samples` shares from 0 to 1. Computed once per
    model and PMD."""
    key = (id(system.model), id(pmd))
    hit = _FRAMES.get(key)
    if hit is not None and hit[0] is system.model and hit[1] is pmd:
        return hit[2]
    model, kin, checker = system.model, system.kinematics, system.checker
    hi = kin.hand_index
    lower, upper = model.lower[hi], model.upper[hi]
    hands = pmd_line(pmd, np.linspace(0.0, 1.0, int(samples)), lower, upper)
    q = kin.configuration(np.zeros((len(hands), len(kin.arm_index))), hands)
    links = model.fk(q)
    li = model.link_index
    palm_inv = np.linalg.inv(links[:, li[kin.palm_link]])
    # The checker's poses are in the world (the robot's base applied).
    gp = np.linalg.inv(kin.palm_pose(q))[:, None] @ checker.geometry_poses(q)  # (T, G, 4, 4) in the palm frame

    hand_fingers = fingers(system)
    tips = [max(f.geometries, key=lambda g: link_depth(model, checker.geometry_links[g])) for f in hand_fingers]
    thumb = np.array([f.thumb for f in hand_fingers])
    # The flexion axis: the non-thumb joints below the finger's base, at the closing end.
    names = kin.hand_joint_names
    joints = {j.name: j for j in model.joints}
    axes = []
    for f in hand_fingers:
        if f.thumb:
            continue
        for i in f.joints:
            j = joints[names[i]]
            if j.parent == kin.palm_link:
                continue
            a = (palm_inv[0] @ links[0, li[j.child]])[:3, :3] @ np.asarray(j.axis, float)
            axes.append(a if not axes or a @ axes[0] >= 0 else -a)
    wrap = np.mean(axes, axis=0)
    wrap /= np.linalg.norm(wrap)
    tip_points = gp[:, tips][:, :, :3, 3]  # (T, F, 3)
    # The grip: the fingers' direction when open (their bases to their tips, the thumb left out).
    roots = [min((joints[names[i]] for i in f.joints), key=lambda j: link_depth(model, j.child))
             for f in hand_fingers]
    bases = np.array([(palm_inv[-1] @ links[-1, li[r.child]])[:3, 3] for r in roots])  # at the open end
    grip = (tip_points[-1, ~thumb] - bases[~thumb]).mean(axis=0)
    grip -= (grip @ wrap) * wrap
    grip /= np.linalg.norm(grip)
    normal = np.cross(wrap, grip)
    if np.mean((tip_points[0, ~thumb] - bases[~thumb]) @ normal) < 0:  # the fingers close towards + normal
        wrap, normal = -wrap, -normal
    basis = np.stack([wrap, grip, normal], axis=1)
    coords = tip_points.reshape(-1, 3) @ basis
    finger_geometries = {g for f in hand_fingers for g in f.geometries}
    palm = [g for g in np.flatnonzero(checker.geometry_is_hand) if g not in finger_geometries]
    front = float((_box_corners(gp[0], checker.geometry_half_extents, palm) @ normal).max()) if palm else 0.0
    knuckles = float(np.mean(bases[~thumb] @ grip))
    frame = HandGraspFrame(wrap, grip, normal, coords.min(axis=0), coords.max(axis=0), knuckles, front)
    _FRAMES[key] = (system.model, pmd, frame)
    return frame


def _placements(system, pmd, frame, shape, name, rots, half_back, depths, grips, slides, gap) -> np.ndarray:
    """(K, P, 3) palm-frame points where the object's centre is put, per class (palm
    rotations `rots` (K, 3, 3), the object's half extents back towards the palm (K,)).

    Along the wrap axis: `slides` (shares of the fingertips' range); along the grip: from the
    knuckles by `grips` (shares of the fingertips' reach beyond them); along the normal: the
    object approaches the open hand (the most open of OPENINGS) from beyond its fingertips
    until it comes within `gap` (GraspIt's approach to contact, on STANDOFF_STEPS positions),
    then stands off by `depths` (shares of the fingers' reach beyond the palm). P = every
    (depth, grip, slide), depth slowest."""
    kin, checker = system.kinematics, system.checker
    half_back = np.atleast_1d(np.asarray(half_back, float))
    reach_n = max(float(frame.high[2]) - frame.palm_front, 1e-3)
    reach_g = max(float(frame.high[1]) - frame.knuckles, 1e-3)
    gg, ss = (a.ravel() for a in np.meshgrid(np.asarray(grips, float), np.asarray(slides, float), indexing="ij"))
    along_g = frame.knuckles + gg * reach_g
    along_w = frame.low[0] + ss * (frame.high[0] - frame.low[0])
    n_k, n_q = len(rots), len(gg)
    # The approach: the centre's normal coordinate from inside the palm to beyond the fingertips.
    sweep = np.linspace(0.0, 1.0, STANDOFF_STEPS)
    lo_n = frame.palm_front + half_back - 0.01
    hi_n = frame.high[2] + half_back + gap
    along_n = lo_n[:, None] + sweep[None] * (hi_n - lo_n)[:, None]  # (K, S)
    coords = np.empty((n_k, n_q, STANDOFF_STEPS, 3))
    coords[..., 0] = along_w[None, :, None]
    coords[..., 1] = along_g[None, :, None]
    coords[..., 2] = along_n[:, None, :]
    pts = coords @ frame.basis.T  # (K, Q, S, 3) palm frame
    hand = pmd_line(pmd, OPENINGS[-1], system.model.lower[kin.hand_index], system.model.upper[kin.hand_index])
    q0 = kin.configuration(np.zeros((1, len(kin.arm_index))), hand)
    g0 = np.linalg.inv(kin.palm_pose(q0)[0]) @ checker.geometry_poses(q0)[0]  # (G, 4, 4) palm frame
    poses = np.tile(np.eye(4), pts.shape[:3] + (1, 1))
    poses[..., :3, :3] = rots[:, None, None]
    poses[..., :3, 3] = shape.centre - np.einsum("kij,kqsj->kqsi", rots, pts)
    gp = poses.reshape(-1, 1, 4, 4) @ g0[None]
    clr = checker.geometry_clearance(geometry_poses=gp, padding=hand_target_padding(checker, name),
                                     cutoff=gap)[0].min(axis=1)
    hit = (clr <= gap).reshape(n_k, n_q, STANDOFF_STEPS)
    # The first position clear of the hand coming from beyond the fingertips.
    last_hit = np.where(hit.any(axis=2), STANDOFF_STEPS - 1 - np.argmax(hit[..., ::-1], axis=2), -1)
    first_clear = np.minimum(last_hit + 1, STANDOFF_STEPS - 1)
    stand = np.take_along_axis(along_n[:, None, :].repeat(n_q, axis=1), first_clear[..., None], axis=2)[..., 0]
    d = np.asarray(depths, float)
    out = np.empty((n_k, len(d), n_q, 3))
    out[..., 0] = along_w[None, None]
    out[..., 1] = along_g[None, None]
    out[..., 2] = stand[:, None, :] + d[None, :, None] * reach_n
    return out.reshape(n_k, -1, 3) @ frame.basis.T


def generate_grasps(system, name, pmd, *, padding: float = 0.005, contact_tolerance: float = 0.001,
                    friction: float = 0.5, count=None, start=None, approach: float = 0.06,
                    spins: int = 12, depths=DEPTHS, grips=GRIPS, slides=SLIDES) -> GraspSet:
    """Grasp candidates for obstacle `name` (see the module docstring), ranked.

    padding: m kept from the world at the preshape, the approach and (but the target's
    contacts) the closed hand; contact_tolerance: a finger touches within it (never 0);
    friction: the contacts' Coulomb coefficient; count: keep the best `count` (None: all);
    start: a configuration (the reach cost's reference and the IK's; None: the arm at 0);
    approach: m of free corridor back along the line of sight; spins: orientations about a
    cylinder's axis (a sphere's: half as many about each of SPHERE_AXES axes); depths, grips,
    slides: where the object's centre is put in the hand (`_placements`), every combination.
    The generation is deterministic. ValueError for an unknown object or one wider than the
    hand's span.
    """
    obstacles = {o.name: o for o in system.scene.obstacles}
    if name not in obstacles:
        raise ValueError(f"unknown object {name!r}; the world's obstacles are {sorted(obstacles)}")
    shape = ObjectShape(obstacles[name])
    span = hand_span(system, pmd)
    if shape.too_wide(span):
        raise ValueError(f"no grasp: {name} is wider than the hand's span ({span:.3f} m)")
    kin, checker, model = system.kinematics, system.checker, system.model
    hi = kin.hand_index
    lower, upper = model.lower[hi], model.upper[hi]
    arm_ref = np.zeros(len(kin.arm_index)) if start is None else np.asarray(start, float)[kin.arm_index]
    gs = GraspSet(name, list(kin.hand_joint_names), span=span)
    frame = hand_grasp_frame(system, pmd)

    # Classes: the hand's orientations relative to the object that its symmetries do not map
    # onto each other. Each class's placements (rows) are closed once with the hand alone (the
    # fingers' contacts depend on the hand and the object only); their symmetric copies are
    # the candidates, filtered in the world.
    wrap_w, grip_w = shape.classes(int(spins))
    syms = shape.symmetries(int(spins))
    fits = shape.support(grip_w) + shape.support(-grip_w) <= span
    wrap_w, grip_w = wrap_w[fits], grip_w[fits]
    rots = np.stack([wrap_w, grip_w, np.cross(wrap_w, grip_w)], axis=2) @ frame.basis.T  # (K, 3, 3) palm in the world
    # What depends on the hand and the object only (not where it stands) is kept between calls.
    memo = _hand_memo(model, pmd, shape, (int(spins), tuple(np.asarray(depths, float)), tuple(np.asarray(grips, float)),
                                          tuple(np.asarray(slides, float)), float(padding), float(contact_tolerance)))
    if memo.get("points") is None:
        memo["points"] = _placements(system, pmd, frame, shape, name, rots, shape.support(-(rots @ frame.normal)),
                                     depths, grips, slides, gap=2 * padding)  # (K, P, 3)
    points = memo["points"]
    n_k, n_p = points.shape[:2]
    points = points.reshape(-1, 3)
    # The generated copies: none whose line of sight rises more than MAX_RISE (from below).
    sight = np.einsum("mij,kj->kmi", syms, rots @ kin.palm_to_sight[:3, 0])  # (K, M, 3)
    rows, ms = np.nonzero(np.repeat(sight[..., 2] <= MAX_RISE, n_p, axis=0))  # (C,) each: row, symmetry
    base = np.tile(np.eye(4), (n_k * n_p, 1, 1))
    base[:, :3, :3] = np.repeat(rots, n_p, axis=0)
    base[:, :3, 3] = shape.centre - np.einsum("nij,nj->ni", base[:, :3, :3], points)
    poses = base[rows].copy()  # the candidates' palm poses: the rows' virtual poses turned about the centre
    poses[:, :3, :3] = syms[ms] @ base[rows, :3, :3]
    poses[:, :3, 3] = shape.centre + np.einsum("nij,nj->ni", syms[ms], base[rows, :3, 3] - shape.centre)
    app = poses[:, :3, :3] @ kin.palm_to_sight[:3, 0]
    n_c = len(rows)
    gs.info.update(generated=int(n_c), classes=int(n_k), symmetries=int(len(syms)), placements=int(n_p))
    reason = np.full(n_c, "", dtype=object)

    hand_only = _HandAlone(system, pmd, name, base, lower, upper)
    arm, reach = _arm_solutions(system, poses, arm_ref, padding, hand_only.hands, name)
    reason[~reach] = "unreachable"
    # Preshapes on the PMD line: per copy the least opened opening whose hand keeps `padding`
    # from the object and is free of itself (per row, found as needed and kept), then, where
    # the world blocks that one, the most open (a flatter hand may pass beside a table).
    if memo.get("clear") is None:
        memo["clear"] = np.full((n_k * n_p, len(OPENINGS)), -1, np.int8)  # -1: not looked at, 0 / 1
    clear = memo["clear"]
    lev = np.full(n_c, -1)
    world_why = np.full(n_c, "", dtype=object)

    def try_opening(copies, lv) -> np.ndarray:
        """The copies whose hand at opening lv clears the object, through the world filters:
        those that pass get that opening; returns the ones tried."""
        hand_only.find_clear(clear, np.unique(rows[copies]), lv, padding)
        at = copies[clear[rows[copies], lv] == 1]
        if len(at):
            why = _world_filter(system, poses[at], arm[at], np.repeat(hand_only.hands[lv][None], len(at), axis=0),
                                app[at], padding, approach)
            lev[at[why == ""]] = lv
            world_why[at] = why
        return at

    pending = np.flatnonzero(reason == "")
    for lv in range(len(OPENINGS)):
        if not len(pending):
            break
        pending = np.setdiff1d(pending, try_opening(pending, lv))
    # The most open, for the copies whose least opened preshape the world blocked.
    top = len(OPENINGS) - 1
    again = np.flatnonzero((reason == "") & np.isin(world_why, ("collision_preshape", "approach_blocked")))
    if len(again[lev[again] < top]):
        try_opening(again[lev[again] < top], top)
    left = (reason == "") & (lev < 0)
    reason[left] = np.where(world_why[left] != "", world_why[left], "preshape_blocked")
    # Closing: each (row, opening) with a copy still in, once (kept).
    need = sorted({(int(r), int(v)) for r, v in zip(rows[reason == ""], lev[reason == ""])})
    new = [k for k in need if k not in memo["templates"] and k not in memo["reasons"]]
    if new:
        made, why_not = hand_only.close(np.array([r for r, _ in new], int), np.array([v for _, v in new], int),
                                        shape, contact_tolerance)
        to_local = np.linalg.inv(shape.pose)
        for t in made.values():  # kept in the object's frame
            t["contacts"] = _moved(t["contacts"], to_local)
        memo["templates"].update(made)
        memo["reasons"].update(why_not)
    templates = {}
    for k in need:
        t = memo["templates"].get(k)
        if t is not None:  # its contacts in the world, at the row's own pose
            templates[k] = {**t, "contacts": _moved(t["contacts"], shape.pose), "memo": t}
    key = list(zip(rows.tolist(), lev.tolist()))
    for c in np.flatnonzero(reason == ""):
        if key[c] not in templates:
            reason[c] = memo["reasons"][key[c]]
    # The closed hand against the world (the target allowed down to contact).
    alive = np.flatnonzero(reason == "")
    if len(alive):
        closed = np.array([templates[key[c]]["closed"] for c in alive])
        ok = checker.valid(kin.configuration(arm[alive], closed), padding=padding, obstacle_padding={name: 0.0})
        reason[alive[~ok]] = "collision_closed"

    def candidate(c, full=True):
        t = templates.get(key[c])
        cand = GraspCandidate(poses[c].copy(), approach=app[c].copy(), grasp_centre=points[rows[c]].copy(),
                              standoff=float(points[rows[c]] @ frame.normal))
        if t is not None and full:
            turn = np.eye(4)  # the symmetry: a rotation about the object's centre
            turn[:3, :3] = syms[ms[c]]
            turn[:3, 3] = shape.centre - syms[ms[c]] @ shape.centre
            cand.preshape, cand.closed, cand.closing = t["preshape"].copy(), t["closed"].copy(), t["closing"].copy()
            cand.contacts = _moved(t["contacts"], turn)
            cand.opposition = t["opposition"]
            cand.q = kin.configuration(arm[c][None], t["preshape"][None])[0]
        return cand

    accepted = []
    rejected = np.flatnonzero(reason != "")
    gs.rejected_reasons = [str(r) for r in reason[rejected]]
    blocked = np.flatnonzero(reason == "collision_preshape")
    if len(blocked):  # what blocks them, shown on one (the failure's message names it)
        c = int(blocked[0])
        gs.info["collision_preshape_example"] = _what_blocks(
            system, kin.configuration(arm[c][None], hand_only.hands[max(int(lev[c]), 0)][None])[0], padding)
    gs._make_rejected = lambda: [(candidate(c, full=reason[c] == "collision_closed"), str(reason[c]))
                                 for c in rejected]
    for c in range(n_c):
        if reason[c]:
            continue
        t = templates[key[c]]
        if t["memo"]["quality"].get(friction) is None:  # once per template: its copies have the same quality
            t["memo"]["quality"][friction] = grasp_quality(
                [x["point"] for x in t["contacts"]], [x["normal"] for x in t["contacts"]], friction,
                torque_scale=shape.radius, centre=shape.centre)
        t["quality"] = t["memo"]["quality"][friction]
        cand = candidate(c)
        cand.quality = t["quality"]
        cand.reach_cost = 0.0 if start is None else float(np.linalg.norm(arm[c] - arm_ref))
        accepted.append(cand)
    accepted.sort(key=lambda x: (-round(x.quality, QUALITY_DIGITS), -round(x.opposition, QUALITY_DIGITS),
                                 x.reach_cost))
    gs.candidates = accepted if count is None else accepted[:int(count)]
    return gs


def _moved(contacts, transform) -> list:
    """The contacts (dicts with a point and a surface normal) moved rigidly by a 4x4 transform."""
    R, t = transform[:3, :3], transform[:3, 3]
    return [{**x, "point": R @ np.asarray(x["point"], float) + t, "normal": R @ np.asarray(x["normal"], float)}
            for x in contacts]


_MEMO = {}  # the hand-object results by (model, PMD, object shape, parameters), the newest MEMO_SIZE
MEMO_SIZE = 32


def _hand_memo(model, pmd, shape, params) -> dict:
    """The stage-1 results kept for this hand and object shape (any pose): placements, clear
    openings, closed templates (contacts in the object's frame, quality by friction) and the
    closing's rejections, filled as they are computed."""
    key = (id(model), id(pmd), shape.signature, params)
    hit = _MEMO.pop(key, None)
    if hit is None or hit["model"] is not model or hit["pmd"] is not pmd:
        hit = {"model": model, "pmd": pmd, "points": None, "clear": None, "templates": {}, "reasons": {}}
    _MEMO[key] = hit  # the newest last
    while len(_MEMO) > MEMO_SIZE:
        _MEMO.pop(next(iter(_MEMO)))
    return hit


def forget_hand_results() -> None:
    """Drop the kept hand-object results (the next generation of any object runs cold)."""
    _MEMO.clear()


def _what_blocks(system, q, padding) -> str:
    """What keeps configuration q from being valid with `padding`: a colliding pair, else the
    robot link and obstacle nearer than the padding, with their distance."""
    checker = system.checker
    pairs = checker.colliding_pairs(q)
    if pairs:
        return f"{pairs[0]} in contact"
    c = checker.clearance(q)
    return f"{c.link[0]} {1000 * c.distance[0]:.1f} mm from {c.other[0]} (padding {1000 * padding:.0f} mm)"


def _world_filter(system, poses, arm, preshapes, app, padding, approach) -> np.ndarray:
    """Per candidate '' (free) or why not: the preshape at its arm solution against the world
    with `padding` (collision_preshape); the palm `approach` m back (and half way) along the
    line of sight: an arm solution there (approach_unreachable) whose preshape is free
    (approach_blocked)."""
    kin, checker = system.kinematics, system.checker
    out = np.full(len(poses), "", dtype=object)
    if not len(poses):
        return out
    ok = checker.valid(kin.configuration(arm, preshapes), padding=padding)
    out[~ok] = "collision_preshape"
    live = np.flatnonzero(ok)
    if approach > 0 and len(live):
        backs = (0.5 * approach, approach)
        back_poses = np.concatenate([poses[live] for _ in backs])
        back_poses[:, :3, 3] -= np.concatenate([b * app[live] for b in backs])
        back_arm, back_ok = kin.nearest_arm_solutions(back_poses, np.tile(arm[live], (len(backs), 1)))
        reach = back_ok.reshape(len(backs), -1).all(axis=0)
        out[live[~reach]] = "approach_unreachable"
        todo = np.tile(reach, len(backs))
        free = np.zeros(len(back_poses), bool)
        free[todo] = checker.valid(kin.configuration(back_arm[todo], np.tile(preshapes[live], (len(backs), 1))[todo]),
                                   padding=padding)
        good = free.reshape(len(backs), -1).all(axis=0)
        out[live[reach & ~good]] = "approach_blocked"
    return out


class _HandAlone:
    """The hand alone with the target at the rows' virtual palm poses `base` (no arm, no other
    obstacle: the hand's primitives are its own FK moved rigidly with the palm)."""

    def __init__(self, system, pmd, name, base, lower, upper):
        self.system, self.pmd, self.name, self.base = system, pmd, name, base
        self.lower, self.upper = lower, upper
        kin, checker = system.kinematics, system.checker
        self.hands = pmd_line(pmd, OPENINGS, lower, upper)
        self.q0 = kin.configuration(np.zeros((len(self.hands), len(kin.arm_index))), self.hands)
        self.moves = base @ np.linalg.inv(kin.palm_pose(self.q0[:1])[0])  # the hand at arm 0 -> the virtual pose
        self.only_target = hand_target_padding(checker, name)

    def find_clear(self, clear, rows, lv, padding) -> None:
        """clear[rows, lv] (those still -1) <- 1 where the hand at opening `lv` keeps `padding`
        from the target and is free of itself, else 0."""
        checker = self.system.checker
        todo = np.asarray([r for r in rows if clear[r, lv] == -1], int)
        if not len(todo):
            return
        if not checker.valid(self.q0[lv][None], categories=("hand",))[0]:
            clear[todo, lv] = 0
            return
        g0 = checker.geometry_poses(self.q0[lv][None])[0]  # (G, 4, 4) the arm at 0
        gp = self.moves[todo][:, None] @ g0[None]
        clr = checker.geometry_clearance(geometry_poses=gp, padding=self.only_target, cutoff=padding)[0]
        clear[todo, lv] = (clr.min(axis=1) > padding).astype(np.int8)

    def close(self, rows, levels, shape, tol):
        """Close the hand from the preshapes hands[levels] at rows (method/grasp_closing.py).
        Returns ({(row, level): template}, {(row, level): why not}); a template: preshape, closed, contacts (world
        points at the virtual pose), opposition, closing (the motion's waypoints), quality {} (by
        friction, scored when a copy is accepted)."""
        system, checker, kin = self.system, self.system.checker, self.system.kinematics
        if not len(rows):
            return {}, {}
        pre = self.hands[levels]
        q_pre = self.q0[levels]
        frames = self.moves[rows]
        closed, touches, paths = close_on_target(system, q_pre, pre, self.pmd, self.name, tol, self.lower,
                                                 self.upper, frames=frames)
        hand_fingers = fingers(system)
        q_closed = q_pre.copy()
        q_closed[:, kin.hand_index] = closed
        gp = frames[:, None] @ checker.geometry_poses(q_closed)
        out, why = {}, {}
        for j, r in enumerate(rows):
            k = (int(r), int(levels[j]))
            touching = touches[j]
            if not any(hand_fingers[f].thumb for f, _, _ in touching):
                why[k] = "no_thumb_contact"
                continue
            if len({f for f, _, _ in touching}) < 2:
                why[k] = "too_few_contacts"
                continue
            contacts = []
            for f, g, dist in touching:
                point = np.array(checker.nearest_obstacle_point(g, gp[j, g], self.name))
                contacts.append({"finger": hand_fingers[f].name, "thumb": hand_fingers[f].thumb,
                                 "link": checker.geometry_links[g], "point": point,
                                 "normal": shape.normal(point), "distance": dist})
            opposed = opposition(contacts)
            if opposed < OPPOSITION_MIN:
                why[k] = "no_opposition"
                continue
            keep = np.r_[True, np.abs(np.diff(paths[j], axis=0)).max(axis=1) > 1e-12]
            out[k] = {"preshape": pre[j].copy(), "closed": closed[j].copy(), "contacts": contacts,
                      "opposition": opposed, "quality": {}, "closing": paths[j][keep]}
        # The motion the close will follow: straight from the preshape to the closed hand where
        # that keeps the hand off the object and itself, else the closing's own waypoints.
        todo = list(out)
        if todo:
            straight = self.motion_free([k[0] for k in todo], [out[k]["closing"][[0, -1]] for k in todo], q_pre[0])
            for r, ok in zip(todo, straight):
                if ok:
                    out[r]["closing"] = out[r]["closing"][[0, -1]]
            bent = [r for r, ok in zip(todo, straight) if not ok and len(out[r]["closing"]) > 2]
            bent_ok = self.motion_free([k[0] for k in bent], [out[k]["closing"] for k in bent], q_pre[0]) \
                if bent else []
            for r in [r for r, ok in zip(todo, straight) if not ok]:
                if r not in bent or not bent_ok[bent.index(r)]:
                    del out[r]
                    why[r] = "closing_blocked"
        return out, why

    def motion_free(self, rows, polylines, q_ref, step: float = CLOSING_STEP) -> list:
        """Per row: its hand polyline (K, H) keeps every hand primitive off the target and the
        hand free of itself at points no primitive moves more than `step` apart (ends included)."""
        checker, kin = self.system.checker, self.system.kinematics
        hi = kin.hand_index
        samples, owner = [], []
        for k, (r, line) in enumerate(zip(rows, polylines)):
            q = np.repeat(q_ref[None], len(line), axis=0)
            q[:, hi] = line
            for a, b, d in zip(q[:-1], q[1:], checker.displacement_bound(q)):
                n = int(max(1, np.ceil(d / step)))
                samples.append(a + (b - a) * np.linspace(0.0, 1.0, n + 1)[:, None])
                owner.append(np.full(n + 1, k))
        q = np.concatenate(samples)
        owner = np.concatenate(owner)
        frames = self.moves[np.asarray(rows)[owner]]
        gp = frames[:, None] @ checker.geometry_poses(q)
        off = checker.geometry_clearance(geometry_poses=gp, padding=self.only_target, cutoff=1e-6)[0].min(axis=1) > 0
        free = off & checker.valid(q, categories=("hand",))
        return [bool(free[owner == k].all()) for k in range(len(rows))]


def _arm_solutions(system, poses, arm_ref, padding, hands=None, target=None):
    """(arm (N, arm dof), ok (N,)): per palm pose the arm solution nearest to arm_ref (max norm)
    among those whose arm keeps `padding` from the world and is free of itself and the hand
    (the hand at rest: the arm-hand pairs are the wrist's), over every IK branch; the nearest
    solution where none is free (the filters reject it later); ok False: no solution.

    hands (L, H) or None: the preshapes a pose may get; a pose where every one of them meets
    the world but the target (with `padding`; the target is the hand-alone test's) keeps the
    nearest solution: the world filter rejects it whatever its arm, so its other branches are
    not looked at."""
    kin, checker = system.kinematics, system.checker
    arm, ok = kin.nearest_arm_solutions(poses, arm_ref, thorough=True)  # grasps all around: far from arm_ref
    if not ok.any():
        return arm, ok
    hand = np.clip(np.zeros(len(kin.hand_index)), system.model.lower[kin.hand_index],
                   system.model.upper[kin.hand_index])
    arm_only = ~checker.geometry_is_hand

    def free(a):
        return checker.valid(kin.configuration(a, hand), categories=("environment", "arm", "hand_arm"),
                             padding=padding, environment_geometries=arm_only)

    good = np.zeros_like(ok)
    good[ok] = free(arm[ok])
    bad = np.flatnonzero(ok & ~good)
    if len(bad) and hands is not None:  # the hand at the pose is the same on every branch
        hand_free = np.zeros(len(bad), bool)
        for h in hands:
            todo = np.flatnonzero(~hand_free)
            if not len(todo):
                break
            hand_free[todo] = checker.valid(kin.configuration(arm[bad[todo]], np.repeat(h[None], len(todo), axis=0)),
                                            categories=("environment",), padding=padding,
                                            environment_geometries=checker.geometry_is_hand,
                                            exclude_obstacles=() if target is None else (target,))
        bad = bad[hand_free]
    if len(bad):
        alt, reach = kin.nearest_arm_solutions_each_branch(poses[bad], arm_ref)  # (B, n, 6), (B, n)
        usable = np.zeros_like(reach)
        usable[reach] = free(alt[reach])
        dist = np.where(usable, np.abs(alt - np.asarray(arm_ref, float)).max(axis=2), np.inf)
        pick = np.argmin(dist, axis=0)
        has = np.isfinite(dist[pick, np.arange(len(bad))])
        arm[bad[has]] = alt[pick[has], np.flatnonzero(has)]
    return arm, ok
