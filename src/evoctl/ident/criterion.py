"""The identification criterion of the paper's eq. 5, with initial conditions and trim estimated.

For a window of inputs ``u`` (N, 2) ``[V_p, V_y]`` and outputs ``y`` (N, 2) ``[pitch, yaw]``, the
criterion of a candidate model ``Theta`` is

    V(Theta) = log det( (1/N) sum_t e(t) e(t)^T ),        e = P (F y - G(Theta, q) F u)

where ``F`` is the band-pass of the preprocessing (applied alike to inputs and outputs, so that it
commutes with the linear model), ``G`` the ZOH-discretised model simulated from zero state, and
``P`` projects each output's error orthogonally to that output's *nuisance basis*: the filtered
free responses to a unit initial angle, a unit initial rate and a unit constant input.

Why the projection: the plant integrates twice and the data starts in motion, with a trim offset
(gravity, the reaction torque of the pitch motor) that the inputs do not show. A prediction from
zero initial state therefore drifts away from the data by ``c0 + c1 (1 - e^{-a t}) / a + c2 r(t)``
per output (``r`` the response to a constant input). The band-pass alone does not remove this: the
drift grows like ``t^2`` and a 4th-order high-pass turns it into a transient of several seconds.
Estimating ``c0, c1, c2`` by least squares for every candidate (MATLAB's
``InitialState='estimate'``) removes the drift exactly for a linear plant, and also absorbs the
filter's own start-up transient; it costs three degrees of freedom per output.

With ``a_p`` and ``a_y`` fixed (the paper's structure) the projected errors of every candidate are
linear in the ``k``'s: :func:`window_factor` reduces the window once (O(N)) to a 6 x 6 triangular
factor and :func:`criterion_fixed_batch` evaluates any number of candidates in O(1) each. The
extended structure evolves ``a_p`` and ``a_y`` too, so :func:`criterion_batch` simulates each
candidate (O(N) each); both give the same values (to about 1e-12 relative).

References
----------
Tan, Cheong, Peng, section 3.2, eq. 3-5; L. Ljung, *System Identification: Theory for the User*,
2nd ed., 1999, sections 7.3 (multi-output criterion ``det``) and 14.1 (estimating initial
conditions); MATLAB System Identification Toolbox, ``compare`` and ``InitialState``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError
from evoctl.ident import _kernels
from evoctl.ident.preprocess import BandPass
from evoctl.models.discretize import check_models, check_sample_time
from evoctl.models.linear import LinearModel, check_model

FloatArray = npt.NDArray[np.float64]

BAD_CRITERION = _kernels.BAD_CRITERION
"""Criterion value of a candidate whose prediction error is not finite (worse than any other)."""
DET_FLOOR = _kernels.DET_FLOOR
"""Floor of the determinant before the log: a perfect fit gets ``log(DET_FLOOR)``, not -inf."""

MIN_SAMPLES = 16
"""Fewest samples in a window (the projection alone takes three degrees of freedom per output)."""


class NuisanceBasis(NamedTuple):
    """The part of the nuisance basis shared by every damping rate, for one filter and length.

    Build it with :func:`nuisance_basis`; it depends only on the filter, ``ts`` and ``N``, so a
    loop over windows of one length computes it once.
    """

    q0: FloatArray
    """Orthonormal rows (m, N): the filtered constant and ramp ``t`` (m = 2), followed by the
    rows of any excluded segments (:func:`exclude_segments`)."""
    h: FloatArray
    """Impulse response (N,) of the filter (for the damping-rate dependent vectors)."""
    starts: npt.NDArray[np.int64] = np.zeros(1, dtype=np.int64)
    """Samples from which each output's free rate response is estimated: ``[0]``, plus the
    sample after each excluded segment."""


class Window(NamedTuple):
    """A window of preprocessed data, ready for the criterion.

    Build it with :func:`evoctl.ident.prepare_window` (initial values and trim removed, then the
    band-pass) or with :func:`make_window` from data filtered with ``sos``.
    """

    uf: FloatArray
    """Filtered inputs (N, 2): ``[V_p, V_y]`` (V), initial value removed."""
    yf: FloatArray
    """Filtered outputs (N, 2): ``[pitch, yaw]`` (rad), initial value removed."""
    sos: FloatArray
    """The causal band-pass (n_sections, 6) applied to ``uf`` and ``yf`` from zero state."""
    ts: float
    """Sampling period (s)."""
    basis: NuisanceBasis
    """The shared nuisance basis for ``sos``, ``ts`` and ``N``."""


class WindowFactor(NamedTuple):
    """A window reduced for fixed damping rates: the O(1)-per-candidate form of eq. 5."""

    r: FloatArray
    """Upper-triangular factor (6, 6) of the projected regressors, scaled by ``1/sqrt(N)``."""
    a_p: float
    """Pitch damping rate (1/s) the factor was built with."""
    a_y: float
    """Yaw damping rate (1/s) the factor was built with."""


def _as_signal(x: npt.ArrayLike, name: str) -> FloatArray:
    try:
        arr = np.ascontiguousarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a numeric array of shape (N, 2): {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ConfigError(f"{name} must have shape (N, 2), got {arr.shape}")
    if arr.shape[0] < MIN_SAMPLES:
        raise ConfigError(
            f"{name} must have at least {MIN_SAMPLES} samples (rows), got {arr.shape[0]}"
        )
    if not np.isfinite(arr).all():  # the method: np.all adds a wrapper call
        raise ConfigError(f"{name} must hold finite numbers only")
    return arr


def check_sos(sos: npt.ArrayLike) -> FloatArray:
    """Return second-order sections as a C-contiguous float64 array (n_sections, 6), or raise.

    Raises
    ------
    ConfigError
        Unless the shape is (n, 6) with n >= 1, the values are finite and every ``a0`` is 1.
    """
    try:
        arr = np.ascontiguousarray(sos, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"sos must be a numeric array of shape (n_sections, 6): {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != 6 or arr.shape[0] < 1:
        raise ConfigError(f"sos must have shape (n_sections, 6), got {arr.shape}")
    if not np.isfinite(arr).all():  # the method: np.all adds a wrapper call
        raise ConfigError("sos must hold finite numbers only")
    if not np.allclose(arr[:, 3], 1.0):
        raise ConfigError("sos must be normalised: column 3 (a0) of every section must be 1")
    return arr


def nuisance_basis(sos: npt.ArrayLike, ts: float, n: int) -> NuisanceBasis:
    """Compute the damping-rate independent nuisance basis for a filter, ``ts`` and length.

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)
        The causal band-pass of the preprocessing.
    ts : float
        Sampling period (s).
    n : int
        Window length (samples), at least :data:`MIN_SAMPLES`.

    Returns
    -------
    NuisanceBasis
    """
    f = check_sos(sos)
    t = check_sample_time(ts)
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < MIN_SAMPLES:
        raise ConfigError(f"window length n must be an integer >= {MIN_SAMPLES}, got {n!r}")
    q0, h = _kernels._fixed_basis(f, t, int(n))
    return NuisanceBasis(q0, h)


def make_window(
    uf: npt.ArrayLike,
    yf: npt.ArrayLike,
    sos: npt.ArrayLike,
    ts: float,
    *,
    basis: NuisanceBasis | None = None,
) -> Window:
    """Check already filtered data and attach the nuisance basis (reused if given and fitting).

    Parameters
    ----------
    uf, yf : array_like, shape (N, 2)
        Inputs (V) and outputs (rad), initial value removed and filtered by ``sos`` from zero
        state.
    sos : array_like, shape (n_sections, 6)
    ts : float
        Sampling period (s).
    basis : NuisanceBasis or None, optional
        Reused when its length is N (the caller vouches that it was made for ``sos`` and ``ts``).

    Returns
    -------
    Window
    """
    u = _as_signal(uf, "uf (filtered inputs)")
    y = _as_signal(yf, "yf (filtered outputs)")
    if u.shape != y.shape:
        raise ConfigError(f"uf and yf must have the same shape, got {u.shape} and {y.shape}")
    f = check_sos(sos)
    t = check_sample_time(ts)
    if basis is None or basis.h.shape != (u.shape[0],):
        basis = nuisance_basis(f, t, u.shape[0])
    return Window(u, y, f, t, basis)


def prepare_window(
    u: npt.ArrayLike,
    y: npt.ArrayLike,
    ts: float,
    *,
    band: BandPass | None = None,
    basis: NuisanceBasis | None = None,
) -> Window:
    """Preprocess one window of raw data (paper section 3.2, Figure 3) for the criterion.

    The same operations as :func:`evoctl.ident.preprocess.preprocess`: the first sample of every
    signal is subtracted (initial condition; this also removes any constant trim), then the
    causal Butterworth band-pass of ``band`` is applied from zero state, alike to inputs and
    outputs. What is left of the trim and the initial state (the free response of the double
    integrators) is estimated inside the criterion (see the module docstring).

    Parameters
    ----------
    u : array_like, shape (N, 2)
        Motor voltages ``[V_p, V_y]`` (V).
    y : array_like, shape (N, 2)
        Angles ``[pitch, yaw]`` (rad).
    ts : float
        Sampling period (s).
    band : BandPass, optional
        The band-pass; ``BandPass(Ts=ts)`` (0.3-5 Hz, 4th order) by default.
    basis : NuisanceBasis, optional
        A basis from an earlier window of the same length and band, to save its computation.

    Returns
    -------
    Window

    Raises
    ------
    ConfigError
        For bad shapes, non-finite samples, a window shorter than one period of the lower band
        edge, or a band made for another sampling period.
    """
    t = check_sample_time(ts)
    if band is None:
        band = BandPass(Ts=t)
    elif not isinstance(band, BandPass):
        raise ConfigError(f"band must be an evoctl.ident.BandPass, got {type(band).__name__}")
    elif not math.isclose(band.Ts, t, rel_tol=1e-12, abs_tol=0.0):
        raise ConfigError(f"ts ({t!r} s) differs from band.Ts ({band.Ts!r} s)")
    ua = _as_signal(u, "u (voltages [V_p, V_y])")
    ya = _as_signal(y, "y (angles [pitch, yaw])")
    if ua.shape != ya.shape:
        raise ConfigError(f"u and y must have the same shape, got {ua.shape} and {ya.shape}")
    n = ua.shape[0]
    if n < band.min_samples:
        raise ConfigError(
            f"window too short: {n} samples, need at least {band.min_samples} "
            f"(one period of the {band.low_hz!r} Hz lower band edge)"
        )
    sos = np.array(band.sos, dtype=np.float64)  # a writable, contiguous copy for the kernels
    uf, yf = _kernels._filter_window(ua, ya, sos)
    if basis is None or basis.h.shape != (n,):
        basis = NuisanceBasis(*_kernels._fixed_basis(sos, t, n))
    return Window(uf, yf, sos, t, basis)


def check_window(window: Window) -> Window:
    """Return ``window`` checked (arrays contiguous float64, shapes consistent), or raise."""
    if not isinstance(window, Window):
        raise ConfigError(f"window must be an evoctl.ident.Window, got {type(window).__name__}")
    w = make_window(window.uf, window.yf, window.sos, window.ts, basis=window.basis)
    q0 = np.ascontiguousarray(w.basis.q0, dtype=np.float64)
    h = np.ascontiguousarray(w.basis.h, dtype=np.float64)
    starts = np.ascontiguousarray(w.basis.starts, dtype=np.int64)
    n = w.uf.shape[0]
    if q0.ndim != 2 or q0.shape[0] < 2 or q0.shape[1] != n or h.shape != (n,):
        raise ConfigError(f"window.basis must have q0 of shape (m >= 2, {n}) and h of shape ({n},)")
    if starts.ndim != 1 or starts.size < 1 or starts[0] != 0 or np.any(starts >= n):
        raise ConfigError(f"window.basis.starts must start with 0 and lie below {n}")
    return w._replace(basis=NuisanceBasis(q0, h, starts))


def _check_rate(value: float, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ConfigError(f"{name} must be a finite positive number (1/s), got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ConfigError(f"{name} must be a finite positive number (1/s), got {value!r}")
    return v


def criterion_batch(window: Window, models: npt.ArrayLike) -> FloatArray:
    """Eq. 5 for a population of models, simulating each one (any structure).

    Parameters
    ----------
    window : Window
        Preprocessed data (see :func:`evoctl.ident.prepare_window`).
    models : array_like, shape (P, 6)
        Rows ``[k11, k12, k21, k22, a_p, a_y]`` (rad s^-2 V^-1 and 1/s).

    Returns
    -------
    ndarray, shape (P,)
        ``log det`` of the covariance (rad^2) of the projected prediction error; lower is better.
        Never NaN: a determinant below :data:`DET_FLOOR` is floored, a non-finite one gives
        :data:`BAD_CRITERION`.

    Raises
    ------
    ConfigError
        For a malformed window or population.
    """
    w = check_window(window)
    m = check_models(models)
    b = w.basis
    return _kernels._criterion_batch_sim(w.uf, w.yf, w.ts, b.q0, b.h, b.starts, m)


def window_factor(window: Window, a_p: float, a_y: float) -> WindowFactor:
    """Reduce a window to the 6 x 6 factor of eq. 5 for fixed damping rates (O(N) once).

    Parameters
    ----------
    window : Window
    a_p, a_y : float
        Pitch and yaw damping rates (1/s), finite and positive.

    Returns
    -------
    WindowFactor
        For :func:`criterion_fixed_batch`.
    """
    w = check_window(window)
    ap = _check_rate(a_p, "a_p")
    ay = _check_rate(a_y, "a_y")
    b = w.basis
    r = _kernels._window_factor(w.uf, w.yf, w.ts, b.q0, b.h, b.starts, ap, ay)
    return WindowFactor(r, ap, ay)


def criterion_fixed_batch(factor: WindowFactor, gains: npt.ArrayLike) -> FloatArray:
    """Eq. 5 for a population of gains at the damping rates of ``factor``: O(1) per candidate.

    Parameters
    ----------
    factor : WindowFactor
        From :func:`window_factor`.
    gains : array_like, shape (P, 4) or (P, 6)
        Columns ``k11, k12, k21, k22`` (rad s^-2 V^-1); with six columns the last two must equal
        the factor's ``a_p``, ``a_y`` (a population of full models is accepted as is).

    Returns
    -------
    ndarray, shape (P,)
        The same values as :func:`criterion_batch` for those models.

    Raises
    ------
    ConfigError
        For a malformed population, or damping rates that differ from the factor's.
    """
    try:
        g = np.ascontiguousarray(gains, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"gains must be a numeric array of shape (P, 4): {exc}") from None
    if g.ndim != 2 or g.shape[1] not in (4, 6):
        raise ConfigError(
            f"gains must have shape (P, 4) [k11, k12, k21, k22] or (P, 6), got {g.shape}"
        )
    if not np.all(np.isfinite(g)):
        raise ConfigError("gains must hold finite numbers only")
    if g.shape[1] == 6 and not (np.all(g[:, 4] == factor.a_p) and np.all(g[:, 5] == factor.a_y)):
        raise ConfigError(
            f"models must have a_p = {factor.a_p} and a_y = {factor.a_y}, the damping rates of "
            "the window factor; use criterion_batch for other damping rates"
        )
    r = np.ascontiguousarray(factor.r, dtype=np.float64)
    if r.shape != (6, 6):
        raise ConfigError(f"factor.r must have shape (6, 6), got {r.shape}")
    return _kernels._criterion_batch_factor(r, g)


def prediction_error(window: Window, model: LinearModel) -> FloatArray:
    """Projected prediction error (N, 2) of one model: the ``e`` of eq. 4-5 (rad).

    ``window.yf - prediction_error(window, model)`` is the model's simulated output with its
    initial state and trim estimated, the signal that MATLAB's ``compare`` plots.
    """
    w = check_window(window)
    m = np.array(check_model(model), dtype=np.float64)
    if m[4] <= 0.0 or m[5] <= 0.0:
        raise ConfigError(f"model damping rates a_p, a_y must be positive, got {m[4]}, {m[5]}")
    b = w.basis
    return _kernels._residuals_one(w.uf, w.yf, w.ts, b.q0, b.h, b.starts, m)


def exclude_segments(window: Window, segments: npt.ArrayLike) -> Window:
    """Return ``window`` with the outputs left free on ``segments`` and their state restarted.

    An unmeasured input of any shape (a torque push, a set-point transient the model does not
    explain) or a sensor glitch acting on a segment changes the outputs there arbitrarily and
    leaves the plant in another state after it. Both are nuisance, estimated by least squares
    with the initial state: one parameter per output and sample of the segment (the filtered
    unit impulse there), and a new initial angle and rate from the sample after it. The
    criterion then does not see the segment, and the free response it caused afterwards is
    removed exactly for a linear plant (Ljung 1999, sections 14.2 and 14.3: outliers treated as
    unknown values, segments merged with their own initial conditions).

    Parameters
    ----------
    window : Window
        A window from :func:`prepare_window` (any exclusions it carries are kept).
    segments : array_like of int, shape (S, 2)
        Inclusive sample ranges ``[k0, k1]``, ``0 <= k0 <= k1 < N``.

    Returns
    -------
    Window
        The same data with the extended nuisance basis; costs O(N K^2) for K excluded samples.
    """
    w = check_window(window)
    n = w.uf.shape[0]
    seg = np.ascontiguousarray(segments, dtype=np.int64).reshape(-1, 2)
    if np.any(seg[:, 0] < 0) or np.any(seg[:, 1] >= n) or np.any(seg[:, 0] > seg[:, 1]):
        raise ConfigError(f"segments must be ranges [k0, k1] with 0 <= k0 <= k1 < {n}, got {seg}")
    if seg.shape[0] == 0:
        return w
    return w._replace(basis=excluded_basis(w.sos, w.basis, seg))


def excluded_basis(
    sos: FloatArray, basis: NuisanceBasis, segments: npt.NDArray[np.int64]
) -> NuisanceBasis:
    """Compute the basis of :func:`exclude_segments` without its checks (valid ``segments``).

    It depends on the filter, the length, the basis and the segments only, not on the data: a
    loop whose windows share a basis may keep it for a later window with the same segments.
    """
    n = basis.h.shape[0]
    q = _kernels._segment_basis(sos, n, basis.q0, segments)
    restarts = segments[:, 1] + 1
    starts = np.unique(np.concatenate([basis.starts, restarts[restarts < n]]))
    return NuisanceBasis(q, basis.h, starts.astype(np.int64))


def log_det_criterion(e: npt.ArrayLike) -> float:
    """``log det((1/N) sum e e^T)`` of a prediction-error matrix (eq. 5, with the floor).

    Parameters
    ----------
    e : array_like, shape (N, 2)
        Prediction errors of pitch and yaw (rad).

    Returns
    -------
    float
    """
    arr = _as_signal(e, "e (prediction errors)")
    n = arr.shape[0]
    s11 = float(arr[:, 0] @ arr[:, 0]) / n
    s22 = float(arr[:, 1] @ arr[:, 1]) / n
    s12 = float(arr[:, 0] @ arr[:, 1]) / n
    return float(_kernels._log_det2(s11, s22, s12))


__all__ = [
    "BAD_CRITERION",
    "DET_FLOOR",
    "MIN_SAMPLES",
    "NuisanceBasis",
    "Window",
    "WindowFactor",
    "check_sos",
    "check_window",
    "criterion_batch",
    "criterion_fixed_batch",
    "exclude_segments",
    "excluded_basis",
    "log_det_criterion",
    "make_window",
    "nuisance_basis",
    "prepare_window",
    "prediction_error",
    "window_factor",
]
