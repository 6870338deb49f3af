"""Closed-form inverse kinematics of the Staubli TX90 (6 DOF, spherical wrist).

Pure numpy / ``math``; no ROS dependency.

Kinematic chain (URDF style, every joint origin has rpy = 0)::

    T_link6 = Tz(h) Rz(q1) Tx(a1) Ry(q2) T(0, d, l2) Ry(q3) Rz(q4) Tz(l3) Ry(q5) Tz(l6) Rz(q6)

with the defaults h = 0.478, a1 = 0.05, d = 0.05, l2 = 0.425, l3 = 0.425, l6 = 0.1
(metres).  Axes 4, 5 and 6 intersect at the wrist centre (origin of ``link_5``), so
the problem decouples into a position problem (q1, q2, q3) for the wrist centre and
a ZYZ Euler-angle problem (q4, q5, q6) for the wrist orientation.

Solution layout
---------------
For a generic reachable pose there are up to 8 *branches*
(shoulder left/right x elbow up/down x wrist flip).  Joints 4 and 6 have a range
of +-270 deg (more than one turn) and joint 1 spans exactly [-180, 180] deg, so
every branch is expanded to *all* 2*pi-equivalent values of every joint that lie
inside the limits.  Consequently ``TX90IK.solve`` may return more than 8 rows
(at most 8 * 2 * 2 = 32 for the default limits, a few more when q1 = +-pi).
"""

from __future__ import annotations

import itertools
import math
from typing import List, Optional, Sequence

import numpy as np

__all__ = ["TX90_LIMITS", "TX90_GEOMETRY", "tx90_fk", "TX90IK"]

#: Joint limits [rad], shape (6, 2): columns are (lower, upper).
TX90_LIMITS = np.deg2rad(
    np.array(
        [
            [-180.0, 180.0],
            [-130.0, 147.5],
            [-145.0, 145.0],
            [-270.0, 270.0],
            [-115.0, 140.0],
            [-270.0, 270.0],
        ]
    )
)
TX90_LIMITS.setflags(write=False)

#: Default geometric parameters [m] (see module docstring).
TX90_GEOMETRY = dict(h=0.478, a1=0.05, d=0.05, l2=0.425, l3=0.425, l6=0.1)
_G = TX90_GEOMETRY  # the defaults below

_TWO_PI = 2.0 * math.pi
_PI = math.pi


def tx90_fk(q, h=_G["h"], a1=_G["a1"], d=_G["d"], l2=_G["l2"], l3=_G["l3"], l6=_G["l6"]) -> np.ndarray:
    """Forward kinematics of the TX90 flange (``link_6``) in ``base_link``.

    Parameters
    ----------
    q : array_like, shape (6,) or (N, 6)
        Joint angles [rad].
    h, a1, d, l2, l3, l6 : float
        Geometric parameters [m] (defaults: the TX90).

    Returns
    -------
    np.ndarray, shape (4, 4) or (N, 4, 4)
        Homogeneous transform(s) ``T_base_link6``.
    """
    q = np.asarray(q, dtype=float)
    single = q.ndim == 1
    q = np.atleast_2d(q)
    if q.shape[-1] != 6 or q.ndim != 2:
        raise ValueError(f"q must have shape (6,) or (N, 6), got shape {q.shape}")
    c = np.cos(q)
    s = np.sin(q)
    q23 = q[:, 1] + q[:, 2]
    c23, s23 = np.cos(q23), np.sin(q23)
    c1, s1 = c[:, 0], s[:, 0]
    c2, s2 = c[:, 1], s[:, 1]
    c4, s4 = c[:, 3], s[:, 3]
    c5, s5 = c[:, 4], s[:, 4]
    c6, s6 = c[:, 5], s[:, 5]

    # Wrist rotation W = Rz(q4) Ry(q5) Rz(q6) (ZYZ Euler), written out.
    w00 = c4 * c5 * c6 - s4 * s6
    w01 = -c4 * c5 * s6 - s4 * c6
    w02 = c4 * s5
    w10 = s4 * c5 * c6 + c4 * s6
    w11 = -s4 * c5 * s6 + c4 * c6
    w12 = s4 * s5
    w20 = -s5 * c6
    w21 = s5 * s6
    w22 = c5
    # A = Ry(q2 + q3) W  (the two parallel y joints add up).
    a00 = c23 * w00 + s23 * w20
    a01 = c23 * w01 + s23 * w21
    a02 = c23 * w02 + s23 * w22
    a20 = -s23 * w00 + c23 * w20
    a21 = -s23 * w01 + c23 * w21
    a22 = -s23 * w02 + c23 * w22
    # R = Rz(q1) A  (row 1 of A is row 1 of W).
    n = q.shape[0]
    T = np.zeros((n, 4, 4))
    T[:, 0, 0] = c1 * a00 - s1 * w10
    T[:, 0, 1] = c1 * a01 - s1 * w11
    T[:, 0, 2] = c1 * a02 - s1 * w12
    T[:, 1, 0] = s1 * a00 + c1 * w10
    T[:, 1, 1] = s1 * a01 + c1 * w11
    T[:, 1, 2] = s1 * a02 + c1 * w12
    T[:, 2, 0] = a20
    T[:, 2, 1] = a21
    T[:, 2, 2] = a22
    # Wrist centre in the link_1 frame: planar 2-link arm plus the sideways offset d.
    x = a1 + l2 * s2 + l3 * s23
    z = l2 * c2 + l3 * c23
    T[:, 0, 3] = c1 * x - s1 * d + l6 * T[:, 0, 2]
    T[:, 1, 3] = s1 * x + c1 * d + l6 * T[:, 1, 2]
    T[:, 2, 3] = h + z + l6 * T[:, 2, 2]
    T[:, 3, 3] = 1.0
    return T[0] if single else T


