"""Inlets and forests: several arterial trees, one per inlet, competing for one tissue.

The brain is fed by several arteries (both internal carotids, the basilar). An :class:`Inlet`
is a fixed point of the world (mm) with a name and a flow mode; a :class:`Forest` is one
:class:`~savo_gui.model.tree.VascularTree` per inlet, rooted at it. A forest of one inlet named
``"root"`` is the paper's single tree.

Flow modes (``FLOW_MODES``):

- ``"free"``: the cost decides how much tissue (how many terminals, hence how much flow) the
  inlet's tree takes.
- ``"prescribed"``: the inlet's flow is given in ml/min (e.g. measured by phase-contrast MRI);
  the anneal keeps its tree's terminal count at the flow's share, to one terminal.

Engine node numbers (``ids`` of every tree of a forest from the engine): nodes ``0..K-1`` are the
K inlets (in the order of ``Forest.inlets``), then the bifurcations, then the terminals; one
inlet is the paper's layout (node 0 the inlet). :meth:`Forest.node_table` gives every node of
every tree back in that numbering with the index of its inlet, as ``tree.csv`` stores them.

This is the bottom layer: numpy and the standard library only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .tree import NodeTable, TreeError, VascularTree

__all__ = [
    "Inlet",
    "Forest",
    "FLOW_MODES",
    "ROOT_NAME",
    "INLET_COLOURS",
    "inlet_colour",
    "inlet_colours",
    "NAMED_COLOURS",
    "check_inlets",
    "InletError",
    "inlet_of_nodes",
]

FLOW_MODES = ("free", "prescribed")
#: the name of the one inlet of a run given a root (``--root``), as before inlets had names
ROOT_NAME = "root"
#: default colours of inlets, by position in the forest (RGB 0..1): red, blue, green, ...
INLET_COLOURS = (
    (0.89, 0.10, 0.11),
    (0.22, 0.49, 0.72),
    (0.30, 0.69, 0.29),
    (0.60, 0.31, 0.64),
    (1.00, 0.50, 0.00),
    (0.65, 0.34, 0.16),
    (0.97, 0.51, 0.75),
    (0.40, 0.76, 0.65),
)


#: arteries whose colour does not depend on their place in a list (so that ICA-R stays blue
#: when ICA-L is blocked, in every view and file): the palette's index by name, upper case
NAMED_COLOURS = {"ICA-L": 0, "ICA-R": 1, "BA": 2, "VA-L": 3, "VA-R": 4, "ROOT": 0}


def inlet_colour(k: int, name: str | None = None) -> tuple[float, float, float]:
    """The colour of the k-th inlet: a named artery's own (:data:`NAMED_COLOURS`: ICA-L red,
    ICA-R blue, BA green, ...), any other name's by its place (cycling ``INLET_COLOURS``)."""
    if name is not None and str(name).strip().upper() in NAMED_COLOURS:
        return INLET_COLOURS[NAMED_COLOURS[str(name).strip().upper()]]
    return INLET_COLOURS[k % len(INLET_COLOURS)]


def inlet_colours(names) -> list[tuple[float, float, float]]:
    """:func:`inlet_colour` of every inlet of a list of names (or of Inlets)."""
    return [inlet_colour(k, getattr(n, "name", n)) for k, n in enumerate(names)]


def inlet_of_nodes(parent) -> np.ndarray:
    """The root (the row with parent -1) above every row of a forest's ``parent`` array.

    Pointer jumping: each pass doubles how far every row looks up, so the passes are the log
    of the depth. A cycle (no root above a row) raises :class:`TreeError`."""
    parent = np.asarray(parent, dtype=np.int64)
    n = parent.size
    anc = np.where(parent < 0, np.arange(n), parent)
    if n and (anc.max() >= n or anc.min() < 0):
        raise TreeError("a parent number is out of range")
    for _ in range(max(1, int(n).bit_length() + 1)):
        nxt = anc[anc]
        if np.array_equal(nxt, anc):
            break
        anc = nxt
    if np.any(parent[anc] >= 0):
        raise TreeError("the parents form a cycle")
    return anc


class InletError(ValueError):
    """An inlet or a list of inlets that cannot be used; the message names the fix."""


_BAD_NAME_CHARS = set(',"\n\r\t=[]')


