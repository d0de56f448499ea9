"""Excitation and reference signals, sampled at ``t_k = k Ts`` (k = 0 .. n-1).

What the genetic identification needs from an excitation added to the control voltages:

- Persistent excitation over the band the model is fitted in: the preprocessing band-pass starts
  at 0.3 Hz and the plant's poles lie at 0.55 Hz (yaw) and 1.5 Hz (pitch), so the signal should
  carry power from 0.3 Hz to a few hertz, in both inputs, preferably uncorrelated between them so
  that the four gains k11..k22 can be told apart.
- A small amplitude: the excitation rides on the closed-loop voltages and must not spoil tracking
  or drive the amplifiers into their limits; a fraction of a volt to a volt is typical
  (the hover voltage is about 12.5 V, the limits +-24 V and +-15 V).
- Enough length: at least one period of the lowest frequency of interest per estimation window
  (3.3 s at 0.3 Hz; the paper's window is N = 1000 samples = 10 s).

:func:`prbs` (a maximum-length binary sequence) and :func:`multisine` (flat amplitude spectrum,
low crest factor) are the usual choices; :func:`chirp` sweeps the band; :func:`step_reference`
builds piecewise-constant set points. Every function returns a float64 array of shape (n,);
the only stochastic one, :func:`prbs`, takes an ``rng``.

References
----------
Ljung, *System Identification: Theory for the User* (1999), sections 13.2-13.3 (PRBS,
multisines, persistent excitation). Schroeder, "Synthesis of low-peak-factor signals and binary
sequences with low autocorrelation", IEEE Trans. Inf. Theory 16(1), 1970.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from typing import Literal

import numpy as np
import scipy.signal
from numpy.typing import NDArray

from evoctl.errors import ConfigError

_MAX_NBITS = 32  # scipy.signal.max_len_seq knows taps up to 32 bits


def _check_n(n: int, name: str = "n") -> int:
    try:
        value = operator.index(n)
    except TypeError:
        raise ConfigError(f"{name} must be an integer >= 1, got {n!r}") from None
    if value < 1:
        raise ConfigError(f"{name} must be an integer >= 1, got {n!r}")
    return value


def _check_positive(x: float, name: str) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float | np.floating):
        raise ConfigError(f"{name} must be a finite number > 0, got {x!r}")
    if not (math.isfinite(x) and x > 0.0):
        raise ConfigError(f"{name} must be a finite number > 0, got {x!r}")
    return float(x)


def _check_amplitude(a: float) -> float:
    if isinstance(a, bool) or not isinstance(a, int | float | np.floating):
        raise ConfigError(f"amplitude must be a finite number >= 0, got {a!r}")
    if not (math.isfinite(a) and a >= 0.0):
        raise ConfigError(f"amplitude must be a finite number >= 0, got {a!r}")
    return float(a)


def _check_band(f_low: float, f_high: float, Ts: float) -> tuple[float, float]:
    lo = _check_positive(f_low, "f_low")
    hi = _check_positive(f_high, "f_high")
    nyq = 0.5 / Ts
    if not lo < hi:
        raise ConfigError(f"f_low must be < f_high, got f_low={f_low!r}, f_high={f_high!r}")
    if hi > nyq:
        raise ConfigError(f"f_high must be <= the Nyquist frequency {nyq!r} Hz, got {f_high!r}")
    return lo, hi


def prbs(
    n: int,
    *,
    amplitude: float,
    rng: np.random.Generator,
    clock: int = 1,
    nbits: int | None = None,
) -> NDArray[np.float64]:
    """Return a pseudo-random binary sequence of values ``+-amplitude``.

    A maximum-length sequence (period ``2**nbits - 1`` bits) from
    :func:`scipy.signal.max_len_seq`, started from a random non-zero register state, each bit held
    for ``clock`` samples. Its power is nearly flat from ``1 / (period clock Ts)`` up to about
    ``0.44 / (clock Ts)`` Hz (the first spectral null is at ``1 / (clock Ts)``); at ``Ts = 0.01 s``,
    ``clock = 10`` puts the flat part below about 4.4 Hz.

    Parameters
    ----------
    n : int
        Number of samples, >= 1.
    amplitude : float
        Level (e.g. V), >= 0.
    rng : numpy.random.Generator
        Chooses the register's start state (the sequence's phase).
    clock : int, optional
        Samples per bit, >= 1.
    nbits : int, optional
        Register length in 2..32; by default the smallest whose period covers the ``ceil(n /
        clock)`` bits needed, so the sequence does not repeat within the signal.

    Returns
    -------
    numpy.ndarray, shape (n,), float64
    """
    n = _check_n(n)
    clock = _check_n(clock, "clock")
    amplitude = _check_amplitude(amplitude)
    n_bits_needed = -(-n // clock)
    if nbits is None:
        nb = 2
        while (2**nb - 1) < n_bits_needed and nb < _MAX_NBITS:
            nb += 1
    else:
        nb = _check_n(nbits, "nbits")
        if not 2 <= nb <= _MAX_NBITS:
            raise ConfigError(f"nbits must be in 2..{_MAX_NBITS}, got {nbits!r}")
    state = rng.integers(0, 2, size=nb).astype(np.int8)
    if not state.any():
        state[int(rng.integers(0, nb))] = 1  # the all-zero register never leaves zero
    bits, _ = scipy.signal.max_len_seq(nb, state=state, length=n_bits_needed)
    levels = amplitude * (2.0 * bits.astype(np.float64) - 1.0)
    return np.repeat(levels, clock)[:n]


def multisine(
    n: int,
    Ts: float,
    *,
    f_low: float,
    f_high: float,
    amplitude: float,
    period: int | None = None,
) -> NDArray[np.float64]:
    """Return a Schroeder-phased multisine with a flat spectrum on ``[f_low, f_high]`` Hz.

    The sum of equal-amplitude cosines at every harmonic ``k / (period Ts)`` of the period that
    lies in the band, with Schroeder's phases ``-pi k (k - 1) / K`` for a low crest factor,
    scaled so that its peak over the ``n`` samples is ``amplitude``. It is exactly periodic with
    ``period`` samples, so an estimation window of that length sees no leakage.

    Parameters
    ----------
    n : int
        Number of samples, >= 1.
    Ts : float
        Sample period (s), > 0.
    f_low, f_high : float
        Band (Hz), ``0 < f_low < f_high <= 1 / (2 Ts)``.
    amplitude : float
        Peak value (e.g. V), >= 0.
    period : int, optional
        Period in samples; ``n`` by default. The band must contain at least one of its harmonics.

    Returns
    -------
    numpy.ndarray, shape (n,), float64
        Its maximum absolute value is ``amplitude``.
    """
    n = _check_n(n)
    Ts = _check_positive(Ts, "Ts")
    lo, hi = _check_band(f_low, f_high, Ts)
    amplitude = _check_amplitude(amplitude)
    p = n if period is None else _check_n(period, "period")
    f0 = 1.0 / (p * Ts)
    harmonics = np.arange(math.ceil(lo / f0 - 1e-9), math.floor(hi / f0 + 1e-9) + 1)
    harmonics = harmonics[harmonics >= 1]
    if harmonics.size == 0:
        raise ConfigError(
            f"no harmonic of 1/(period Ts) = {f0!r} Hz lies in [{f_low!r}, {f_high!r}] Hz: "
            "widen the band or lengthen the period"
        )
    count = harmonics.size
    k = np.arange(1, count + 1, dtype=np.float64)
    phases = -np.pi * k * (k - 1.0) / count
    # One period by inverse FFT: sum_k cos(2 pi k m / p + phi_k) is p/2 irfft(X) with X_k = e^{j
    # phi_k}; the bin at p/2 (Nyquist) enters irfft once instead of twice, hence its factor 2.
    spectrum = np.zeros(p // 2 + 1, dtype=np.complex128)
    spectrum[harmonics] = np.exp(1j * phases)
    if p % 2 == 0 and harmonics[-1] == p // 2:
        spectrum[p // 2] *= 2.0
    x = np.resize(np.fft.irfft(spectrum, p) * (p / 2.0), n)
    peak = float(np.max(np.abs(x)))
    if peak == 0.0 or amplitude == 0.0:
        return np.zeros(n, dtype=np.float64)
    return x / peak * amplitude


def chirp(
    n: int,
    Ts: float,
    *,
    f_start: float,
    f_end: float,
    amplitude: float,
    method: Literal["linear", "logarithmic"] = "logarithmic",
) -> NDArray[np.float64]:
    """Return a swept sine from ``f_start`` to ``f_end`` Hz over the ``n`` samples.

    ``amplitude sin(phase(t))`` via :func:`scipy.signal.chirp` (with ``phi = -90`` so that the
    signal starts at 0 rather than with a step); the logarithmic sweep spends equal time per
    decade, which suits a band spanning a decade such as 0.3-5 Hz.

    Parameters
    ----------
    n : int
        Number of samples, >= 2.
    Ts : float
        Sample period (s), > 0.
    f_start, f_end : float
        Frequencies at the first and the last sample (Hz), each in ``(0, 1 / (2 Ts)]``.
    amplitude : float
        Peak value (e.g. V), >= 0.
    method : {"linear", "logarithmic"}, optional
        Sweep law.

    Returns
    -------
    numpy.ndarray, shape (n,), float64
    """
    n = _check_n(n)
    if n < 2:
        raise ConfigError(f"n must be >= 2 for a chirp, got {n!r}")
    Ts = _check_positive(Ts, "Ts")
    f0 = _check_positive(f_start, "f_start")
    f1 = _check_positive(f_end, "f_end")
    nyq = 0.5 / Ts
    for name, f in (("f_start", f0), ("f_end", f1)):
        if f > nyq:
            raise ConfigError(f"{name} must be <= the Nyquist frequency {nyq!r} Hz, got {f!r}")
    if method not in ("linear", "logarithmic"):
        raise ConfigError(f"method must be 'linear' or 'logarithmic', got {method!r}")
    amplitude = _check_amplitude(amplitude)
    t = np.arange(n, dtype=np.float64) * Ts
    x = scipy.signal.chirp(t, f0=f0, t1=t[-1], f1=f1, method=method, phi=-90.0)
    return amplitude * np.clip(x, -1.0, 1.0)


def step_reference(
    n: int,
    Ts: float,
    times: Sequence[float],
    levels: Sequence[float],
    *,
    initial: float = 0.0,
) -> NDArray[np.float64]:
    """Return a piecewise-constant reference.

    The value is ``initial`` until ``times[0]``, then ``levels[i]`` from ``times[i]`` on. A change
    takes effect at the first sample at or after its time (within 1e-9 of a sample, so that
    ``t = 1.0`` at ``Ts = 0.01`` is sample 100 despite rounding).

    Parameters
    ----------
    n : int
        Number of samples, >= 1.
    Ts : float
        Sample period (s), > 0.
    times : sequence of float, shape (m,)
        Change times (s), finite, >= 0, non-decreasing.
    levels : sequence of float, shape (m,)
        Values from each change time on (e.g. rad), finite.
    initial : float, optional
        Value before the first change.

    Returns
    -------
    numpy.ndarray, shape (n,), float64
    """
    n = _check_n(n)
    Ts = _check_positive(Ts, "Ts")
    tt = np.asarray(times, dtype=np.float64).reshape(-1)
    lv = np.asarray(levels, dtype=np.float64).reshape(-1)
    if tt.shape != lv.shape:
        raise ConfigError(
            f"times and levels must have the same length, got {tt.size} and {lv.size}"
        )
    if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(lv)) and math.isfinite(initial)):
        raise ConfigError("times, levels and initial must be finite")
    if np.any(tt < 0.0) or np.any(np.diff(tt) < 0.0):
        raise ConfigError("times must be >= 0 and non-decreasing")
    out = np.full(n, float(initial), dtype=np.float64)
    starts = np.minimum(np.ceil(tt / Ts - 1e-9), n).astype(np.int64)
    for k, level in zip(starts, lv, strict=True):
        if k < n:
            out[k:] = level
    return out


__all__ = ["chirp", "multisine", "prbs", "step_reference"]
