"""Warm starts on disk: read any tree as a run's initial tree, and keep it in the run.

``savo run --init-tree TREE`` reads TREE (a run directory, a tree.csv, an SWC or a VTP:
:func:`savo_gui.io.trees.read_tree`), makes it the engine's binary tree
(:func:`savo_gui.core.warmstart.engine_tree`, which says what it changed) and writes the
engine arrays, exactly, into the run directory as ``init-tree.npz``; the run starts from them
(:meth:`savo_gui.io.rundir.RunDirectory.new_annealer`), so it is resumable and reproducible
from its own files like any run.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np

from ..core.atomic import atomic_write
from ..core.state import TreeArrays
from ..core.warmstart import WarmStartReport, engine_tree

__all__ = [
    "INIT_TREE_FILE",
    "read_initial_tree",
    "write_initial_tree",
    "warm_start",
    "same_initial_tree",
]

#: a run directory's warm start (engine arrays); absent: the run builds its own initial tree
INIT_TREE_FILE = "init-tree.npz"


def warm_start(path: str | os.PathLike, root_mm=None) -> tuple[TreeArrays, WarmStartReport]:
    """The engine arrays of the tree at ``path`` and what was changed to make them binary
    (``root_mm``: where a VTP's root is, see :func:`savo_gui.io.vtp.read_vtp`)."""
    from .trees import read_tree

    return engine_tree(read_tree(path, root_mm=root_mm))


def write_initial_tree(path, tree: TreeArrays, report: WarmStartReport, source: str) -> Path:
    """Save ``tree`` exactly (npz) with where it came from and what was changed."""
    buf = io.BytesIO()
    meta = {"source": str(source), **report.__dict__}
    np.savez(buf, **tree._asdict(), meta=np.array(json.dumps(meta)))
    return atomic_write(Path(path), buf.getvalue())


def read_initial_tree(path) -> TreeArrays:
    with np.load(Path(path)) as z:
        return TreeArrays(*(np.ascontiguousarray(z[f]) for f in TreeArrays._fields))


def same_initial_tree(a: TreeArrays, b: TreeArrays) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a, b))