@dataclass(frozen=True)
class Inlet:
    """A fixed arterial inlet: a name, a world position (mm) and a flow mode.

    ``flow_ml_per_min`` is the prescribed flow (required and > 0 when ``flow_mode`` is
    ``"prescribed"``; ignored, and kept None, when ``"free"``).
    """

    name: str
    xyz_mm: tuple[float, float, float]
    flow_mode: str = "free"
    flow_ml_per_min: float | None = None

    def __post_init__(self):
        name = str(self.name).strip()
        if not name:
            raise InletError("an inlet needs a name (e.g. ICA-L)")
        if any(c in _BAD_NAME_CHARS for c in name):
            raise InletError(
                f"inlet name {name!r} holds a character files cannot keep "
                '(, " = [ ] or a line break): choose another name'
            )
        object.__setattr__(self, "name", name)
        xyz = tuple(float(v) for v in np.asarray(self.xyz_mm, dtype=float).reshape(3))
        if not all(math.isfinite(v) for v in xyz):
            raise InletError(f"inlet {name}: its position must be three finite numbers (mm)")
        object.__setattr__(self, "xyz_mm", xyz)
        if self.flow_mode not in FLOW_MODES:
            raise InletError(
                f"inlet {name}: flow mode {self.flow_mode!r} is not one of {', '.join(FLOW_MODES)}"
            )
        if self.flow_mode == "prescribed":
            f = self.flow_ml_per_min
            if f is None or not math.isfinite(float(f)) or float(f) <= 0:
                raise InletError(
                    f"inlet {name}: a prescribed flow must be a positive number of ml/min "
                    f"(got {f!r})"
                )
            object.__setattr__(self, "flow_ml_per_min", float(f))
        else:
            object.__setattr__(self, "flow_ml_per_min", None)

    @property
    def prescribed(self) -> bool:
        return self.flow_mode == "prescribed"

    def moved(self, xyz_mm) -> Inlet:
        return Inlet(self.name, xyz_mm, self.flow_mode, self.flow_ml_per_min)

    def renamed(self, name: str) -> Inlet:
        return Inlet(name, self.xyz_mm, self.flow_mode, self.flow_ml_per_min)

    def to_dict(self) -> dict:
        d = {"name": self.name, "xyz_mm": list(self.xyz_mm), "flow_mode": self.flow_mode}
        if self.prescribed:
            d["flow_ml_per_min"] = self.flow_ml_per_min
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Inlet:
        try:
            return cls(
                d["name"],
                d["xyz_mm"],
                d.get("flow_mode", "free"),
                d.get("flow_ml_per_min"),
            )
        except KeyError as e:
            raise InletError(f"an inlet entry lacks {e.args[0]!r} (name and xyz_mm)") from None


