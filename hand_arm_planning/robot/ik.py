# SPDX-License-Identifier: BSD-3-Clause
"""Closed-form inverse kinematics of the Staubli TX90 (6 DOF, spherical wrist).

The closed form is one compiled (numba) kernel for the 8 branches of a pose, shared by the
limit-aware solver (``TX90IK.solve``) and the batched one (``tx90_ik_branches``); no ROS
dependency.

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

import math
from typing import Optional, Sequence
import time

import numpy as np
from numba import njit

from hand_arm_planning.robot.angles import wrap_angle_once_scalar, wrap_angle_scalar
from hand_arm_planning.robot.kernels.jit import JIT_OPTIONS

__all__ = ["TX90_LIMITS", "TX90_GEOMETRY", "tx90_fk", "TX90IK", "tx90_ik_branches", "follow_branch",
           "nearest_solutions", "warm_up"]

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


def _kernel_layout(a: np.ndarray) -> np.ndarray:
    """A float64 array in the layout the kernels are compiled for: C order and writable (numba
    compiles other layouts and read-only arrays apart, at run time). Copies only if needed."""
    flags = a.flags
    return a if flags.c_contiguous and flags.writeable else np.array(a, dtype=np.float64, order="C")


def _as_matrix(T, name: str) -> np.ndarray:
    """T as a float64 4x4 array in the kernels' layout (`_kernel_layout`)."""
    try:
        M = np.asarray(T, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 4x4 matrix of numbers: {exc}") from None
    if M.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 matrix, got shape {M.shape}")
    return _kernel_layout(M)


def _raise_for_status(name: str, M: np.ndarray, status: int, err: float):
    """The ValueError for a `_transform_status` code (status 5: q_ref, see `_solve_kernel`)."""
    if status == 1:
        raise ValueError(f"{name} contains NaN or inf")
    if status == 2:
        raise ValueError(f"{name} rotation part is not orthonormal (max |R^T R - I| = {err:.3g})")
    if status == 3:
        raise ValueError(f"{name} rotation part is a reflection (det < 0)")
    if status == 4:
        raise ValueError(f"{name} bottom row must be [0, 0, 0, 1], got {M[3].tolist()}")
    if status == 5:
        raise ValueError("q_ref contains NaN or inf")
    raise AssertionError(f"unknown status {status}")


def _check_transform(T, name: str, orth_tol: float) -> np.ndarray:
    """Validate a 4x4 rigid transform, return it as a float array."""
    M = _as_matrix(T, name)
    status, err = _transform_status_kernel(M, orth_tol)
    if status:
        _raise_for_status(name, M, status, err)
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
        self._lim = np.array(lim, dtype=np.float64, order="C")  # the kernel's own copy
        self.h, self.a1, self.d, self.l2, self.l3, self.l6 = (
            float(h), float(a1), float(d), float(l2), float(l3), float(l6))
        if self.l2 <= 0.0 or self.l3 <= 0.0:
            raise ValueError("l2 and l3 must be positive")
        self.wrist_tol = float(wrist_tol)
        self.limit_tol = float(limit_tol)
        self.dup_tol = float(dup_tol)
        self.orth_tol = float(orth_tol)
        # The kernel's parameters (layout: _P_* below the class).
        self._params = np.array([self.h, self.a1, self.d, self.l2, self.l3, self.l6,
                                 self.wrist_tol, self.limit_tol, self.dup_tol, self.orth_tol])
        warm_up()
        if tool is None:
            self.tool = None
            self._tool_inv = np.eye(4)  # unused (has_tool False), for the kernel's signature
        else:
            self.tool = _check_transform(tool, "tool", orth_tol).copy()
            self._tool_inv = _rigid_inverse(self.tool)

    # ------------------------------------------------------------------ helpers
    def fk(self, q) -> np.ndarray:
        """FK of the tool frame (flange if no tool) with this solver's geometry."""
        T = tx90_fk(q, self.h, self.a1, self.d, self.l2, self.l3, self.l6)
        return T if self.tool is None else T @ self.tool

    def _check_q_ref(self, q_ref) -> np.ndarray:
        try:
            q = np.asarray(q_ref, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"q_ref must be 6 numbers: {exc}") from None
        if q.ndim != 1:
            raise ValueError(f"q_ref must be a 1-D sequence of 6 values, got shape {q.shape}")
        if q.size != 6:
            raise ValueError(f"q_ref has {q.size} values, expected 6")
        return _kernel_layout(q)  # NaN/inf: checked in the kernel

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
        P = _as_matrix(pose, "pose")
        if q_ref is None:
            qr, has_qr = _NO_REF, False
        else:
            try:
                qr, has_qr = self._check_q_ref(q_ref), True
            except ValueError:
                _check_transform(P, "pose", self.orth_tol)  # a bad pose is reported first
                raise
        # One compiled call: validation, the tool, the branches, limits, turns and order.
        status, err, out = _solve_kernel(P, self._tool_inv, self.tool is not None, self._params,
                                         self._lim, qr, has_qr)
        if status:
            _raise_for_status("pose", P, status, err)
        return out


# ====================================================================== compiled kernels
# The closed form is written once, in `_branches_one` (8 branches of one flange pose);
# `_solve_kernel` (limits, merging, 2*pi turns, q_ref order: `TX90IK.solve`) and
# `_branches_batch` (N poses, no limits: `tx90_ik_branches`) are built on it. Compilation is
# cached on disk (cache=True) like robot/kernels/'s; `warm_up` loads it once per process.
_NO_REF = np.zeros(6)  # writable, like every array passed to the kernels: numba compiles read-only arrays apart
# Layout of TX90IK._params: geometry (h, a1, d, l2, l3, l6), then the tolerances.
_P_WRIST_TOL, _P_LIMIT_TOL, _P_DUP_TOL, _P_ORTH_TOL = 6, 7, 8, 9


@njit(inline="always", **JIT_OPTIONS)
def _transform_status(M, orth_tol):
    """(code, err) of a 4x4 matrix: 0 a rigid transform; 1 NaN or inf; 2 rotation not
    orthonormal (err = max |R^T R - I|); 3 a reflection (det < 0); 4 bottom row not
    [0, 0, 0, 1] (within orth_tol)."""
    for r in range(4):
        for c in range(4):
            if not math.isfinite(M[r, c]):
                return 1, 0.0
    a, b, c = M[0, 0], M[0, 1], M[0, 2]
    e, f, g = M[1, 0], M[1, 1], M[1, 2]
    i, j, k = M[2, 0], M[2, 1], M[2, 2]
    err = max(abs(a * a + e * e + i * i - 1.0), abs(b * b + f * f + j * j - 1.0),
              abs(c * c + g * g + k * k - 1.0), abs(a * b + e * f + i * j),
              abs(a * c + e * g + i * k), abs(b * c + f * g + j * k))
    if err > orth_tol:
        return 2, err
    # Columns orthonormal: det = +-1; (col0 x col1) . col2 < 0 means a reflection.
    if (e * j - i * f) * c + (i * b - a * j) * g + (a * f - e * b) * k < 0.0:
        return 3, 0.0
    if max(abs(M[3, 0]), abs(M[3, 1]), abs(M[3, 2]), abs(M[3, 3] - 1.0)) > orth_tol:
        return 4, 0.0
    return 0, 0.0


@njit(**JIT_OPTIONS)
def _transform_status_kernel(M, orth_tol):
    return _transform_status(M, orth_tol)


@njit(inline="always", **JIT_OPTIONS)
def _matmul4(A, B, out):
    """out <- A @ B (4x4)."""
    for r in range(4):
        for c in range(4):
            out[r, c] = A[r, 0] * B[0, c] + A[r, 1] * B[1, c] + A[r, 2] * B[2, c] + A[r, 3] * B[3, c]


@njit(inline="always", **JIT_OPTIONS)
def _branches_one(P, geom, use_singular, q4_singular, q1_free, wrist_tol, q, ok, singular):
    """The closed-form IK of one flange pose P (4x4): every branch into q (8, 6), ok (8,)
    (the branch reaches the pose) and singular (8,) (the wrist is singular, |sin q5| <
    wrist_tol). Branch b = 4 * shoulder + 2 * elbow + wrist (bit set: the negative root).

    Angles are in [-pi, pi) except q1 when the wrist centre is on the joint-1 axis (only
    possible with d = 0: q1 := q1_free) and q4 at a singular wrist when `use_singular`: then
    q4 := q4_singular, q6 takes up the coupled sum, and the wrist-flip branch (the same
    self-motion family) is marked not ok. Without `use_singular` singular wrists are not
    treated apart (q4 = atan2 of ~0, q6 exact for it). A non-finite pose reaches nothing
    (q = 0, ok False)."""
    h, a1, d, l2, l3, l6 = geom[0], geom[1], geom[2], geom[3], geom[4], geom[5]
    # Wrist centre: back off l6 along the flange z axis (Rz(q6) keeps z).
    wx = P[0, 3] - l6 * P[0, 2]
    wy = P[1, 3] - l6 * P[1, 2]
    v = P[2, 3] - l6 * P[2, 2] - h
    r2 = wx * wx + wy * wy
    finite = math.isfinite(r2 + v)
    for r in range(3):
        for c in range(3):
            finite = finite and math.isfinite(P[r, c])
    if not finite:
        for b in range(8):
            ok[b] = False
            singular[b] = False
            for j in range(6):
                q[b, j] = 0.0
        return
    # Joint 1. In the link_1 frame the wrist centre is (x, d, z) with the fixed sideways
    # offset d, so r^2 = x^2 + d^2 (PUMA-style offset); x = +-root: the two shoulder branches.
    disc = r2 - d * d
    reach_sh = disc >= -1e-14
    root = math.sqrt(max(disc, 0.0)) if reach_sh else 0.0
    axis_1 = r2 < 1e-24
    for sh in range(2):
        x = root if sh == 0 else -root
        # Rz(q1) (x, d) = (wx, wy): one atan2, no offset bookkeeping.
        q1 = q1_free if axis_1 else wrap_angle_once_scalar(math.atan2(x * wy - d * wx, x * wx + d * wy))
        u = x - a1
        c3 = (u * u + v * v - l2 * l2 - l3 * l3) / (2.0 * l2 * l3)
        reach = reach_sh and abs(c3) <= 1.0 + 1e-12
        c3 = min(max(c3, -1.0), 1.0)
        c1, s1 = math.cos(q1), math.sin(q1)
        # The flange orientation in the link_1 frame: B = Rz(-q1) R (rows b0, b1, b2).
        b00 = c1 * P[0, 0] + s1 * P[1, 0]
        b01 = c1 * P[0, 1] + s1 * P[1, 1]
        b02 = c1 * P[0, 2] + s1 * P[1, 2]
        b10 = -s1 * P[0, 0] + c1 * P[1, 0]
        b11 = -s1 * P[0, 1] + c1 * P[1, 1]
        b12 = -s1 * P[0, 2] + c1 * P[1, 2]
        b22 = P[2, 2]
        root3 = math.sqrt(max(1.0 - c3 * c3, 0.0))
        q3_up = math.atan2(root3, c3)
        for el in range(2):
            s3 = root3 if el == 0 else -root3
            q3 = q3_up if el == 0 else -q3_up  # atan2 is odd in y
            A = l2 + l3 * c3
            B = l3 * s3
            # u = A sin q2 + B cos q2, v = A cos q2 - B sin q2 (solved for q2).
            q2 = math.atan2(A * u - B * v, A * v + B * u)
            q23 = q2 + q3
            c23, s23 = math.cos(q23), math.sin(q23)
            # Wrist rotation M = Ry(-q23) B = Rz(q4) Ry(q5) Rz(q6) (ZYZ); row 1 of M is b1.
            m00 = c23 * b00 - s23 * P[2, 0]
            m01 = c23 * b01 - s23 * P[2, 1]
            m02 = c23 * b02 - s23 * b22
            m22 = s23 * b02 + c23 * b22
            sb = math.hypot(m02, b12)  # |sin q5|
            is_sing = use_singular and sb < wrist_tol
            if is_sing:
                q4 = q4_singular
                c4, s4 = math.cos(q4), math.sin(q4)
            else:
                q4 = math.atan2(b12, m02)
                if sb > 0.0:
                    c4, s4 = m02 / sb, b12 / sb  # cos and sin of that atan2, without the calls
                else:
                    c4, s4 = math.cos(q4), math.sin(q4)
            q5 = math.atan2(c4 * m02 + s4 * b12, m22)
            # q6 from the residual Rz(-q4) M = Ry(q5) Rz(q6) (row 1 = (s6, c6, 0)); this keeps
            # the orientation exact even when q4 is ill-conditioned.
            q6 = math.atan2(-s4 * m00 + c4 * b10, -s4 * m01 + c4 * b11)
            b = 4 * sh + 2 * el
            q[b, 0] = q1
            q[b, 1] = wrap_angle_once_scalar(q2)
            q[b, 2] = wrap_angle_once_scalar(q3)
            q[b, 3] = q4 if is_sing else wrap_angle_once_scalar(q4)
            q[b, 4] = wrap_angle_once_scalar(q5)
            q[b, 5] = wrap_angle_once_scalar(q6)
            ok[b] = reach
            singular[b] = is_sing
            # The wrist flip (q4 + pi, -q5, q6 + pi): Rz(pi) Ry(-q5) Rz(pi) = Ry(q5). At a
            # singular wrist it is the same self-motion family: the same row, not ok.
            b += 1
            q[b, 0] = q1
            q[b, 1] = q[b - 1, 1]
            q[b, 2] = q[b - 1, 2]
            if is_sing:
                q[b, 3] = q4
                q[b, 4] = q[b - 1, 4]
                q[b, 5] = q[b - 1, 5]
            else:
                q[b, 3] = wrap_angle_once_scalar(q4 + _PI if q4 <= 0.0 else q4 - _PI)
                q[b, 4] = wrap_angle_once_scalar(-q5)
                q6 = q[b - 1, 5]
                q[b, 5] = q6 + _PI if q6 < 0.0 else q6 - _PI  # in [-pi, pi)
            ok[b] = reach and not is_sing
            singular[b] = is_sing


@njit(**JIT_OPTIONS)
def _branches_batch(poses, left, right, has_frames, geom, q, ok):
    """`_branches_one` for N poses (N, 4, 4) into q (N, 8, 6), ok (N, 8): of the flange poses
    left @ poses[n] @ right when has_frames, else poses[n]; singular wrists not treated
    apart, q1 := 0 on the joint-1 axis."""
    singular = np.empty(8, np.bool_)
    tmp = np.empty((4, 4))
    flange = np.empty((4, 4))
    for n in range(poses.shape[0]):
        if has_frames:
            _matmul4(left, poses[n], tmp)
            _matmul4(tmp, right, flange)
            _branches_one(flange, geom, False, 0.0, 0.0, 0.0, q[n], ok[n], singular)
        else:
            _branches_one(poses[n], geom, False, 0.0, 0.0, 0.0, q[n], ok[n], singular)


@njit(inline="always", **JIT_OPTIONS)
def _first_equivalent(q, lo, tol):
    """The smallest q + 2*pi*k >= lo - tol."""
    return q + _TWO_PI * np.ceil((lo - tol - q) / _TWO_PI)


@njit(inline="always", **JIT_OPTIONS)
def _n_equivalents(q, lo, hi, tol):
    """How many q + 2*pi*k lie inside [lo - tol, hi + tol]."""
    v = _first_equivalent(q, lo, tol)
    n = 0
    while v <= hi + tol:
        n += 1
        v += _TWO_PI
    return n


@njit(**JIT_OPTIONS)
def _solve_kernel(P, tool_inv, has_tool, params, lim, qr, has_qr):
    """(status, err, solutions): status and err of `_transform_status` for pose P (4x4), or
    5 when qr (used only if has_qr) is not finite; solutions (0, 6) unless status is 0.

    The solutions (M, 6) of flange pose P (P @ tool_inv if has_tool) within the limits lim
    (6, 2): the branches of `_branches_one` pruned by the limits of joints 1-3, merged where
    all joints agree mod
    2*pi within dup_tol, each joint expanded to all its 2*pi equivalents inside the limits
    (a value within limit_tol outside a limit is clipped onto it; a singular wrist's q4 is a
    choice and is not expanded), in branch order (itertools.product order within a branch),
    or sorted nearest-first (stable, squared joint distance) to qr when has_qr. At a singular
    wrist q4 := qr[3] when has_qr and it lies within joint 4's limits, else 0 clipped into
    them; on the joint-1 axis q1 := qr[0] (0 without qr)."""
    status, err = _transform_status(P, params[_P_ORTH_TOL])
    if status == 0 and has_qr:
        for j in range(6):
            if not math.isfinite(qr[j]):
                status = 5
    if status != 0:
        return status, err, np.empty((0, 6))
    if has_tool:
        flange = np.empty((4, 4))
        _matmul4(P, tool_inv, flange)
        P = flange
    wrist_tol, tol, dup_tol = params[_P_WRIST_TOL], params[_P_LIMIT_TOL], params[_P_DUP_TOL]
    lo4, hi4 = lim[3, 0], lim[3, 1]
    if has_qr and lo4 <= qr[3] <= hi4:
        q4_singular = qr[3]
    else:
        q4_singular = min(max(0.0, lo4), hi4)
    q1_free = qr[0] if has_qr else 0.0
    q = np.empty((8, 6))
    ok = np.empty(8, np.bool_)
    singular = np.empty(8, np.bool_)
    _branches_one(P, params, True, q4_singular, q1_free, wrist_tol, q, ok, singular)

    # Branches within the limits of joints 1-3, merged where they coincide (shoulder/elbow
    # singular, x ~ 0 or s3 ~ 0); joints 4-6 are checked by the expansion below (no turn of
    # one of them inside its limits: no rows).
    kept = np.empty(8, np.int64)
    n_kept = 0
    for b in range(8):
        if not ok[b]:
            continue
        if (_n_equivalents(q[b, 0], lim[0, 0], lim[0, 1], tol) == 0
                or _n_equivalents(q[b, 2], lim[2, 0], lim[2, 1], tol) == 0
                or _n_equivalents(q[b, 1], lim[1, 0], lim[1, 1], tol) == 0):
            continue
        duplicate = False
        for k in range(n_kept):
            same = True
            for j in range(6):
                if abs(wrap_angle_scalar(q[b, j] - q[kept[k], j])) >= dup_tol:
                    same = False
                    break
            if same:
                duplicate = True
                break
        if not duplicate:
            kept[n_kept] = b
            n_kept += 1

    # Expand every joint to all its 2*pi equivalents inside the limits.
    counts = np.empty((n_kept, 6), np.int64)
    total = 0
    for k in range(n_kept):
        b = kept[k]
        prod = 1
        for j in range(6):
            if j == 3 and singular[b]:
                counts[k, j] = 1
            else:
                counts[k, j] = _n_equivalents(q[b, j], lim[j, 0], lim[j, 1], tol)
            prod *= counts[k, j]
        total += prod
    out = np.empty((total, 6))
    row = 0
    idx = np.zeros(6, np.int64)
    for k in range(n_kept):
        b = kept[k]
        n_rows = 1
        for j in range(6):
            n_rows *= counts[k, j]
        if n_rows == 0:
            continue
        for j in range(6):
            idx[j] = 0
        for _ in range(n_rows):
            for j in range(6):
                if j == 3 and singular[b]:
                    v = q[b, j]
                else:
                    # The same cumulative sum as counting (v += 2 pi), then clipped.
                    lo, hi = lim[j, 0], lim[j, 1]
                    v = _first_equivalent(q[b, j], lo, tol)
                    for _i in range(idx[j]):
                        v += _TWO_PI
                    v = lo if v < lo else (hi if v > hi else v)
                out[row, j] = v
            row += 1
            # Next index tuple, the last joint fastest.
            j = 5
            while j >= 0:
                idx[j] += 1
                if idx[j] < counts[k, j]:
                    break
                idx[j] = 0
                j -= 1
    if has_qr and total > 1:
        dist = np.empty(total)
        for i in range(total):
            s = 0.0
            for j in range(6):
                e = out[i, j] - qr[j]
                s += e * e
            dist[i] = s
        order = np.argsort(dist, kind="mergesort")
        return 0, 0.0, out[order]
    return 0, 0.0, out


FOLLOW_OK, FOLLOW_NO_START, FOLLOW_UNREACHED, FOLLOW_JUMP, FOLLOW_END = 0, 1, 2, 3, 4


@njit(**JIT_OPTIONS)
def _follow_branch(branches, reach, arm_from, arm_to, max_step, out):
    """Continue the IK branch of arm_from along N poses: see `follow_branch`."""
    n = branches.shape[0]
    best, bi = np.inf, 0
    for b in range(8):
        if not reach[0, b]:
            continue
        worst = 0.0
        for j in range(6):
            e = abs(wrap_angle_scalar(branches[0, b, j] - arm_from[j]))
            worst = max(worst, e)
        if worst < best:
            best, bi = worst, b
    if best > 1e-6:
        return FOLLOW_NO_START
    for i in range(n):
        if not reach[i, bi]:
            return FOLLOW_UNREACHED
    for j in range(6):
        out[0, j] = arm_from[j]
    for i in range(1, n):
        for j in range(6):
            step = wrap_angle_scalar(branches[i, bi, j] - branches[i - 1, bi, j])
            if abs(step) > max_step:
                return FOLLOW_JUMP
            out[i, j] = out[i - 1, j] + step
    for j in range(6):
        if abs(out[n - 1, j] - arm_to[j]) > 1e-6:
            return FOLLOW_END
        out[n - 1, j] = arm_to[j]
    return FOLLOW_OK


def follow_branch(branches, reach, arm_from, arm_to, max_step: float):
    """The arm along N poses on the closed-form branch of arm_from, unwrapped for continuity.

    branches (N, 8, 6), reach (N, 8): `tx90_ik_branches` of the poses (the first pose is
    arm_from's, the last arm_to's). The branch is the one that gives arm_from at the first
    pose (to 1e-6 rad, mod 2 pi); its joints are followed pose to pose with steps wrapped to
    [-pi, pi). Returns (code, arm (N, 6)): code FOLLOW_OK, or why the motion is not one
    continuous branch: FOLLOW_NO_START (arm_from is on no reaching branch), FOLLOW_UNREACHED
    (the branch loses a pose), FOLLOW_JUMP (a joint steps more than max_step: a singularity
    or a branch change), FOLLOW_END (the last pose lands elsewhere than arm_to: another
    branch, or another turn of a joint). arm[0] is arm_from, arm[-1] arm_to exactly."""
    out = np.empty((branches.shape[0], 6))
    code = _follow_branch(np.ascontiguousarray(branches, dtype=float), np.ascontiguousarray(reach, dtype=np.bool_),
                          np.ascontiguousarray(arm_from, dtype=float), np.ascontiguousarray(arm_to, dtype=float),
                          float(max_step), out)
    return int(code), out


@njit(inline="always", **JIT_OPTIONS)
def _nearest_turn(q, lo, hi, r, tol):
    """(turn, |turn - r|): the angle q + 2 pi k inside [lo - tol, hi + tol] nearest to r, or
    (0, inf) when no turn of q is inside. It is the turn just below or just above r, or, when
    r is outside the range, the range's first or last turn."""
    v = q + _TWO_PI * math.floor((r - q) / _TWO_PI)
    pick, gap = 0.0, np.inf
    for cand in (v, v + _TWO_PI):
        if lo - tol <= cand <= hi + tol and abs(cand - r) < gap:
            pick, gap = cand, abs(cand - r)
    if gap == np.inf:
        first = _first_equivalent(q, lo, tol)
        if first <= hi + tol:
            last = first
            while last + _TWO_PI <= hi + tol:
                last += _TWO_PI
            pick = first if abs(first - r) <= abs(last - r) else last
            gap = abs(pick - r)
    return pick, gap


@njit(**JIT_OPTIONS)
def _nearest_turns(branches, reach, lim, ref, out, ok, which):
    """See `nearest_solutions`; out (N, 6), ok (N,), which (N,): the chosen branch's index."""
    pick = np.empty(6)
    for n in range(branches.shape[0]):
        best = np.inf
        for b in range(branches.shape[1]):
            if not reach[n, b]:
                continue
            worst = 0.0
            for j in range(6):
                pick[j], gap = _nearest_turn(branches[n, b, j], lim[j, 0], lim[j, 1], ref[n, j], 1e-9)
                worst = max(worst, gap)
                if worst >= best:
                    break
            if worst < best:
                best = worst
                which[n] = b
                for j in range(6):
                    out[n, j] = min(max(pick[j], lim[j, 0]), lim[j, 1])
        ok[n] = best < np.inf


def nearest_solutions(branches, reach, limits, ref):
    """Per pose, the solution within the limits nearest to ref in the max norm, over the
    reaching branches and every turn (+- 2 pi k) of each joint (per branch each joint's
    turn is chosen alone: that minimises the max norm; then the best branch).

    branches (N, B, 6), reach (N, B) (`tx90_ik_branches`, or a subset of its branches),
    limits (6, 2), ref (6,) or (N, 6). Returns (arm (N, 6), ok (N,), branch (N,)): ok False
    where no branch reaches the pose with every joint inside its limits (to 1e-9 rad); branch:
    the index (along B) of the branch chosen, -1 where none."""
    branches = np.ascontiguousarray(branches, dtype=float)
    n = branches.shape[0]
    ref_rows = np.empty((n, 6))  # writable, C strides: the one compiled version (warm_up's)
    ref_rows[:] = np.asarray(ref, float)
    ref = ref_rows
    out = np.zeros((n, 6))
    ok = np.zeros(n, np.bool_)
    which = np.full(n, -1, np.int64)
    _nearest_turns(branches, np.ascontiguousarray(reach, dtype=np.bool_), np.ascontiguousarray(limits, dtype=float),
                   ref, out, ok, which)
    return out, ok, which


_WARMED_UP = []


def warm_up() -> float:
    """Compile (or load from numba's disk cache) the IK kernels once per process, so the first
    solve of a plan does not pay it. Returns the seconds it took (0 after the first call)."""
    if _WARMED_UP:
        return 0.0

    t0 = time.perf_counter()
    P = tx90_fk(np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]))
    params = np.array([*(_G[k] for k in ("h", "a1", "d", "l2", "l3", "l6")), 1e-10, 1e-12, 1e-9, 1e-6])
    eye = np.eye(4)
    _transform_status_kernel(P, 1e-6)
    _solve_kernel(P, eye, True, params, np.array(TX90_LIMITS), np.zeros(6), True)
    _branches_batch(P[None], eye, eye, True, params[:6], np.empty((1, 8, 6)), np.empty((1, 8), np.bool_))
    _nearest_turns(np.zeros((1, 8, 6)), np.ones((1, 8), np.bool_), np.array(TX90_LIMITS), np.zeros((1, 6)),
                   np.empty((1, 6)), np.empty(1, np.bool_), np.empty(1, np.int64))
    _follow_branch(np.zeros((2, 8, 6)), np.ones((2, 8), np.bool_), np.zeros(6), np.zeros(6), 0.1, np.empty((2, 6)))
    _WARMED_UP.append(time.perf_counter() - t0)
    return _WARMED_UP[0]


