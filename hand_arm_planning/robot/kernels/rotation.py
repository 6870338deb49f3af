# SPDX-License-Identifier: BSD-3-Clause
"""The rotation about a unit axis (Rodrigues), for the compiled kernels that build rotations
one at a time (the palm constraint's map, the numeric IK's chain)."""
from numba import njit


@njit(inline="always", cache=True, nogil=True)
def rotation_about(x, y, z, c, s, out):
    """Rodrigues: out (3, 3) = Rot(angle, (x, y, z)) from c = cos(angle), s = sin(angle)."""
    cc = 1.0 - c
    out[0, 0] = c + x * x * cc
    out[0, 1] = x * y * cc - z * s
    out[0, 2] = x * z * cc + y * s
    out[1, 0] = y * x * cc + z * s
    out[1, 1] = c + y * y * cc
    out[1, 2] = y * z * cc - x * s
    out[2, 0] = z * x * cc - y * s
    out[2, 1] = z * y * cc + x * s
    out[2, 2] = c + z * z * cc
