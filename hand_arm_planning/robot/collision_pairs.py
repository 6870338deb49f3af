# SPDX-License-Identifier: BSD-3-Clause
"""The allowed self-collision pairs of a robot, found as MoveIt's Setup Assistant finds them.

`generate_allowed_pairs` classifies every pair of links that both carry collision geometry
(the pairs the `CollisionChecker` could check; the geometries of one link are never a pair)
in this order, the first reason that applies winning:

- `adjacent`: joined by a joint, directly or through links without geometry (the checker's
  own rule: it never checks these whatever the config says);
- `default`: in collision at the default configuration (every joint at 0 clipped into its
  limits, or the configuration given);
- `always`: in collision in at least `always_fraction` of the random configurations;
- `never`: in collision in none of the random configurations;
- `checked`: the rest, which the checker keeps checking.

The random configurations are uniform within the joint limits (continuous joints within
[-pi, pi]); mimic joints follow their leaders through the forward kinematics. Collisions are
the checker's own answers (`CollisionChecker.colliding_pairs`: the compiled kernels for the
primitives, python-fcl for meshes), so a pair is decided exactly as the planner would decide it.

Caveat of `never` (as in the Setup Assistant): a pair seen in collision in none of N samples
may still collide, in a part of the joint space too small for the samples to hit. With N
independent samples the colliding share of the joint space is below about 3/N at 95%
confidence (the "rule of three"; 6e-5 for the default 50000), not 0: review the never pairs of
links that can come close (e.g. fingertips against the forearm) before trusting them, since
an allowed pair is never checked again.

What sampling cannot find: a pair whose collision geometry is more conservative than the
parts (a bounding box that holds its neighbour over part of a joint's range) collides in
some but not nearly all samples and stays 'checked'. On the TX90+SAH this is config/
collision.yaml's hand-written (link_4, link_6): link_4's box holds the flange for about 60% of
joint_5's range. Such pairs still have to be allowed by hand.

`write_allowed_pairs` writes the result as the `allowed_pairs` YAML that
`collision.load_allowed_pairs` reads (the format of config/collision.yaml).
"""
from __future__ import annotations

import math
import os
import shlex
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from hand_arm_planning.robot.collision import CollisionChecker
from hand_arm_planning.robot.model import RobotModel
from hand_arm_planning.yamlio import excerpt, one_line

__all__ = ["PairResult", "PairReport", "generate_allowed_pairs", "write_allowed_pairs",
           "REASONS", "ALLOWED_REASONS", "DEFAULT_SAMPLES", "DEFAULT_ALWAYS_FRACTION"]

# MoveIt's Setup Assistant's default is 10000. Here a sample costs about 55 us on the TX90+SAH
# (190 checked pairs), so the default is 50000 (about 3 s): against a 100000-sample run, 10000
# samples called 3-8 pairs 'never' that collide in 1e-5 to 1.3e-4 of the joint space (a finger
# against the forearm, thumb against palm), 50000 samples 1-3 pairs below 3e-5.
DEFAULT_SAMPLES = 50000
DEFAULT_ALWAYS_FRACTION = 0.95
REASONS = ("adjacent", "default", "always", "never", "checked")
ALLOWED_REASONS = ("adjacent", "default", "always", "never")
_BATCH = 500  # configurations between two stop/progress calls
_SELF = ("arm", "hand", "hand_arm")  # the checker's self-collision categories


@dataclass(frozen=True)
class PairResult:
    """One link pair (first before second in the URDF's link order): why it is allowed (or
    'checked'), and in how many of the random configurations it collided (`collisions`,
    `share` = collisions / samples; NaN for adjacent pairs, which are not sampled, and when no
    sample was drawn)."""

    first: str
    second: str
    reason: str
    collisions: int
    share: float

    @property
    def allowed(self) -> bool:
        return self.reason in ALLOWED_REASONS


@dataclass
class PairReport:
    """What `generate_allowed_pairs` found: every link pair with geometry on both sides."""

    robot: str
    pairs: list[PairResult]
    samples: int  # random configurations checked
    requested_samples: int
    seed: int
    always_fraction: float
    default_q: np.ndarray
    joint_names: list[str]
    stopped: bool = False  # True when `stop` ended the sampling before `requested_samples`
    seconds: float = 0.0
    by_pair: dict = field(init=False, repr=False)

    def __post_init__(self):
        self.by_pair = {frozenset((p.first, p.second)): p for p in self.pairs}

    def pair(self, a: str, b: str) -> PairResult:
        """The result of links a and b (either order); KeyError if they are not a pair."""
        return self.by_pair[frozenset((a, b))]

    def with_reason(self, *reasons) -> list[PairResult]:
        return [p for p in self.pairs if p.reason in reasons]

    def allowed_pairs(self, adjacent: bool = False) -> list[tuple[str, str]]:
        """(first, second) of the allowed pairs; the adjacent ones only with `adjacent` (the
        checker adds them itself)."""
        reasons = ALLOWED_REASONS if adjacent else ALLOWED_REASONS[1:]
        return [(p.first, p.second) for p in self.pairs if p.reason in reasons]

    def counts(self) -> dict:
        """{reason: number of pairs} for every reason."""
        return {r: sum(p.reason == r for p in self.pairs) for r in REASONS}


