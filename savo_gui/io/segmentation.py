"""Grey/white tissue from what users have: a label map, grey and white probability maps, or a
raw T1-weighted image with a brain mask (segmented here by a 3-class Gaussian mixture).

Every function returns a core :class:`~savo_gui.core.tissue.Tissue` (labels 0 outside,
1 grey, 2 white, on the input's grid and affine) or raises a
:class:`~savo_gui.io.errors.SegmentationError` / :class:`~savo_gui.io.errors.GeometryError`
that names the file and says what is wrong. See docs/io.md for the rules and their reasons.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp

from savo_gui.core.tissue import GREY, OUTSIDE, WHITE, Tissue, TissueError

from .errors import GeometryError, InputError, SegmentationError
from .image import Volume, same_grid

__all__ = [
    "FREESURFER_GREY",
    "FREESURFER_WHITE",
    "FREESURFER_OUTSIDE",
    "FREESURFER_CORTEX_PARCELS",
    "label_convention",
    "tissue_from_labels",
    "tissue_from_probabilities",
    "as_probability",
    "MixtureFit",
    "fit_gaussian_mixture",
    "segment_t1",
    "tissue_from_t1",
    "make_tissue",
]

log = logging.getLogger(__name__)

#: FreeSurfer aseg / SynthSeg labels counted as grey matter by default: cerebral cortex
#: (3, 42), cerebellar cortex (8, 47), thalamus (10, 49), caudate (11, 50), putamen (12, 51),
#: pallidum (13, 52), hippocampus (17, 53), amygdala (18, 54), accumbens (26, 58).
FREESURFER_GREY = (3, 42, 8, 47, 10, 49, 11, 50, 12, 51, 13, 52, 17, 53, 18, 54, 26, 58)
#: ... and as white matter: cerebral white matter (2, 41), cerebellar white matter (7, 46),
#: brain stem (16), ventral diencephalon (28, 60), WM hypointensities (77), corpus callosum
#: (251-255). Everything else (ventricles, CSF, vessels, choroid plexus, optic chiasm,
#: unknown) is outside.
FREESURFER_WHITE = (2, 41, 7, 46, 16, 28, 60, 77, 251, 252, 253, 254, 255)
#: ... the non-tissue labels FreeSurfer's aseg, aparc+aseg, SynthSeg and SAMSEG write:
#: ventricles (4, 5, 14, 15, 43, 44, 72), CSF (24), vessel (30, 62), choroid plexus (31, 63),
#: undetermined (29, 61), non-WM hypointensities (80), optic chiasm (85), and SAMSEG's skull,
#: soft non-brain tissue and eye fluid (165, 258, 259).
FREESURFER_OUTSIDE = (4, 5, 14, 15, 24, 29, 30, 31, 43, 44, 61, 62, 63, 72, 80, 85, 165, 258, 259)
#: ... and the cortical parcels that replace the cortex labels 3/42 in aparc+aseg, aparc.DKTatlas
#: +aseg and SynthSeg ``--parc`` (1000-1035 left, 2000-2035 right) and aparc.a2009s+aseg
#: (11100-11175, 12100-12175): cerebral cortex, hence grey.
FREESURFER_CORTEX_PARCELS = tuple(
    [*range(1000, 1036), *range(2000, 2036), *range(11100, 11176), *range(12100, 12176)]
)
_FS_CORTEX = frozenset({3, 42, *FREESURFER_CORTEX_PARCELS})
_FS_CEREBRAL_WHITE = frozenset({2, 41})
_FS_KNOWN = frozenset(
    {OUTSIDE, *FREESURFER_GREY, *FREESURFER_WHITE, *FREESURFER_OUTSIDE, *FREESURFER_CORTEX_PARCELS}
)
_SAVO = frozenset({OUTSIDE, GREY, WHITE})


def make_tissue(labels: np.ndarray, affine, name: str) -> Tissue:
    """A :class:`Tissue` from 0/1/2 labels, refusing all-zero and one-class volumes.

    Raises
    ------
    SegmentationError
        No tissue at all, or only one of grey/white: SAVO's root flow is
        ``q_grey V_grey + q_white V_white`` and the paper grows in both tissues, so a volume
        with one class is almost always a wrong file (a brain mask, a single probability map)
        or wrong label values.
    """
    n_grey = int(np.count_nonzero(labels == GREY))
    n_white = int(np.count_nonzero(labels == WHITE))
    if n_grey == 0 and n_white == 0:
        raise SegmentationError("holds no grey or white matter (no tissue voxel at all)", name)
    if n_grey == 0 or n_white == 0:
        have, miss = ("white", "grey") if n_grey == 0 else ("grey", "white")
        raise SegmentationError(
            f"holds only one tissue class ({have}, {max(n_grey, n_white)} voxels) and no "
            f"{miss} matter; SAVO needs both. A binary brain mask is not a segmentation: open "
            "it together with its T1 image (a T1 and brain mask), or say which label values are "
            "grey and which white",
            name,
            open_as=("t1",),
        )
    try:
        return Tissue(labels, affine, name=name)
    except TissueError as err:
        if isinstance(err, InputError):
            raise
        raise SegmentationError(str(err)) from err


def _finite(volume: Volume, what: str) -> np.ndarray:
    data = volume.data
    if np.issubdtype(data.dtype, np.floating):
        bad = ~np.isfinite(data)
        if np.any(bad):
            raise SegmentationError(
                f"{int(bad.sum())} {what} values are NaN or infinite; replace them (e.g. "
                "with 0 outside the brain) before loading",
                volume.name,
            )
    return data


def _as_int_set(values, what: str) -> set[int]:
    if isinstance(values, int | np.integer):
        return {int(values)}
    try:
        return {int(v) for v in values}
    except (TypeError, ValueError) as err:
        raise InputError(f"{what} must be whole numbers, got {values!r}") from err


def label_convention(values) -> str | None:
    """Which label convention a map's values follow cleanly: "savo", "freesurfer" or None.

    "savo": every value is 0, 1 or 2. "freesurfer": the map holds a cerebral cortex label
    (3, 42 or a cortical parcel) and a cerebral white matter label (2, 41), and every value is
    one that FreeSurfer's aseg / aparc+aseg / SynthSeg / SAMSEG write (:data:`FREESURFER_GREY`,
    :data:`FREESURFER_WHITE`, :data:`FREESURFER_OUTSIDE`, :data:`FREESURFER_CORTEX_PARCELS`).
    None otherwise: a value of neither convention (SAVO's grey value 1 beside FreeSurfer
    labels, an atlas's own numbers) would be dropped or misread by a guess.
    """
    vals = {int(v) for v in np.asarray(values).ravel()}
    if vals <= _SAVO:
        return "savo"
    if vals & _FS_CORTEX and vals & _FS_CEREBRAL_WHITE and vals <= _FS_KNOWN:
        return "freesurfer"
    return None


def _ml_text(ml: float) -> str:
    return f"{ml:.1f}" if ml >= 1 else f"{ml:.2g}"


def _values_list(vals, many: int = 10) -> str:
    return ", ".join(str(v) for v in vals[:many]) + (" ..." if len(vals) > many else "")


def _values_text(values, label: str) -> str:
    vals = [int(v) for v in values]
    shown = _values_list(vals)
    if len(vals) == 1:
        return f"value {shown} is not a {label}"
    return f"values {shown} are not {label}s"


def _convention_message(data: np.ndarray, affine, many: int = 60) -> str:
    """Why a label map fits neither convention: its values, their voxels and ml, what to
    give instead (one line). Up to ``many`` values are listed with their volumes, first
    those that are no FreeSurfer label."""
    values, counts = np.unique(data, return_counts=True)
    voxel_ml = abs(float(np.linalg.det(np.asarray(affine, float)[:3, :3]))) / 1000.0
    vals = [int(v) for v in values]
    not_savo = [v for v in vals if v not in _SAVO]
    not_fs = [v for v in vals if v not in _FS_KNOWN]
    if len(vals) > many:
        keep = set(not_fs[:many])
        keep |= set([v for v in vals if v not in keep][: many - len(keep)])
    else:
        keep = set(vals)
    listed = "; ".join(
        f"{v}: {int(n)} voxels ({_ml_text(int(n) * voxel_ml)} ml)"
        for v, n in zip(vals, counts)
        if v in keep
    )
    if len(vals) > many:
        rest = int(sum(int(n) for v, n in zip(vals, counts) if v not in keep))
        listed += f"; and {len(vals) - many} more values ({rest} voxels)"
    why = []
    if GREY in vals or WHITE in vals:
        why.append(_values_text(not_savo, "SAVO label"))
    if not_fs:
        why.append(_values_text(not_fs, "FreeSurfer aseg/SynthSeg label"))
    elif not set(vals) & _FS_CORTEX:
        why.append("there is no FreeSurfer cerebral cortex label (3, 42 or a cortical parcel)")
    elif not set(vals) & _FS_CEREBRAL_WHITE:
        why.append("there is no FreeSurfer cerebral white matter label (2, 41)")
    shown = str(vals[:20])[:-1] + (", ...]" if len(vals) > 20 else "]")
    text = (
        f"label values {shown} fit neither SAVO's convention (0 outside, 1 grey, 2 white) nor "
        f"FreeSurfer's aseg/SynthSeg labels ({'; '.join(why)}), so SAVO will not guess which "
        f"are tissue. Values found: {listed}. Say which values are grey and which white "
        "(every other value is outside) with --grey-labels and --white-labels (savo run, savo "
        "ensemble)"
    )
    examples = []
    fs_grey = [v for v in vals if v in FREESURFER_GREY or v in _FS_CORTEX]
    fs_white = [v for v in vals if v in FREESURFER_WHITE]
    if fs_grey and fs_white:
        drop = [v for v in not_fs if v != OUTSIDE]
        examples.append(
            f"{_label_options(fs_grey, fs_white)} reads it as FreeSurfer"
            + (f" ({_values_list(drop)} outside)" if drop else "")
        )
    if GREY in vals and WHITE in vals and len(not_savo) <= 10:
        examples.append(
            f"{_label_options([GREY], [WHITE])} reads it as SAVO's ("
            f"{_values_list(not_savo)} outside)"
        )
    if examples:
        text += ": e.g. " + "; or ".join(examples)
    return text + "; or relabel the file to 0 outside, 1 grey, 2 white"


def _label_options(grey, white) -> str:
    """The command-line options naming these label lists, e.g. ``--grey-labels 3
    --white-labels 2,255``."""
    return (
        f"--grey-labels {','.join(str(v) for v in grey)} "
        f"--white-labels {','.join(str(v) for v in white)}"
    )


def tissue_from_labels(
    volume: Volume,
    grey_labels: Iterable[int] | int | None = None,
    white_labels: Iterable[int] | int | None = None,
    *,
    name: str | None = None,
) -> Tissue:
    """Tissue from a label map with chosen label values for grey and white.

    Parameters
    ----------
    volume : Volume
        Integer label map (floats holding whole numbers are accepted).
    grey_labels, white_labels : int or iterable of int, optional
        The values that mean grey (white) matter; all other values are outside. Give both or
        neither. With neither, the convention is read from the values
        (:func:`label_convention`): a map using only 0, 1, 2 is taken as SAVO's own labels
        (1 grey, 2 white); a FreeSurfer map (aseg, aparc+aseg, SynthSeg) uses
        :data:`FREESURFER_GREY` (+ :data:`FREESURFER_CORTEX_PARCELS`) and
        :data:`FREESURFER_WHITE`; a map fitting neither cleanly is refused, listing each
        value with its voxels and ml and the ``grey_labels`` / ``white_labels`` to give.
    name : str, optional
        Name of the tissue (default: the volume's name).

    Returns
    -------
    Tissue
    """
    name = name or volume.name
    data = _finite(volume, "label")
    if not np.issubdtype(data.dtype, np.integer):
        if np.any(data != np.round(data)):
            raise SegmentationError(
                "holds fractional values, so it is not a label map: probability maps open as "
                "a grey/white pair, intensities as a T1 with its brain mask",
                volume.name,
                open_as=("probabilities", "t1"),
            )
        data = np.round(data).astype(np.int64)
    values = np.unique(data)
    if (grey_labels is None) != (white_labels is None):
        raise InputError(
            "give both grey_labels and white_labels (or neither, for a 0/1/2 or FreeSurfer map)",
            volume.name,
        )
    if grey_labels is None:
        convention = label_convention(values)
        if convention == "savo":
            grey, white = {GREY}, {WHITE}
        elif convention == "freesurfer":
            grey = set(FREESURFER_GREY) | set(FREESURFER_CORTEX_PARCELS)
            white = set(FREESURFER_WHITE)
            log.info("%s: FreeSurfer/SynthSeg label map; default grey/white label sets", name)
        else:
            raise SegmentationError(_convention_message(data, volume.affine), volume.name)
    else:
        grey = _as_int_set(grey_labels, "grey_labels")
        white = _as_int_set(white_labels, "white_labels")
        both = grey & white
        if both:
            raise InputError(
                f"label value(s) {sorted(both)} are given as both grey and white", volume.name
            )
    labels = np.zeros(data.shape, np.int8)
    labels[np.isin(data, sorted(grey))] = GREY
    labels[np.isin(data, sorted(white))] = WHITE
    if not np.any(labels):
        if values.size == 1:
            raise SegmentationError(
                f"is empty: every voxel is {values[0]!r}, so it holds no tissue", volume.name
            )
        raise SegmentationError(
            f"none of its label values {sorted(int(v) for v in values)[:20]} is a grey "
            f"({sorted(grey)[:10]}) or white ({sorted(white)[:10]}) label",
            volume.name,
        )
    return make_tissue(labels, volume.affine, name)


def as_probability(volume: Volume, scale: float | None = None) -> np.ndarray:
    """A probability map's values as float64 in [0, 1].

    Floats must already lie in [0, 1] (SPM c1/c2 as read through their scaling, FSL FAST
    pve). Integer maps whose maximum exceeds 1 are taken as 8-bit probabilities and divided
    by 255 (nilearn's MNI templates, SPM's uint8 files written without scaling), unless
    ``scale`` (the value meaning probability 1) is given.
    """
    data = _finite(volume, "probability")
    p = data.astype(np.float64)
    if scale is not None:
        if not np.isfinite(scale) or scale <= 0:
            raise InputError(f"the probability scale must be positive, got {scale!r}")
        p = p / float(scale)
    elif np.issubdtype(data.dtype, np.integer) and p.max(initial=0.0) > 1:
        if p.max() > 255:
            raise SegmentationError(
                f"integer values up to {p.max():g}: not a probability map (0..1, or 0..255 for "
                "8-bit maps); pass scale= if this map uses another range",
                volume.name,
            )
        p = p / 255.0
    lo, hi = p.min(initial=0.0), p.max(initial=0.0)
    if lo < -1e-3 or hi > 1 + 1e-3:
        raise SegmentationError(
            f"values range {lo:g} .. {hi:g}: a probability map must lie in 0..1 (is it an "
            "intensity image or a label map?)",
            volume.name,
        )
    return np.clip(p, 0.0, 1.0)


def _check_same_grid(a: Volume, b: Volume, what: str) -> None:
    if a.shape != b.shape:
        raise GeometryError(
            f"{what} have different shapes: {a.name} is {a.shape}, {b.name} is {b.shape}; "
            "they must be on the same grid"
        )
    if not same_grid(a.shape, a.affine, b.shape, b.affine):
        raise GeometryError(
            f"{what} have different affines (the same voxel is at different world places): "
            f"{a.name} vs {b.name}; resample one onto the other first"
        )


def tissue_from_probabilities(
    grey: Volume,
    white: Volume,
    threshold: float = 0.5,
    *,
    scale: float | None = None,
    name: str | None = None,
) -> Tissue:
    """Tissue from grey and white probability maps (SPM c1/c2, FSL FAST pve_1/pve_2).

    A voxel is grey if ``p_grey >= threshold`` and ``p_grey >= p_white``; white if
    ``p_white >= threshold`` and ``p_white > p_grey``; outside otherwise.

    Parameters
    ----------
    grey, white : Volume
        Probability maps on the same grid (see :func:`as_probability` for value ranges).
    threshold : float
        In (0, 1]; the paper's data and the demo use 0.5.
    scale : float, optional
        Value meaning probability 1, for integer maps not in 0..255.
    name : str, optional
        Name of the tissue.
    """
    if not (0.0 < float(threshold) <= 1.0):
        raise InputError(f"the probability threshold must be in (0, 1], got {threshold!r}")
    _check_same_grid(grey, white, "the grey and white probability maps")
    pg = as_probability(grey, scale)
    pw = as_probability(white, scale)
    labels = np.zeros(grey.shape, np.int8)
    labels[(pg >= threshold) & (pg >= pw)] = GREY
    labels[(pw >= threshold) & (pw > pg)] = WHITE
    return make_tissue(labels, grey.affine, name or f"{grey.name} + {white.name}")


@dataclass(frozen=True)
class MixtureFit:
    """A 1-D Gaussian mixture fitted by EM; classes sorted by increasing mean.

    Attributes
    ----------
    means, sds, weights : (n,) arrays
        Class means and standard deviations (intensity units) and mixing weights (sum 1).
    log_likelihood : float
        Final log-likelihood of the fitted values.
    n_iter : int
        EM iterations run.
    converged : bool
        Whether the relative change of the log-likelihood fell below the tolerance.
    """

    means: np.ndarray
    sds: np.ndarray
    weights: np.ndarray
    log_likelihood: float
    n_iter: int
    converged: bool

    def log_joint(self, x) -> np.ndarray:
        """log(w_k N(x; mu_k, sd_k)) for each value and class, shape (..., n)."""
        x = np.asarray(x, dtype=np.float64)[..., None]
        var = self.sds**2
        return (
            np.log(self.weights)
            - 0.5 * np.log(2.0 * np.pi * var)
            - 0.5 * (x - self.means) ** 2 / var
        )

    def classify(self, x) -> np.ndarray:
        """Most probable class of each value; values beyond the outermost means go to the
        outermost classes (so a broad class cannot claim the far tail of a narrow one)."""
        x = np.asarray(x, dtype=np.float64)
        k = np.argmax(self.log_joint(x), axis=-1)
        k[x <= self.means[0]] = 0
        k[x >= self.means[-1]] = len(self.means) - 1
        return k


def fit_gaussian_mixture(
    values,
    n_classes: int = 3,
    *,
    max_iter: int = 500,
    tol: float = 1e-9,
    max_levels: int = 4096,
) -> MixtureFit:
    """Fit a 1-D Gaussian mixture to intensities by expectation-maximisation.

    Parameters
    ----------
    values : array
        Intensities (any shape; must be finite).
    n_classes : int
        Number of Gaussian classes (3: CSF, grey, white for a T1 inside a brain mask).
    max_iter : int
        EM iteration limit.
    tol : float
        Stop when the log-likelihood changes by less than ``tol * |log-likelihood|``.
    max_levels : int
        EM runs on the distinct values with their counts, which is exact for images with at
        most this many distinct levels (8/12-bit scans); otherwise on a histogram of
        ``max_levels`` equal bins (centres, with a variance floor of bin_width^2 / 12).

    Returns
    -------
    MixtureFit

    Notes
    -----
    Initialisation is deterministic: means at the quantiles (2k+1)/(2n), standard deviations
    all equal to the overall one divided by n, equal weights. E-step: responsibilities
    r_lk = w_k N(x_l; mu_k, s_k) / sum_j w_j N(x_l; mu_j, s_j); M-step with level counts c_l:
    N_k = sum_l c_l r_lk, w_k = N_k / N, mu_k = sum_l c_l r_lk x_l / N_k,
    s_k^2 = sum_l c_l r_lk (x_l - mu_k)^2 / N_k (+ floor).

    References
    ----------
    Dempster, Laird & Rubin (1977), J R Stat Soc B 39:1-38. Ashburner & Friston (2005),
    "Unified segmentation", NeuroImage 26:839-851 (the mixture SPM's segmentation builds on).
    """
    x = np.asarray(values, dtype=np.float64).ravel()
    n = int(n_classes)
    if x.size < 10 * n:
        raise SegmentationError(f"too few voxels ({x.size}) to fit a {n}-class mixture")
    if not np.all(np.isfinite(x)):
        raise SegmentationError("intensities contain NaN or infinite values")
    levels, counts = np.unique(x, return_counts=True)
    if levels.size < n:
        raise SegmentationError(
            f"only {levels.size} distinct intensity value(s) inside the mask; a {n}-class "
            "mixture needs a real image (is this a label map or a mask?)"
        )
    floor = 1e-12 * max(float(np.var(x)), 1e-300)
    if levels.size > max_levels:
        counts, edges = np.histogram(x, bins=max_levels)
        levels = 0.5 * (edges[:-1] + edges[1:])
        keep = counts > 0
        levels, counts = levels[keep], counts[keep]
        floor = max(floor, (edges[1] - edges[0]) ** 2 / 12.0)
    c = counts.astype(np.float64)
    total = c.sum()
    cdf = np.cumsum(c) / total
    q = (2 * np.arange(n) + 1) / (2.0 * n)
    mu = levels[np.minimum(np.searchsorted(cdf, q), levels.size - 1)].astype(np.float64)
    sd = np.full(
        n, np.sqrt(np.average((levels - np.average(levels, weights=c)) ** 2, weights=c)) / n
    )
    w = np.full(n, 1.0 / n)
    ll_old = -np.inf
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 (it is reported)
        var = sd**2
        lj = np.log(w) - 0.5 * np.log(2 * np.pi * var) - 0.5 * (levels[:, None] - mu) ** 2 / var
        lse = logsumexp(lj, axis=1)
        ll = float(np.dot(c, lse))
        r = np.exp(lj - lse[:, None]) * c[:, None]
        nk = r.sum(axis=0)
        if np.any(nk <= 1e-9 * total):
            raise SegmentationError(
                f"the {n}-class mixture collapsed (a class lost all its voxels); the intensities "
                "inside the mask do not show three tissue classes"
            )
        w = nk / total
        mu = (r * levels[:, None]).sum(axis=0) / nk
        sd = np.sqrt((r * (levels[:, None] - mu) ** 2).sum(axis=0) / nk + floor)
        if abs(ll - ll_old) <= tol * abs(ll):
            converged = True
            break
        ll_old = ll
    order = np.argsort(mu)
    return MixtureFit(mu[order], sd[order], w[order], ll, it, converged)


def segment_t1(t1: Volume, mask: Volume, *, name: str | None = None) -> tuple[Tissue, MixtureFit]:
    """Segment a T1-weighted image inside a brain mask into CSF / grey / white.

    A 3-class Gaussian mixture (:func:`fit_gaussian_mixture`) is fitted to the intensities of
    the voxels inside the mask; each voxel goes to its most probable class. On T1 weighting
    CSF is darkest and white matter brightest, so the classes sorted by mean are CSF (outside),
    grey, white.

    Parameters
    ----------
    t1 : Volume
        T1-weighted intensities (bias-corrected is better; no correction is done here).
    mask : Volume
        Brain mask on the same grid; nonzero = inside (it should hold CSF, grey and white,
        not the skull).
    name : str, optional
        Name of the tissue.

    Returns
    -------
    (Tissue, MixtureFit)
    """
    _check_same_grid(t1, mask, "the T1 and its brain mask")
    m = np.asarray(mask.data)
    if np.issubdtype(m.dtype, np.floating) and not np.all(np.isfinite(m)):
        raise SegmentationError("the brain mask holds NaN or infinite values", mask.name)
    inside = m != 0
    if not np.any(inside):
        raise SegmentationError("the brain mask is empty (all zero)", mask.name)
    vals = np.asarray(t1.data)[inside].astype(np.float64)
    bad = ~np.isfinite(vals)
    if np.any(bad):
        raise SegmentationError(
            f"{int(bad.sum())} intensities inside the brain mask are NaN or infinite; replace "
            "them or fix the mask",
            t1.name,
        )
    try:
        fit = fit_gaussian_mixture(vals, 3)
    except SegmentationError as err:
        raise SegmentationError(err.reason, t1.name) from err
    cls = fit.classify(vals)
    labels = np.zeros(t1.shape, np.int8)
    labels[inside] = np.array([OUTSIDE, GREY, WHITE], np.int8)[cls]
    log.info(
        "%s: 3-class mixture means %s, sds %s, weights %s",
        t1.name,
        np.round(fit.means, 3),
        np.round(fit.sds, 3),
        np.round(fit.weights, 3),
    )
    return make_tissue(labels, t1.affine, name or f"{t1.name} (mixture model)"), fit


def tissue_from_t1(t1: Volume, mask: Volume, *, name: str | None = None) -> Tissue:
    """Tissue from a T1 and a brain mask; see :func:`segment_t1`."""
    return segment_t1(t1, mask, name=name)[0]
