# SPDX-License-Identifier: BSD-3-Clause
"""Valid finger postures drawn once per process and read by every plan (`finger_pool`).

A finger sampler's valid postures (hand/pmd.py: uniform in the PMD box, or in the joints'
limits, rejected outside the limits or in hand self-collision) depend on the hand alone: not on
the world, the palm or the plan. So instead of rejecting afresh in every plan (about 1,200 hand
self-collision checks a two-can first query, for some 360 postures), the planner keeps them:

- the pool holds `size` entries in chunks of CHUNK; chunk c is the first CHUNK valid postures of
  the sampler's draws from `np.random.default_rng([POOL_SEED, c])`, in fixed batches: what an
  entry holds depends neither on the plans before nor on the order chunks are filled in;
- a plan (each sampler made for it) starts at an entry drawn from its own random stream and
  reads on from there, wrapping round; a chunk is filled when a plan first reaches it (the
  plan's `finger_draws` counts those draws: 0 once the chunks it reads are filled), unless the
  whole pool was filled before (`fill`): a planner fills the pool of its configuration's
  sampler when it is made (HandArmPlanner.fill_finger_pool; about 0.1 s for the default 64
  chunks on the SAH, once a process; pools above EAGER_FILL_ENTRIES are left to the reads),
  since a two-can first query reads one to three chunks and would otherwise pay about a
  millisecond a plan for its fills over the first hundred or so plans in a process.

Consecutive entries are independent draws of the same distribution, so a plan that reads fewer
than `size` postures gets what fresh draws would give it (one that reads more meets its first
ones again), and the same plan (seed) gets the same postures whatever ran before; plans of
different seeds read different parts of the pool (a start anywhere, not one of a few: what a
plan decides from its fingers, e.g. the pocket test, stays as random from seed to seed). Pools
are shared by the samplers of robot models of the same content (`model_digest`: every scene
loads its own model of the same robot) with the same distribution (joints, limits, PMD set, the
hand's checked self pairs): `shared_pool`. No ROS here.
"""
from __future__ import annotations

import hashlib
import threading
import weakref

import numpy as np

__all__ = ["CHUNK", "EAGER_FILL_ENTRIES", "POOL_SEED", "PosturePool", "model_digest", "shared_pool"]

CHUNK = 256  # entries filled at once (the draws for about 256 valid postures: ~1.5 ms on the SAH)
POOL_SEED = 20261225  # the pool's own random stream, never a plan's
# A planner fills a pool of at most this many entries when it is made (about 0.4 s on the SAH);
# a larger one is filled chunk by chunk as plans read it (10 million entries would take minutes).
EAGER_FILL_ENTRIES = 65536


class PosturePool:
    """`size` valid postures (rounded up to a multiple of CHUNK) of one sampler's distribution,
    filled chunk by chunk as plans reach them (module docstring)."""

    def __init__(self, size: int):
        size = int(size)
        if size < 1:
            raise ValueError(f"a posture pool needs at least 1 entry, got {size}")
        self.chunks = -(-size // CHUNK)
        self.size = self.chunks * CHUNK
        self.filled = np.zeros(self.chunks, bool)
        self.q = self.e = None  # (size, joints), (size, coordinates): allocated at the first fill
        self._lock = threading.Lock()  # planners in several threads may share a pool

    def start(self, rng) -> int:
        """Where a reader starts: any entry, drawn from rng."""
        return int(rng.integers(self.size))

    def take(self, sampler, start: int, n: int, stop=None) -> tuple[np.ndarray, np.ndarray]:
        """Entries start, start + 1, ... (n of them, modulo size) as (postures (n, joints),
        coordinates (n, .)), filling the chunks they fall in with `sampler`'s draws (its
        counters count them); SamplingError/SamplingInterrupted as the sampler's own loop."""
        start, n = int(start), int(n)
        idx = (start + np.arange(n)) % self.size
        first, last = start // CHUNK, (start + n - 1) // CHUNK  # the chunks read (before wrapping round)
        for c in sorted({c % self.chunks for c in range(first, min(last, first + self.chunks - 1) + 1)}):
            self._ensure(sampler, c, stop)
        return self.q[idx], self.e[idx]

    def fill(self, sampler, stop=None) -> int:
        """Fill every chunk not filled yet with `sampler`'s draws (what reading them would fill:
        the same entries); the number of chunks filled. A planner does this when it is made
        (HandArmPlanner.fill_finger_pool), so that its plans never pay for a fill."""
        return sum(self._ensure(sampler, c, stop) for c in range(self.chunks))

    def _ensure(self, sampler, c: int, stop) -> bool:
        """Fill chunk c unless it is (the check again under the lock: another thread may have
        filled it meanwhile); True when this call filled it."""
        if self.filled[c]:
            return False
        with self._lock:
            if self.filled[c]:
                return False
            self._fill(sampler, c, stop)
            return True

    def _fill(self, sampler, c: int, stop) -> None:
        # Fixed batches (not sized by the acceptance seen so far): the chunk is the same every time.
        q, e = sampler.draw_valid(np.random.default_rng([POOL_SEED, c]), CHUNK, CHUNK, stop, batch=2 * CHUNK,
                                  what=f"while filling the finger posture pool (chunk {c})")
        if self.q is None:
            self.q = np.empty((self.size, q.shape[1]))
            self.e = np.empty((self.size, e.shape[1]))
        self.q[c * CHUNK:(c + 1) * CHUNK] = q
        self.e[c * CHUNK:(c + 1) * CHUNK] = e
        self.filled[c] = True


# (the model's content, distribution key, size) -> PosturePool. By content, not identity: every
# scene's system loads its own model of the same robot, and they should share one pool.
_POOLS: dict = {}
_POOLS_LOCK = threading.Lock()
_DIGESTS: dict = {}  # id(model) -> (weak reference, digest): a model's content hashed once


def model_digest(model) -> str:
    """A hash of what a robot model's postures and self-collisions depend on: its joints (order,
    limits), links, packed kinematics and collision geometry."""
    entry = _DIGESTS.get(id(model))
    if entry is not None and entry[0]() is model:
        return entry[1]
    h = hashlib.sha256()
    root, fk_int, fk_float = model.fk_tables
    for part in (repr(model.joint_names), repr(model.link_names), repr(root)):
        h.update(part.encode())
    for arr in (fk_int, fk_float, model.lower, model.upper):
        h.update(np.ascontiguousarray(arr).tobytes())
    for g in model.geometries:
        h.update(repr((g.link, g.type, tuple(map(float, g.size)), g.mesh_file, tuple(map(float, g.mesh_scale)),
                       g.approximation)).encode())
        h.update(np.ascontiguousarray(g.origin, dtype=float).tobytes())
        for arr in (g.hull or ()):
            h.update(np.ascontiguousarray(arr).tobytes())
    digest = h.hexdigest()
    _DIGESTS[id(model)] = (weakref.ref(model), digest)
    weakref.finalize(model, _DIGESTS.pop, id(model), None)
    return digest


def shared_pool(model, key: tuple, size: int) -> PosturePool:
    """The process's pool of `size` entries for samplers of a robot model like `model` (the same
    content: `model_digest`) whose distribution is `key` (hashable: what the postures and their
    validity depend on besides the model)."""
    full = (model_digest(model), key, int(size))
    with _POOLS_LOCK:
        pool = _POOLS.get(full)
        if pool is None:
            pool = _POOLS[full] = PosturePool(size)
        return pool
