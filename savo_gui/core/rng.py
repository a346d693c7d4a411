"""A small, fast, serialisable random number generator for the numba kernels.

xoshiro256** (Blackman & Vigna, 2018): 256 bits of state in a ``uint64[4]`` array that is saved
in every checkpoint, so a resumed run draws exactly the numbers an uninterrupted run would.
Seeded from ``numpy.random.SeedSequence`` (no global random state anywhere).
"""

from __future__ import annotations

import numpy as np

from ._config import njit_helper

__all__ = ["new_state", "next_u64", "uniform", "randbelow"]

_U1 = np.uint64(1)


def new_state(seed) -> np.ndarray:
    """A fresh ``uint64[4]`` state from an int seed or a ``numpy.random.SeedSequence``."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    s = ss.generate_state(4, dtype=np.uint64)
    if not np.any(s):  # the all-zero state is the one forbidden state
        s[0] = _U1
    return s.astype(np.uint64)


@njit_helper
def _rotl(x, k):
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@njit_helper
def next_u64(s):
    result = _rotl(s[1] * np.uint64(5), 7) * np.uint64(9)
    t = s[1] << np.uint64(17)
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = _rotl(s[3], 45)
    return result


@njit_helper
def uniform(s):
    """A double uniform in [0, 1) with 53 random bits."""
    return np.float64(next_u64(s) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit_helper
def randbelow(s, n):
    """An integer uniform in [0, n) (n < 2**53)."""
    return np.int64(uniform(s) * n)