def _check_int(value, name, low):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {excerpt(value)}")
    return int(value)


def _check_fraction(value, name):
    ok = not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, float, np.integer, np.floating))
    if not (ok and 0.0 < float(value) <= 1.0):
        raise ValueError(f"{name} must be a number in (0, 1], got {excerpt(value)}")
    return float(value)


def _sampling_box(model: RobotModel):
    """(low, high) (dof,) of the uniform samples: the limits, [-pi, pi] for continuous joints."""
    lo, hi = model.lower.copy(), model.upper.copy()
    kind = {j.name: j.type for j in model.joints}
    for i, name in enumerate(model.joint_names):
        if np.isinf(lo[i]) and np.isinf(hi[i]) and kind[name] != "prismatic":
            lo[i], hi[i] = -math.pi, math.pi
        elif not (np.isfinite(lo[i]) and np.isfinite(hi[i])):
            raise ValueError(f"model: joint {name} has no finite limits [{lo[i]}, {hi[i]}] to sample within")
    return lo, hi


def _default_configuration(model: RobotModel, default_q):
    """The default configuration: 0 clipped into the limits, or `default_q` (a (dof,)
    sequence, or {joint: value} over some joints, the others at the clipped 0)."""
    home = np.clip(np.zeros(model.dof), model.lower, model.upper)
    if default_q is None:
        return home
    if isinstance(default_q, dict):
        values = model.joint_values(default_q, "default_q", partial=True, limits=True)
        q = home.copy()
        for name, v in values.items():
            q[model.joint_index(name)] = v
        return q
    try:
        q = np.array(default_q, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"default_q must be {model.dof} joint values or a {{joint: value}} mapping, "
                         f"got {excerpt(default_q)}") from None
    q = model.check_configuration(q, "default_q")
    bad = model.limit_violations(q)
    if bad:
        raise ValueError(f"default_q outside the joint limits: {'; '.join(bad[:5])}")
    return q


def generate_allowed_pairs(model: RobotModel, samples: int = DEFAULT_SAMPLES, seed: int = 0,
                           always_fraction: float = DEFAULT_ALWAYS_FRACTION, default_q=None,
                           stop=None, progress=None) -> PairReport:
    """Classify every link pair of `model` as adjacent, default, always, never or checked (see
    the module docstring) from `samples` random configurations drawn with `seed`.

    `always_fraction` in (0, 1]: the share of the samples in which a pair must collide to be
    'always'. `default_q`: the default configuration ((dof,) values or {joint: value}; None:
    0 clipped into the limits). `stop`: a callable (e.g. planning.stop.StopCondition) asked
    between batches of configurations; when it returns True the report covers the samples
    checked so far (`stopped` True, `samples` their number; with none, no pair is 'always'
    or 'never'). `progress(done, total)`: called after each batch.

    'never' means "in collision in none of `samples` configurations", not "cannot collide":
    a pair colliding in a share of the joint space below about 3 / samples (95% confidence)
    may be missed; check such pairs by hand before using the list.

    Deterministic for a seed: the configurations are drawn at once, before any check.
    ValueError naming the argument for a model that is not a RobotModel, samples < 1, a
    fraction outside (0, 1], a default_q of the wrong size, non-finite or outside the limits.
    """
    if not isinstance(model, RobotModel):
        raise ValueError(f"model must be a RobotModel, got {type(model).__name__} {excerpt(model)}")
    samples = _check_int(samples, "samples", 1)
    seed = _check_int(seed, "seed", 0)
    always_fraction = _check_fraction(always_fraction, "always_fraction")
    for name, fn in (("stop", stop), ("progress", progress)):
        if fn is not None and not callable(fn):
            raise ValueError(f"{name} must be callable or None, got {excerpt(fn)}")
    t0 = time.perf_counter()
    q_default = _default_configuration(model, default_q)
    lo, hi = _sampling_box(model)
    q_random = np.random.default_rng(seed).uniform(lo, hi, (samples, model.dof))

    checker = CollisionChecker(model)  # empty scene; allowed pairs: the adjacent ones only
    order = {name: i for i, name in enumerate(model.link_names)}
    links = sorted({g.link for g in model.geometries}, key=order.get)
    checked = {frozenset(p[:2]) for p in checker.self_pairs}
    keys = [frozenset((a, b)) for i, a in enumerate(links) for b in links[i + 1:]]
    index = {k: n for n, k in enumerate(keys) if k in checked}

    def hits(q):
        return {frozenset((p.first, p.second)) for p in checker.colliding_pairs(q, _SELF)}

    in_default = hits(q_default)
    counts = np.zeros(len(keys), np.int64)
    done, stopped = 0, False
    while done < samples:
        if stop is not None and stop():
            stopped = True
            break
        end = min(done + _BATCH, samples)
        for k in range(done, end):
            for key in hits(q_random[k]):
                counts[index[key]] += 1
        done = end
        if progress is not None:
            progress(done, samples)

    results = []
    for n, key in enumerate(keys):
        a, b = sorted(key, key=order.get)
        if key not in index:
            results.append(PairResult(a, b, "adjacent", 0, math.nan))
            continue
        c = int(counts[n])
        share = c / done if done else math.nan
        if key in in_default:
            reason = "default"
        elif done and c >= always_fraction * done:
            reason = "always"
        elif done and c == 0:
            reason = "never"
        else:
            reason = "checked"
        results.append(PairResult(a, b, reason, c, share))
    return PairReport(robot=model.name, pairs=results, samples=done, requested_samples=samples, seed=seed,
                      always_fraction=always_fraction, default_q=q_default, joint_names=list(model.joint_names),
                      stopped=stopped, seconds=time.perf_counter() - t0)


