"""One place for numba options (as stumpy's ``config`` module)."""

from __future__ import annotations

import numba

#: options of every long-running kernel: compiled once to the on-disk cache, GIL released
#: so that a GUI thread stays live while the annealer runs.
KERNEL = {"nogil": True, "cache": True, "fastmath": False, "error_model": "numpy"}
#: options of small helpers inlined into the kernels.
HELPER = {"nogil": True, "cache": True, "inline": "always", "error_model": "numpy"}

njit_kernel = numba.njit(**KERNEL)
njit_helper = numba.njit(**HELPER)