def _check_transform(T, name: str, orth_tol: float) -> np.ndarray:
    """Validate a 4x4 rigid transform, return it as a float array."""
    try:
        M = np.asarray(T, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 4x4 matrix of numbers: {exc}") from None
    if M.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 matrix, got shape {M.shape}")
    if not np.isfinite(M).all():
        raise ValueError(f"{name} contains NaN or inf")
    # Plain-float checks: ~3x faster than numpy on a 3x3 (this runs on every solve).
    (a, b, c, _), (e, f, g, _), (i, j, k, _), last = M.tolist()
    err = max(
        abs(a * a + e * e + i * i - 1.0),
        abs(b * b + f * f + j * j - 1.0),
        abs(c * c + g * g + k * k - 1.0),
        abs(a * b + e * f + i * j),
        abs(a * c + e * g + i * k),
        abs(b * c + f * g + j * k),
    )
    if err > orth_tol:
        raise ValueError(
            f"{name} rotation part is not orthonormal (max |R^T R - I| = {err:.3g})"
        )
    # Columns orthonormal: det = +-1; (col0 x col1) . col2 < 0 means a reflection.
    if (e * j - i * f) * c + (i * b - a * j) * g + (a * f - e * b) * k < 0.0:
        raise ValueError(f"{name} rotation part is a reflection (det < 0)")
    if max(abs(last[0]), abs(last[1]), abs(last[2]), abs(last[3] - 1.0)) > orth_tol:
        raise ValueError(f"{name} bottom row must be [0, 0, 0, 1], got {last}")
    return M


def _rigid_inverse(T: np.ndarray) -> np.ndarray:
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


class TX90IK:
    """Analytic IK for the TX90 flange or for a tool rigidly attached to it.

    Parameters
    ----------
    limits : array_like (6, 2)
        Joint limits [rad] (lower, upper).
    tool : array_like (4, 4), optional
        Fixed transform ``T_link6_tool``.  ``solve(pose)`` then takes the *tool* pose
        ``T_base_tool`` and solves for the flange pose ``pose @ inv(tool)``.
    h, a1, d, l2, l3, l6 : float
        Geometry [m]; see the module docstring.
    wrist_tol : float
        Wrist singularity threshold on ``|sin q5|``.  Below it q4 and q6 are
        treated as coupled (only q4 + q6 is determined, or q4 - q6 at q5 = pi).
        Choosing q4 freely at a tilt of ``sin q5 = eps`` costs at most ~eps rad of
        orientation error, so the default 1e-10 keeps the < 1e-9 rad accuracy while
        being far above the ~1e-16 numerical noise of an exact q5 = 0 pose.
    limit_tol : float
        Values up to this far [rad] outside a limit (rounding at a limit) are
        accepted and clipped onto the limit.
    dup_tol : float
        Solutions whose joints all agree within this [rad] are merged.
    orth_tol : float
        Tolerance on ``|R^T R - I|`` for input rotations.
    """

    def __init__(
        self,
        limits=TX90_LIMITS,
        tool=None,
        *,
        h: float = _G["h"],
        a1: float = _G["a1"],
        d: float = _G["d"],
        l2: float = _G["l2"],
        l3: float = _G["l3"],
        l6: float = _G["l6"],
        wrist_tol: float = 1e-10,
        limit_tol: float = 1e-12,
        dup_tol: float = 1e-9,
        orth_tol: float = 1e-6,
    ):
        lim = np.asarray(limits, dtype=float)
        if lim.shape != (6, 2):
            raise ValueError(f"limits must have shape (6, 2), got shape {lim.shape}")
        if not np.isfinite(lim).all():
            raise ValueError("limits contain NaN or inf")
        if (lim[:, 0] > lim[:, 1]).any():
            raise ValueError("limits: lower bound above upper bound")
        self.limits = lim.copy()
        self._lim = [tuple(r) for r in lim.tolist()]
        self.h, self.a1, self.d, self.l2, self.l3, self.l6 = (
            float(h), float(a1), float(d), float(l2), float(l3), float(l6))
        if self.l2 <= 0.0 or self.l3 <= 0.0:
            raise ValueError("l2 and l3 must be positive")
        self.wrist_tol = float(wrist_tol)
        self.limit_tol = float(limit_tol)
        self.dup_tol = float(dup_tol)
        self.orth_tol = float(orth_tol)
        if tool is None:
            self.tool = None
            self._tool_inv = None
        else:
            self.tool = _check_transform(tool, "tool", orth_tol).copy()
            self._tool_inv = _rigid_inverse(self.tool)

    # ------------------------------------------------------------------ helpers
    def fk(self, q) -> np.ndarray:
        """FK of the tool frame (flange if no tool) with this solver's geometry."""
        T = tx90_fk(q, self.h, self.a1, self.d, self.l2, self.l3, self.l6)
        return T if self.tool is None else T @ self.tool

    def _check_q_ref(self, q_ref) -> List[float]:
        try:
            q = np.asarray(q_ref, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"q_ref must be 6 numbers: {exc}") from None
        if q.ndim != 1:
            raise ValueError(f"q_ref must be a 1-D sequence of 6 values, got shape {q.shape}")
        if q.size != 6:
            raise ValueError(f"q_ref has {q.size} values, expected 6")
        if not np.isfinite(q).all():
            raise ValueError("q_ref contains NaN or inf")
        return q.tolist()

    def _equivalents(self, q: float, j: int) -> List[float]:
        """All q + 2*pi*k inside the limits of joint j (clipped within limit_tol)."""
        lo, hi = self._lim[j]
        tol = self.limit_tol
        v = q + _TWO_PI * math.ceil((lo - tol - q) / _TWO_PI)
        out = []
        while v <= hi + tol:
            out.append(lo if v < lo else (hi if v > hi else v))
            v += _TWO_PI
        return out

    # ------------------------------------------------------------------ solve
    def solve(self, pose, q_ref: Optional[Sequence[float]] = None) -> np.ndarray:
        """All joint solutions within the limits for a 4x4 pose.

        Parameters
        ----------
        pose : array_like (4, 4)
            ``T_base_link6`` or, if a tool was given, ``T_base_tool``.
        q_ref : array_like (6,), optional
            Reference configuration.  Used (a) at the wrist singularity, where
            q4 := q_ref[3] (if within the joint-4 limits, else 0 clipped into them)
            and q6 takes up the coupled sum; and (b) to sort the result by
            Euclidean joint distance to q_ref (nearest first).

        Returns
        -------
        np.ndarray (M, 6)
            Every solution within the limits: up to 8 branches, each expanded to
            all 2*pi-equivalent values of every joint inside the limits (so M can
            exceed 8).  Near-duplicates (all joints within ``dup_tol``) are merged.
            At the wrist singularity (|sin q5| < wrist_tol) only one wrist branch
            is produced per arm branch (the flip belongs to the same self-motion
            family), with q4 chosen as described above and *not* 2*pi-expanded;
            q6 absorbs q4 + q6 and is expanded.  Other arm branches of the same
            pose are usually not singular and are solved normally.
            ``(0, 6)`` if the pose is unreachable or all solutions violate limits.
            Order: branch order, or nearest-first when q_ref is given.

        Raises
        ------
        ValueError
            Malformed pose (shape, NaN/inf, non-orthonormal rotation, bottom row)
            or q_ref (length, NaN/inf).
        """
        P = _check_transform(pose, "pose", self.orth_tol)
        qr = None if q_ref is None else self._check_q_ref(q_ref)
        if self._tool_inv is not None:
            P = P @ self._tool_inv
        sols = self._solve_flange(P, qr)
        if not sols:
            return np.empty((0, 6))
        out = np.array(sols)
        if qr is not None and len(sols) > 1:
            dist = ((out - np.asarray(qr)) ** 2).sum(axis=1)
            out = out[np.argsort(dist, kind="stable")]
        return out

    def _solve_flange(self, P, qr) -> List[tuple]:
        """Core solver on a validated flange pose (4x4 array): the 8 closed-form branches of
        `_branches` (the one place the geometry is solved), pruned by the limits of joints
        1-3, merged where they coincide and expanded to every 2*pi equivalent in the limits."""
        lo4, hi4 = self._lim[3]
        q4_singular = qr[3] if qr is not None and lo4 <= qr[3] <= hi4 else min(max(0.0, lo4), hi4)
        q1_free = qr[0] if qr is not None else 0.0
        q, ok, singular = _branches(P[None], self.h, self.a1, self.d, self.l2, self.l3, self.l6,
                                    q4_singular=q4_singular, q1_free=q1_free, wrist_tol=self.wrist_tol)
        eq = self._equivalents
        base = []
        for b in np.flatnonzero(ok[0]).tolist():
            row = q[0, b].tolist()
            if not (eq(row[0], 0) and eq(row[2], 2) and eq(row[1], 1)):
                continue
            base.append((*row, bool(singular[0, b])))
        if not base:
            return []

        # Merge branches that coincide (shoulder/elbow singular, x ~ 0 or s3 ~ 0).
        if len(base) > 1:
            tol = self.dup_tol
            kept = []
            for b in base:
                for k in kept:
                    for i in range(6):
                        dq = (b[i] - k[i]) % _TWO_PI
                        if dq > _PI:
                            dq = _TWO_PI - dq
                        if dq >= tol:
                            break
                    else:
                        break  # all 6 joints equal mod 2*pi: duplicate
                else:
                    kept.append(b)
            base = kept

        # Expand every joint to all its 2*pi equivalents inside the limits.
        sols = []
        for b in base:
            q4s = [b[3]] if b[6] else eq(b[3], 3)  # a singular wrist's q4 is a choice: not expanded
            lists = [eq(b[0], 0), eq(b[1], 1), eq(b[2], 2), q4s, eq(b[4], 4), eq(b[5], 5)]
            sols.extend(itertools.product(*lists))
        return sols


def _branches(poses, h, a1, d, l2, l3, l6, q4_singular=None, q1_free=0.0, wrist_tol=1e-10):
    """The closed-form IK of N flange poses (N, 4, 4), every branch at once.

    Returns q (N, 8, 6), ok (N, 8) (the branch reaches the pose) and singular (N, 8) (the
    wrist is singular, |sin q5| < wrist_tol). Branch b = 4 * shoulder + 2 * elbow + wrist.
    Angles are in (-pi, pi] except q4 at a singular wrist when `q4_singular` is given: then
    q4 := q4_singular, q6 takes up the coupled sum, and the wrist-flip branch (the same
    self-motion family) is marked not ok. Without `q4_singular` singular wrists are not
    treated apart (q4 = atan2 of ~0, q6 exact for it). The wrist centre on the joint-1 axis
    (only possible with d = 0) takes q1 := q1_free.
    """
    poses = np.asarray(poses, float)
    n = poses.shape[0]
    rot, p = poses[:, :3, :3], poses[:, :3, 3]
    # Wrist centre: back off l6 along the flange z axis (Rz(q6) keeps z).
    w = p - l6 * rot[:, :, 2]
    wx, wy, v = w[:, 0], w[:, 1], w[:, 2] - h
    # Joint 1. In the link_1 frame the wrist centre is (x, d, z) with the fixed sideways
    # offset d, so r^2 = x^2 + d^2 (PUMA-style offset); x = +-root: the two shoulder branches.
    with np.errstate(over="ignore", invalid="ignore"):
        r2 = wx * wx + wy * wy
        finite = np.isfinite(r2 + v)
        disc = r2 - d * d
    reach_sh = finite & (disc >= -1e-14)
    root = np.sqrt(np.where(reach_sh, np.maximum(disc, 0.0), 0.0))
    wx, wy, v = (np.where(finite, a, 0.0)[:, None] for a in (wx, wy, v))
    axis_1 = r2 < 1e-24
    x = root[:, None] * _SIGNS  # (n, 2): shoulder
    # Rz(q1) (x, d) = (wx, wy): one atan2, no offset bookkeeping.
    q1 = np.where(axis_1[:, None], q1_free, np.arctan2(x * wy - d * wx, x * wx + d * wy))
    u = x - a1
    c3 = (u * u + v * v - l2 * l2 - l3 * l3) / (2.0 * l2 * l3)
    reach = reach_sh[:, None] & (np.abs(c3) <= 1.0 + 1e-12)  # (n, 2)
    c3 = np.clip(c3, -1.0, 1.0)
    c1, s1 = np.cos(q1)[..., None], np.sin(q1)[..., None]
    # The flange orientation in the link_1 frame: B = Rz(-q1) R, rows (n, 2, 3).
    b0 = c1 * rot[:, None, 0] + s1 * rot[:, None, 1]
    b1 = -s1 * rot[:, None, 0] + c1 * rot[:, None, 1]
    b2 = rot[:, None, 2]
    # Elbow: (n, 2, 2) for shoulder x elbow.
    s3 = np.sqrt(np.maximum(1.0 - c3 * c3, 0.0))[..., None] * _SIGNS
    c3, u, v = c3[..., None], u[..., None], v[..., None]
    q3 = np.arctan2(s3, c3)
    A, B = l2 + l3 * c3, l3 * s3
    # u = A sin q2 + B cos q2, v = A cos q2 - B sin q2 (solved for q2).
    q2 = np.arctan2(A * u - B * v, A * v + B * u)
    c23, s23 = np.cos(q2 + q3)[..., None], np.sin(q2 + q3)[..., None]
    # Wrist rotation M = Ry(-q23) B = Rz(q4) Ry(q5) Rz(q6) (ZYZ), rows (n, 2, 2, 3).
    m0 = c23 * b0[:, :, None] - s23 * b2[:, :, None]
    m1 = np.broadcast_to(b1[:, :, None], m0.shape)
    m2 = s23 * b0[:, :, None] + c23 * b2[:, :, None]
    sb = np.hypot(m0[..., 2], m1[..., 2])
    is_sing = (sb < wrist_tol) if q4_singular is not None else np.zeros(sb.shape, bool)
    # Wrist: (n, 2, 2, 2); the flip is (q4 + pi, -q5, q6 + pi).
    q4 = np.arctan2(m1[..., 2, None] * _SIGNS, m0[..., 2, None] * _SIGNS)
    sing = np.broadcast_to(is_sing[..., None], q4.shape)
    if q4_singular is not None:
        q4 = np.where(sing, q4_singular, q4)
    c4, s4 = np.cos(q4), np.sin(q4)
    q5 = np.arctan2(c4 * m0[..., 2, None] + s4 * m1[..., 2, None], m2[..., 2, None])
    # q6 from the residual Rz(-q4) M = Ry(q5) Rz(q6) (row 1 = (s6, c6, 0)); this keeps the
    # orientation exact even when q4 is ill-conditioned.
    q6 = np.arctan2(-s4 * m0[..., 0, None] + c4 * m1[..., 0, None], -s4 * m0[..., 1, None] + c4 * m1[..., 1, None])
    shape = q4.shape
    q = np.stack([np.broadcast_to(q1[:, :, None, None], shape), np.broadcast_to(q2[..., None], shape),
                  np.broadcast_to(q3[..., None], shape), q4, q5, q6], -1).reshape(n, 8, 6)
    ok = (np.broadcast_to(reach[:, :, None, None], shape) & ~(sing & _FLIP)).reshape(n, 8)
    singular = sing.reshape(n, 8)
    # Wrap to (-pi, pi] (q1_free and a chosen singular q4 are kept as given).
    wrapped = np.angle(np.exp(1j * q))
    keep = np.zeros_like(q, bool)
    keep[:, :, 0] = axis_1[:, None]
    keep[:, :, 3] = singular
    return np.where(keep, q, wrapped), ok, singular


_SIGNS = np.array([1.0, -1.0])
_FLIP = np.array([False, True])  # the wrist-flip branch (last axis of the (n, 2, 2, 2) layout)


def tx90_ik_branches(poses, h=_G["h"], a1=_G["a1"], d=_G["d"], l2=_G["l2"], l3=_G["l3"], l6=_G["l6"]):
    """All 8 closed-form branches for N flange poses at once (numpy, no limit handling).

    Returns (q, ok): q (N, 8, 6) with every angle in (-pi, pi], ok (N, 8) False where the
    branch does not reach the pose. Branch b = 4 * shoulder + 2 * elbow + wrist (bits of the
    sign choices). Used along edges, where the branch is known and the joints are unwrapped
    for continuity afterwards; `TX90IK.solve` is the general, limit-aware solver built on the
    same `_branches`.
    """
    q, ok, _ = _branches(np.asarray(poses, float), h, a1, d, l2, l3, l6)
    return q, ok
