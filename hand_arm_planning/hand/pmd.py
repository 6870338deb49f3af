# SPDX-License-Identifier: BSD-3-Clause
"""Principal motion directions (PMDs) of a hand: fitting, files, sampling, projection.

The finger half of the paper's dimension reduction (Sec. III):
- `fit_pmds`: PCA of hand postures (mean-centre, SVD), directions sorted by variance, k kept
  (a number, or the fewest reaching a variance fraction), and the sampling box: half-widths
  lambda_i = c * sigma_i with one factor c chosen so that the box holds `box_fraction` of the
  samples (their projections onto the kept subspace).
- `default_pmds_from_limits`: a subspace without posture data, one open-to-closed sweep per
  finger between the joint limits (a fallback for a new hand, not a synergy).
- `PmdSet`: b (mean), E' (directions, one column per PMD), lambdas; Eq. (1)
  theta = E' e + b, uniform coordinates e in the box, and least-squares projection (the
  directions need not be orthonormal: the paper's are not).
- `FingerSampler` (Algorithm 1's finger part): draw in the box, map, reject postures outside
  the joint limits or in self-collision (never clipped). `UniformFingerSampler`: the baseline
  without PMDs, uniform in the joints' own limits, same rejection. Either reads its valid
  postures from a pool kept per process (`use_pool`, hand/posture_pool.py) when the planner
  asks (`finger_pool`).

Units are radians, flexion positive (the URDF's). No ROS here.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import yaml

from hand_arm_planning.hand.posture_pool import shared_pool
from hand_arm_planning.robot.model import LIMIT_TOLERANCE  # the one joint-limit tolerance
from hand_arm_planning.resources import data_path
from hand_arm_planning.yamlio import duplicates, excerpt, listing, number, one_line, read_yaml_mapping

FORMAT = "hand_arm_planning/pmd-v1"
DEFAULT_TOL = 1e-6  # rad: a posture farther than this from the subspace is "off" it


class SamplingError(RuntimeError):
    """The sampler ran out of attempts before collecting the requested postures."""


class SamplingInterrupted(SamplingError):
    """The sampler's stop condition fired (deadline or cancel) before it had the postures;
    `reason` is the stop condition's ('timeout' or 'cancelled'), `attempts` the draws made."""

    def __init__(self, message, reason, attempts):
        super().__init__(message)
        self.reason = reason
        self.attempts = attempts


