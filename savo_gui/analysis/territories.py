"""Perfusion territories: split a tree into k branches, label terminals and tissue voxels.

* :func:`split_territories` finds the k largest vessels emanating from the inlet (paper,
  Results: "the three large generated vessels"): starting from the root segment, the
  highest-flow vessel that still branches is repeatedly replaced by its daughters until k
  vessels remain. Territory 1 is the one with the largest flow, then 2, ...; label 0 marks the
  trunk above the split.
* :func:`label_tissue` gives each tissue voxel the territory of the terminal supplying it: the
  terminal whose supply sphere holds the voxel centre (nearest centre if several do), or the
  nearest terminal if none does. The sphere radius R of a terminal is 4/3 pi R^3 = f_term / q
  with f_term = f_root / N_end and q = q_grey or q_white after the label at the terminal
  (white if the voxel nearest the terminal is white, grey otherwise, as the engine does).
* :func:`mirror_label_volume` and :func:`mirrored_labels` reflect a hemisphere's result about
  the mid-sagittal plane for whole-brain pictures (mirrored territories get labels k+1..2k).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from savo_gui.core.tissue import GREY, WHITE, Tissue
from savo_gui.model.tree import Segments

__all__ = [
    "Territories",
    "split_territories",
    "TerritoryMap",
    "label_tissue",
    "supply_radius_mm",
    "assign_tissue",
    "mirrored_labels",
    "mirror_label_volume",
    "Q_GREY_PER_S",
    "Q_WHITE_PER_S",
]

Q_GREY_PER_S = 10.9e-3
Q_WHITE_PER_S = 3.57e-3


@dataclass
class Territories:
    """A split of a tree into territories.

    Attributes
    ----------
    top_segment : (k,) int
        The segment heading each territory, territory ``i + 1`` = ``top_segment[i]``.
    segment_label : (m,) int
        Territory of each segment (0 for the trunk above the split).
    node_label : (n,) int
        Territory of each node's compartment (0 for the trunk and the root).
    key : str
        What "largest" meant: "flow" (ml/min) or "radius" when the tree has no flows.
    """

    segments: Segments
    top_segment: np.ndarray
    segment_label: np.ndarray
    node_label: np.ndarray
    key: str

    @property
    def k(self) -> int:
        return int(self.top_segment.size)

    @property
    def terminal_label(self) -> np.ndarray:
        """Territory of each terminal, in the order of ``tree.terminals``."""
        return self.node_label[self.segments.tree.terminals]


def split_territories(segs: Segments, k: int = 3) -> Territories:
    """Split into the ``k`` largest vessels emanating from the inlet.

    Parameters
    ----------
    segs : Segments
        The tree's segments.
    k : int
        Number of territories (paper: 3).

    Returns
    -------
    Territories

    Notes
    -----
    Start with the vessel(s) leaving the root; while fewer than ``k`` remain, replace the one
    with the highest flow that has daughters by its daughters (ties: lower segment index).
    Without flows (SWC trees) the radius is the key instead, ties broken by downstream
    terminal count. A multifurcation can overshoot to more than ``k``; fewer remain if every
    vessel is terminal first. Territories are numbered by decreasing key.
    """
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    flow = segs.flow_ml_per_min
    if np.all(np.isfinite(flow)):
        key_name, key = "flow", flow
        tie = np.zeros(segs.n)
    else:
        key_name, key = "radius", segs.radius_mm
        tie = segs.n_terminals.astype(np.float64)
    current = [int(s) for s in np.flatnonzero(segs.parent < 0)]
    while len(current) < k:
        cand = [s for s in current if segs.n_children[s] > 0]
        if not cand:
            break
        best = max(cand, key=lambda s: (key[s], tie[s], -s))
        current.remove(best)
        current.extend(int(c) for c in segs.children(best))
    top = np.array(sorted(current, key=lambda s: (-key[s], -tie[s], s)), dtype=np.int64)
    seg_label = np.zeros(segs.n, dtype=np.int64)
    seg_label[top] = np.arange(1, top.size + 1)
    for s in range(segs.n):  # topological: a parent's label is final before its children
        p = segs.parent[s]
        if seg_label[s] == 0 and p >= 0:
            seg_label[s] = seg_label[p]
    node_label = np.zeros(segs.tree.n_nodes, dtype=np.int64)
    ns = segs.node_segment[1:]
    node_label[1:] = np.where(ns >= 0, seg_label[np.maximum(ns, 0)], 0)
    return Territories(segs, top, seg_label, node_label, key_name)


def supply_radius_mm(f_term_ml_per_min: float, q_per_s: float) -> float:
    """R with 4/3 pi R^3 = f_term / q (paper, supply spheres), in mm.

    f_term in ml/min is converted to mm^3/s (x 1000 / 60); q is in 1/s.
    """
    f = f_term_ml_per_min * 1000.0 / 60.0
    return float((3.0 * f / (4.0 * np.pi * q_per_s)) ** (1.0 / 3.0))


@dataclass
class TerritoryMap:
    """Tissue voxels labelled by territory.

    Attributes
    ----------
    labels : (I, J, K) int array
        0 outside tissue, else the territory (1..k) of the voxel.
    voxel_terminal : (I, J, K) int array
        Node index of the terminal supplying each tissue voxel (-1 outside).
    covered : (I, J, K) bool array
        Tissue voxels inside at least one supply sphere.
    terminal_radius_mm : (t,) float
        Supply-sphere radius of each terminal (order of ``tree.terminals``).
    table : list of dict
        Per territory: ``territory``, ``top_segment``, ``n_terminals``, ``flow_ml_per_min``
        (tree flow into the territory), ``volume_ml``, ``grey_ml``, ``white_ml``,
        ``demand_ml_per_min`` (q_grey V_grey + q_white V_white of its voxels).
    """

    labels: np.ndarray
    voxel_terminal: np.ndarray
    covered: np.ndarray
    terminal_radius_mm: np.ndarray
    f_term_ml_per_min: float
    table: list[dict]
    affine: np.ndarray

    def format(self) -> str:
        lines = [
            f"{'territory':>9} {'terminals':>9} {'flow ml/min':>12} {'volume ml':>10} "
            f"{'grey ml':>8} {'white ml':>8} {'demand ml/min':>13}"
        ]
        for r in self.table:
            lines.append(
                f"{r['territory']:>9} {r['n_terminals']:>9} {r['flow_ml_per_min']:>12.2f} "
                f"{r['volume_ml']:>10.2f} {r['grey_ml']:>8.2f} {r['white_ml']:>8.2f} "
                f"{r['demand_ml_per_min']:>13.2f}"
            )
        return "\n".join(lines)


def _assign_voxels(centres, term_xyz, term_r, k0: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """For each centre: the nearest terminal whose sphere holds it, else the nearest terminal.

    Exact: query the k nearest terminals (sorted by distance) and take the first whose
    sphere holds the centre; centres for which all k are within the largest sphere radius but
    none holds them are re-queried with twice as many neighbours.
    """
    kd = cKDTree(term_xyz)
    nt = term_xyz.shape[0]
    rmax = float(term_r.max())
    out = np.full(centres.shape[0], -1, dtype=np.int64)
    covered = np.zeros(centres.shape[0], dtype=bool)
    nearest = kd.query(centres, k=1)[1]
    todo = np.arange(centres.shape[0])
    k = min(k0, nt)
    while todo.size:
        d, j = kd.query(centres[todo], k=k)
        if k == 1:
            d, j = d[:, None], j[:, None]
        jj = np.minimum(j, nt - 1)
        inside = (d <= term_r[jj]) & np.isfinite(d)
        hit = inside.any(axis=1)
        first = np.argmax(inside, axis=1)
        out[todo[hit]] = j[hit, first[hit]]
        covered[todo[hit]] = True
        # unresolved: no hit, but the k-th neighbour may still be inside some sphere
        more = ~hit & (d[:, -1] <= rmax) & (k < nt)
        done = ~hit & ~more
        out[todo[done]] = nearest[todo[done]]
        todo = todo[more]
        k = min(2 * k, nt)
    return out, covered


def assign_tissue(
    term_xyz_mm: np.ndarray,
    f_term_ml_per_min: float,
    tissue: Tissue,
    *,
    q_grey_per_s: float = Q_GREY_PER_S,
    q_white_per_s: float = Q_WHITE_PER_S,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The terminal supplying each tissue voxel (the rule of :func:`label_tissue`).

    Parameters
    ----------
    term_xyz_mm : (t, 3) array
        Terminal positions (world mm), of one tree or of every tree of a forest.
    f_term_ml_per_min : float
        The flow of each terminal (every terminal carries the same, f_root / N_end).
    tissue : Tissue
        The labels (1 grey, 2 white) and affine.

    Returns
    -------
    ijk : (v, 3) int
        The tissue voxels (``np.argwhere(tissue.mask)``).
    which : (v,) int
        Index into ``term_xyz_mm`` of each voxel's terminal.
    covered : (v,) bool
        Whether the voxel lies in a supply sphere.
    radius_mm : (t,) float
        Each terminal's supply-sphere radius (q of the label at the terminal).
    """
    term_xyz = np.asarray(term_xyz_mm, dtype=np.float64).reshape(-1, 3)
    if term_xyz.shape[0] == 0:
        raise ValueError("no terminals to supply the tissue")
    term_lab = np.array([tissue.label_at_world_mm(x) for x in term_xyz], dtype=np.int64)
    q = np.where(term_lab == WHITE, q_white_per_s, q_grey_per_s)
    term_r = np.array([supply_radius_mm(f_term_ml_per_min, qq) for qq in q])
    ijk = np.argwhere(tissue.mask)
    which, cov = _assign_voxels(tissue.voxel_to_world_mm(ijk), term_xyz, term_r)
    return ijk, which, cov, term_r


