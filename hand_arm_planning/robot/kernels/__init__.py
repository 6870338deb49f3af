# SPDX-License-Identifier: BSD-3-Clause
"""Compiled (numba) kernels, one module per concept.

numpy's fixed cost per call dominated the planner (thousands of small FK and collision calls
per plan), so the inner loops are compiled. Everything is plain arrays in, arrays out;
`RobotModel` and `CollisionChecker` pack their data once and call these:

- `fk`: forward kinematics of a batch of configurations and the posed collision primitives;
- `geometry`: the primitives' type codes, support functions, GJK, closest points, box tests;
- `queries`: distance and collision queries of one pair and of the checker's batches;
- `motion`: motion bounds of an edge's steps (the certified edges of `robot/edges.py`);
- `splines`: the extremes of the controller's cubic and quintic segment splines
  (execution/controller_splines.py, what the trajectory timing checks);
- `path_profile`: a toppra path profile slowed down locally (execution/trajectory.py);
- `warmup`: `warm_up`, which compiles (or loads) all of the above once per process;
- `jit`: the numba options they share.

Compilation is cached on disk (`cache=True`: next to each module, or in NUMBA_CACHE_DIR / the
user's cache when that is not writable), so a new process loads machine code instead of
compiling it. numba keys a kernel's cache entry on its own source file only: a kernel that
calls one in another module (`queries` calls `geometry` and `fk`) keeps its cached machine
code when only the callee's file changes. After editing a kernel, delete the package's
numba cache (`find hand_arm_planning -name '*.nb[ci]' -delete`) and run `hand-arm-plan warmup`.
"""
