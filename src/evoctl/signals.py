"""Excitation and reference signals, sampled at ``t_k = k Ts`` (k = 0 .. n-1).

What the genetic identification needs from an excitation added to the control voltages:

- Persistent excitation over the band the model is fitted in: the preprocessing band-pass starts
  at 1.9 rad/s (0.3 Hz) and the plant's poles lie at about 3.5 rad/s (yaw) and 9.3 rad/s (pitch),
  so the signal should carry power from 1.9 rad/s to a few tens of rad/s, in both inputs,
  preferably uncorrelated between them so that the four gains k11..k22 can be told apart.
- A small amplitude: the excitation rides on the closed-loop voltages and must not spoil tracking
  or drive the amplifiers into their limits; a fraction of a volt to a volt is typical
  (the hover voltage is about 12.5 V, the limits +-24 V and +-15 V).
- Enough length: at least one period of the lowest frequency of interest per estimation window
  (3.3 s at 1.9 rad/s; the paper's window is N = 1000 samples = 10 s).

Frequencies are in rad/s, as in the paper and everywhere else in evoctl; the Hz keywords of
earlier versions (``f_low``, ``f_high``, ``f_start``, ``f_end``) still work with a
:class:`DeprecationWarning` (``w = 2 pi f``).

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
import warnings
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from evoctl.errors import ConfigError

# Feedback taps of a maximal-length shift register per register length, the ones that
# scipy.signal.max_len_seq uses (the tests compare the sequences bit for bit).
_MLS_TAPS: dict[int, tuple[int, ...]] = {
    2: (1,), 3: (2,), 4: (3,), 5: (3,), 6: (5,), 7: (6,), 8: (7, 6, 1), 9: (5,), 10: (7,),
    11: (9,), 12: (11, 10, 4), 13: (12, 11, 8), 14: (13, 12, 2), 15: (14,), 16: (15, 13, 4),
    17: (14,), 18: (11,), 19: (18, 17, 14), 20: (17,), 21: (19,), 22: (21,), 23: (18,),
    24: (23, 22, 17), 25: (22,), 26: (25, 24, 20), 27: (26, 25, 22), 28: (25,), 29: (27,),
    30: (29, 28, 7), 31: (28,), 32: (31, 30, 10),
}  # fmt: skip
_MAX_NBITS = max(_MLS_TAPS)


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


def _hz_alias(new: float | None, old: float | None, new_name: str, old_name: str) -> float | None:
    """Return the rad/s keyword's value, or the deprecated Hz one's converted (w = 2 pi f)."""
    if old is None:
        return new
    if new is not None:
        raise ConfigError(f"give {new_name} (rad/s) or the deprecated {old_name} (Hz), not both")
    warnings.warn(
        f"{old_name} (Hz) is deprecated: give {new_name} = 2 pi {old_name} in rad/s",
        DeprecationWarning,
        stacklevel=3,
    )
    return 2.0 * math.pi * _check_positive(old, old_name)


def _check_frequency(w: float | None, name: str, Ts: float) -> float:
    if w is None:
        raise ConfigError(f"{name} (rad/s) is required")
    value = _check_positive(w, name)
    nyq = math.pi / Ts
    if value > nyq * (1.0 + 1e-12):
        raise ConfigError(
            f"{name} must be <= the Nyquist frequency pi/Ts = {nyq!r} rad/s, got {w!r}"
        )
    return value


def _max_len_seq(nbits: int, state: NDArray[np.int8], length: int) -> NDArray[np.int8]:
    """Return the first ``length`` bits of the maximum-length sequence of ``nbits`` bits.

    The shift register's output obeys ``s[i + nbits] = s[i] ^ XOR_t s[i + t]`` over the taps t,
    with ``s[:nbits] = state``. Over GF(2) the characteristic polynomial p satisfies ``p(x)**m
    = p(x**m)`` for m a power of 2, so ``s[i + m nbits] = s[i] ^ XOR_t s[i + m t]`` as well: with
    m as large as the bits already known allow, each numpy step computes ``m (nbits - max t)``
    bits at once, and the whole sequence takes O(log(length)) steps instead of a Python loop per
    bit.
    """
    taps = _MLS_TAPS[nbits]
    gap = nbits - max(taps)
    s = np.empty(max(length, nbits), dtype=np.int8)
    s[:nbits] = state
    have = nbits
    m = 1
    while have < length:
        while 2 * m * nbits <= have:
            m *= 2
        stop = min(have + m * gap, length)
        lag = have - m * nbits
        block = s[lag : lag + stop - have].copy()
        for t in taps:
            block ^= s[lag + m * t : lag + m * t + stop - have]
        s[have:stop] = block
        have = stop
    return s[:length]


def prbs(
    n: int,
    *,
    amplitude: float,
    rng: np.random.Generator,
    clock: int = 1,
    nbits: int | None = None,
) -> NDArray[np.float64]:
    """Return a pseudo-random binary sequence of values ``+-amplitude``.

    A maximum-length sequence (period ``2**nbits - 1`` bits, the taps of
    :func:`scipy.signal.max_len_seq`), started from a random non-zero register state, each bit held
    for ``clock`` samples. Its power is nearly flat from ``2 pi / (period clock Ts)`` up to about
    ``2.8 / (clock Ts)`` rad/s (the first spectral null is at ``2 pi / (clock Ts)``); at ``Ts =
    0.01 s``, ``clock = 10`` puts the flat part below about 28 rad/s (4.4 Hz).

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
    bits = _max_len_seq(nb, state, n_bits_needed)
    levels = amplitude * (2.0 * bits.astype(np.float64) - 1.0)
    return np.repeat(levels, clock)[:n]