def label_tissue(
    territories: Territories,
    tissue: Tissue,
    *,
    q_grey_per_s: float = Q_GREY_PER_S,
    q_white_per_s: float = Q_WHITE_PER_S,
    root_flow_ml_per_min: float | None = None,
) -> TerritoryMap:
    """Label every tissue voxel with the territory of the terminal that supplies it.

    Parameters
    ----------
    territories : Territories
        From :func:`split_territories`.
    tissue : Tissue
        The label volume (1 grey, 2 white) and its affine (world mm, the tree's frame).
    q_grey_per_s, q_white_per_s : float
        Flow requirement per unit volume of grey and white matter, 1/s (paper: 10.9e-3,
        3.57e-3).
    root_flow_ml_per_min : float, optional
        f_root; default the tree's own root flow, or, if the tree has no flows, the tissue's
        demand q_grey V_grey + q_white V_white.

    Returns
    -------
    TerritoryMap
    """
    tree = territories.segments.tree
    terms = tree.terminals
    if terms.size == 0:
        raise ValueError(f"{tree.name}: the tree has no terminals")
    if root_flow_ml_per_min is None:
        root_flow_ml_per_min = tree.root_flow_ml_per_min
        if not np.isfinite(root_flow_ml_per_min):
            root_flow_ml_per_min = tissue.root_flow_m3_per_s(q_grey_per_s, q_white_per_s) * 6e7
    f_term = float(root_flow_ml_per_min) / terms.size
    ijk, which, cov, term_r = assign_tissue(
        tree.xyz_mm[terms], f_term, tissue, q_grey_per_s=q_grey_per_s, q_white_per_s=q_white_per_s
    )
    labels = np.zeros(tissue.shape, dtype=np.int64)
    vox_term = np.full(tissue.shape, -1, dtype=np.int64)
    covered = np.zeros(tissue.shape, dtype=bool)
    tlab = territories.node_label[terms]
    idx = tuple(ijk.T)
    labels[idx] = tlab[which]
    vox_term[idx] = terms[which]
    covered[idx] = cov
    vml = tissue.voxel_volume_ml
    tis = tissue.labels[idx]
    segs = territories.segments
    table = []
    for t in range(1, territories.k + 1):
        sel = labels[idx] == t
        g = float(np.count_nonzero(sel & (tis == GREY))) * vml
        w = float(np.count_nonzero(sel & (tis == WHITE))) * vml
        top = int(territories.top_segment[t - 1])
        flow = float(segs.flow_ml_per_min[top])
        table.append(
            {
                "territory": t,
                "top_segment": top,
                "n_terminals": int(np.count_nonzero(tlab == t)),
                "flow_ml_per_min": flow if np.isfinite(flow) else f_term * segs.n_terminals[top],
                "volume_ml": g + w,
                "grey_ml": g,
                "white_ml": w,
                "demand_ml_per_min": (q_grey_per_s * g + q_white_per_s * w) * 60.0,
            }
        )
    return TerritoryMap(labels, vox_term, covered, term_r, f_term, table, tissue.affine.copy())


