# SPDX-License-Identifier: BSD-3-Clause
"""Samplers for narrow regions, generic (no hands): an adaptive neighbourhood of a point and
the Gaussian pair test.

`AdaptiveRegion` (after the goal-region sampling of Kautham's PRMPCA planner, "distance
sampling PCA goal"): samples are drawn uniformly in a box of half-size radius x scale around
a centre: the region's own centre (the goal) or, with probability `expand`, one of the valid
samples drawn so far (the farther from the centre of two picked at random; so the region
grows along the free space that leads away from the centre: out of a pocket); each drawn
sample is reported valid or not, and the radius grows by `grow` after a valid one and
shrinks by `shrink` after an invalid one, within [low, high]. In
a pocket the radius settles where about log(1/shrink) / log(grow/shrink) of the draws are
valid, so the samples stay where the free space is, however thin it is.

`gaussian_pair`: a narrow-passage test (Boor, Overmars and van der Stappen's Gaussian
sampler): a first sample, a second one at a Gaussian distance from it; only a valid one whose
partner is invalid is kept (samples near obstacles, where the narrow passages are).
"""
from __future__ import annotations

import numpy as np


class AdaptiveRegion:
    """A neighbourhood whose half-size adapts to the validity of its samples (module docstring)."""

    def __init__(self, centre, radius: float, low: float, high: float, grow: float = 1.25, shrink: float = 0.8,
                 expand: float = 0.5, keep: int = 1000, dims: int | None = None):
        if not (0 < low <= radius <= high):
            raise ValueError(f"AdaptiveRegion needs 0 < low <= radius <= high, got {low}, {radius}, {high}")
        self.centre = np.asarray(centre, float)
        self.radius, self.low, self.high = float(radius), float(low), float(high)
        self.grow, self.shrink, self.expand, self.keep = float(grow), float(shrink), float(expand), int(keep)
        self.dims = dims  # the leading coordinates that measure the distance to the centre (None: all)
        self.points = []  # the valid samples (expansion centres), the latest `keep`
        self.valid = 0
        self.invalid = 0

    def pick(self, rng: np.random.Generator) -> np.ndarray:
        """Where the next sample is drawn around: the centre or (with probability `expand`) a
        valid sample drawn before."""
        if self.points and rng.random() < self.expand:
            # The farther of two valid samples from the centre: a gentle push to the frontier.
            a, b = (self.points[int(i)] for i in rng.integers(len(self.points), size=2))
            d = slice(None, self.dims)
            return a if np.linalg.norm((a - self.centre)[d]) >= np.linalg.norm((b - self.centre)[d]) else b
        return self.centre

    def draw(self, rng: np.random.Generator, scale=1.0) -> np.ndarray:
        """One point uniform in c +- radius * scale (per coordinate), c = pick(rng)."""
        c = self.pick(rng)
        half = self.radius * np.broadcast_to(np.asarray(scale, float), c.shape)
        return c + rng.uniform(-1.0, 1.0, c.shape) * half

    def report(self, point, valid: bool) -> None:
        """Grow after a valid sample (kept as a centre), shrink after an invalid one."""
        if valid:
            self.valid += 1
            self.radius = min(self.high, self.radius * self.grow)
            self.points.append(np.asarray(point, float))
            if len(self.points) > self.keep:
                self.points.pop(0)
        else:
            self.invalid += 1
            self.radius = max(self.low, self.radius * self.shrink)


def gaussian_pair(rng: np.random.Generator, first, sigma, valid):
    """The Gaussian test around `first` (a point): partner = first + N(0, sigma) per coordinate;
    returns the valid one of the two when exactly one is valid (valid(points (2, d)) -> (2,)
    bools), else None."""
    first = np.asarray(first, float)
    pair = np.stack([first, first + rng.normal(0.0, 1.0, first.shape) * np.asarray(sigma, float)])
    ok = np.asarray(valid(pair), bool)
    return pair[int(np.argmax(ok))] if ok.sum() == 1 else None
