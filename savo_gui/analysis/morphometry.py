"""Morphometry per order: counts, radii, lengths, asymmetry ratios, bifurcation exponent.

Everything here works on :class:`~savo_gui.model.tree.Segments` (vessels between branch
points) and an order per segment (Strahler, DDSO or MDDSO from
:mod:`savo_gui.analysis.strahler`).

* Per order: number of segments, mean and 25th/75th percentiles of radius and length.
* Asymmetry ratios at each bifurcation: r_p / r_d> and r_p / r_d< (parent over larger and
  smaller daughter), grouped by the parent's order (paper, Results).
* Bifurcation exponent gamma at every bifurcation: the root of r_p^g = sum_i r_di^g
  (Murray's law generalised), found by bisection; NaN where there is no positive root.
* A log-normal fit to the gamma values (paper: mean 3.2 on BraVa).

Percentiles use numpy's default linear interpolation.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import OptimizeWarning, curve_fit

from savo_gui.analysis.strahler import OrderResult, ddso, mddso, strahler_order
from savo_gui.model.tree import Segments, VascularTree

__all__ = [
    "Bifurcations",
    "bifurcations",
    "bifurcation_exponent",
    "LogNormalFit",
    "fit_lognormal",
    "gamma_histogram",
    "OrderTable",
    "order_table",
    "pooled_order_table",
    "Morphometry",
    "morphometry",
    "ORDER_TABLE_COLUMNS",
]


@dataclass
class Bifurcations:
    """Every branch point of a segment tree with a parent vessel.

    Attributes
    ----------
    parent_segment : (b,) int
        The parent vessel of each branch point.
    r_parent_mm, r_large_mm, r_small_mm : (b,) float
        Radii of the parent and its largest and smallest daughter.
    n_daughters : (b,) int
        2 for a bifurcation, 3 or more for a multifurcation.
    daughter_radii_mm : (b, k) float
        All daughter radii, largest first, NaN-padded to the most daughters seen.
    """

    parent_segment: np.ndarray
    r_parent_mm: np.ndarray
    r_large_mm: np.ndarray
    r_small_mm: np.ndarray
    n_daughters: np.ndarray
    daughter_radii_mm: np.ndarray

    @property
    def n(self) -> int:
        return int(self.parent_segment.size)

    @property
    def ratio_large(self) -> np.ndarray:
        """r_p / r_d> (NaN where the daughter radius is 0)."""
        return _safe_div(self.r_parent_mm, self.r_large_mm)

    @property
    def ratio_small(self) -> np.ndarray:
        """r_p / r_d< (NaN where the daughter radius is 0)."""
        return _safe_div(self.r_parent_mm, self.r_small_mm)

    @property
    def gamma(self) -> np.ndarray:
        """Bifurcation exponent at each branch point (see :func:`bifurcation_exponent`)."""
        return bifurcation_exponent(self.r_parent_mm, self.daughter_radii_mm)


def _safe_div(a, b):
    out = np.full(np.shape(a), np.nan)
    np.divide(a, b, out=out, where=np.asarray(b) > 0)
    return out


def bifurcations(segs: Segments) -> Bifurcations:
    """The branch points of ``segs`` that have a parent vessel, with parent/daughter radii.

    A branch point at the root itself (a root point with two or more children) has no parent
    vessel and is left out.
    """
    par = np.flatnonzero(segs.branching)
    r = segs.radius_mm
    kmax = int(segs.n_children[par].max()) if par.size else 2
    dr = np.full((par.size, kmax), np.nan)
    for row, s in enumerate(par):
        d = np.sort(r[segs.children(int(s))])[::-1]
        dr[row, : d.size] = d
    nd = segs.n_children[par]
    small = dr[np.arange(par.size), nd - 1] if par.size else np.zeros(0)
    return Bifurcations(
        parent_segment=par,
        r_parent_mm=r[par],
        r_large_mm=dr[:, 0] if par.size else np.zeros(0),
        r_small_mm=small,
        n_daughters=nd,
        daughter_radii_mm=dr,
    )


def bifurcation_exponent(r_parent, r_daughters, *, n_iter: int = 200) -> np.ndarray:
    """Solve r_p^g = sum_i r_di^g for g > 0 at each bifurcation.

    Parameters
    ----------
    r_parent : (b,) array
        Parent radii.
    r_daughters : (b, k) array
        Daughter radii (NaN entries are ignored, so rows may have different counts).
    n_iter : int
        Bisection steps (200 halve the bracket far below float resolution).

    Returns
    -------
    (b,) array
        g, or NaN where no positive root exists.

    Notes
    -----
    With x_i = r_di / r_p, h(g) = sum_i x_i^g - 1 has h(0) = k - 1 > 0. If every x_i < 1, h
    falls strictly to -1, so there is exactly one root; it lies in (0, g_hi] with
    g_hi = ln(2k) / -ln(max x_i), where h(g_hi) <= -1/2. If any daughter is at least as wide
    as its parent (x_i >= 1, common in voxel-discretised data where radii come in steps) or a
    radius is zero, no positive root exists and NaN is returned; such bifurcations are counted
    and left out of the histogram and fit.
    """
    rp = np.atleast_1d(np.asarray(r_parent, dtype=np.float64))
    rd = np.asarray(r_daughters, dtype=np.float64)
    if rd.ndim == 1:
        rd = rd[None, :]
    if rd.shape[0] != rp.shape[0]:
        raise ValueError("r_daughters must have one row per parent radius")
    valid = np.isfinite(rd)
    k = valid.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(valid, rd / rp[:, None], np.nan)
    xmax = np.nanmax(np.where(valid, x, -np.inf), axis=1) if rd.shape[1] else np.zeros(0)
    ok = (rp > 0) & (k >= 2) & np.all(~valid | (x > 0), axis=1) & (xmax < 1)
    out = np.full(rp.shape, np.nan)
    if not np.any(ok):
        return out
    xs = np.where(valid[ok], x[ok], 0.0)
    lo = np.zeros(xs.shape[0])
    hi = np.log(2.0 * k[ok]) / -np.log(xmax[ok])
    for _ in range(n_iter):
        mid = 0.5 * (lo + hi)
        with np.errstate(under="ignore"):
            h = np.where(xs > 0, xs ** mid[:, None], 0.0).sum(axis=1) - 1.0
        pos = h > 0
        lo = np.where(pos, mid, lo)
        hi = np.where(pos, hi, mid)
    out[ok] = 0.5 * (lo + hi)
    return out


@dataclass
class LogNormalFit:
    """A log-normal fit to gamma values: ln g ~ Normal(mu, sigma).

    ``mean`` = exp(mu + sigma^2 / 2) is the fitted distribution's mean (what the paper reports
    as 3.2), ``median`` = exp(mu); ``sample_mean`` and ``sample_median`` are those of the values
    themselves; ``n_excluded`` counts values left out (NaN: bifurcations without a root).
    ``method`` is "histogram" (least-squares fit of the curve to the histogram, as the paper)
    or "mle" (maximum likelihood on the values).
    """

    mu: float
    sigma: float
    n: int
    n_excluded: int
    sample_mean: float
    sample_median: float
    method: str = "histogram"
    bins: int = 40
    range_: tuple[float, float] = (0.0, 10.0)
    amplitude: float = float("nan")
    n_in_range: int = 0

    def density_in_range(self, g) -> np.ndarray:
        """The fitted curve in the units of a density histogram of the values in ``range_``
        (what :func:`gamma_figure` draws): amplitude x pdf / (values in range x bin width)."""
        w = (self.range_[1] - self.range_[0]) / self.bins
        return self.amplitude * self.pdf(g) / (max(self.n_in_range, 1) * w)

    @property
    def mean(self) -> float:
        return float(np.exp(self.mu + 0.5 * self.sigma**2))

    @property
    def median(self) -> float:
        return float(np.exp(self.mu))

    @property
    def mode(self) -> float:
        return float(np.exp(self.mu - self.sigma**2))

    def pdf(self, g) -> np.ndarray:
        """Probability density of the fitted distribution at ``g``."""
        return _lognormal_pdf(np.asarray(g, dtype=np.float64), self.mu, self.sigma)


def _lognormal_pdf(g: np.ndarray, mu: float, sigma: float) -> np.ndarray:
    out = np.zeros_like(g, dtype=np.float64)
    pos = g > 0
    z = (np.log(g[pos]) - mu) / sigma
    out[pos] = np.exp(-0.5 * z * z) / (g[pos] * sigma * np.sqrt(2 * np.pi))
    return out


def fit_lognormal(
    values, *, method: str = "histogram", bins: int = 40, range_=(0.0, 10.0)
) -> LogNormalFit:
    """Fit a log-normal distribution to positive values (the bifurcation exponents).

    Parameters
    ----------
    values : array
        Values to fit; NaN and non-positive values are excluded and counted.
    method : {"histogram", "mle"}
        "histogram" (default, the paper's "fit of a log normal curve to the histogram"):
        least-squares fit of A pdf(g; mu, sigma) to the counts of ``bins`` equal bins over
        ``range_`` (amplitude A free, so mass beyond the range is allowed for), started from
        the MLE.
        "mle": mu and sigma are the mean and population standard deviation of ln(values).
    bins, range_ :
        The histogram for the "histogram" method (default 40 bins over [0, 10]).

    Notes
    -----
    The two differ on BraVa because the gamma distribution has a long right tail (daughters
    nearly as wide as their parent give large gamma); the curve fit follows the histogram's
    bulk, the MLE weights the tail. Both are reported by ``savo analyse``.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    good = np.isfinite(v) & (v > 0)
    vg = v[good]
    if vg.size < 2:
        raise ValueError(f"need at least two positive values to fit, got {vg.size}")
    lv = np.log(vg)
    mu, sigma = float(lv.mean()), float(lv.std())
    if method == "histogram":
        counts, edges = np.histogram(vg, bins=bins, range=range_)
        x = 0.5 * (edges[1:] + edges[:-1])
        w = float(edges[1] - edges[0])
        total = float(counts.sum())
        if total == 0:
            raise ValueError(f"no values inside the histogram range {range_}")

        def model(g, a, m, s):
            return a * _lognormal_pdf(g, m, abs(s))

        with warnings.catch_warnings():
            # the covariance of the parameters is not used; its warning is irrelevant here
            warnings.simplefilter("ignore", OptimizeWarning)
            try:
                (amp, mu, sigma), _ = curve_fit(
                    model,
                    x,
                    counts.astype(float),
                    p0=(total * w, mu, max(sigma, 1e-3)),
                    maxfev=10000,
                )
            except RuntimeError as e:
                raise ValueError(
                    f"the log-normal curve could not be fitted to the histogram of {vg.size} "
                    f"values ({e}); use method='mle'"
                ) from e
        sigma = abs(float(sigma))
        mu = float(mu)
    elif method == "mle":
        w = (range_[1] - range_[0]) / bins
        amp = vg.size * w
    else:
        raise ValueError(f"method must be 'histogram' or 'mle', got {method!r}")
    n_in = int(np.count_nonzero((vg >= range_[0]) & (vg <= range_[1])))
    return LogNormalFit(
        mu=mu,
        sigma=sigma,
        n=int(vg.size),
        n_excluded=int(v.size - vg.size),
        sample_mean=float(vg.mean()),
        sample_median=float(np.median(vg)),
        method=method,
        bins=int(bins),
        range_=(float(range_[0]), float(range_[1])),
        amplitude=float(amp),
        n_in_range=n_in,
    )


def gamma_histogram(values, bins: int = 40, range_=(0.0, 10.0)) -> tuple[np.ndarray, np.ndarray]:
    """Histogram (counts, edges) of the finite gamma values; default 40 bins over [0, 10]."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    return np.histogram(v, bins=bins, range=range_)


ORDER_TABLE_COLUMNS = (
    "order",
    "count",
    "radius_mean_mm",
    "radius_p25_mm",
    "radius_p75_mm",
    "length_mean_mm",
    "length_p25_mm",
    "length_p75_mm",
    "n_bifurcations",
    "ratio_large_mean",
    "ratio_large_p25",
    "ratio_large_p75",
    "ratio_small_mean",
    "ratio_small_p25",
    "ratio_small_p75",
)


@dataclass
class OrderTable:
    """Per-order statistics (one row per order present), columns ``ORDER_TABLE_COLUMNS``.

    ``ratio_large`` is r_p / r_d>, ``ratio_small`` r_p / r_d<, over the branch points whose
    parent vessel has that order. Percentiles are the 25th and 75th (or those asked for).
    """

    columns: dict[str, np.ndarray]
    scheme: str = "mddso"
    n_trees: int = 1
    percentiles: tuple[float, float] = (25.0, 75.0)

    @property
    def orders(self) -> np.ndarray:
        return self.columns["order"]

    def __getitem__(self, key: str) -> np.ndarray:
        return self.columns[key]

    def row(self, order: int) -> dict[str, float]:
        k = int(np.flatnonzero(self.orders == order)[0])
        return {c: self.columns[c][k].item() for c in ORDER_TABLE_COLUMNS}

    def format(self, title: str | None = None) -> str:
        """A plain-text table (mean [p25, p75]) for printing."""
        head = (
            f"{'order':>5} {'count':>6}  {'radius mm':>20}  {'length mm':>22}  "
            f"{'n_bif':>5}  {'r_p/r_d>':>18}  {'r_p/r_d<':>18}"
        )
        lines = [title] if title else []
        lines.append(head)

        def trip(name, k, w, p=3):
            unit = "_mm" if name in ("radius", "length") else ""
            m, a, b = (self.columns[f"{name}_{s}{unit}"][k] for s in ("mean", "p25", "p75"))
            if not np.isfinite(m):
                return f"{'-':>{w}}"
            return f"{m:.{p}f} [{a:.{p}f},{b:.{p}f}]".rjust(w)

        for k, o in enumerate(self.orders):
            lines.append(
                f"{int(o):>5} {int(self.columns['count'][k]):>6}  {trip('radius', k, 20)}  "
                f"{trip('length', k, 22, 2)}  {int(self.columns['n_bifurcations'][k]):>5}  "
                f"{trip('ratio_large', k, 18, 2)}  {trip('ratio_small', k, 18, 2)}"
            )
        return "\n".join(lines)


def _stats(v: np.ndarray, pct) -> tuple[float, float, float]:
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (np.nan, np.nan, np.nan)
    a, b = np.percentile(v, pct)
    return float(v.mean()), float(a), float(b)


def _table_from_pools(radius, length, order, bif_order, rl, rs, pct, scheme, n_trees):
    orders = np.unique(order)
    cols: dict[str, list] = {c: [] for c in ORDER_TABLE_COLUMNS}
    for o in orders:
        sel = order == o
        bsel = bif_order == o
        cols["order"].append(int(o))
        cols["count"].append(int(sel.sum()))
        for name, v in (("radius", radius[sel]), ("length", length[sel])):
            m, a, b = _stats(v, pct)
            cols[f"{name}_mean_mm"].append(m)
            cols[f"{name}_p25_mm"].append(a)
            cols[f"{name}_p75_mm"].append(b)
        cols["n_bifurcations"].append(int(bsel.sum()))
        for name, v in (("ratio_large", rl[bsel]), ("ratio_small", rs[bsel])):
            m, a, b = _stats(v, pct)
            cols[f"{name}_mean"].append(m)
            cols[f"{name}_p25"].append(a)
            cols[f"{name}_p75"].append(b)
    arrs = {
        c: np.asarray(v, dtype=np.int64 if c in ("order", "count", "n_bifurcations") else float)
        for c, v in cols.items()
    }
    return OrderTable(arrs, scheme=scheme, n_trees=n_trees, percentiles=tuple(pct))


def order_table(
    segs: Segments, order: np.ndarray, *, scheme: str = "mddso", percentiles=(25.0, 75.0)
) -> OrderTable:
    """Per-order count, radius, length and asymmetry ratios of one tree.

    Parameters
    ----------
    segs : Segments
    order : (m,) int
        Order of each segment (e.g. ``mddso(segs).order``).
    scheme : str
        Name of the ordering, kept with the table.
    percentiles : (float, float)
        Which percentiles to report besides the mean (paper: 25th and 75th).
    """
    order = np.asarray(order)
    b = bifurcations(segs)
    return _table_from_pools(
        segs.radius_mm,
        segs.length_mm,
        order,
        order[b.parent_segment],
        b.ratio_large,
        b.ratio_small,
        percentiles,
        scheme,
        1,
    )


def pooled_order_table(items, *, scheme: str = "mddso", percentiles=(25.0, 75.0)) -> OrderTable:
    """Per-order statistics over several trees, pooling their segments (paper: "averaged over
    all trees"): ``items`` is a sequence of (segments, order) pairs."""
    rad, lng, odr, bodr, rl, rs = [], [], [], [], [], []
    n = 0
    for segs, order in items:
        order = np.asarray(order)
        b = bifurcations(segs)
        rad.append(segs.radius_mm)
        lng.append(segs.length_mm)
        odr.append(order)
        bodr.append(order[b.parent_segment])
        rl.append(b.ratio_large)
        rs.append(b.ratio_small)
        n += 1
    if n == 0:
        raise ValueError("no trees to pool")
    cat = np.concatenate
    return _table_from_pools(
        cat(rad), cat(lng), cat(odr), cat(bodr), cat(rl), cat(rs), percentiles, scheme, n
    )


@dataclass
class Morphometry:
    """The whole per-tree analysis: segments, the three orderings, bifurcations and tables."""

    tree: VascularTree
    segments: Segments
    strahler: np.ndarray
    ddso: OrderResult
    mddso: OrderResult
    bifurcations: Bifurcations
    gamma: np.ndarray
    table: OrderTable
    notes: list[str] = field(default_factory=list)

    @property
    def n_orders(self) -> int:
        return self.mddso.n_orders

    @property
    def kept_for_comparison(self) -> tuple[bool, str]:
        """The paper's filter: no zero-radius point and a converged MDDSO."""
        if self.tree.n_zero_radius:
            return False, f"{self.tree.n_zero_radius} zero radius point(s)"
        if not self.mddso.converged:
            return False, self.mddso.message
        return True, "kept"

    def table_for(self, scheme: str) -> OrderTable:
        order = {"strahler": self.strahler, "ddso": self.ddso.order, "mddso": self.mddso.order}
        return order_table(
            self.segments, order[scheme], scheme=scheme, percentiles=self.table.percentiles
        )


def morphometry(
    tree: VascularTree,
    *,
    radius: str = "mean",
    percentiles=(25.0, 75.0),
    max_iter: int = 100,
) -> Morphometry:
    """Segments, Strahler, DDSO, MDDSO, bifurcation exponents and the MDDSO order table.

    Parameters
    ----------
    tree : VascularTree
    radius : {"mean", "median"}
        How a merged chain's radius is formed from its compartments.
    percentiles : (float, float)
        MDDSO bins and the table's spread (paper: 25th, 75th).
    max_iter : int
        Scans allowed to DDSO and MDDSO.
    """
    segs = tree.segments(radius)
    so = strahler_order(segs)
    dd = ddso(segs, max_iter=max_iter)
    md = mddso(segs, percentiles=percentiles, max_iter=max_iter)
    b = bifurcations(segs)
    g = b.gamma
    tab = order_table(segs, md.order, scheme="mddso", percentiles=percentiles)
    notes = []
    if not md.converged:
        notes.append(md.message)
    n_nan = int(np.count_nonzero(~np.isfinite(g)))
    if n_nan:
        notes.append(
            f"{n_nan} of {g.size} branch points have no positive gamma root "
            "(a daughter at least as wide as its parent, or a zero radius)"
        )
    return Morphometry(tree, segs, so, dd, md, b, g, tab, notes)