def check_inlets(inlets) -> tuple[Inlet, ...]:
    """The inlets as a tuple, refused when empty or when two share a name."""
    out = tuple(inlets)
    if not out:
        raise InletError("give at least one inlet (e.g. --inlet ICA-L X Y Z, or --root X Y Z)")
    for i in out:
        if not isinstance(i, Inlet):
            raise InletError(f"not an inlet: {i!r}")
    names = [i.name for i in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InletError(f"two inlets share the name {dup[0]!r}: give each inlet its own name")
    return out


@dataclass(eq=False)
class Forest:
    """One tree per inlet. ``trees[k]`` is rooted at ``inlets[k]`` (its node 0)."""

    inlets: tuple[Inlet, ...]
    trees: tuple[VascularTree, ...]
    name: str = "forest"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.inlets = check_inlets(self.inlets)
        self.trees = tuple(self.trees)
        if len(self.trees) != len(self.inlets):
            raise TreeError(f"{self.name}: {len(self.inlets)} inlets but {len(self.trees)} trees")
        self.meta = dict(self.meta)

    @classmethod
    def single(cls, tree: VascularTree, inlet: Inlet | None = None) -> Forest:
        """A forest of one tree (its inlet named ``"root"`` unless given)."""
        if inlet is None:
            inlet = Inlet(ROOT_NAME, tree.xyz_mm[0])
        return cls((inlet,), (tree,), name=tree.name, meta=dict(tree.meta))

    # --- structure ---
    @property
    def n_inlets(self) -> int:
        return len(self.inlets)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(i.name for i in self.inlets)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise InletError(
                f"no inlet named {name!r} (the inlets are {', '.join(self.names)})"
            ) from None

    def tree(self, name: str) -> VascularTree:
        return self.trees[self.index(name)]

    @property
    def n_terminals_total(self) -> int:
        return sum(t.n_terminals_total for t in self.trees)

    def n_terminals_per_inlet(self) -> np.ndarray:
        return np.array([t.n_terminals_total for t in self.trees], dtype=np.int64)

    def flow_per_inlet_ml_per_min(self) -> np.ndarray:
        return np.array([t.root_flow_ml_per_min for t in self.trees], dtype=np.float64)

    def only_tree(self) -> VascularTree:
        """The tree of a one-inlet forest (a clear error for several)."""
        if len(self.trees) != 1:
            raise TreeError(
                f"{self.name} has {len(self.trees)} inlets ({', '.join(self.names)}): "
                "choose one inlet's tree"
            )
        return self.trees[0]

    # --- node numbering (tree.csv, engine) ---
    def node_table(self) -> tuple[NodeTable, np.ndarray]:
        """Every node of every tree in the engine's numbering, and each row's inlet index.

        The trees' ``ids`` must be node numbers of one forest (disjoint, together 0..n-1, inlet k
        being node k); a forest built otherwise is numbered inlet by inlet (inlets first).
        """
        trees = self.trees
        ids = np.concatenate([t.ids for t in trees])
        n = ids.size
        engine_numbered = np.array_equal(np.sort(ids), np.arange(n)) and all(
            int(t.ids[0]) == k for k, t in enumerate(trees)
        )
        nums, start = [], len(trees)
        for k, t in enumerate(trees):
            if engine_numbered:
                nums.append(t.ids.astype(np.int64))
            else:  # inlets 0..K-1, then each tree's other nodes in its topological order
                new = np.empty(t.n_nodes, np.int64)
                new[0] = k
                new[1:] = start + np.arange(t.n_nodes - 1)
                start += t.n_nodes - 1
                nums.append(new)
        pars = [
            np.where(t.parent < 0, -1, num[np.maximum(t.parent, 0)]) for t, num in zip(trees, nums)
        ]
        inlet = np.concatenate([np.full(t.n_nodes, k, np.int64) for k, t in enumerate(trees)])
        node = np.concatenate(nums)
        order = np.argsort(node, kind="stable")
        table = NodeTable(
            node=node[order],
            parent=np.concatenate(pars)[order],
            xyz_mm=np.concatenate([t.xyz_mm for t in trees])[order],
            radius_mm=np.concatenate([t.radius_mm for t in trees])[order],
            flow_ml_per_min=np.concatenate([t.flow_ml_per_min for t in trees])[order],
            n_terminals=np.concatenate([t.n_terminals for t in trees])[order],
        )
        return table, inlet[order]

    @classmethod
    def from_node_table(
        cls,
        inlets,
        parent,
        xyz_mm,
        radius_mm,
        flow_ml_per_min=None,
        node=None,
        name: str = "forest",
        meta: dict | None = None,
    ) -> Forest:
        """Split rows numbered ``node`` (default 0..n-1) with ``parent`` numbers (-1 for each
        inlet's row) into one tree per inlet; row ``k``'s root is ``inlets[k]``'s (the roots are
        matched to the inlets in the order of their node numbers)."""
        inlets = check_inlets(inlets)
        parent = np.asarray(parent, dtype=np.int64)
        n = parent.size
        node = np.arange(n, dtype=np.int64) if node is None else np.asarray(node, np.int64)
        xyz = np.asarray(xyz_mm, dtype=np.float64).reshape(n, 3)
        rad = np.asarray(radius_mm, dtype=np.float64).reshape(n)
        flow = (
            np.full(n, np.nan)
            if flow_ml_per_min is None
            else np.asarray(flow_ml_per_min, dtype=np.float64).reshape(n)
        )
        pos_of = {int(v): i for i, v in enumerate(node)}
        if len(pos_of) != n:
            raise TreeError(f"{name}: node numbers repeat")
        try:
            prow = np.array([pos_of[int(p)] if p >= 0 else -1 for p in parent], np.int64)
        except KeyError as e:
            raise TreeError(f"{name}: parent {e.args[0]} is no node") from None
        roots = np.flatnonzero(prow < 0)
        roots = roots[np.argsort(node[roots], kind="stable")]
        if roots.size != len(inlets):
            raise TreeError(
                f"{name}: {roots.size} rows have parent -1 but {len(inlets)} inlets are named"
            )
        # the inlet of every row (its root's index among the roots)
        root_rank = np.full(n, -1, np.int64)
        root_rank[roots] = np.arange(roots.size)
        owner = root_rank[inlet_of_nodes(prow)]
        trees = []
        for k in range(roots.size):
            rows = np.flatnonzero(owner == k)
            rows = rows[np.argsort(rows != roots[k], kind="stable")]  # the inlet first
            local = np.full(n, -1, np.int64)
            local[rows] = np.arange(rows.size)
            par = np.where(prow[rows] < 0, -1, local[np.maximum(prow[rows], 0)])
            trees.append(
                VascularTree(
                    xyz[rows],
                    par,
                    rad[rows],
                    flow[rows],
                    ids=node[rows],
                    name=f"{name} {inlets[k].name}",
                )
            )
        return cls(inlets, tuple(trees), name=name, meta=dict(meta or {}))
