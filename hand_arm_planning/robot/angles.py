# SPDX-License-Identifier: BSD-3-Clause
"""Angle wrapping, written once, to one convention: [-pi, pi).

`wrap_angle` for numpy arrays and `wrap_angle_scalar` for the compiled kernels (numba): the
same formula and the same floored modulo (numba's float `%` follows Python's, as numpy's
does), so both give the same bits. `wrap_angle_once_scalar`, for the IK's atan2 results
(angles within a turn of the range), moves a value by one turn at most and returns one
already in [-pi, pi) as it is, where the modulo would round it in the last bit."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from hand_arm_planning.robot.kernels.jit import JIT_OPTIONS

__all__ = ["wrap_angle", "wrap_angle_scalar", "wrap_angle_once_scalar"]

_PI = math.pi
_TWO_PI = 2.0 * math.pi


def wrap_angle(a):
    """Angle(s) a (any shape) -> [-pi, pi): (a + pi) mod 2 pi - pi."""
    return (a + np.pi) % (2 * np.pi) - np.pi


@njit(inline="always", **JIT_OPTIONS)
def wrap_angle_scalar(a):
    """`wrap_angle` of one float inside a compiled kernel."""
    return (a + _PI) % _TWO_PI - _PI


@njit(inline="always", **JIT_OPTIONS)
def wrap_angle_once_scalar(a):
    """a in [-3 pi, 3 pi) -> [-pi, pi) by one turn at most (inside a compiled kernel): a value
    already in the range keeps its bits (pi and -pi are exact: -pi + 2 pi is pi)."""
    if a >= _PI:
        return a - _TWO_PI
    if a < -_PI:
        return a + _TWO_PI
    return a
