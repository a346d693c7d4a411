"""Per-node values the 3-D view colours by, computed by the analysis layer, and the territory
colours and names (the 3-D view, its legend and the Inspect tab's territory table use these).

A forest of several inlets is coloured, in the territory mode, by inlet: each tree (and so
each inlet's territory, live during the anneal) in its inlet's colour
(:func:`~savo_gui.model.forest.inlet_colour`, :data:`INLET_RGB`); a forest of one inlet is
coloured as a single tree, by its sub-territories.

The GUI adds no numerics: territories are :func:`savo_gui.analysis.territories.split_territories`
(k = 3, label 0 for the trunk above the split, 1..3 by decreasing flow) and orders are
:func:`savo_gui.analysis.strahler.strahler_order`, each mapped back from segments to the
tree's nodes.
"""

from __future__ import annotations

import numpy as np

from savo_gui.analysis.strahler import strahler_order
from savo_gui.analysis.territories import split_territories
from savo_gui.io.povray import MIRROR_COLOURS, TERRITORY_COLOURS, TRUNK_COLOUR
from savo_gui.model.forest import INLET_COLOURS, Forest
from savo_gui.model.tree import VascularTree

from .tree_geometry import live_detail, tree_fill_mm2, tree_mesh

__all__ = [
    "node_colour_values",
    "MeshRecipe",
    "N_TERRITORIES",
    "TERRITORY_RGB",
    "MIRROR_TERRITORY_RGB",
    "UNASSIGNED_RGB",
    "INLET_RGB",
    "TERRITORY_COLOUR_NAMES",
    "territory_name",
    "LIVE_INTERVAL_S",
]

N_TERRITORIES = 3

#: Territory colours as in the paper's figure and the POV-Ray export (io.povray): territories
#: 1, 2, 3 (by decreasing flow) yellow, green, purple on the grown hemisphere and blue, cyan,
#: red on its mirror image; label 0 (the trunk above the split) grey.
TERRITORY_RGB = np.round(TERRITORY_COLOURS[:N_TERRITORIES] * 255).astype(np.uint8)
MIRROR_TERRITORY_RGB = np.round(MIRROR_COLOURS[:N_TERRITORIES] * 255).astype(np.uint8)
UNASSIGNED_RGB = np.round(TRUNK_COLOUR * 255).astype(np.uint8)
#: the inlets' colours (model.forest.INLET_COLOURS), 0..255, by inlet index
INLET_RGB = np.round(np.asarray(INLET_COLOURS) * 255).astype(np.uint8)
#: the colours of territories 1..3 in words, for those who cannot tell the swatches apart
TERRITORY_COLOUR_NAMES = ("yellow", "green", "purple")
_RANKS = ("largest", "second", "third")  # territories are ranked by flow


def territory_name(label: int) -> str:
    """A territory's short name for tables and legends: ``1`` -> "largest (yellow)"."""
    if 1 <= label <= min(len(_RANKS), len(TERRITORY_COLOUR_NAMES)):
        return f"{_RANKS[label - 1]} ({TERRITORY_COLOUR_NAMES[label - 1]})"
    return "trunk above the split (grey)" if label == 0 else f"territory {label}"


#: at most one live tree every this many seconds: each render holds the anneal back (the chunks
#: wait at the render gate); 5 a second kept it at 79 % of its headless speed, 3 at 86-90 %
#: (docs/gui.md)
LIVE_INTERVAL_S = 0.3


def node_colour_values(tree, k: int = N_TERRITORIES) -> dict[str, np.ndarray]:
    """``{"territory": (N,), "order": (N,)}`` in the tree's node order (that of its arrays,
    which :func:`~.tree_geometry.tree_mesh` draws); for a forest, its trees' one after
    another (:func:`~.tree_geometry.drawable`), each tree's territories its own."""
    if isinstance(tree, Forest):
        per_tree = [node_colour_values(t, k) for t in tree.trees]
        return {key: np.concatenate([v[key] for v in per_tree]) for key in per_tree[0]}
    return _tree_values(tree, k)


def _tree_values(tree: VascularTree, k: int) -> dict[str, np.ndarray]:
    segs = tree.segments()
    terr = split_territories(segs, k=k)
    order_seg = strahler_order(segs)
    territory = np.asarray(terr.node_label, dtype=np.int64).copy()
    ns = segs.node_segment
    on = ns >= 0
    order = np.zeros(tree.n_nodes, dtype=np.int64)
    order[on] = np.asarray(order_seg)[ns[on]]
    return {"territory": territory, "order": order}


class MeshRecipe:
    """How the worker builds tree meshes; the GUI thread may change the attributes any time.

    Calling the recipe with a tree (the model tree) returns ``(mesh, extras)``, extras holding the
    per-node territory and order arrays. ``live=True`` (the running anneal) uses detail level
    ``live_level`` (:func:`~.tree_geometry.live_detail`), which the window raises or lowers to
    keep each render of the live view within its time budget; ``live=False`` gives every
    vessel as a tube.
    """

    def __init__(self, radius_scale: float = 2.0, n_sides: int = 8):
        self.radius_scale = float(radius_scale)
        self.n_sides = int(n_sides)
        self.live_level = 0
        #: the worker builds live meshes at most this often; the window sets it from the
        #: render time so that rendering takes at most a quarter of the GUI thread's time
        self.min_interval_s = LIVE_INTERVAL_S

    def __call__(self, tree, live: bool = False):
        return self.build(tree, self.live_level if live else None)

    def build(self, tree, level: int | None):
        """``(mesh, extras)`` of a model tree or a forest at live detail ``level``, or every
        vessel as a tube for None; ``extras["fill_mm2"]`` estimates what the mesh costs to
        draw (:func:`~.tree_geometry.tree_fill_mm2`). A forest of one inlet is drawn as its
        tree."""
        if isinstance(tree, Forest) and tree.n_inlets == 1:
            tree = tree.trees[0]
        values = node_colour_values(tree)
        lines_up_to, hide_up_to = (0, 0) if level is None else live_detail(level)
        mesh = tree_mesh(
            tree,
            territory=values["territory"],
            order=values["order"],
            radius_scale=self.radius_scale,
            n_sides=self.n_sides,
            lines_up_to=lines_up_to,
            hide_up_to=hide_up_to,
        )
        values["live_level"] = level
        values["fill_mm2"] = tree_fill_mm2(tree, self.radius_scale, lines_up_to, hide_up_to)
        return mesh, values
