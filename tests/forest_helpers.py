"""Small forests in the engine's numbering, built from terminal positions (import as
``forest_helpers``): the engine's forest output is not wired yet, so tests of the files and the
analysis of forests build theirs with ``Forest.from_node_table`` exactly as the engine lays them
out (inlets 0..K-1, then bifurcations, then terminals)."""

from __future__ import annotations

import numpy as np

from savo_gui.core.tissue import Tissue
from savo_gui.model.forest import Forest, Inlet


def forest_from_terminals(inlets, terminals, f_term=0.5, r_root=1.5) -> Forest:
    """A forest whose tree k joins ``terminals[k]`` ((t_k, 3) mm, t_k >= 1) to ``inlets[k]``:
    the inlet's one child is the first bifurcation (or the terminal), and each bifurcation at
    the mean of its terminals splits them in two along their widest axis. Flow f_term per
    terminal (ml/min), radius r_root (f / f_root)^(1/3)."""
    inlets = tuple(inlets)
    k = len(inlets)
    n_end = sum(len(t) for t in terminals)
    parent = [-1] * k
    xyz = [list(i.xyz_mm) for i in inlets]
    nterm = [0] * k
    # bifurcations get numbers k..n_end-1, terminals n_end..2 n_end-1
    bif_rows: list[tuple[int, list, int]] = []  # (parent, xyz, n_terminals)
    term_rows: list[tuple[int, list]] = []

    def place(pts, par):
        if len(pts) == 1:
            term_rows.append((par, list(pts[0])))
            return ("t", len(term_rows) - 1)
        me = len(bif_rows)
        bif_rows.append((par, list(np.mean(pts, axis=0)), len(pts)))
        ax = int(np.argmax(np.ptp(pts, axis=0)))
        order = np.argsort(pts[:, ax], kind="stable")
        half = len(pts) // 2
        for part in (pts[order[:half]], pts[order[half:]]):
            place(part, ("b", me))
        return ("b", me)

    for i, pts in enumerate(terminals):
        pts = np.asarray(pts, dtype=float).reshape(-1, 3)
        nterm[i] = len(pts)
        place(pts, ("i", i))

    def number(ref):
        kind, j = ref
        return j if kind == "i" else (k + j if kind == "b" else n_end + j)

    for par, p, nt in bif_rows:
        parent.append(number(par))
        xyz.append(p)
        nterm.append(nt)
    for par, p in term_rows:
        parent.append(number(par))
        xyz.append(p)
        nterm.append(1)
    nt = np.array(nterm, dtype=float)
    flow = nt * f_term
    f_root = n_end * f_term
    radius = r_root * (flow / f_root) ** (1 / 3)
    return Forest.from_node_table(inlets, parent, xyz, radius, flow)


def box_tissue(shape=(20, 24, 12), voxel_mm=2.0, origin=(-20.0, -24.0, -12.0), white=None):
    """A grey box (label 1) with the given voxels; ``white`` a boolean mask of label 2."""
    lab = np.ones(shape, dtype=np.int16)
    if white is not None:
        lab[white] = 2
    aff = np.diag([voxel_mm, voxel_mm, voxel_mm, 1.0])
    aff[:3, 3] = origin
    return Tissue(lab, aff, name="box")


def three_inlet_forest() -> Forest:
    """Three inlets, ICA-L (left, x < 0), ICA-R (right) and BA (posterior), each feeding four
    terminals in its own part of the box of :func:`box_tissue` (x, y, z in -20..20, -24..24,
    -12..12 mm): ICA-L the left front, ICA-R the right front, BA the back."""
    inlets = (
        Inlet("ICA-L", (-8.0, 6.0, -10.0)),
        Inlet("ICA-R", (8.0, 6.0, -10.0)),
        Inlet("BA", (0.0, -6.0, -10.0)),
    )
    terms = [
        [(-15, 15, -5), (-15, 15, 5), (-5, 15, -5), (-5, 15, 5)],
        [(15, 15, -5), (15, 15, 5), (5, 15, -5), (5, 15, 5)],
        [(-10, -15, -5), (-10, -15, 5), (10, -15, -5), (10, -15, 5)],
    ]
    return forest_from_terminals(inlets, terms)