def mirrored_labels(labels: np.ndarray, k: int) -> np.ndarray:
    """Territory labels of a mirrored copy: 1..k become k+1..2k, 0 (trunk) stays 0."""
    labels = np.asarray(labels)
    return np.where(labels > 0, labels + k, 0)


def _split_for_exact_mirror(labels, aff, plane_x_mm):
    """``labels`` and ``aff`` with the voxels split in ``f`` = 1 or 2 along the axis that runs
    along world x, the smallest ``f`` that makes x -> 2 plane - x map voxel centres onto voxel
    centres (``mirror_label_volume``); unchanged when neither does or the grid is rotated."""
    lin = aff[:3, :3]
    along_x = np.flatnonzero(np.abs(lin[0]) > 0)
    if along_x.size != 1 or np.any(lin[1:, along_x[0]] != 0):
        return labels, aff
    ax = int(along_x[0])
    step = float(lin[0, ax])
    # voxel boundaries at c0 - s/2 + j s/f: the reflection maps sub-voxel centres onto
    # sub-voxel centres iff 2 f (plane - c0 + s/2) / s is an integer
    half = (plane_x_mm - aff[0, 3]) / step + 0.5

    def whole(t):
        return abs(t - round(t)) < 1e-6

    if whole(2 * half) or not whole(4 * half):
        return labels, aff  # exact as it is (f = 1), or not exact with any f
    f = 2
    out_aff = aff.copy()
    out_aff[:3, ax] = aff[:3, ax] / f
    out_aff[:3, 3] = aff[:3, 3] + aff[:3, ax] * (-0.5 + 0.5 / f)
    return np.repeat(labels, f, axis=ax), out_aff