def _flow(a: str, b: str) -> str:
    """[a, b] as one line of YAML: plain names, quoted where YAML needs it, double-quoted
    with escapes when a name holds a line break or other non-printable character."""
    opts = {"default_flow_style": True, "width": 1 << 30, "allow_unicode": True}
    text = yaml.safe_dump([a, b], **opts).strip()
    return text if "\n" not in text else yaml.safe_dump([a, b], default_style='"', **opts).strip()


def _comment(text) -> str:
    """Text safe inside a '#' comment: one line."""
    return one_line(text, 2000)


def write_allowed_pairs(report: PairReport, path, robot_name: str | None = None, command=None) -> Path:
    """Write `report` to `path` as `allowed_pairs: [[a, b], ...]` (collision.load_allowed_pairs
    reads it), each pair followed by a comment with its reason and collision share; a header
    says how it was generated (robot, command, samples, seed, fraction, default
    configuration) and the caveat of 'never'. Adjacent pairs are not listed as entries (the
    checker adds them itself); they are named in comments at the end. `command`: a string or
    an argument list (shell-quoted). Written to a temporary file and renamed (a reader sees
    the old file or the whole new one). Returns the path."""
    if not isinstance(report, PairReport):
        raise ValueError(f"report must be a PairReport, got {type(report).__name__}")
    path = Path(path)
    robot_name = report.robot if robot_name is None else robot_name
    if command is not None and not isinstance(command, str):
        command = shlex.join(str(c) for c in command)
    counts = report.counts()
    n = report.samples
    bound = f"{3.0 / n:.2g}" if n else "1"
    default = ", ".join(f"{j}={v:.6g}" for j, v in zip(report.joint_names, report.default_q))
    lines = [
        f"# Allowed self-collision pairs of robot {_comment(robot_name)}, generated as MoveIt's Setup",
        "# Assistant does (hand_arm_planning.robot.collision_pairs.generate_allowed_pairs).",
    ]
    if command:
        lines.append(f"# Command: {_comment(command)}")
    lines += [
        f"# Samples: {n} random configurations (uniform within the joint limits, seed {report.seed})"
        + (f", stopped early: {report.requested_samples} asked" if report.stopped else "") + ";",
        f"# 'always' = in collision in >= {report.always_fraction:g} of them; 'default' = in collision at the",
        "# default configuration:",
        *(f"#   {line}" for line in textwrap.wrap(_comment(default) + ".", 92)),
        f"# Pairs: {sum(counts[r] for r in ALLOWED_REASONS[1:])} listed ("
        + ", ".join(f"{counts[r]} {r}" for r in ALLOWED_REASONS[1:])
        + f"), {counts['checked']} checked, {counts['adjacent']} adjacent.",
        f"# CAVEAT: 'never' means in collision in none of the {n} samples, not that the links cannot",
        f"# collide: a pair colliding in less than about {bound} of the joint space (95% confidence)",
        "# may be missed, and an allowed pair is never checked. Review the never pairs of links that",
        "# can come close before relying on this list. Pairs that only collide through conservative",
        "# geometry (a box holding its neighbour over part of a joint's range) stay checked: allow",
        "# those by hand.",
        "# Adjacent pairs (joined by a joint, directly or through links without geometry) are not",
        "# listed: the checker never checks them anyway. They are named at the end of the file.",
    ]
    listed = report.with_reason(*ALLOWED_REASONS[1:])
    if listed:
        lines.append("allowed_pairs:")
        for p in listed:
            lines.append(f"  - {_flow(p.first, p.second)}  # {p.reason}, in collision in "
                         f"{p.collisions}/{n} samples ({_percent(p.share)})")
    else:
        lines.append("allowed_pairs: []")
    adjacent = report.with_reason("adjacent")
    if adjacent:
        lines.append("# adjacent (not listed, the checker adds them):")
        lines += [f"#   {_comment(_flow(p.first, p.second))}" for p in adjacent]
    checked = report.with_reason("checked")
    if checked:
        lines.append("# checked (in collision in some but not nearly all samples):")
        lines += [f"#   {_comment(_flow(p.first, p.second))}  {p.collisions}/{n} ({_percent(p.share)})"
                  for p in checked]
    text = "\n".join(lines) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _percent(share) -> str:
    return "n/a" if math.isnan(share) else f"{100.0 * share:.3g}%"
