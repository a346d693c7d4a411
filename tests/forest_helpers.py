"""Small forests in the engine's numbering, built from terminal positions (import as
``forest_helpers``): the engine's forest output is not wired yet, so tests of the files and the
analysis of forests build theirs with ``Forest.from_node_table`` exactly as the engine lays them
out (inlets 0..K-1, then bifurcations, then terminals)."""

from __future__ import annotations

import numpy as np

from savo_gui.core.tissue import Tissue
from savo_gui.model.forest import Forest, Inlet


def forest_from_terminals(inlets, terminals, f_term=0.5, r_root=1.5) -> Forest:
    """A forest whose tree k joins ``terminals[k]`` to ``inlets[k]``.

    ``terminals[k]`` is a point (x, y, z mm) or a list of items (points or lists): the inlet's
    one child is the first bifurcation (or the terminal), and a list's bifurcation, at the mean
    of its terminals, splits it into its first and second half (so ``[[a, b], [c, d, e]]``
    branches into a two- and a three-terminal group). Flow f_term per terminal (ml/min),
    radius r_root (f / f_root)^(1/3)."""
    inlets = tuple(inlets)
    k = len(inlets)
    parent = [-1] * k
    xyz = [list(i.xyz_mm) for i in inlets]
    nterm = [0] * k
    # bifurcations get numbers k..n_end-1, terminals n_end..2 n_end-1
    bif_rows: list[tuple[int, list, int]] = []  # (parent, xyz, n_terminals)
    term_rows: list[tuple[int, list]] = []

    def is_point(item):
        a = np.asarray(item, dtype=object)
        return a.shape == (3,) and all(np.isscalar(v) for v in a)

    def count(item):
        return 1 if is_point(item) else sum(count(c) for c in item)

    def place(item, par):
        while not is_point(item) and len(item) == 1:
            item = item[0]
        if is_point(item):
            term_rows.append((par, [float(v) for v in item]))
            return
        pts = np.array(flat(item), dtype=float)
        me = len(bif_rows)
        bif_rows.append((par, list(pts.mean(axis=0)), len(pts)))
        half = len(item) // 2
        for part in (item[:half], item[half:]):
            place(part, ("b", me))

    def flat(item):
        return [list(item)] if is_point(item) else [p for c in item for p in flat(c)]

    for i, item in enumerate(terminals):
        nterm[i] = count(item)
        place(item, ("i", i))

    n_end = sum(nterm)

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


def three_inlet_forest(jitter_mm: float = 0.0) -> Forest:
    """Three inlets, ICA-L (left, x < 0), ICA-R (right) and BA (posterior), each feeding four
    terminals in its own part of the box of :func:`box_tissue` (x, y, z in -20..20, -24..24,
    -12..12 mm): ICA-L the left front, ICA-R the right front, BA the back. ``jitter_mm`` moves
    the terminals by a fixed random offset (no voxel then lies at equal distance from two)."""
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
    if jitter_mm:
        rng = np.random.default_rng(1)
        terms = [[tuple(np.add(p, rng.normal(0, jitter_mm, 3))) for p in t] for t in terms]
    return forest_from_terminals(inlets, terms)


def mni_hemisphere_tissue(voxel_mm=5.0) -> Tissue:
    """A block where the left hemisphere lies in MNI space (x -70..-2, y -100..70, z -50..80
    mm), grey, the lower half of it white, at ``voxel_mm``."""
    lo = np.array([-70.0, -100.0, -50.0])
    hi = np.array([-2.0, 70.0, 80.0])
    shape = tuple(int(v) for v in np.floor((hi - lo) / voxel_mm) + 1)
    lab = np.ones(shape, dtype=np.int16)
    lab[:, :, : shape[2] // 2] = 2
    aff = np.diag([voxel_mm, voxel_mm, voxel_mm, 1.0])
    aff[:3, 3] = lo
    return Tissue(lab, aff, name="mni-like left hemisphere")


def cluster(centre, n, spread=4.0):
    """n points around ``centre`` (mm), on a small cross (deterministic)."""
    c = np.asarray(centre, dtype=float)
    offs = [(0, 0, 0), (spread, 0, 0), (0, spread, 0), (0, 0, spread), (-spread, 0, 0)]
    offs += [(0, -spread, 0), (0, 0, -spread)]
    return [tuple(c + offs[i % len(offs)]) for i in range(n)]


def ica_with_posterior_largest() -> Forest:
    """One inlet, ICA-L at the left ICA terminus, whose tree has four branches: ACA (3
    terminals, medial and up), MCA (4, lateral), PCA (6, back: the largest flow) and cerebellar
    (2, back and down); the ACA and MCA share a trunk, as do the PCA and cerebellar."""
    aca = [(-6.0, y, 45.0) for y in (40.0, 15.0, -10.0)]  # along the medial surface
    mca = [(-58.0, y, 15.0) for y in (30.0, 10.0, -10.0, -30.0)]  # along the convexity
    pca = cluster((-25.0, -70.0, 5.0), 6)
    cer = cluster((-25.0, -65.0, -35.0), 2)
    return forest_from_terminals([Inlet("ICA-L", (-14.0, 3.0, -21.0))], [[[aca, mca], [pca, cer]]])