# ---------------------------------------------------------------------------- the PMD set
@dataclass
class PmdSet:
    """A PMD subspace: theta = directions @ e + mean, e in [-lambdas, lambdas].

    directions: (n_joints, k), one column per PMD (unit vectors for fitted sets).
    Optional fit figures: explained_variance_ratio (of every component, length n_joints or
    at least k), box_coverage (fraction of the fit samples inside the box), n_samples.
    """

    joint_names: list
    mean: np.ndarray
    directions: np.ndarray
    lambdas: np.ndarray
    name: str = "pmd"
    source: str = ""
    explained_variance_ratio: Optional[np.ndarray] = None
    box_fraction: Optional[float] = None
    box_coverage: Optional[float] = None
    n_samples: Optional[int] = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        self.joint_names = [str(j) for j in self.joint_names]
        self.mean = np.asarray(self.mean, float)
        self.directions = np.asarray(self.directions, float)
        self.lambdas = np.asarray(self.lambdas, float)
        n = len(self.joint_names)
        if len(set(self.joint_names)) != n:
            raise ValueError(f"PMD set {self.name}: duplicate joint names {self.joint_names}")
        if self.mean.shape != (n,):
            raise ValueError(f"PMD set {self.name}: mean has shape {self.mean.shape}, expected ({n},)")
        if self.directions.ndim != 2 or self.directions.shape[0] != n or self.directions.shape[1] < 1:
            raise ValueError(f"PMD set {self.name}: directions have shape {self.directions.shape}, "
                             f"expected ({n}, k) with k >= 1")
        if self.directions.shape[1] > n:
            raise ValueError(f"PMD set {self.name}: {self.directions.shape[1]} directions for {n} joints")
        if self.lambdas.shape != (self.k,):
            raise ValueError(f"PMD set {self.name}: {self.lambdas.size} lambdas for {self.k} directions")
        for what, arr in (("mean", self.mean), ("directions", self.directions), ("lambdas", self.lambdas)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"PMD set {self.name}: {what} not finite")
        if np.any(self.lambdas <= 0):
            raise ValueError(f"PMD set {self.name}: lambdas must be > 0, got {self.lambdas.tolist()}")
        if np.linalg.matrix_rank(self.directions) < self.k:
            raise ValueError(f"PMD set {self.name}: the {self.k} directions are linearly dependent")
        self._pinv = np.linalg.pinv(self.directions)

    @property
    def k(self) -> int:
        return self.directions.shape[1]

    @property
    def dim(self) -> int:
        return len(self.joint_names)

    # ------------------------------------------------------------------ Eq. (1)
    def sample_coordinates(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, k) coordinates uniform in the box [-lambda_i, lambda_i]."""
        return rng.uniform(-self.lambdas, self.lambdas, size=(int(n), self.k))

    def postures_from_coordinates(self, e) -> np.ndarray:
        """theta = E' e + b for e (k,) or (n, k); returns (dim,) or (n, dim)."""
        e = np.asarray(e, float)
        if e.shape[-1] != self.k:
            raise ValueError(f"PMD set {self.name}: coordinates have {e.shape[-1]} values, expected {self.k}")
        return e @ self.directions.T + self.mean

    def project(self, theta):
        """Least-squares PMD coordinates of posture(s) and the distance to the subspace.

        theta (dim,) or (n, dim) -> (e (k,) or (n, k), residual () or (n,)), residual the
        Euclidean norm [rad] of theta - (E' e + b). Pseudo-inverse, not E'^T.
        """
        theta = np.asarray(theta, float)
        if theta.shape[-1] != self.dim:
            raise ValueError(f"PMD set {self.name}: posture has {theta.shape[-1]} values, "
                             f"expected {self.dim} ({', '.join(self.joint_names)})")
        d = theta - self.mean
        e = d @ self._pinv.T
        residual = np.linalg.norm(d - e @ self.directions.T, axis=-1)
        return e, residual

    def offset(self, theta) -> np.ndarray:
        """theta (dim,) or (n, dim) minus its least-squares projection onto the subspace (the
        vector whose norm project() returns as the residual)."""
        d = np.asarray(theta, float) - self.mean
        return d - (d @ self._pinv.T) @ self.directions.T

    def coordinates(self, theta, tol: float = DEFAULT_TOL, what: str = "posture") -> np.ndarray:
        """PMD coordinates of one posture that must lie on the subspace (ValueError if not)."""
        e, r = self.project(theta)
        if np.any(r > tol):
            raise ValueError(f"{what} is off the PMD subspace of {self.name}: residual "
                             f"{float(np.max(r)):.3g} rad > tolerance {tol:g}")
        return e

    def on_subspace(self, theta, tol: float = DEFAULT_TOL) -> np.ndarray:
        return self.project(theta)[1] <= tol

    def in_box(self, e, tol: float = 1e-12) -> np.ndarray:
        return np.all(np.abs(np.asarray(e, float)) <= self.lambdas + tol, axis=-1)

    def reorder(self, joint_names) -> "PmdSet":
        """The same set with its joints in another order (all of them, by name)."""
        joint_names = list(joint_names)
        if sorted(joint_names) != sorted(self.joint_names):
            raise ValueError(f"PMD set {self.name}: joints {self.joint_names} do not match {joint_names}")
        idx = [self.joint_names.index(j) for j in joint_names]
        return PmdSet(joint_names, self.mean[idx], self.directions[idx], self.lambdas, self.name,
                      self.source, self.explained_variance_ratio, self.box_fraction,
                      self.box_coverage, self.n_samples, dict(self.extra))

    def variance_table(self) -> str:
        """Text table: component, variance ratio, cumulative, lambda (kept ones marked)."""
        if self.explained_variance_ratio is None:
            return "no variance figures in this PMD set"
        ratio = np.asarray(self.explained_variance_ratio)
        cum = np.cumsum(ratio)
        lines = ["  PMD  variance  cumulative  lambda [rad]"]
        for i, (r, c) in enumerate(zip(ratio, cum)):
            lam = f"{self.lambdas[i]:.4f}" if i < self.k else "-"
            mark = " *" if i < self.k else ""
            lines.append(f"  {i + 1:3d}  {100 * r:7.2f}%  {100 * c:9.2f}%  {lam:>12s}{mark}")
        lines.append(f"  kept k = {self.k} (*), {100 * cum[self.k - 1]:.2f}% of the variance")
        if self.box_coverage is not None:
            req = f" (requested {100 * self.box_fraction:.1f}%)" if self.box_fraction is not None else ""
            lines.append(f"  sampling box holds {100 * self.box_coverage:.2f}% of the samples{req}")
        return "\n".join(lines)


