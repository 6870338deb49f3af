# SPDX-License-Identifier: BSD-3-Clause
"""The numba options every cached kernel of the package is compiled with.

cache=True stores the machine code on disk per source file (next to the module in
__pycache__, or in NUMBA_CACHE_DIR), so a new process loads it instead of compiling;
nogil lets threads check at once; error_model="numpy" gives inf/nan instead of raising on a
division by zero (and keeps the division unchecked, as in numpy).
"""

JIT_OPTIONS = dict(cache=True, nogil=True, error_model="numpy")