def mirror_label_volume(
    labels: np.ndarray, affine: np.ndarray, k: int, plane_x_mm: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """A volume holding a hemisphere's labels and their mirror image about x = plane_x_mm.

    Parameters
    ----------
    labels : (I, J, K) int array
        Territory labels 0..k of one hemisphere.
    affine : (4, 4) array
        Voxel index -> world mm.
    k : int
        Number of territories; mirrored voxels get label + k.
    plane_x_mm : float
        The mid-sagittal plane (world x; MNI: 0).

    Returns
    -------
    labels2, affine2
        A grid extended to hold both halves; each voxel takes the original label if the
        original has tissue there, else the mirrored one.

    Notes
    -----
    The mirror is exact (every voxel centre reflects onto a voxel centre) when the voxel axis
    along world x is parallel to it and the plane lies on a voxel centre or boundary. When the
    plane lies a quarter voxel off (the demo's 2 mm MNI grid has centres at x = ..., -1.5, 0.5
    mm), each voxel is split in two along x, so that both halves are still exact and meet at
    the plane without a gap; the original half keeps its voxels (two halves each). Otherwise
    (a rotated grid, another offset) the mirrored half takes the nearest voxel of each
    reflected centre.
    """
    labels, affine = _split_for_exact_mirror(
        np.asarray(labels), np.asarray(affine, dtype=np.float64), plane_x_mm
    )
    labels = np.asarray(labels)
    aff = np.asarray(affine, dtype=np.float64)
    shape = np.asarray(labels.shape)
    inv = np.linalg.inv(aff)
    corners = np.array(
        [[a, b, c] for a in (0, shape[0] - 1) for b in (0, shape[1] - 1) for c in (0, shape[2] - 1)]
    )
    w = corners @ aff[:3, :3].T + aff[:3, 3]
    wm = w.copy()
    wm[:, 0] = 2 * plane_x_mm - wm[:, 0]
    allw = np.vstack([w, wm])
    ijk_all = allw @ inv[:3, :3].T + inv[:3, 3]
    lo = np.floor(ijk_all.min(axis=0) + 1e-6).astype(int)
    hi = np.ceil(ijk_all.max(axis=0) - 1e-6).astype(int)
    new_shape = tuple(int(v) for v in hi - lo + 1)
    aff2 = aff.copy()
    aff2[:3, 3] = aff[:3, :3] @ lo + aff[:3, 3]
    grid = np.indices(new_shape).reshape(3, -1).T
    src = grid + lo
    out = np.zeros(len(src), dtype=np.int64)

    def lookup(ijk):
        r = np.floor(ijk + 0.5).astype(int)
        ok = np.all((r >= 0) & (r < shape), axis=1)
        v = np.zeros(len(ijk), dtype=np.int64)
        v[ok] = labels[tuple(r[ok].T)]
        return v

    out = lookup(src.astype(float))
    world = src @ aff[:3, :3].T + aff[:3, 3]
    world[:, 0] = 2 * plane_x_mm - world[:, 0]
    mir = lookup(world @ inv[:3, :3].T + inv[:3, 3])
    use = (out == 0) & (mir > 0)
    out[use] = mir[use] + k
    return out.reshape(new_shape), aff2