# ---------------------------------------------------------------------------- fitting
def choose_k(ratio, k=None, variance=None) -> int:
    """k given, or the fewest components whose cumulative ratio reaches `variance`."""
    ratio = np.asarray(ratio, float)
    n = ratio.size
    if k is not None and variance is not None:
        raise ValueError("give either k or variance, not both")
    if k is not None:
        if int(k) != k or k < 1:
            raise ValueError(f"k must be a positive integer, got {k!r}")
        if k > n:
            raise ValueError(f"k = {k} is larger than the dimension {n}")
        return int(k)
    if variance is None:
        variance = 0.95
    if not (0 < variance <= 1):
        raise ValueError(f"variance fraction must be in (0, 1], got {variance!r}")
    cum = np.cumsum(ratio)
    # A tiny slack so that "reaches 95 %" is not lost to rounding when it is reached exactly.
    return int(min(n, np.searchsorted(cum, variance - 1e-12) + 1))


def box_scale(coords, sigma, fraction) -> tuple[float, float]:
    """Factor c so that the box |e_i| <= c sigma_i holds `fraction` of the coords.

    Each sample needs c >= max_i |e_i| / sigma_i to be inside; c is that quantity's
    `fraction` quantile (the smallest value reaching the fraction). Returns (c, coverage).
    """
    if not (0 < fraction <= 1):
        raise ValueError(f"box fraction must be in (0, 1], got {fraction!r}")
    need = np.max(np.abs(coords) / sigma, axis=1)
    s = np.sort(need)
    m = len(s)
    idx = max(0, int(math.ceil(fraction * m - 1e-9)) - 1)
    c = float(s[idx])
    coverage = float(np.mean(need <= c))
    return c, coverage


def fit_pmds(postures, joint_names, k=None, variance=None, box_fraction=0.95, name="pmd",
             source="") -> PmdSet:
    """PCA of postures (N, n_joints) -> PmdSet with k directions and the sampling box.

    Directions are unit vectors sorted by decreasing variance, each with its largest
    component made positive (a deterministic sign). lambda_i = c sigma_i with c from
    `box_scale`; box_coverage is the fraction of the samples whose projections lie inside.
    """
    x = np.asarray(postures, float)
    joint_names = list(joint_names)
    if x.ndim != 2:
        raise ValueError(f"postures must be a 2-D array (N, {len(joint_names)}), got shape {x.shape}")
    n, d = x.shape
    if d != len(joint_names):
        raise ValueError(f"postures have {d} columns but {len(joint_names)} joint names")
    if not np.all(np.isfinite(x)):
        rows = np.unique(np.nonzero(~np.isfinite(x))[0])
        raise ValueError(f"postures not finite in row(s) {rows[:10].tolist()}")
    if n <= d:
        raise ValueError(f"{n} samples are too few for {d} joints (need more than {d})")
    if k is not None and (int(k) != k or k < 1 or k > d):
        raise ValueError(f"k = {k} must be an integer in 1 .. {d} (the dimension)")
    mean = x.mean(axis=0)
    xc = x - mean
    _, s, vt = np.linalg.svd(xc, full_matrices=False)
    var = s ** 2 / (n - 1)
    total = var.sum()
    if total <= 0:
        raise ValueError("the postures do not vary: no principal directions")
    ratio = var / total
    kk = choose_k(ratio, k, variance)
    dirs = vt[:kk].T.copy()  # (d, k)
    for j in range(kk):
        if dirs[np.argmax(np.abs(dirs[:, j])), j] < 0:
            dirs[:, j] *= -1
    sigma = np.sqrt(var[:kk])
    if np.any(sigma <= 0):
        raise ValueError(f"k = {kk} keeps directions without variance (rank {int(np.sum(var > 0))})")
    coords = xc @ dirs
    c, coverage = box_scale(coords, sigma, box_fraction)
    return PmdSet(joint_names, mean, dirs, c * sigma, name=name, source=source,
                  explained_variance_ratio=ratio, box_fraction=float(box_fraction),
                  box_coverage=coverage, n_samples=n,
                  extra={"box_sigma_factor": c, "stddev": sigma.tolist()})


