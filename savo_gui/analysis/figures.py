"""Matplotlib figures like the paper's (Agg backend, no pyplot global state).

* :func:`order_figure` - one quantity (radius, r_p/r_d>, r_p/r_d<, length) against MDDSO, a
  series per tree or tree group, mean with 25-75 % bars (paper, Figs. of radii, asymmetry
  ratios and lengths).
* :func:`gamma_figure` - the histogram of bifurcation exponents with its log-normal fit
  (paper, Fig. of gamma).
* :func:`comparison_figures` - all of them for a :class:`~savo_gui.analysis.compare.Comparison`.
* :func:`save_figure` - write a figure to PNG (or any format matplotlib knows).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from savo_gui.analysis.morphometry import LogNormalFit, OrderTable

from ..core.atomic import atomic_path

__all__ = ["order_figure", "gamma_figure", "comparison_figures", "save_figure", "QUANTITIES"]

# quantity -> (column prefix, unit suffix, axis label)
QUANTITIES = {
    "radius": ("radius", "_mm", "mean radius r (mm)"),
    "ratio_large": ("ratio_large", "", r"$r_p / r_{d>}$"),
    "ratio_small": ("ratio_small", "", r"$r_p / r_{d<}$"),
    "length": ("length", "_mm", "mean length (mm)"),
}

_MARKERS = ("o", "s", "^", "D", "v", "P", "X")


def _new_figure(size=(5.0, 4.0)) -> Figure:
    fig = Figure(figsize=size, dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def order_figure(
    series: dict[str, OrderTable], quantity: str = "radius", *, title: str | None = None
) -> Figure:
    """Mean of ``quantity`` per order for each series, with 25th-75th percentile bars.

    Parameters
    ----------
    series : dict of label -> OrderTable
    quantity : {"radius", "ratio_large", "ratio_small", "length"}
    """
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity must be one of {sorted(QUANTITIES)}, got {quantity!r}")
    prefix, unit, ylabel = QUANTITIES[quantity]
    fig = _new_figure()
    ax = fig.add_subplot()
    n = max(len(series), 1)
    for i, (label, tab) in enumerate(series.items()):
        o = tab.orders.astype(float)
        m = tab[f"{prefix}_mean{unit}"]
        lo = tab[f"{prefix}_p25{unit}"]
        hi = tab[f"{prefix}_p75{unit}"]
        ok = np.isfinite(m)
        dx = (i - (n - 1) / 2) * 0.08  # offset the series so the bars do not overlap
        yerr = np.vstack([np.clip(m - lo, 0, None), np.clip(hi - m, 0, None)])[:, ok]
        ax.errorbar(
            o[ok] + dx,
            m[ok],
            yerr=yerr,
            marker=_MARKERS[i % len(_MARKERS)],
            capsize=3,
            linestyle="-",
            label=label,
        )
    if quantity.startswith("ratio"):
        ax.axhline(1.0, color="0.6", linewidth=0.8, linestyle=":")
    ax.set_xlabel("MDDSO")
    ax.set_ylabel(ylabel)
    if quantity == "radius":
        ax.set_yscale("log")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.legend(fontsize="small")
    if title:
        ax.set_title(title)
    return fig


def gamma_figure(
    gammas: dict[str, np.ndarray],
    fit: LogNormalFit | None = None,
    *,
    bins: int = 40,
    range_=(0.0, 10.0),
    title: str | None = None,
    fit_series: str | None = None,
) -> Figure:
    """Histogram of bifurcation exponents of each series, as a density, one panel per series
    (a shared gamma axis, each panel its own density axis), with the fit curve.

    A generated tree's exponents sit in a spike at the cost's gamma (3.2) while BraVa's spread
    over [1, 10]; on one density axis the spike squeezed BraVa's histogram into the bottom
    tenth, so every series gets a panel. ``fit`` is drawn on the panel of ``fit_series``
    (default: the last series, the reference in :func:`comparison_figures`). Values without a
    root (NaN) are left out; each panel's legend gives how many were plotted.
    """
    series = {}
    for label, g in gammas.items():
        g = np.asarray(g, dtype=float)
        g = g[np.isfinite(g)]
        if g.size:
            series[label] = g
    n = max(len(series), 1)
    fig = _new_figure((5.0, 1.2 + 1.6 * n))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    if fit_series is None and series:
        fit_series = list(series)[-1]
    for k, (ax, (label, g)) in enumerate(zip(axes, series.items())):
        ax.hist(
            g,
            bins=bins,
            range=range_,
            density=True,
            histtype="stepfilled",
            alpha=0.6,
            color=f"C{k}",
            label=f"{label} (n={g.size})",
        )
        if fit is not None and label == fit_series:
            x = np.linspace(max(range_[0], 1e-3), range_[1], 400)
            ax.plot(
                x,
                fit.density_in_range(x),
                color="k",
                label=f"log-normal fit: mean {fit.mean:.2f}, median {fit.median:.2f}",
            )
        ax.set_ylabel("density")
        ax.legend(fontsize="small")
    if fit is not None and not series:
        axes[0].set_ylabel("density")
    axes[-1].set_xlabel(r"bifurcation exponent $\gamma$")
    axes[-1].set_xlim(*range_)
    if title:
        axes[0].set_title(title)
    return fig


def comparison_figures(comparison) -> dict[str, Figure]:
    """The paper's comparison figures for a :class:`~savo_gui.analysis.compare.Comparison`:
    ``radius``, ``ratio_large``, ``ratio_small``, ``length`` against MDDSO, and ``gamma``."""
    figs = {q: order_figure(comparison.tables, q) for q in QUANTITIES}
    figs["gamma"] = gamma_figure(comparison.gammas, comparison.reference_fit)
    return figs


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 150) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    return path