def tx90_ik_branches(poses, h=_G["h"], a1=_G["a1"], d=_G["d"], l2=_G["l2"], l3=_G["l3"], l6=_G["l6"], *,
                     left=None, right=None):
    """All 8 closed-form branches for N flange poses at once (compiled, no limit handling).

    poses (N, 4, 4): flange poses in the base frame, or, with `left` and/or `right` (4x4),
    poses whose flange poses are left @ poses[n] @ right (e.g. world palm poses, the base's
    inverse and the palm -> flange transform), applied inside the kernel.

    Returns (q, ok): q (N, 8, 6) with every angle in [-pi, pi), ok (N, 8) False where the
    branch does not reach the pose (or the pose is not finite). Branch b = 4 * shoulder +
    2 * elbow + wrist (bits of the sign choices: shoulder x = +-sqrt(r^2 - d^2) in the link_1
    frame, elbow sin q3 >= 0 or <= 0, wrist sin q5 >= 0 or <= 0). Used along edges, where
    the branch is known and the joints are unwrapped for continuity afterwards;
    `TX90IK.solve` is the general, limit-aware solver built on the same `_branches_one`.
    """
    P = np.asarray(poses, float)
    if P.ndim != 3 or P.shape[1:] != (4, 4):
        raise ValueError(f"poses must have shape (N, 4, 4), got shape {P.shape}")
    n = P.shape[0]
    q = np.empty((n, 8, 6))
    ok = np.empty((n, 8), np.bool_)
    has_frames = left is not None or right is not None
    frames = [np.eye(4) if T is None else _kernel_layout(np.asarray(T, float)) for T in (left, right)]
    for T, name in zip(frames, ("left", "right")):
        if T.shape != (4, 4):
            raise ValueError(f"{name} must be a 4x4 matrix, got shape {T.shape}")
    _branches_batch(_kernel_layout(P), frames[0], frames[1], has_frames,
                    np.array([h, a1, d, l2, l3, l6], float), q, ok)
    return q, ok