def box_coverage(pmd: PmdSet, postures) -> float:
    """Fraction of postures whose least-squares projections lie in the sampling box."""
    e, _ = pmd.project(np.asarray(postures, float))
    return float(np.mean(pmd.in_box(e)))


DEFAULT_KIND = "default_from_limits"  # PmdSet.extra['kind'] of the sets made below


def default_pmds_from_limits(joint_names, lower, upper, groups=None, name="default", source="") -> PmdSet:
    """A PMD subspace for a hand without posture data: one open-to-closed sweep per finger.

    mean b: the middle of each joint's range. Direction i: the unit vector from group i's
    lower limits to its upper limits (the group's joints only, zero elsewhere), and
    lambda_i half that span's norm, so that e_i = -lambda_i puts the group's joints at their
    lower limits ("open"), e_i = +lambda_i at their upper limits ("closed") and the box
    covers each group's sweep exactly: every box corner is a posture at the limits, every
    point of the box within them (no draw is rejected for the limits).

    groups: lists of joint indices (each finger's joints), disjoint and non-empty; None means
    one group of all joints (the whole hand closes at once). A joint in no group stays at
    the middle of its range. Directions are ordered as the groups, all components >= 0.

    What this is not: a synergy. It is a fallback that makes the PMD planner usable on a hand
    before postures are recorded for it, and it has the limits of a guess from the URDF
    alone:
    - "closed" is each joint's upper limit: right when a joint's upper limit flexes (the
      convention of this package's URDFs); a joint that flexes towards its lower limit opens
      while the others close;
    - within a group every joint moves in proportion to its range, abduction or rotation
      joints (a thumb's roll, a finger's base) included: they sweep from one limit to the
      other together with flexion, not held at a neutral angle;
    - fingers are independent coordinates: nothing couples them (k = the number of groups),
      so pre-shapes that need several fingers to move together take several coordinates;
    - joints with infinite limits (continuous joints) have no range to sweep: refused.
    The set has no variance figures (explained_variance_ratio None); extra records
    kind 'default_from_limits' and the groups' joint names.
    """
    joint_names = [str(j) for j in joint_names]
    n = len(joint_names)
    lower = np.asarray(lower, float).reshape(-1)
    upper = np.asarray(upper, float).reshape(-1)
    if lower.shape != (n,) or upper.shape != (n,):
        raise ValueError(f"default PMDs: {lower.size} lower and {upper.size} upper limits for {n} joints")
    bad = [joint_names[i] for i in range(n) if not (np.isfinite(lower[i]) and np.isfinite(upper[i]))]
    if bad:
        raise ValueError(f"default PMDs: joint(s) {listing(bad)} have no finite limits (no range to sweep)")
    bad = [joint_names[i] for i in range(n) if lower[i] > upper[i]]
    if bad:
        raise ValueError(f"default PMDs: joint(s) {listing(bad)} have a lower limit above the upper")
    if groups is None:
        groups = [list(range(n))]
    groups = [list(g) for g in groups]
    if not groups:
        raise ValueError("default PMDs: no groups")
    owner = {}
    for gi, g in enumerate(groups):
        if not g:
            raise ValueError(f"default PMDs: group {gi + 1} is empty")
        for i in g:
            if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)) or not 0 <= i < n:
                raise ValueError(f"default PMDs: group {gi + 1}: {excerpt(i)} is not a joint index in 0 .. {n - 1}")
            if int(i) in owner:
                raise ValueError(f"default PMDs: joint {joint_names[i]} is in group {owner[int(i)] + 1} and "
                                 f"group {gi + 1} (groups must be disjoint)")
            owner[int(i)] = gi
    mean = (lower + upper) / 2
    dirs = np.zeros((n, len(groups)))
    lambdas = np.zeros(len(groups))
    for gi, g in enumerate(groups):
        span = np.zeros(n)
        span[g] = upper[g] - lower[g]
        norm = float(np.linalg.norm(span))
        if not norm > 0:
            raise ValueError(f"default PMDs: group {gi + 1} ({listing([joint_names[i] for i in g])}) "
                             f"has no range (lower = upper limits)")
        dirs[:, gi] = span / norm
        lambdas[gi] = norm / 2
    extra = {"kind": DEFAULT_KIND, "groups": [[joint_names[i] for i in g] for g in groups]}
    return PmdSet(joint_names, mean, dirs, lambdas, name=name, source=source, extra=extra)


