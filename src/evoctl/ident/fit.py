"""Goodness of fit and an empirical frequency response, to judge an identified model.

:func:`fit_percent` is the NRMSE fit of MATLAB's ``compare``: ``100 (1 - ||y - y_hat|| /
||y - mean(y)||)`` per output, where ``y_hat`` is the model's output simulated from the inputs
with its initial state (and here also the trim) estimated. It is computed on the preprocessed
(band-passed) data the criterion sees, so it measures the fit in the band of the identification.

:func:`empirical_frequency_response` is the multi-input H1 estimate ``G(f) = S_yu(f) S_uu(f)^-1``
from Welch cross spectra: with two inputs excited at once, the per-channel ratio
``S_yu_j / S_uu_j`` would be biased by the other input unless the inputs are uncorrelated; the
matrix form is not. In closed loop H1 is also biased where the sensor noise that the controller
feeds back dominates the inputs; with an excitation well above the noise this bias is small.

References
----------
MATLAB System Identification Toolbox, ``compare`` (NRMSE fit); J. S. Bendat and A. G. Piersol,
*Random Data*, 4th ed., 2010, section 7.2 (multiple-input H1 estimate); Ljung (1999), sections
6.3 and 13.4.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError
from evoctl.ident.criterion import Window, check_window, prediction_error
from evoctl.models.linear import LinearModel

FloatArray = npt.NDArray[np.float64]
ComplexArray = npt.NDArray[np.complex128]


class FitPercent(NamedTuple):
    """NRMSE fit per output (%), 100 for a perfect fit, 0 for the mean, negative if worse."""

    pitch: float
    """Fit of the pitch angle (%)."""
    yaw: float
    """Fit of the yaw angle (%)."""


class FrequencyResponseEstimate(NamedTuple):
    """An empirical frequency response of the two outputs to the two inputs."""

    f: FloatArray
    """Frequencies (n_f,) (Hz)."""
    g: ComplexArray
    """``G[i, output, input]`` (n_f, 2, 2), outputs ``[pitch, yaw]`` (rad), inputs (V)."""
    coherence: FloatArray
    """Multiple coherence of each output with both inputs (n_f, 2), in [0, 1]."""


def nrmse_fit(y: npt.ArrayLike, y_hat: npt.ArrayLike) -> FloatArray:
    """``100 (1 - ||y - y_hat|| / ||y - mean(y)||)`` per column, as MATLAB's ``compare``.

    Parameters
    ----------
    y, y_hat : array_like, shape (N, m)
        Measured and simulated outputs.

    Returns
    -------
    ndarray, shape (m,)
        Fit (%); ``-inf`` for a constant ``y`` that ``y_hat`` misses, 100 if it matches.
    """
    ya = np.asarray(y, dtype=np.float64)
    yh = np.asarray(y_hat, dtype=np.float64)
    if ya.ndim != 2 or ya.shape != yh.shape:
        raise ConfigError(f"y and y_hat must have one shape (N, m), got {ya.shape} and {yh.shape}")
    num = np.linalg.norm(ya - yh, axis=0)
    den = np.linalg.norm(ya - ya.mean(axis=0), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        fit = 100.0 * (1.0 - num / den)
    fit[(den == 0.0) & (num == 0.0)] = 100.0
    return np.asarray(fit, dtype=np.float64)


def fit_percent(window: Window, model: LinearModel) -> FitPercent:
    """NRMSE fit (%) of a model on a preprocessed window, per output (MATLAB ``compare``).

    The simulated output is ``window.yf - e`` with ``e`` the projected prediction error of
    :func:`evoctl.ident.prediction_error` (initial state and trim estimated).
    """
    w = check_window(window)
    e = prediction_error(w, model)
    fit = nrmse_fit(w.yf, w.yf - e)
    return FitPercent(float(fit[0]), float(fit[1]))


def empirical_frequency_response(
    u: npt.ArrayLike, y: npt.ArrayLike, ts: float, *, segment_s: float | None = None
) -> FrequencyResponseEstimate:
    """Multi-input H1 estimate ``S_yu S_uu^-1`` of the response of the angles to the voltages.

    Parameters
    ----------
    u : array_like, shape (N, 2)
        Voltages ``[V_p, V_y]`` (V); the mean is removed (Welch's ``detrend='constant'``).
    y : array_like, shape (N, 2)
        Angles ``[pitch, yaw]`` (rad); a linear trend is removed per segment (the double
        integrators make the angles drift).
    ts : float
        Sampling period (s).
    segment_s : float, optional
        Welch segment length (s); default a quarter of the record (at least 64 samples), which
        resolves ``4 / duration`` Hz with 7 averaged, half-overlapping segments.

    Returns
    -------
    FrequencyResponseEstimate
        Frequencies from the first non-zero bin to Nyquist.
    """
    ua = np.asarray(u, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    if ua.ndim != 2 or ua.shape[1] != 2 or ya.shape != ua.shape:
        raise ConfigError(f"u and y must both have shape (N, 2), got {ua.shape} and {ya.shape}")
    if not (math.isfinite(ts) and ts > 0):
        raise ConfigError(f"ts must be a finite sampling period > 0 (s), got {ts!r}")
    n = ua.shape[0]
    nper = max(64, n // 4) if segment_s is None else round(segment_s / ts)
    if nper < 8 or nper > n:
        raise ConfigError(f"segment_s gives {nper} samples per segment; allowed 8 .. {n}")
    fs = 1.0 / ts
    import scipy.signal  # here, not at the top: a run imports this module but never calls this

    def csd(a: FloatArray, b: FloatArray, detrend: str) -> tuple[FloatArray, ComplexArray]:
        f, p = scipy.signal.csd(a, b, fs=fs, nperseg=nper, detrend=detrend)
        return np.asarray(f), np.asarray(p)

    f, _ = csd(ua[:, 0], ua[:, 0], "constant")
    suu = np.empty((f.shape[0], 2, 2), dtype=np.complex128)
    syu = np.empty((f.shape[0], 2, 2), dtype=np.complex128)
    syy = np.empty((f.shape[0], 2), dtype=np.float64)
    for i in range(2):
        for j in range(2):
            # scipy's csd(x, y) estimates E[conj(X) Y]: S_{u_j y_i} with X = u_j.
            suu[:, i, j] = csd(ua[:, j], ua[:, i], "constant")[1]
            syu[:, i, j] = csd(ua[:, j], ya[:, i], "linear")[1]
        syy[:, i] = csd(ya[:, i], ya[:, i], "linear")[1].real
    keep = f > 0
    f, suu, syu, syy = f[keep], suu[keep], syu[keep], syy[keep]
    g = np.full_like(syu, np.nan)
    coh = np.full((f.shape[0], 2), np.nan)
    for k in range(f.shape[0]):
        if np.linalg.cond(suu[k]) < 1e12:
            inv = np.linalg.inv(suu[k])
            g[k] = syu[k] @ inv
            for i in range(2):
                explained = (syu[k, i] @ inv @ syu[k, i].conj()).real
                coh[k, i] = explained / syy[k, i] if syy[k, i] > 0 else np.nan
    return FrequencyResponseEstimate(f, g, np.clip(coh, 0.0, 1.0))


__all__ = [
    "FitPercent",
    "FrequencyResponseEstimate",
    "empirical_frequency_response",
    "fit_percent",
    "nrmse_fit",
]