def multisine(
    n: int,
    Ts: float,
    *,
    w_low: float | None = None,
    w_high: float | None = None,
    amplitude: float,
    period: int | None = None,
    f_low: float | None = None,
    f_high: float | None = None,
) -> NDArray[np.float64]:
    """Return a Schroeder-phased multisine with a flat spectrum on ``[w_low, w_high]`` rad/s.

    The sum of equal-amplitude cosines at every harmonic ``k w0``, ``w0 = 2 pi / (period Ts)``,
    of the period that lies in the band, with Schroeder's phases ``-pi k (k - 1) / K`` for a low
    crest factor, scaled so that its peak over the ``n`` samples is ``amplitude``. It is exactly
    periodic with ``period`` samples, so an estimation window of that length sees no leakage.

    Parameters
    ----------
    n : int
        Number of samples, >= 1.
    Ts : float
        Sample period (s), > 0.
    w_low, w_high : float
        Band (rad/s), ``0 < w_low < w_high <= pi / Ts``.
    amplitude : float
        Peak value (e.g. V), >= 0.
    period : int, optional
        Period in samples; ``n`` by default. The band must contain at least one of its harmonics.
    f_low, f_high : float, optional
        Deprecated: the band in Hz (``w = 2 pi f``), with a :class:`DeprecationWarning`.

    Returns
    -------
    numpy.ndarray, shape (n,), float64
        Its maximum absolute value is ``amplitude``.
    """
    n = _check_n(n)
    Ts = _check_positive(Ts, "Ts")
    lo = _check_frequency(_hz_alias(w_low, f_low, "w_low", "f_low"), "w_low", Ts)
    hi = _check_frequency(_hz_alias(w_high, f_high, "w_high", "f_high"), "w_high", Ts)
    if not lo < hi:
        raise ConfigError(f"w_low must be < w_high, got w_low={lo!r}, w_high={hi!r} rad/s")
    amplitude = _check_amplitude(amplitude)
    p = n if period is None else _check_n(period, "period")
    w0 = 2.0 * math.pi / (p * Ts)
    harmonics = np.arange(math.ceil(lo / w0 - 1e-9), math.floor(hi / w0 + 1e-9) + 1)
    harmonics = harmonics[harmonics >= 1]
    if harmonics.size == 0:
        raise ConfigError(
            f"no harmonic of 2 pi/(period Ts) = {w0!r} rad/s lies in [{lo!r}, {hi!r}] rad/s: "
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
    w_start: float | None = None,
    w_end: float | None = None,
    amplitude: float,
    method: Literal["linear", "logarithmic"] = "logarithmic",
    f_start: float | None = None,
    f_end: float | None = None,
) -> NDArray[np.float64]:
    """Return a swept sine from ``w_start`` to ``w_end`` rad/s over the ``n`` samples.

    ``amplitude sin(phase(t))`` with ``phase(0) = 0`` (the signal starts at 0 rather than with a
    step) and the instantaneous frequency ``d phase / dt`` going from ``w_start`` at the first
    sample to ``w_end`` at the last (``t1 = (n - 1) Ts``): linear, ``phase = w0 t + (w1 - w0)
    t**2 / (2 t1)``, or logarithmic, ``phase = w0 t1 (r**(t / t1) - 1) / ln r`` with ``r = w1 /
    w0``, which spends equal time per decade and suits a band spanning one, such as 2-30 rad/s.
    The waveform of :func:`scipy.signal.chirp` with ``phi = -90`` (the tests compare).

    Parameters
    ----------
    n : int
        Number of samples, >= 2.
    Ts : float
        Sample period (s), > 0.
    w_start, w_end : float
        Frequencies at the first and the last sample (rad/s), each in ``(0, pi / Ts]``.
    amplitude : float
        Peak value (e.g. V), >= 0.
    method : {"linear", "logarithmic"}, optional
        Sweep law.
    f_start, f_end : float, optional
        Deprecated: the frequencies in Hz (``w = 2 pi f``), with a :class:`DeprecationWarning`.

    Returns
    -------
    numpy.ndarray, shape (n,), float64
    """
    n = _check_n(n)
    if n < 2:
        raise ConfigError(f"n must be >= 2 for a chirp, got {n!r}")
    Ts = _check_positive(Ts, "Ts")
    w0 = _check_frequency(_hz_alias(w_start, f_start, "w_start", "f_start"), "w_start", Ts)
    w1 = _check_frequency(_hz_alias(w_end, f_end, "w_end", "f_end"), "w_end", Ts)
    if method not in ("linear", "logarithmic"):
        raise ConfigError(f"method must be 'linear' or 'logarithmic', got {method!r}")
    amplitude = _check_amplitude(amplitude)
    t = np.arange(n, dtype=np.float64) * Ts
    t1 = float(t[-1])
    if method == "linear":
        phase = w0 * t + 0.5 * ((w1 - w0) / t1) * t * t
    elif w0 == w1:
        phase = w0 * t
    else:
        # expm1, not r**s - 1: with w1 within a few ulps of w0, ln r is tiny and r**s - 1
        # loses every digit (the phase of a 0.05 Hz chirp came out twice its value)
        log_r = math.log(w1 / w0)
        phase = w0 * (t1 / log_r) * np.expm1(log_r * (t / t1))
    return amplitude * np.clip(np.sin(phase), -1.0, 1.0)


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