# ---------------------------------------------------------------------------- files
def _vector(data, key, path, length=None):
    if key not in data:
        raise ValueError(f"PMD file {path}: missing field {key!r}")
    v = data[key]
    if not isinstance(v, (list, tuple)):
        raise ValueError(f"PMD file {path}: field {key!r} must be a list, got {type(v).__name__}")
    out = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise ValueError(f"PMD file {path}: field {key!r}[{i}] = {excerpt(x)} is not a number")
        out.append(number(x, f"PMD file {path}: field {key!r}[{i}]"))
    if length is not None and len(out) != length:
        raise ValueError(f"PMD file {path}: field {key!r} has {len(out)} values, expected {length}")
    return out


def load_pmd(path) -> PmdSet:
    """Read a hand_arm_planning/pmd-v1 YAML file (see docs/pmd.md)."""
    path = Path(path)
    data = read_yaml_mapping(path, "PMD file")
    fmt = data.get("format")
    if fmt != FORMAT:
        raise ValueError(f"PMD file {path}: unknown format {excerpt(fmt)} (expected {FORMAT!r})")
    names = data.get("joint_names")
    if not isinstance(names, list) or not names or not all(isinstance(j, str) for j in names):
        raise ValueError(f"PMD file {path}: field 'joint_names' must be a non-empty list of names")
    if len(set(names)) != len(names):
        raise ValueError(f"PMD file {path}: field 'joint_names' has duplicates: {listing(duplicates(names))}")
    n = len(names)
    mean = _vector(data, "mean", path, n)
    dirs = data.get("directions")
    if not isinstance(dirs, list) or not dirs:
        raise ValueError(f"PMD file {path}: field 'directions' must be a non-empty list of vectors")
    if len(dirs) > n:
        raise ValueError(f"PMD file {path}: {len(dirs)} directions for {n} joints")
    cols = []
    for j, d in enumerate(dirs):
        if not isinstance(d, list):
            raise ValueError(f"PMD file {path}: field 'directions'[{j}] must be a list of {n} numbers, "
                             f"got {excerpt(d)}")
        cols.append(_vector({f"directions[{j}]": d}, f"directions[{j}]", path, n))
    lambdas = _vector(data, "lambdas", path, len(dirs))
    if any(x <= 0 for x in lambdas):
        raise ValueError(f"PMD file {path}: field 'lambdas' must be > 0, got {excerpt(lambdas)}")
    opt = {}
    if "explained_variance_ratio" in data:
        opt["explained_variance_ratio"] = np.array(_vector(data, "explained_variance_ratio", path))
        if opt["explained_variance_ratio"].size < len(dirs):
            raise ValueError(f"PMD file {path}: field 'explained_variance_ratio' has fewer values "
                             f"than the {len(dirs)} directions")
    for key in ("box_coverage", "box_fraction"):
        if key in data:
            opt[key] = number(data[key], f"PMD file {path}: field {key!r}", low=0, high=1)
    if "n_samples" in data:
        opt["n_samples"] = number(data["n_samples"], f"PMD file {path}: field 'n_samples'", integer=True,
                                  low=0, high=2 ** 63 - 1)
    known = {"format", "name", "source", "joint_names", "mean", "directions", "lambdas",
             "explained_variance_ratio", "box_coverage", "box_fraction", "n_samples"}
    extra = {k: v for k, v in data.items() if k not in known}
    try:
        return PmdSet(names, mean, np.array(cols).T, lambdas, name=str(data.get("name", path.stem)),
                      source=str(data.get("source", "")), extra=extra, **opt)
    except ValueError as exc:
        raise ValueError(f"PMD file {path}: {one_line(exc)}") from None


def resolve_pmd_path(path) -> Path:
    """Where the planner reads a `pmd_file` from: the path itself when it is absolute or an
    existing file, else the package's data file of that name (resources.data_path)."""
    full = Path(path)
    if not full.is_absolute() and not full.is_file():
        full = data_path(str(path))
    return full


