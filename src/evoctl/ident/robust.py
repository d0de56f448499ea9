"""How far to trust an identified model: unexplained transients, search bounds, fit, excitation.

**Transients.** An unmeasured torque push, a set-point transient the linear model does not
explain or a sensor glitch shows in the prediction error of a model as a short burst far above
the error elsewhere. :func:`find_transients` compares the mean-square error of half-second
chunks with its median over the window (a robust scale that the bursts barely move; Huber
1981) and returns the chunks above :data:`TRANSIENT_RATIO` times it, grown over their
neighbours and started :data:`TRANSIENT_LEAD_S` earlier (the causal band-pass delays the
error). The identifier then leaves those segments out of the criterion with
:func:`evoctl.ident.criterion.exclude_segments` (the outputs are free there and the state
restarts after them: Ljung 1999, sections 14.2-14.3) and fits again. A misfit spread over the
whole window (a changed plant) raises the robust scale with it and is not flagged: that is what
a model replacement is for.

**Warnings.** :func:`model_warnings` lists, as sentences, what makes a model unfit to be used
without a look: a parameter on its search bound, a fit below :data:`POOR_FIT_PERCENT` on an
output, too little excitation, and the transients left out (with their time spans). The
supervisor never replaces the running model by one with a warning.

References
----------
P. J. Huber, *Robust Statistics*, Wiley, 1981 (the MAD as a robust scale); L. Ljung, *System
Identification: Theory for the User*, 2nd ed., 1999, sections 14.2 (outliers and missing data
as unknown parameters) and 14.3 (selecting segments of data, merging experiments).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError
from evoctl.ident import _kernels
from evoctl.ident.criterion import Window
from evoctl.models.linear import LinearModel

FloatArray = npt.NDArray[np.float64]

TRANSIENT_CHUNK_S = 0.5
"""Length (s) of the chunks whose mean-square prediction error is compared."""
TRANSIENT_RATIO = 30.0
"""A chunk whose mean-square error on an output exceeds this many times the median chunk's
holds a transient. With the true model on simulated closed-loop data without pushes, the
largest of 20-60 chunks reaches 2-14 times the median (pitch excursions of 8 deg under PID
leave the linear range a little); a push of 0.4 N m or 0.3 N m for 0.5 s gives 1e5 and more
(measured in docs/identification.md)."""
POOR_FIT_RATIO = 6.0
"""Start threshold offline when the fit is poor (below :data:`POOR_FIT_PERCENT`) on an output:
a push that distorted the fit is partly absorbed by it and stands out less; the result carries
the warnings either way."""
TRANSIENT_EDGE_RATIO = 3.0
"""Neighbouring chunks above this ratio (or a tenth of the burst's own ratio, if larger) join
the transient's segment, up to two chunks before and three after it; a longer burst is found
again in the next round."""
TRANSIENT_LEAD_S = 0.3
"""Seconds added before each segment: the band-pass delays the error behind its cause."""
MAX_EXCLUDED_FRACTION = 0.4
"""If the flagged segments would cover more of the window than this, none is left out: the
model does not explain the window as a whole (a poor fit, not a transient)."""
POOR_FIT_PERCENT = 50.0
"""NRMSE fit (%) below which an output is reported as poorly fitted (on the band-passed data,
after leaving out transients). Closed-loop simulator data with encoder quantisation and 0.02 deg
noise fit at 94-99 % (docs/identification.md)."""
BOUND_TOLERANCE = 1e-3
"""A gene within this fraction of its search range of a bound counts as on the bound."""
MIN_INPUT_RMS_V = 0.02
"""Band-passed input RMS (V) below which an input is reported as barely excited."""
MAX_INPUT_CORRELATION = 0.98
"""Correlation of the two band-passed inputs above which k11..k22 cannot be told apart."""


def robust_scale(e: FloatArray, keep: npt.NDArray[np.bool_] | None = None) -> FloatArray:
    """1.4826 times the median absolute deviation of each column of ``e`` (N, m), on ``keep``."""
    x = e if keep is None else e[keep]
    med = np.median(x, axis=0)
    return np.asarray(1.4826 * np.median(np.abs(x - med), axis=0), dtype=np.float64)


def _runs(mask: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Inclusive index ranges of the True runs of a boolean vector."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    stops = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def excluded_mask(n: int, segments: Sequence[tuple[int, int]]) -> npt.NDArray[np.bool_]:
    """Boolean (n,) that is True on the samples of ``segments`` (inclusive ranges)."""
    m = np.zeros(n, dtype=np.bool_)
    for k0, k1 in segments:
        m[k0 : k1 + 1] = True
    return m


def chunk_size(ts: float) -> int:
    """Return the samples per chunk of :func:`find_transients` at the sampling period ``ts`` (s)."""
    return max(1, round(TRANSIENT_CHUNK_S / ts))


def residual(window: Window, model: LinearModel) -> FloatArray:
    """Projected prediction error (N, 2) of ``model`` on a checked ``window`` (rad).

    :func:`evoctl.ident.prediction_error` without the re-validation of the window, for the
    on-line instance where every microsecond counts.
    """
    b = window.basis
    m = np.array(model, dtype=np.float64)
    return _kernels._residuals_one(window.uf, window.yf, window.ts, b.q0, b.h, b.starts, m)


def find_transients(
    window: Window,
    model: LinearModel,
    *,
    excluded: Sequence[tuple[int, int]] = (),
    worst_only: bool = False,
    ratio_limit: float = TRANSIENT_RATIO,
    e: FloatArray | None = None,
    ratio: FloatArray | None = None,
) -> list[tuple[int, int]]:
    """Sample ranges where ``model`` leaves a short burst of error it does not explain.

    The window is cut into chunks of :data:`TRANSIENT_CHUNK_S`; a chunk whose mean-square
    prediction error on either output exceeds :data:`TRANSIENT_RATIO` times the median over the
    chunks (a robust scale that the bursts barely move; Huber 1981) starts a segment, which
    grows over the neighbouring chunks above :data:`TRANSIENT_EDGE_RATIO` and starts
    :data:`TRANSIENT_LEAD_S` earlier.

    Parameters
    ----------
    window : Window
        Preprocessed data (any segments already excluded in its basis).
    model : LinearModel
        A model of the plant (the running one on line, the latest fit offline).
    excluded : sequence of (int, int)
        Segments already left out (their chunks take no part).
    worst_only : bool
        Return only the segment around the worst chunk (offline, where each one found is
        followed by a new fit: a burst distorts the first fit, which can hide a second).
    ratio_limit : float
        The start threshold (default :data:`TRANSIENT_RATIO`); offline, a fit that is poor
        on an output uses :data:`POOR_FIT_RATIO`, because a burst that distorted the fit is
        partly absorbed by it.
    e : ndarray, shape (N, 2), optional
        ``model``'s residual on ``window`` (:func:`residual`), if already computed.
    ratio : ndarray, shape (N // chunk_size(ts),), optional
        The chunk ratios of ``e`` (:func:`evoctl.ident._kernels._chunk_ratios`) with the
        chunks of ``excluded`` taking no part, if already computed.

    Returns
    -------
    list of (int, int)
        New inclusive ranges ``[k0, k1]``, sorted; empty when no chunk stands out, or when the
        segments would cover more than :data:`MAX_EXCLUDED_FRACTION` of the window.
    """
    e = residual(window, model) if e is None else e
    n = e.shape[0]
    size = chunk_size(window.ts)
    n_chunks = n // size
    if n_chunks < 5:
        return []
    if ratio is None:
        free = np.ones(n_chunks, dtype=np.bool_)
        for k0, k1 in excluded:
            free[k0 // size : min(k1 // size, n_chunks - 1) + 1] = False
        ratio = _kernels._chunk_ratios(e, size, free)
    r = ratio.tolist()  # Python floats: the same comparisons, without numpy's per-call cost
    # np.max's test: Python's max passes over a NaN that np.max would return, so a NaN is
    # looked for where the maximum reaches the limit
    if not max(r) >= ratio_limit or any(v != v for v in r):
        return []
    order = np.argsort(-ratio)  # numpy's order, ties included
    lead = round(TRANSIENT_LEAD_S / window.ts)
    segs: list[tuple[int, int]] = []
    taken = [False] * n_chunks
    for j in order.tolist():
        if r[j] < ratio_limit:
            break
        if taken[j]:
            continue
        lo = hi = j
        edge = max(TRANSIENT_EDGE_RATIO, r[j] / ratio_limit)
        while lo > max(0, j - 2) and r[lo - 1] > edge and not taken[lo - 1]:
            lo -= 1
        while hi < min(n_chunks - 1, j + 3) and r[hi + 1] > edge and not taken[hi + 1]:
            hi += 1
        taken[lo : hi + 1] = [True] * (hi + 1 - lo)
        # chunk j spans [j size, (j + 1) size); the last one takes the remainder
        end = (hi + 1) * size if hi < n_chunks - 1 else n
        segs.append((max(0, lo * size - lead), end - 1))
        if worst_only:
            break
    segs = merge_segments(segs)
    total = sum(b - a + 1 for a, b in segs)
    if len(excluded):
        total += int(np.count_nonzero(excluded_mask(n, excluded)))
    if total > MAX_EXCLUDED_FRACTION * n:
        return []
    return segs


def merge_segments(segments: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    """Sort and merge overlapping or touching inclusive ranges."""
    out: list[list[int]] = []
    for a, b in sorted(segments):
        if out and a <= out[-1][1] + 1:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def excitation_problems(
    window: Window, sums: FloatArray | None = None
) -> tuple[list[str], list[str]]:
    """Check the band-passed data for excitation: ``(errors, warnings)`` as sentences.

    An error is a signal that is constant over the window (nothing to identify from); a warning
    is an input with less than :data:`MIN_INPUT_RMS_V` in the band, or two inputs correlated
    above :data:`MAX_INPUT_CORRELATION`. ``sums``: the window's
    :func:`evoctl.ident._kernels._excitation_sums`, if already computed.
    """
    names_u = ("V_p", "V_y")
    names_y = ("pitch", "yaw")
    errors: list[str] = []
    warnings: list[str] = []
    n = window.uf.shape[0]
    # The band-passed inputs have (nearly) zero mean: their Gram matrix gives RMS and correlation.
    if sums is None:
        sums = _kernels._excitation_sums(window.uf, window.yf)
    uu0, uu1, uu01, yy0, yy1 = sums.tolist()
    rms_u = (math.sqrt(uu0 / n), math.sqrt(uu1 / n))
    rms_y = (math.sqrt(yy0 / n), math.sqrt(yy1 / n))
    for name, r in zip(names_u, rms_u, strict=True):
        if not r > 1e-12:
            errors.append(f"too little excitation: input {name} is constant over the data")
        elif r < MIN_INPUT_RMS_V:
            warnings.append(
                f"too little excitation: input {name} has {r:.3g} V RMS in the band "
                f"(< {MIN_INPUT_RMS_V:g} V)"
            )
    for name, r in zip(names_y, rms_y, strict=True):
        if not r > 1e-15:
            errors.append(f"too little excitation: output {name} is constant over the data")
    if not errors:
        c = uu01 / (math.sqrt(uu0) * math.sqrt(uu1))
        if math.isfinite(c) and abs(c) > MAX_INPUT_CORRELATION:
            warnings.append(
                f"too little excitation: the inputs are correlated ({c:.3f}), the gains of "
                "V_p and V_y cannot be told apart"
            )
    return errors, warnings


def fit_of(
    window: Window,
    model: LinearModel,
    excluded: Sequence[tuple[int, int]],
    e: FloatArray | None = None,
) -> FloatArray:
    """NRMSE fit (%) per output on the samples outside ``excluded`` (``e``: the residual)."""
    e = residual(window, model) if e is None else e
    keep = ~excluded_mask(e.shape[0], excluded)
    return np.asarray(_kernels._fit_kept(window.yf, e, keep), dtype=np.float64)


def bound_warnings(
    names: Sequence[str],
    genes: FloatArray,
    bounds: FloatArray,
    values: Sequence[float],
) -> list[str]:
    """Sentences for the genes on (within :data:`BOUND_TOLERANCE` of) their search bounds."""
    out = []
    for name, g, (lo, hi), v in zip(names, genes.tolist(), bounds.tolist(), values, strict=True):
        tol = BOUND_TOLERANCE * (hi - lo)
        if g <= lo + tol or g >= hi - tol:
            side = "lower" if g <= lo + tol else "upper"
            out.append(f"parameter {name} = {v:.5g} is on its {side} search bound")
    return out


def model_warnings(
    window: Window,
    model: LinearModel,
    *,
    excluded: Sequence[tuple[int, int]],
    t0: float,
    fit: FloatArray,
    bound_notes: Sequence[str] = (),
    excitation_notes: Sequence[str] = (),
) -> list[str]:
    """All warnings of one identification, in a fixed order (bounds, fit, excitation, transients).

    ``t0`` (s) is the time of the window's first sample, for the spans of the transients.
    """
    if not isinstance(window, Window):
        raise ConfigError("model_warnings needs a Window")
    out = list(bound_notes)
    for name, f in zip(("pitch", "yaw"), fit.tolist(), strict=True):
        if not (math.isfinite(f) and f >= POOR_FIT_PERCENT):
            out.append(f"poor fit on {name}: {f:.1f} % (< {POOR_FIT_PERCENT:g} %)")
    out.extend(excitation_notes)
    ts = window.ts
    for k0, k1 in excluded:
        out.append(
            f"transient not explained by the model at t = {t0 + k0 * ts:.2f}-{t0 + k1 * ts:.2f} s "
            "(left out of the fit)"
        )
    return out


__all__ = [
    "MAX_EXCLUDED_FRACTION",
    "POOR_FIT_PERCENT",
    "TRANSIENT_RATIO",
    "bound_warnings",
    "chunk_size",
    "excitation_problems",
    "excluded_mask",
    "find_transients",
    "fit_of",
    "merge_segments",
    "model_warnings",
    "residual",
    "robust_scale",
]
