"""Branching orders of segments: Strahler, Jiang's diameter-defined Strahler (DDSO), MDDSO.

All three work on :class:`~savo_gui.model.tree.Segments` (vessels between branch points)
and number terminal segments 1.

* :func:`strahler_order` - Horton-Strahler: a parent is one more than its daughters' highest
  order if two or more daughters share that highest order, else equal to it.
* :func:`ddso` - the diameter-defined Strahler order of Jiang, Kassab & Fung (1994): start from
  Strahler, compute the mean and standard deviation of the radius in each order, and rescan
  from the terminals: where vessels meet, the parent takes the daughters' highest order O, and
  rises to O + 1 only if its radius exceeds ((m_O + s_O) + (m_{O+1} - s_{O+1})) / 2. Repeat to
  a fixed point.
* :func:`mddso` - the paper's modified scheme (Appendix): the same scan with the bound
  (P75_O + P25_{O+1}) / 2 from the 25th and 75th percentiles of each order's radii.

A bound for O + 1 exists only when order O + 1 holds segments in the current assignment; at the
highest order the parent therefore stays at O, so the number of orders never grows during the
iteration. "Exceeds" is exact but for rounding: a radius within a relative :data:`TIE_RTOL`
(1e-9) of the bound ties with it and does not rise, so the orders do not depend on the order in
which a chain mean or a percentile was summed. Iteration stops when one scan changes no order:
then the per-order mean radii are exactly those of the previous iteration (the paper's "until
the mean radius at each order converges"). If an assignment recurs (a cycle) or ``max_iter``
scans pass, the result says so (``converged`` False, ``message`` explains) and
:meth:`OrderResult.check` raises.

References
----------
Jiang ZL, Kassab GS, Fung YC (1994). Diameter-defined Strahler system and connectivity matrix
of the pulmonary arterial tree. J Appl Physiol 76(2):882-892.
Keelan J, Chung EML, Hague JP. Development of a globally optimised model of the cerebral
arteries, Appendix "Modified diameter defined Strahler order scheme".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from savo_gui.model.tree import Segments

__all__ = [
    "strahler_order",
    "ddso",
    "mddso",
    "order_bounds",
    "OrderResult",
    "OrderingNotConverged",
    "TIE_RTOL",
]


#: radii within this relative distance of an order bound are ties with it (they do not exceed it)
TIE_RTOL = 1e-9


class OrderingNotConverged(RuntimeError):
    """DDSO/MDDSO did not reach a fixed point; the message gives the iterations and the cycle."""


@dataclass
class OrderResult:
    """Orders from an iterated diameter-defined scheme.

    Attributes
    ----------
    order : (m,) int
        Order of each segment in the last assignment (1 = terminal).
    converged : bool
        True if the last scan changed no order.
    iterations : int
        Number of rescans made.
    scheme : str
        "ddso" or "mddso".
    mean_radius_history : list of dict
        Mean radius per order (mm) after the initial Strahler assignment and after each scan.
    message : str
        How it ended, in words (the cycle period when it cycled).
    """

    order: np.ndarray
    converged: bool
    iterations: int
    scheme: str
    mean_radius_history: list[dict[int, float]] = field(default_factory=list)
    message: str = ""

    @property
    def n_orders(self) -> int:
        return int(self.order.max()) if self.order.size else 0

    def check(self) -> OrderResult:
        """Return self, or raise :class:`OrderingNotConverged` with the message."""
        if not self.converged:
            raise OrderingNotConverged(self.message)
        return self


def _scan(segs: Segments, rule) -> np.ndarray:
    """Assign orders from the terminals up; ``rule(max_child_order, n_at_max, s)`` per parent.

    Segments are processed by height (levels from the terminals), each level vectorised.
    """
    m = segs.n
    order = np.ones(m, dtype=np.int64)
    h = segs.height
    ptr, kids = segs._child_csr
    by_height = np.argsort(h, kind="stable")
    bounds = np.searchsorted(h[by_height], np.arange(1, int(h.max()) + 2))
    for lev in range(1, int(h.max()) + 1):
        ss = by_height[bounds[lev - 1] : bounds[lev]]
        starts, stops = ptr[ss], ptr[ss + 1]
        idx = np.concatenate([kids[a:b] for a, b in zip(starts, stops)])
        counts = stops - starts
        child_order = order[idx]
        offs = np.concatenate(([0], np.cumsum(counts)[:-1]))
        omax = np.maximum.reduceat(child_order, offs)
        nmax = np.add.reduceat((child_order == np.repeat(omax, counts)).astype(np.int64), offs)
        order[ss] = rule(omax, nmax, ss)
    return order


def strahler_order(segs: Segments) -> np.ndarray:
    """Horton-Strahler order of every segment (terminal segments 1).

    With three or more daughters the same rule applies: the parent is O + 1 when at least two
    daughters have the highest order O, else O.
    """
    return _scan(segs, lambda omax, nmax, ss: omax + (nmax >= 2))


def _mean_by_order(r: np.ndarray, order: np.ndarray) -> dict[int, float]:
    return {int(o): float(r[order == o].mean()) for o in np.unique(order)}


def order_bounds(
    radius_mm: np.ndarray, order: np.ndarray, scheme: str, percentiles=(25.0, 75.0)
) -> np.ndarray:
    """Radius a parent must exceed to rise from order O to O + 1, indexed by O (index 0 unused).

    ``scheme`` "mddso": (P_hi(O) + P_lo(O+1)) / 2 with ``percentiles`` (lo, hi) of the radii
    in each order (numpy's linear interpolation). "ddso": ((m_O + s_O) + (m_{O+1} - s_{O+1}))
    / 2 with the mean m and sample standard deviation s (0 for a single segment). Infinity
    where order O + 1 is empty.
    """
    top = int(order.max())
    lo_b = np.full(top + 2, np.nan)
    hi_b = np.full(top + 2, np.nan)
    for o in range(1, top + 1):
        r = radius_mm[order == o]
        if r.size == 0:
            continue
        if scheme == "mddso":
            lo_b[o], hi_b[o] = np.percentile(r, percentiles)
        elif scheme == "ddso":
            m = r.mean()
            s = r.std(ddof=1) if r.size > 1 else 0.0
            lo_b[o], hi_b[o] = m - s, m + s
        else:
            raise ValueError(f"scheme must be 'ddso' or 'mddso', got {scheme!r}")
    out = np.full(top + 2, np.inf)
    ok = np.isfinite(hi_b[:-1]) & np.isfinite(lo_b[1:])
    out[:-1][ok] = 0.5 * (hi_b[:-1][ok] + lo_b[1:][ok])
    return out


def _iterate(segs: Segments, scheme: str, percentiles, max_iter: int) -> OrderResult:
    r = segs.radius_mm
    order = strahler_order(segs)
    history = [_mean_by_order(r, order)]
    seen = {order.tobytes(): 0}
    for it in range(1, max_iter + 1):
        bound = order_bounds(r, order, scheme, percentiles)
        # a parent rises only if its radius exceeds the bound by more than TIE_RTOL: voxel
        # radii (BraVa's 0.62 mm) tie with bounds built from them, and whether the rounding of
        # a chain mean or a percentile lands one ulp above or below must not decide the order
        new = _scan(
            segs, lambda omax, nmax, ss, b=bound: omax + (r[ss] > b[omax] * (1.0 + TIE_RTOL))
        )
        history.append(_mean_by_order(r, new))
        if np.array_equal(new, order):
            return OrderResult(
                new,
                True,
                it,
                scheme,
                history,
                f"{scheme.upper()} converged after {it} scan(s): the last scan changed no order",
            )
        key = new.tobytes()
        if key in seen:
            period = it - seen[key]
            return OrderResult(
                new,
                False,
                it,
                scheme,
                history,
                f"{scheme.upper()} did not converge: the order assignment cycles with period "
                f"{period} (scan {it} repeats scan {seen[key]}); mean radius per order "
                f"alternates between {history[-2]} and {history[-1]}",
            )
        seen[key] = it
        order = new
    return OrderResult(
        order,
        False,
        max_iter,
        scheme,
        history,
        f"{scheme.upper()} did not converge within {max_iter} scans; last mean radius per "
        f"order {history[-1]}",
    )


def ddso(segs: Segments, *, max_iter: int = 100) -> OrderResult:
    """Diameter-defined Strahler order (Jiang, Kassab & Fung 1994), iterated to a fixed point.

    Parameters
    ----------
    segs : Segments
        The tree's segments (radius per segment).
    max_iter : int
        Scans allowed before giving up.

    Returns
    -------
    OrderResult
        ``converged`` False with a message if the iteration cycles or runs out of scans.
    """
    return _iterate(segs, "ddso", (25.0, 75.0), max_iter)


def mddso(segs: Segments, *, percentiles=(25.0, 75.0), max_iter: int = 100) -> OrderResult:
    """Modified diameter-defined Strahler order (paper, Appendix), iterated to a fixed point.

    Parameters
    ----------
    segs : Segments
        The tree's segments.
    percentiles : (float, float)
        The low and high percentiles defining each order's bin (paper: 25th and 75th).
    max_iter : int
        Scans allowed before giving up.

    Returns
    -------
    OrderResult

    Notes
    -----
    1. Strahler orders. 2. P_lo and P_hi of the radii in each order. 3. From the terminals
    up: where vessels meet, O is the daughters' highest order; the parent is O + 1 if and only
    if its radius exceeds (P_hi(O) + P_lo(O+1)) / 2, else O. 4. Repeat 2-3 until a scan
    changes no order.
    """
    lo, hi = (float(p) for p in percentiles)
    if not 0 <= lo < hi <= 100:
        raise ValueError(f"percentiles must satisfy 0 <= lo < hi <= 100, got {percentiles}")
    return _iterate(segs, "mddso", (lo, hi), max_iter)