def load_pmd_for(path, joint_names) -> PmdSet:
    """A PMD file as the planner uses it (`pmd_file`): resolved by resolve_pmd_path and
    reordered to `joint_names` (the system's hand joints). ValueError/OSError name the file."""
    return load_pmd(resolve_pmd_path(path)).reorder(joint_names)


def _fmt(v, digits=9):
    return "[" + ", ".join(f"{float(x):.{digits}f}" for x in v) + "]"


def save_pmd(pmd: PmdSet, path, header: str = "") -> Path:
    """Write pmd-v1 YAML (header lines become '# ' comments at the top)."""
    path = Path(path)
    lines = [("# " + h).rstrip() for h in header.splitlines()] if header else []
    lines += [f"format: {FORMAT}", f"name: {pmd.name}"]
    if pmd.source:
        lines.append(f"source: {json.dumps(pmd.source)}")
    lines.append("joint_names: [" + ", ".join(pmd.joint_names) + "]")
    lines.append("mean: " + _fmt(pmd.mean))
    lines.append("directions:")
    for j in range(pmd.k):
        lines.append("  - " + _fmt(pmd.directions[:, j]) + f"  # PMD {j + 1}")
    lines.append("lambdas: " + _fmt(pmd.lambdas))
    if pmd.explained_variance_ratio is not None:
        lines.append("explained_variance_ratio: " + _fmt(pmd.explained_variance_ratio, 6))
    if pmd.box_fraction is not None:
        lines.append(f"box_fraction: {pmd.box_fraction:.6g}")
    if pmd.box_coverage is not None:
        lines.append(f"box_coverage: {pmd.box_coverage:.6f}")
    if pmd.n_samples is not None:
        lines.append(f"n_samples: {pmd.n_samples}")
    for key, v in pmd.extra.items():
        lines.append(yaml.safe_dump({key: v}, default_flow_style=True, width=1000).strip()
                     .removeprefix("{").removesuffix("}"))
    path.write_text("\n".join(lines) + "\n")
    return path


# ---------------------------------------------------------------------------- samplers
def hand_validity_from_robot(model, checker, joint_names) -> Callable[[np.ndarray], np.ndarray]:
    """Callable (n, len(joint_names)) -> bool (n,): True where the hand is not in
    self-collision. Other joints (the arm) are held at the middle of their limits, clamped to
    include 0 where possible; hand self-collision does not depend on them."""
    idx = np.array([model.joint_index(j) for j in joint_names])
    fill = np.clip(np.zeros(model.dof), model.lower, model.upper)

    def valid(theta):
        theta = np.atleast_2d(theta)
        q = np.tile(fill, (theta.shape[0], 1))
        q[:, idx] = theta
        return ~checker.in_collision(q, categories={"hand"})

    return valid


def hand_validity_key(checker) -> tuple:
    """What `hand_validity_from_robot`'s test depends on besides the robot model: the checker's
    hand self pairs (its collision configuration may leave some out)."""
    return tuple(p for p in checker.self_pairs if p[2] == "hand")


def robot_limits(model, joint_names):
    idx = np.array([model.joint_index(j) for j in joint_names])
    return model.lower[idx].copy(), model.upper[idx].copy()


