"""Preprocessing of identification data (the paper's section 3.2 and Figure 3).

Over a selected window of input and output samples: remove the trim (the operating point), remove
the initial condition (the value at the window start), and pass inputs and outputs alike through a
4th-order Butterworth band-pass above 0.3 Hz, so that the fit of eq. 5 concentrates on the band
where the simple model structure holds.

Design choices:

- **Trim and initial condition.** Both subtract a constant per signal. :func:`remove_trim`
  subtracts the operating-point value when it is known (hover voltages, hover angles) and the
  window mean otherwise; :func:`remove_initial_condition` subtracts the first sample of the
  window. Applied in the paper's order, the second cancels any constant trim exactly, so
  :func:`preprocess` computes ``x - x[0]`` and then filters: the trim step is kept as a function for
  looking at data around the operating point, not because it changes the filtered result.
- **Causal filter from rest.** :func:`preprocess` uses :func:`scipy.signal.sosfilt` with a zero
  initial state, not the zero-phase ``sosfiltfilt``. After the initial-condition removal every
  signal starts at 0, so a zero filter state is the exact continuation of "at rest before the
  window", and the filter F then commutes exactly with any linear model G simulated from rest:
  ``F(G u) = G(F u)``. The prediction error of eq. 4 on filtered data is thus the filtered
  prediction error, whatever the phase of F; that phase does not matter for the fit because both
  inputs and outputs get the same filter. A zero-phase filter would not commute at the window
  ends (its backward pass starts from padded data past the end) and needs samples beyond the
  newest one, which an on-line window does not have.
- **Band.** The lower edge is the paper's 0.3 Hz. The default upper edge, 5 Hz, is 3.4 times the
  fastest pole of the model (pitch, a_p = 9.26 rad/s = 1.5 Hz) and 3 times the 0-10 rad/s band
  where the paper's model matches the plant, while it cuts the encoder quantisation noise
  (0.0879 deg per count) and unmodelled motor and structural dynamics above; at Ts = 0.01 s it is
  a tenth of the Nyquist frequency, where the bilinear transform's frequency warping is small.
- **Order.** ``order`` is the Butterworth prototype order N of :func:`scipy.signal.butter` (as in
  MATLAB's ``butter(4, [f1 f2])``), so the band-pass has 2N = 8 poles, N at each edge; the
  magnitude response is -3 dB exactly at both edges.

References
----------
Tan, Cheong and Peng, "A Genetic Approach for Real-Time Identification and Control of a Helicopter
System", section 3.2, eq. 3-5, Figure 3.
"""

from __future__ import annotations

import functools
import math
import operator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from evoctl.errors import ConfigError
from evoctl.ident._butter import butter_bandpass_sos

DEFAULT_LOW_HZ = 0.3
"""Lower band edge of the paper (Hz)."""
DEFAULT_HIGH_HZ = 5.0
"""Default upper band edge (Hz); see the module docstring."""


@functools.lru_cache(maxsize=16)
def _designed(order: int, low_hz: float, high_hz: float, Ts: float) -> NDArray[np.float64]:
    """Return the sections of one band-pass configuration, designed once per process.

    A run makes a new :class:`BandPass` wherever it rates a model on a window (about 0.3 ms a
    design): the same configuration shares one design, and every caller its read-only array.
    """
    sos = butter_bandpass_sos(order, low_hz, high_hz, 1.0 / Ts)
    sos.setflags(write=False)
    return sos


@dataclass(frozen=True)
class BandPass:
    """A Butterworth band-pass for identification data, with its second-order sections cached.

    Parameters
    ----------
    low_hz : float, optional
        Lower -3 dB edge (Hz), > 0; the paper's 0.3 Hz by default.
    high_hz : float, optional
        Upper -3 dB edge (Hz), ``low_hz < high_hz < 1 / (2 Ts)``; 5 Hz by default.
    order : int, optional
        Butterworth prototype order N, >= 1 (the band-pass has 2N poles); 4 by default.
    Ts : float, optional
        Sample period (s), > 0; the paper's 0.01 s by default.

    Raises
    ------
    ConfigError
        Naming the field that is out of range.
    """

    low_hz: float = DEFAULT_LOW_HZ
    high_hz: float = DEFAULT_HIGH_HZ
    order: int = 4
    Ts: float = 0.01

    def __post_init__(self) -> None:
        for name in ("low_hz", "high_hz", "Ts"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise ConfigError(f"BandPass.{name} must be a finite number > 0, got {value!r}")
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"BandPass.{name} must be a finite number > 0, got {value!r}")
        try:
            order = operator.index(self.order)
        except TypeError:
            raise ConfigError(
                f"BandPass.order must be an integer >= 1, got {self.order!r}"
            ) from None
        if order < 1 or isinstance(self.order, bool):
            raise ConfigError(f"BandPass.order must be an integer >= 1, got {self.order!r}")
        if not self.low_hz < self.high_hz:
            raise ConfigError(
                f"BandPass.low_hz must be < high_hz, got low_hz={self.low_hz!r}, "
                f"high_hz={self.high_hz!r}"
            )
        if not self.high_hz < self.nyquist_hz:
            raise ConfigError(
                f"BandPass.high_hz must be < the Nyquist frequency 1/(2 Ts) = {self.nyquist_hz!r}"
                f" Hz, got {self.high_hz!r}"
            )

    @property
    def nyquist_hz(self) -> float:
        """Nyquist frequency 1 / (2 Ts) (Hz)."""
        return 0.5 / self.Ts

    @property
    def min_samples(self) -> int:
        """Shortest window accepted: one period of the lower edge, ``ceil(1 / (low_hz Ts))``."""
        return math.ceil(1.0 / (self.low_hz * self.Ts) - 1e-9)

    @property
    def sos(self) -> NDArray[np.float64]:
        """Second-order sections, shape (order, 6), those of :func:`scipy.signal.butter` (a copy).

        Designed by :func:`evoctl.ident._butter.butter_bandpass_sos` (numpy, bit for bit the same
        as scipy's), so that an on-line identification does not import scipy.signal.
        """
        return self._sos.copy()

    @property
    def _sos(self) -> NDArray[np.float64]:
        return _designed(int(self.order), float(self.low_hz), float(self.high_hz), float(self.Ts))

    def apply(self, x: ArrayLike) -> NDArray[np.float64]:
        """Filter ``x`` causally along time, from a zero initial state.

        Parameters
        ----------
        x : array_like, shape (n,) or (n, k)
            Time-major samples.

        Returns
        -------
        numpy.ndarray, same shape as ``x``, float64
        """
        import scipy.signal  # offline use only: a run filters in the identification kernels

        xa = np.asarray(x, dtype=np.float64)
        # sosfilt's Cython kernel wants a writable buffer, hence the copy of the cached sections.
        return np.asarray(scipy.signal.sosfilt(self.sos, xa, axis=0), dtype=np.float64)


