"""Emulate what MR angiography and tracing would make of a generated tree (paper, Results).

The paper compares its trees with BraVa after replicating the effects of MRI resolution:

1. vessels thinner than a cutoff R_C are not seen: every compartment with radius < R_C is
   dropped, with everything downstream of it (it is disconnected from the inlet);
2. radii are discretised by voxelisation: each remaining radius is rounded down to a multiple
   of R_C (so every kept radius is at least R_C);
3. vessels close to voxel boundaries look one voxel wider: R_C is added to each remaining
   radius independently with probability ``alias_fraction`` (about 20 % of radii).

R_C = 0.228 mm by default: the paper's choice, close to the MRI resolution cutoff while
keeping the same number of Strahler orders as the MRI data.

The emulation acts on compartments (``tree.csv`` rows, or SWC samples), as a scanner would see
each piece of vessel; the resulting tree is then analysed exactly as a traced BraVa tree, so
branch points left with one child by the pruning become chain points and the vessels on either
side merge into one longer segment ("an apparent lack of small branches ... leading to
overestimation of segment length").
"""

from __future__ import annotations

import numpy as np

from savo_gui.model.tree import VascularTree

__all__ = ["R_C_MM", "emulate_mri", "prune_below", "discretise_radii"]

R_C_MM = 0.228


def _rng(rng) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None:
        raise TypeError("rng is required: pass an int seed or a numpy.random.Generator")
    return np.random.default_rng(rng)


def prune_below(tree: VascularTree, r_c_mm: float = R_C_MM) -> VascularTree:
    """Drop every compartment with radius < ``r_c_mm`` and all that lies downstream of it.

    The root point is always kept (it is the inlet, not a vessel).
    """
    keep = tree.radius_mm >= r_c_mm
    keep[0] = True
    return tree.subset(keep, name=tree.name)


def discretise_radii(radius_mm: np.ndarray, r_c_mm: float = R_C_MM) -> np.ndarray:
    """Round radii down to the nearest multiple of ``r_c_mm``.

    A tiny relative tolerance (1e-9) keeps a radius that is an exact multiple in floating
    point (e.g. 3 R_C computed as 0.684) from dropping to the multiple below.
    """
    q = np.asarray(radius_mm, dtype=np.float64) / r_c_mm
    return np.floor(q * (1.0 + 1e-9)) * r_c_mm


def emulate_mri(
    tree: VascularTree,
    r_c_mm: float = R_C_MM,
    *,
    alias_fraction: float = 0.2,
    rng,
) -> VascularTree:
    """The tree as MRI at resolution ``r_c_mm`` would show it (paper, Results).

    Parameters
    ----------
    tree : VascularTree
        A generated tree (compartment radii in mm).
    r_c_mm : float
        Resolution cutoff R_C in mm (paper: 0.228 mm).
    alias_fraction : float
        Probability that a kept radius gains one extra R_C (paper: about 20 %).
    rng : int or numpy.random.Generator
        Source of the random aliasing; required (no global random state).

    Returns
    -------
    VascularTree
        The pruned tree with discretised radii; ``meta["mri_emulation"]`` records R_C, the
        fraction, the number of compartments dropped and of radii widened. The root point's
        radius is discretised the same way.

    Notes
    -----
    Order of operations: prune (radius < R_C), round down to multiples of R_C, then add R_C
    to each radius with probability ``alias_fraction`` (one Bernoulli draw per kept point,
    in the tree's topological order, so a seed gives the same tree every time).
    """
    if not r_c_mm > 0:
        raise ValueError(f"r_c_mm must be > 0, got {r_c_mm}")
    if not 0 <= alias_fraction <= 1:
        raise ValueError(f"alias_fraction must be in [0, 1], got {alias_fraction}")
    gen = _rng(rng)
    pruned = prune_below(tree, r_c_mm)
    r = discretise_radii(pruned.radius_mm, r_c_mm)
    widen = gen.random(r.size) < alias_fraction
    r = r + widen * r_c_mm
    out = pruned.with_radii(r, name=f"{tree.name} (MRI-emulated, R_C {r_c_mm:g} mm)")
    out.meta["mri_emulation"] = {
        "r_c_mm": float(r_c_mm),
        "alias_fraction": float(alias_fraction),
        "points_dropped": int(tree.n_nodes - pruned.n_nodes),
        "radii_widened": int(np.count_nonzero(widen)),
    }
    return out
