# SPDX-License-Identifier: BSD-3-Clause
"""Angle wrapping, written once: `wrap_angle` for numpy arrays and `wrap_angle_scalar` for the
compiled kernels (numba), the same formula and the same floored modulo (numba's float `%`
follows Python's, as numpy's does), so both give the same bits."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from hand_arm_planning.robot.kernels.jit import JIT_OPTIONS

__all__ = ["wrap_angle", "wrap_angle_scalar"]

_PI = math.pi
_TWO_PI = 2.0 * math.pi


def wrap_angle(a):
    """Angle(s) a (any shape) -> [-pi, pi): (a + pi) mod 2 pi - pi."""
    return (a + np.pi) % (2 * np.pi) - np.pi


@njit(inline="always", **JIT_OPTIONS)
def wrap_angle_scalar(a):
    """`wrap_angle` of one float inside a compiled kernel."""
    return (a + _PI) % _TWO_PI - _PI
