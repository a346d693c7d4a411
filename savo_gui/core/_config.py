"""One place for numba options (as stumpy's ``config`` module), and where the kernels are cached.

**Options.** Every kernel and helper is compiled once to numba's on-disk cache, with the GIL
released so that a GUI thread stays live while the annealer runs. numba's IR-level inlining
(``inline="always"`` on every helper) re-typed each helper at every call site of every kernel
and made the first compile of what ``savo run --demo`` needs take 191 s. Without it the helpers
are calls, and a call passes each NamedTuple of arrays as dozens of scalars: the Metropolis loop
ran 15% slower. So only the few helpers of :data:`INLINED_HELPERS` are inlined, and only into
the loop (:data:`HOT_KERNELS`), through an inline cost model; everywhere else they are calls.
docs/engine.md ("First compile") gives the figures.

**Cache.** numba checks a cached function against the source file of that function only, so
when a helper in ``kernels.py`` changed, a cached ``loop.anneal`` calling it was loaded
unchanged (stale). Every kernel of ``savo_gui/core`` is therefore cached in a folder whose name
is a digest of the bytes of every ``.py`` file of this package and of the numba and llvmlite
versions::

    <base>/savo-<digest>/core_<numba's hash of the package's folder>/*.nbi, *.nbc

``<base>`` is ``NUMBA_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/savo-studio/numba``
(``~/.cache/savo-studio/numba``); numba's own default, ``__pycache__`` beside the source, is
read-only in an installed bundle. Any edit of ``savo_gui/core`` gives a new folder, so nothing
stale is ever loaded. Folders of other digests (about 4 MB each; a checkout being edited makes
one per edit) are removed once they are neither among the :data:`KEEP` most recently used nor
used within :data:`GRACE_S`. The folder is put in ``numba.config.CACHE_DIR`` only while one of
our functions is decorated (numba reads it then, when it builds the function's cache locator),
so other numba users in the process keep theirs.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path

import llvmlite
import numba

__all__ = [
    "KERNEL",
    "HELPER",
    "HOT_KERNELS",
    "INLINED_HELPERS",
    "CACHE_DIR",
    "cache_base",
    "source_digest",
    "kernel_folder",
    "njit_kernel",
    "njit_helper",
]

#: options of every long-running kernel
KERNEL = {"nogil": True, "cache": True, "fastmath": False, "error_model": "numpy"}
#: options of the helpers the kernels call
HELPER = {"nogil": True, "cache": True, "error_model": "numpy"}

#: the kernel whose loop runs every step; the helpers below are inlined into it ...
HOT_KERNELS = frozenset({"savo_gui.core.loop.anneal"})
#: ... at numba's IR level: the node move's cost change with the D^6 traversal it makes for
#: most moves (and the two small functions those call), and the proposal dispatchers with the
#: paper's proposals. Each one left out cost the loop up to 15% (savo bench); inlining more
#: gained nothing measurable and costs compile time.
INLINED_HELPERS = frozenset(
    {
        "savo_gui.core.kernels.eval_node_move",
        "savo_gui.core.kernels.line_d6",
        "savo_gui.core.kernels.seg_length",
        "savo_gui.core.kernels.to_index",
        "savo_gui.core.proposals.propose_position",
        "savo_gui.core.proposals._cube",
        "savo_gui.core.proposals.propose_pair",
        "savo_gui.core.proposals._random_pair",
    }
)

#: cache folders of other digests kept besides the current one (most recently used first) ...
KEEP = 8
#: ... and any used within this many seconds (another checkout or version may be running)
GRACE_S = 3600.0

_HERE = Path(os.path.abspath(__file__)).parent


def cache_base() -> Path:
    """``NUMBA_CACHE_DIR`` if set, else the per-user cache folder of SAVO Studio."""
    d = os.environ.get("NUMBA_CACHE_DIR")
    if d:
        return Path(d)
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "savo-studio" / "numba"


def source_digest(folder: Path = _HERE) -> str:
    """Digest of the numba and llvmlite versions and of every ``.py`` file in ``folder``."""
    h = hashlib.sha256(f"numba {numba.__version__} llvmlite {llvmlite.__version__}".encode())
    for p in sorted(folder.glob("*.py")):
        data = p.read_bytes()
        h.update(f"\0{p.name}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()[:16]


def _mark_used_and_prune(current: Path) -> None:
    """Touch ``current`` (its time says when it was last used) and remove old siblings."""
    try:
        current.mkdir(parents=True, exist_ok=True)
        os.utime(current)
        others = [
            (p.stat().st_mtime, p)
            for p in current.parent.iterdir()
            if p.name.startswith("savo-") and p != current and p.is_dir()
        ]
    except OSError:  # a read-only or vanished cache folder: numba then finds another place
        return
    others.sort(reverse=True)
    now = time.time()
    for mtime, p in others[KEEP:]:
        if now - mtime > GRACE_S:
            shutil.rmtree(p, ignore_errors=True)


#: where every kernel of savo_gui/core is cached
CACHE_DIR = cache_base() / f"savo-{source_digest()}"
_mark_used_and_prune(CACHE_DIR)


def kernel_folder(base: Path | None = None) -> Path:
    """The folder numba keeps these kernels in: under :data:`CACHE_DIR` (or the same digest
    under another ``base``), the subfolder numba names after this package's location."""
    from numba.core.caching import UserProvidedCacheLocator

    sub = UserProvidedCacheLocator.get_suitable_cache_subpath(__file__)
    return (CACHE_DIR if base is None else Path(base) / CACHE_DIR.name) / sub


def _njit(options: dict):
    def decorate(func):
        saved = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = str(CACHE_DIR)
        try:
            return numba.njit(**options)(func)
        finally:
            numba.config.CACHE_DIR = saved

    return decorate


def _name(func_id) -> str:
    return f"{func_id.modname}.{func_id.func_qualname}"


def _inline_in_hot_kernels(expr, caller_ir, callee_ir) -> bool:
    """numba's inline cost model of :data:`INLINED_HELPERS`: inline the calls made in one of
    :data:`HOT_KERNELS` (an inlined helper's own calls are then made in that kernel too)."""
    return _name(caller_ir.func_id) in HOT_KERNELS and _name(callee_ir.func_id) in INLINED_HELPERS


njit_kernel = _njit(KERNEL)
_plain_helper = _njit(HELPER)
_inlined_helper = _njit({**HELPER, "inline": _inline_in_hot_kernels})


def njit_helper(func):
    """Compile a helper of the kernels (inlined into the hot kernel when listed)."""
    if f"{func.__module__}.{func.__qualname__}" in INLINED_HELPERS:
        return _inlined_helper(func)
    return _plain_helper(func)