def _signals(x: ArrayLike, name: str) -> NDArray[np.float64]:
    xa = np.asarray(x, dtype=np.float64)
    if xa.ndim != 2 or xa.shape[0] < 1 or xa.shape[1] < 1:
        raise ConfigError(f"{name} must have shape (n_steps, n_signals), got {xa.shape}")
    if not np.all(np.isfinite(xa)):
        raise ConfigError(f"{name} holds non-finite values; drop or repair the faulty samples")
    return xa


def remove_trim(x: ArrayLike, trim: ArrayLike | None = None) -> NDArray[np.float64]:
    """Subtract the operating point (trim) from every signal.

    Parameters
    ----------
    x : array_like, shape (n, k)
        Time-major samples.
    trim : array_like, shape (k,), optional
        Operating-point values (e.g. hover voltages in V, hover angles in rad); the mean of each
        signal over the window when omitted.

    Returns
    -------
    numpy.ndarray, shape (n, k), float64
    """
    xa = _signals(x, "x")
    if trim is None:
        return xa - xa.mean(axis=0)
    ta = np.asarray(trim, dtype=np.float64).reshape(-1)
    if ta.shape != (xa.shape[1],) or not np.all(np.isfinite(ta)):
        raise ConfigError(f"trim must hold {xa.shape[1]} finite values, got {trim!r}")
    return xa - ta


def remove_initial_condition(x: ArrayLike) -> NDArray[np.float64]:
    """Subtract each signal's value at the window start, so that every signal starts at 0.

    Parameters
    ----------
    x : array_like, shape (n, k)
        Time-major samples.

    Returns
    -------
    numpy.ndarray, shape (n, k), float64
    """
    xa = _signals(x, "x")
    return xa - xa[0]


def preprocess(
    u: ArrayLike,
    y: ArrayLike,
    Ts: float,
    band: BandPass | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Preprocess one identification window: initial condition (and trim) off, then band-pass.

    Inputs and outputs get exactly the same treatment: ``F(x - x[0])`` with F the causal
    Butterworth band-pass of ``band`` from a zero state (see the module docstring for why this
    also removes any constant trim and why the filter is causal).

    Parameters
    ----------
    u : array_like, shape (n, n_u)
        Inputs, time-major, e.g. ``[V_p, V_y]`` (V).
    y : array_like, shape (n, n_y)
        Outputs, time-major, e.g. ``[pitch, yaw]`` (rad); same n as ``u``.
    Ts : float
        Sample period of the data (s).
    band : BandPass, optional
        The filter; ``BandPass(Ts=Ts)`` (0.3-5 Hz, order 4) by default. Its ``Ts`` must equal
        ``Ts``.

    Returns
    -------
    u_f : numpy.ndarray, shape (n, n_u), float64
    y_f : numpy.ndarray, shape (n, n_y), float64

    Raises
    ------
    ConfigError
        For bad shapes, non-finite samples, a window shorter than ``band.min_samples`` (one period
        of the lower edge), or a ``band`` built for another sample period.
    """
    if isinstance(Ts, bool) or not isinstance(Ts, int | float | np.floating):
        raise ConfigError(f"Ts must be a finite number > 0, got {Ts!r}")
    if not (math.isfinite(Ts) and Ts > 0.0):
        raise ConfigError(f"Ts must be a finite number > 0, got {Ts!r}")
    if band is None:
        band = BandPass(Ts=float(Ts))
    elif not isinstance(band, BandPass):
        raise ConfigError(f"band must be a BandPass, got {type(band).__name__}")
    elif not math.isclose(band.Ts, Ts, rel_tol=1e-12, abs_tol=0.0):
        raise ConfigError(f"Ts ({Ts!r} s) differs from band.Ts ({band.Ts!r} s)")
    ua = _signals(u, "u")
    ya = _signals(y, "y")
    if ua.shape[0] != ya.shape[0]:
        raise ConfigError(
            f"u and y must have the same number of samples, got {ua.shape[0]} and {ya.shape[0]}"
        )
    if ua.shape[0] < band.min_samples:
        raise ConfigError(
            f"window too short: {ua.shape[0]} samples, need at least {band.min_samples} "
            f"(one period of the {band.low_hz!r} Hz lower edge)"
        )
    return band.apply(remove_initial_condition(ua)), band.apply(remove_initial_condition(ya))


__all__ = [
    "DEFAULT_HIGH_HZ",
    "DEFAULT_LOW_HZ",
    "BandPass",
    "preprocess",
    "remove_initial_condition",
    "remove_trim",
]