class _RejectionSampler:
    """Common loop: draw a batch, map it, keep what passes the limits and the validity test."""

    def __init__(self, joint_names, lower, upper, valid=None, batch_size=8,
                 max_attempts=200_000, limit_tol=LIMIT_TOLERANCE, prefetch=0):
        self.joint_names = list(joint_names)
        self.lower = np.asarray(lower, float)
        self.upper = np.asarray(upper, float)
        n = len(self.joint_names)
        if self.lower.shape != (n,) or self.upper.shape != (n,):
            raise ValueError(f"limits must have {n} values, got {self.lower.shape} and {self.upper.shape}")
        if np.any(self.lower > self.upper):
            raise ValueError("lower limit above upper limit")
        if int(batch_size) < 1 or int(max_attempts) < 1:
            raise ValueError("batch_size and max_attempts must be >= 1")
        self.valid = valid
        self.batch_size = int(batch_size)
        self.max_attempts = int(max_attempts)
        self.limit_tol = limit_tol
        self.attempts = 0  # counters accumulate over calls
        self.rejected_limits = 0
        self.rejected_collision = 0
        self.last_coordinates = None
        # prefetch > 0: valid postures are drawn this many at a time and handed out in order
        # (the same i.i.d. draws; one validity call serves many small requests).
        self.prefetch = int(prefetch)
        if self.prefetch < 0:
            raise ValueError(f"prefetch must be >= 0, got {prefetch}")
        self._pool_q = self._pool_e = None
        # A process-wide pool of valid postures (hand/posture_pool.py; `use_pool`), read from
        # an entry drawn from the plan's random stream on the first request.
        self.pool = None
        self._pool_next = None

    def _draw(self, rng, n):  # -> (coords, postures)
        raise NotImplementedError

    def distribution_key(self) -> tuple:
        """What the distribution of the valid postures depends on besides the robot model (the
        validity test's hand): the sampler's kind, joints, limits and tolerance (and PMD set)."""
        return (type(self).__name__, tuple(self.joint_names), self.lower.tobytes(), self.upper.tobytes(),
                float(self.limit_tol))

    def use_pool(self, model, size: int, validity_key=()) -> None:
        """Read valid postures from the process's pool of `size` entries for this distribution on
        `model` (posture_pool.shared_pool; validity_key: what the validity test depends on
        besides the model, e.g. the checked hand self pairs), instead of rejecting afresh."""
        self.pool = shared_pool(model, (self.distribution_key(), tuple(validity_key)), size)
        self._pool_next = None

    def _accept(self, q) -> np.ndarray:
        """(n,) which postures q (n, joints) pass the joint limits and the validity test,
        counted in the sampler's rejections."""
        ok = np.all((q >= self.lower - self.limit_tol) & (q <= self.upper + self.limit_tol), axis=1)
        self.rejected_limits += int(np.sum(~ok))
        if self.valid is not None and np.any(ok):
            free = np.asarray(self.valid(q[ok]), bool)
            self.rejected_collision += int(np.sum(~free))
            ok[np.nonzero(ok)[0][~free]] = False
        self.attempts += len(q)
        return ok

    def acceptance_rate(self) -> float:
        accepted = self.attempts - self.rejected_limits - self.rejected_collision
        return accepted / self.attempts if self.attempts else float("nan")

    def sample_with_coordinates(self, rng: np.random.Generator, n: int, stop=None):
        """n valid postures (n, dim) and their sampler coordinates; SamplingError if more than
        max_attempts draws are needed, SamplingInterrupted when `stop` (an object with
        `stop()` and `reason`, e.g. planning.stop.StopCondition) fires between batches.
        With `prefetch`, from the pool of postures drawn earlier, refilled when short; after
        `use_pool`, from the process's posture pool, read on from a start drawn from `rng` at
        the first request (the same postures for the same stream, whatever ran before)."""
        n = int(n)
        if self.pool is not None:
            if self._pool_next is None:  # where this sampler's reading starts: the plan's own draw
                self._pool_next = self.pool.start(rng)
            q, e = self.pool.take(self, self._pool_next, n, stop)
            self._pool_next = (self._pool_next + n) % self.pool.size
            self.last_coordinates = e
            return q, e
        if self.prefetch <= n:
            q, e = self.draw_valid(rng, n, n, stop)
        else:
            have = 0 if self._pool_q is None else len(self._pool_q)
            if have < n:
                q, e = self.draw_valid(rng, n - have, self.prefetch, stop)
                if have:
                    q, e = np.concatenate([self._pool_q, q]), np.concatenate([self._pool_e, e])
            else:
                q, e = self._pool_q, self._pool_e
            self._pool_q, self._pool_e = q[n:], e[n:]
            q, e = q[:n], e[:n]
        self.last_coordinates = e
        return q, e

    def fill_pool(self, stop=None) -> int:
        """Fill the process's posture pool this sampler reads (`use_pool`) now: the chunks
        filled (0 without a pool or when it is full)."""
        return self.pool.fill(self, stop) if self.pool is not None else 0

    def _pooled(self, model, checker, pool_size: int):
        """from_robot's last step: `use_pool` with the robot's hand validity key when
        pool_size > 0; returns the sampler."""
        if pool_size:
            self.use_pool(model, pool_size, hand_validity_key(checker))
        return self

    def draw_valid(self, rng, need: int, want: int, stop=None, batch: int | None = None, what: str = ""):
        """At least `need` (up to `want`) valid postures and their coordinates, drawn from rng.
        batch: draws a round (a fixed schedule: the same rng gives the same postures whatever
        the sampler drew before, as the posture pool needs); None: about what the acceptance
        rate so far says is needed. SamplingError / SamplingInterrupted as
        `sample_with_coordinates`, their message naming `what` the draws were for."""
        got_q, got_e, have, tries = [], [], 0, 0
        for_what = f" {what}" if what else ""
        while have < want:
            if stop is not None and tries and stop.stop():
                if have >= need:
                    break
                raise SamplingInterrupted(
                    f"{type(self).__name__}: stopped ({stop.reason}) with {have} of {need} valid postures "
                    f"after {tries} draws{for_what} ({self.rejected_limits} outside the joint limits, "
                    f"{self.rejected_collision} in self-collision so far)", stop.reason, tries)
            if tries >= self.max_attempts:
                if have >= need:
                    break
                raise SamplingError(
                    f"{type(self).__name__}: only {have} of {need} valid postures after {tries} draws "
                    f"(max_attempts={self.max_attempts}; {self.rejected_limits} outside the joint "
                    f"limits, {self.rejected_collision} in self-collision so far){for_what}")
            if batch is None:
                # Draw about what the acceptance rate so far says is needed (self-collision checks
                # dominate the cost, so a large fixed batch would waste most of them).
                rate = self.acceptance_rate() if self.attempts >= 50 else 0.5
                wanted = math.ceil(1.3 * (want - have) / max(rate, 0.02))
                m = min(self.max_attempts - tries, max(self.batch_size, wanted))
            else:
                m = min(self.max_attempts - tries, int(batch))
            e, q = self._draw(rng, m)
            tries += m
            ok = self._accept(q)
            got_q.append(q[ok])
            got_e.append(e[ok])
            have += int(ok.sum())
        q = np.concatenate(got_q)[:want] if got_q else np.zeros((0, len(self.joint_names)))
        e = np.concatenate(got_e)[:want] if got_e else np.zeros((0, 0))
        return q, e

    def sample(self, rng: np.random.Generator, n: int, stop=None) -> np.ndarray:
        """n valid postures (n, dim); their coordinates are in `last_coordinates`."""
        return self.sample_with_coordinates(rng, n, stop)[0]


