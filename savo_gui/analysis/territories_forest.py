"""Territories of a forest: which inlet feeds each voxel, and named sub-territories within.

:func:`forest_territories` splits every inlet's tree into its k largest branches
(:func:`~savo_gui.analysis.territories.split_territories`, per tree), gives every tissue voxel
the terminal that supplies it (:func:`~savo_gui.analysis.territories.assign_tissue`: the
supply-sphere rule of ``label_tissue`` over the terminals of all trees together, every
terminal carrying f_term = total flow / total terminals, as the engine's), and from that
terminal the voxel's inlet and sub-territory. Sub-territories are named by where their tissue
lies (:mod:`~savo_gui.analysis.territories_anatomy`, for MNI-aligned tissue), by inlet and flow
rank otherwise, or by the user (:func:`name_territories`). A *named territory* is every
sub-territory of one name (two MCA branches of one ICA, or a PCA fed by two inlets, are one
MCA or PCA): the tables give volume (ml, % of tissue), flow (ml/min) and grey/white share per
inlet and per named territory.

One inlet is the paper's single tree: its sub-territories are ``split_territories``'s 1..k
and its voxels ``label_tissue``'s.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from savo_gui.core.tissue import GREY, WHITE, Tissue
from savo_gui.model.forest import ROOT_NAME, Forest
from savo_gui.model.tree import VascularTree

from .territories import Q_GREY_PER_S, Q_WHITE_PER_S, Territories, assign_tissue, split_territories
from .territories_anatomy import anatomical_name, looks_like_mni

__all__ = [
    "SubTerritory",
    "ForestTerritories",
    "forest_territories",
    "name_territories",
    "NAMING_RULES",
]

#: how sub-territories are named: "auto" (anatomy when the tissue looks like MNI space, else
#: rank), "anatomy" (the rule whatever the tissue), "rank" (inlet and flow rank)
NAMING_RULES = ("auto", "anatomy", "rank")


@dataclass
class SubTerritory:
    """One of the k largest branches of one inlet's tree and the tissue its terminals feed.

    ``label`` is its rank within the inlet's split (1..k by decreasing flow, 0 for terminals
    above the split); ``key`` = (inlet name, label) is how :func:`name_territories` names it.
    Volumes are NaN without a tissue; ``centroid_mm`` is that of its voxels (of its terminals
    without a tissue), world mm.
    """

    inlet: int
    inlet_name: str
    label: int
    top_segment: int
    n_terminals: int
    flow_ml_per_min: float
    centroid_mm: np.ndarray
    name: str
    volume_ml: float = float("nan")
    grey_ml: float = float("nan")
    white_ml: float = float("nan")

    @property
    def key(self) -> tuple[str, int]:
        return (self.inlet_name, self.label)


@dataclass
class ForestTerritories:
    """A forest's territories (see the module's notes).

    Attributes
    ----------
    forest : Forest
    splits : tuple of Territories
        Each inlet's split into sub-territories.
    subs : list of SubTerritory
        Every inlet's sub-territories, inlet by inlet, by label.
    naming : str
        How the names were given: "anatomy", "rank", or either followed by "+user".
    notes : list of str
        Why the names are what they are (e.g. the tissue is not in MNI space).
    f_term_ml_per_min : float
        Every terminal's flow.
    inlet_labels : (I, J, K) int array or None
        0 outside tissue, k + 1 where ``forest.inlets[k]`` feeds the voxel.
    sub_labels : (I, J, K) int array or None
        0 outside tissue, s + 1 where ``subs[s]`` feeds the voxel.
    voxel_terminal : (I, J, K) int array or None
        Node number (the trees' ``ids``) of the terminal feeding each voxel, -1 outside.
    covered : (I, J, K) bool array or None
        Tissue voxels inside a supply sphere.
    """

    forest: Forest
    splits: tuple[Territories, ...]
    subs: list[SubTerritory]
    naming: str
    notes: list[str] = field(default_factory=list)
    f_term_ml_per_min: float = float("nan")
    inlet_labels: np.ndarray | None = None
    sub_labels: np.ndarray | None = None
    voxel_terminal: np.ndarray | None = None
    covered: np.ndarray | None = None
    affine: np.ndarray | None = None
    tissue_ml: float = float("nan")
    q_grey_per_s: float = Q_GREY_PER_S
    q_white_per_s: float = Q_WHITE_PER_S

    @property
    def has_tissue(self) -> bool:
        return self.inlet_labels is not None

    @property
    def names(self) -> list[str]:
        """The named territories, each once, in the order of their first sub-territory."""
        return list(dict.fromkeys(s.name for s in self.subs))

    def named_labels(self) -> np.ndarray:
        """0 outside tissue, j + 1 where the named territory ``names[j]`` feeds the voxel."""
        if self.sub_labels is None:
            raise ValueError("no tissue: the territories have no voxels")
        names = self.names
        lut = np.array([0] + [names.index(s.name) + 1 for s in self.subs], dtype=np.int64)
        return lut[self.sub_labels]

    def _named_lut(self, k: int) -> np.ndarray:
        """Tree k's split label (0..k) -> its named territory's label (0 the trunk)."""
        split = self.splits[k]
        lut = np.zeros((0 if split is None else split.k) + 1, dtype=np.int64)
        names = self.names
        for s in self.subs:
            if s.inlet == k and s.label > 0:
                lut[s.label] = names.index(s.name) + 1
        return lut

    def node_named_labels(self, k: int) -> np.ndarray:
        """Per node of tree ``k`` (its array order): j + 1 for the named territory ``names[j]``
        its compartment feeds, 0 for the trunk above the split (what a view colours by)."""
        split = self.splits[k]
        if split is None:
            return np.zeros(self.forest.trees[k].n_nodes, dtype=np.int64)
        return self._named_lut(k)[split.node_label]

    def segment_named_labels(self, k: int) -> np.ndarray:
        """Per segment of tree ``k`` (``tree.segments(radius)``): as :meth:`node_named_labels`."""
        split = self.splits[k]
        if split is None:
            return np.zeros(0, dtype=np.int64)
        return self._named_lut(k)[split.segment_label]

    @property
    def uncovered_voxels(self) -> int | None:
        if self.covered is None:
            return None
        return int(np.count_nonzero((self.inlet_labels > 0) & ~self.covered))

    def _row(self, subs, n_terminals, flow) -> dict:
        g = float(sum(s.grey_ml for s in subs))
        w = float(sum(s.white_ml for s in subs))
        v = g + w
        has = self.has_tissue
        return {
            "n_terminals": int(n_terminals),
            "flow_ml_per_min": float(flow),
            "volume_ml": v if has else None,
            "percent_of_tissue": 100.0 * v / self.tissue_ml if has and self.tissue_ml else None,
            "grey_ml": g if has else None,
            "white_ml": w if has else None,
            "grey_share": g / v if has and v > 0 else None,
            "white_share": w / v if has and v > 0 else None,
        }

    def inlet_table(self) -> list[dict]:
        """Per inlet: ``inlet``, ``label`` (its value in ``inlet_labels``), ``territories``
        (the names within it), terminals, flow (ml/min), volume (ml), % of tissue, grey and
        white ml and share (of the inlet's volume)."""
        rows = []
        for k, (inl, tree) in enumerate(zip(self.forest.inlets, self.forest.trees)):
            subs = [s for s in self.subs if s.inlet == k]
            n = tree.n_terminals_total
            flow = tree.root_flow_ml_per_min
            if not np.isfinite(flow):
                flow = self.f_term_ml_per_min * n
            row = {"inlet": inl.name, "label": k + 1}
            row["territories"] = list(dict.fromkeys(s.name for s in subs))
            row.update(self._row(subs, n, flow))
            rows.append(row)
        return rows

    def territory_table(self) -> list[dict]:
        """Per named territory: ``territory`` (the name), ``label`` (its value in
        :meth:`named_labels`), ``inlets`` feeding it, terminals, flow (ml/min), volume (ml),
        % of tissue, grey and white ml and share, ``centroid_mm``."""
        rows = []
        for j, name in enumerate(self.names):
            subs = [s for s in self.subs if s.name == name]
            row = {"territory": name, "label": j + 1}
            row["inlets"] = list(dict.fromkeys(s.inlet_name for s in subs))
            row.update(
                self._row(
                    subs,
                    sum(s.n_terminals for s in subs),
                    sum(s.flow_ml_per_min for s in subs),
                )
            )
            wts = np.array([s.volume_ml if self.has_tissue else s.n_terminals for s in subs])
            cen = np.array([s.centroid_mm for s in subs])
            wts = wts if wts.sum() > 0 else np.ones(len(subs))
            row["centroid_mm"] = [float(v) for v in (wts[:, None] * cen).sum(0) / wts.sum()]
            rows.append(row)
        return rows

    def format(self) -> str:
        """The two tables as text (``savo analyse`` prints them)."""

        def num(v, f):
            return f"{'-':>{len(format(0.0, f))}}" if v is None else format(v, f)

        head = (
            f"{'terminals':>9} {'flow ml/min':>11} {'volume ml':>9} {'% tissue':>8} "
            f"{'grey %':>6} {'white %':>7}"
        )

        def cells(r):
            gs = None if r["grey_share"] is None else 100 * r["grey_share"]
            ws = None if r["white_share"] is None else 100 * r["white_share"]
            return (
                f"{r['n_terminals']:>9} {r['flow_ml_per_min']:>11.2f} "
                f"{num(r['volume_ml'], '>9.2f')} {num(r['percent_of_tissue'], '>8.1f')} "
                f"{num(gs, '>6.1f')} {num(ws, '>7.1f')}"
            )

        w = max([5] + [len(r["inlet"]) for r in self.inlet_table()])
        lines = [f"per inlet:\n{'inlet':<{w}} {head}"]
        lines += [f"{r['inlet']:<{w}} {cells(r)}" for r in self.inlet_table()]
        w = max([9] + [len(n) for n in self.names])
        lines.append(f"per named territory ({self.naming}):\n{'territory':<{w}} {head}  inlets")
        lines += [
            f"{r['territory']:<{w}} {cells(r)}  {', '.join(r['inlets'])}"
            for r in self.territory_table()
        ]
        lines += [f"({n})" for n in self.notes]
        return "\n".join(lines)


def _rank_name(inlet_name: str, label: int, n_inlets: int) -> str:
    who = "territory" if (n_inlets == 1 and inlet_name == ROOT_NAME) else inlet_name
    return f"{who} trunk" if label == 0 else f"{who} {label}"


def forest_territories(
    forest: Forest | VascularTree,
    tissue: Tissue | None = None,
    *,
    k: int = 3,
    radius: str = "mean",
    q_grey_per_s: float = Q_GREY_PER_S,
    q_white_per_s: float = Q_WHITE_PER_S,
    naming: str = "auto",
    names: Mapping | None = None,
) -> ForestTerritories:
    """Split every inlet's tree, label the tissue by inlet and sub-territory, name them.

    Parameters
    ----------
    forest : Forest or VascularTree
        A tree is a forest of one inlet (``"root"``).
    tissue : Tissue, optional
        Without it there are no voxels: names by rank, volumes None in the tables.
    k : int
        Sub-territories per inlet (the k largest branches of its tree).
    radius : {"mean", "median"}
        Segment radius (the split's key when the trees have no flows).
    q_grey_per_s, q_white_per_s : float
        Perfusion (1/s) for the supply spheres and, without flows, f_term.
    naming : {"auto", "anatomy", "rank"}
        ``"auto"``: by anatomy when the tissue looks like MNI space
        (:func:`~savo_gui.analysis.territories_anatomy.looks_like_mni`), else by rank (a note
        says why).
    names : mapping, optional
        User names, as :func:`name_territories` takes them; they win over the rule.

    Returns
    -------
    ForestTerritories
    """
    if naming not in NAMING_RULES:
        raise ValueError(f"naming must be one of {', '.join(NAMING_RULES)}, got {naming!r}")
    if isinstance(forest, VascularTree):
        forest = Forest.single(forest)
    splits, term_xyz, term_node, term_sub = [], [], [], []
    subs: list[SubTerritory] = []
    for i, (inl, tree) in enumerate(zip(forest.inlets, forest.trees)):
        if tree.n_nodes < 2:
            splits.append(None)
            continue
        terr = split_territories(tree.segments(radius), k)
        splits.append(terr)
        terms = tree.terminals
        lab = terr.node_label[terms]
        segs = terr.segments
        sub_of_label = {}
        for label in sorted(set(lab.tolist()), key=lambda v: (v == 0, v)):
            sel = terms[lab == label]
            top = int(terr.top_segment[label - 1]) if label > 0 else -1
            flow = float(segs.flow_ml_per_min[top]) if top >= 0 else float("nan")
            subs.append(
                SubTerritory(
                    i,
                    inl.name,
                    int(label),
                    top,
                    int(sel.size),
                    flow,
                    tree.xyz_mm[sel].mean(axis=0),
                    _rank_name(inl.name, int(label), forest.n_inlets),
                )
            )
            sub_of_label[label] = len(subs) - 1
        # the terminals in the tree's order (label_tissue's, so that ties go the same way)
        term_xyz.append(tree.xyz_mm[terms])
        term_node.append(tree.ids[terms])
        term_sub.append(np.array([sub_of_label[v] for v in lab.tolist()], dtype=np.int64))
    if not subs:
        raise ValueError(f"{forest.name}: no tree has terminals")
    xyz = np.concatenate(term_xyz)
    nodes = np.concatenate(term_node)
    sub_of = np.concatenate(term_sub)
    n_end = xyz.shape[0]
    flows = forest.flow_per_inlet_ml_per_min()
    if np.all(np.isfinite(flows)) and flows.sum() > 0:
        f_term = float(flows.sum()) / n_end
    elif tissue is not None:
        f_term = tissue.root_flow_m3_per_s(q_grey_per_s, q_white_per_s) * 6e7 / n_end
    else:
        f_term = float("nan")
    for s in subs:
        if not np.isfinite(s.flow_ml_per_min):
            s.flow_ml_per_min = f_term * s.n_terminals
    ft = ForestTerritories(
        forest,
        tuple(splits),
        subs,
        "rank",
        f_term_ml_per_min=f_term,
        q_grey_per_s=q_grey_per_s,
        q_white_per_s=q_white_per_s,
    )
    if tissue is not None:
        _label_voxels(ft, tissue, xyz, nodes, sub_of)
    use_anatomy = naming == "anatomy"
    if naming == "auto":
        if tissue is None:
            ft.notes.append("no tissue: territories named by inlet and flow rank")
        else:
            use_anatomy, why = looks_like_mni(tissue)
            if not use_anatomy:
                ft.notes.append(
                    f"territories named by inlet and flow rank, not by anatomy: {why} (the "
                    "anatomical rule needs MNI-aligned tissue; name them yourself otherwise)"
                )
    if use_anatomy:
        for s in subs:
            s.name = anatomical_name(s.centroid_mm, s.inlet_name)
        ft.naming = "anatomy"
    if names:
        ft = name_territories(ft, names)
    return ft


def _label_voxels(ft: ForestTerritories, tissue: Tissue, xyz, nodes, sub_of) -> None:
    ijk, which, cov, _r = assign_tissue(
        xyz,
        ft.f_term_ml_per_min,
        tissue,
        q_grey_per_s=ft.q_grey_per_s,
        q_white_per_s=ft.q_white_per_s,
    )
    idx = tuple(ijk.T)
    sub = sub_of[which]
    inlet_of_sub = np.array([s.inlet for s in ft.subs], dtype=np.int64)
    ft.sub_labels = np.zeros(tissue.shape, dtype=np.int64)
    ft.sub_labels[idx] = sub + 1
    ft.inlet_labels = np.zeros(tissue.shape, dtype=np.int64)
    ft.inlet_labels[idx] = inlet_of_sub[sub] + 1
    ft.voxel_terminal = np.full(tissue.shape, -1, dtype=np.int64)
    ft.voxel_terminal[idx] = nodes[which]
    ft.covered = np.zeros(tissue.shape, dtype=bool)
    ft.covered[idx] = cov
    ft.affine = tissue.affine.copy()
    vml = tissue.voxel_volume_ml
    ft.tissue_ml = float(ijk.shape[0]) * vml
    tis = tissue.labels[idx]
    world = tissue.voxel_to_world_mm(ijk)
    ns = len(ft.subs)
    count = np.bincount(sub, minlength=ns)
    grey = np.bincount(sub, weights=(tis == GREY).astype(float), minlength=ns)
    white = np.bincount(sub, weights=(tis == WHITE).astype(float), minlength=ns)
    for j, s in enumerate(ft.subs):
        s.grey_ml = float(grey[j]) * vml
        s.white_ml = float(white[j]) * vml
        s.volume_ml = s.grey_ml + s.white_ml
        if count[j]:
            s.centroid_mm = world[sub == j].mean(axis=0)


def _key(k, ft: ForestTerritories) -> tuple[str, int]:
    if isinstance(k, tuple) and len(k) == 2:
        return (str(k[0]), int(k[1]))
    if isinstance(k, str) and ":" in k:
        inlet, _, label = k.rpartition(":")
        return (inlet, int(label))
    if isinstance(k, int | np.integer) and ft.forest.n_inlets == 1:
        return (ft.forest.names[0], int(k))
    raise ValueError(
        f"territory key {k!r}: give (inlet, label) or 'inlet:label' (e.g. ('ICA-L', 2) or "
        "'ICA-L:2'; a plain label only for one inlet)"
    )


def name_territories(ft: ForestTerritories, names: Mapping) -> ForestTerritories:
    """The territories with user-given names (what the GUI's territory table calls).

    Parameters
    ----------
    ft : ForestTerritories
    names : mapping
        Sub-territory -> name. A sub-territory is ``(inlet name, label)`` (label its flow rank
        1..k in the inlet's tree, 0 its trunk; :attr:`SubTerritory.key`), or the string
        ``"inlet:label"``, or for a one-inlet forest the label alone. Sub-territories not
        named keep their names. Giving two sub-territories one name makes them one named
        territory.

    Returns
    -------
    ForestTerritories
        A copy (``ft`` is unchanged); ``naming`` gains ``"+user"``.

    Raises
    ------
    ValueError
        A key that is no sub-territory (the message lists them) or an empty name.
    """
    keys = {s.key: j for j, s in enumerate(ft.subs)}
    subs = [replace(s) for s in ft.subs]
    for k, name in names.items():
        key = _key(k, ft)
        if key not in keys:
            have = ", ".join(f"{a}:{b}" for a, b in keys)
            raise ValueError(f"no sub-territory {key[0]}:{key[1]} (there are {have})")
        name = str(name).strip()
        if not name:
            raise ValueError(f"the name of {key[0]}:{key[1]} is empty")
        subs[keys[key]].name = name
    how = ft.naming if ft.naming.endswith("+user") else f"{ft.naming}+user"
    return replace(ft, subs=subs, naming=how, notes=list(ft.notes))