class FingerSampler(_RejectionSampler):
    """Algorithm 1's finger sampling: e uniform in the PMD box, theta = E' e + b, rejected
    (never clipped) if outside the joint limits or `valid(theta)` is False.

    Coordinates of the samples: the e vectors (k,), from `sample_with_coordinates` or
    `last_coordinates` after `sample`.
    """

    def __init__(self, pmd: PmdSet, lower, upper, valid=None, **kw):
        super().__init__(pmd.joint_names, lower, upper, valid, **kw)
        self.pmd = pmd

    @classmethod
    def from_robot(cls, pmd: PmdSet, model, checker, pool_size: int = 0, **kw) -> "FingerSampler":
        """Limits from the robot model, validity = no hand self-collision (checker); pool_size
        > 0: valid postures from the process's pool of that many (`use_pool`)."""
        lo, hi = robot_limits(model, pmd.joint_names)
        return cls(pmd, lo, hi, hand_validity_from_robot(model, checker, pmd.joint_names), **kw)._pooled(
            model, checker, pool_size)

    def distribution_key(self) -> tuple:
        pmd = self.pmd
        return super().distribution_key() + (pmd.mean.tobytes(), pmd.directions.tobytes(), pmd.lambdas.tobytes())

    def _draw(self, rng, n):
        e = self.pmd.sample_coordinates(rng, n)
        return e, self.pmd.postures_from_coordinates(e)


class UniformFingerSampler(_RejectionSampler):
    """The baseline without PMDs: every joint uniform within its limits, same rejection of
    self-collisions. Its coordinates are the postures themselves."""

    @classmethod
    def from_robot(cls, joint_names, model, checker, pool_size: int = 0, **kw) -> "UniformFingerSampler":
        lo, hi = robot_limits(model, joint_names)
        return cls(joint_names, lo, hi, hand_validity_from_robot(model, checker, joint_names), **kw)._pooled(
            model, checker, pool_size)

    def _draw(self, rng, n):
        q = rng.uniform(self.lower, self.upper, size=(n, len(self.joint_names)))
        return q, q
