"""Performance metrics of sampled responses: step metrics, ITAE (eq. 9), IAE, per-segment metrics.

The step metrics follow the definitions of python-control's ``step_info`` (and MATLAB's
``stepinfo``) on sampled data, generalised to a step that starts from a non-zero value: the step
goes from ``y_initial`` to ``y_final``, and the rise time, settling time and overshoot are measured
relative to that step, sample by sample (no interpolation, so times are multiples of the sample
spacing). Times are measured from the first sample, the step instant.

References
----------
Tan, Cheong and Peng, "A Genetic Approach for Real-Time Identification and Control of a Helicopter
System", eq. 9 (ITAE). python-control, ``control.step_info``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from evoctl.errors import ConfigError


class StepMetrics(NamedTuple):
    """Step-response metrics of one signal; NaN where a quantity is undefined."""

    overshoot: float
    """Overshoot beyond the final value, in percent of the step size (>= 0)."""
    rise_time: float
    """Time from the first crossing of 10 % to the first crossing of 90 % of the step (s)."""
    settling_time: float
    """Time after which the response stays within 2 % of the step size of the final value (s)."""
    peak: float
    """Response value at its largest excursion in the direction of the step."""
    peak_time: float
    """Time of the peak (s)."""
    steady_state_error: float
    """Reference minus final value."""
    final_value: float
    """The final value the metrics refer to."""


def _series(
    t: ArrayLike, x: ArrayLike, name: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    ta = np.asarray(t, dtype=np.float64)
    xa = np.asarray(x, dtype=np.float64)
    if ta.ndim != 1 or ta.size < 2:
        raise ConfigError(f"t must be a 1-D array of at least 2 times, got shape {ta.shape}")
    if xa.shape != ta.shape:
        raise ConfigError(f"{name} must have the shape of t {ta.shape}, got {xa.shape}")
    if not (np.all(np.isfinite(ta)) and np.all(np.isfinite(xa))):
        raise ConfigError(f"t and {name} must be finite")
    if np.any(np.diff(ta) <= 0.0):
        raise ConfigError("t must be strictly increasing")
    return ta, xa


def step_metrics(
    t: ArrayLike,
    y: ArrayLike,
    reference: float,
    *,
    y_initial: float | None = None,
    y_final: float | None = None,
    settling_threshold: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
) -> StepMetrics:
    """Return the step metrics of a sampled response.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (s), strictly increasing; the step happens at ``t[0]``.
    y : array_like, shape (n,)
        Response (e.g. rad).
    reference : float
        Set point of the step (same unit as ``y``), for the steady-state error.
    y_initial : float, optional
        Value before the step; ``y[0]`` by default.
    y_final : float, optional
        Steady-state value; the last sample ``y[-1]`` by default (as ``step_info`` does).
    settling_threshold : float, optional
        Settling band as a fraction of the step size, 2 % by default.
    rise_limits : tuple of float, optional
        Fractions of the step that bound the rise time, 10 % and 90 % by default.

    Returns
    -------
    StepMetrics
        With ``y_initial == 0`` these equal ``control.step_info(y, t, yfinal=y_final)``'s
        Overshoot, RiseTime, SettlingTime (for ``t[0] == 0``) and, for a response that stays on
        the side of the step, Peak and PeakTime. If the step size is 0, overshoot, rise and settling
        times are NaN; a level never reached gives a NaN time.

    Raises
    ------
    ConfigError
        For mismatched shapes, non-finite data, non-increasing times or bad options.
    """
    ta, ya = _series(t, y, "y")
    if not np.isfinite(reference):
        raise ConfigError(f"reference must be finite, got {reference!r}")
    if not 0.0 < settling_threshold < 1.0:
        raise ConfigError(f"settling_threshold must be in (0, 1), got {settling_threshold!r}")
    lo, hi = rise_limits
    if not 0.0 <= lo < hi <= 1.0:
        raise ConfigError(f"rise_limits must satisfy 0 <= low < high <= 1, got {rise_limits!r}")
    y0 = float(ya[0]) if y_initial is None else float(y_initial)
    yf = float(ya[-1]) if y_final is None else float(y_final)
    if not (np.isfinite(y0) and np.isfinite(yf)):
        raise ConfigError("y_initial and y_final must be finite")
    tr = ta - ta[0]
    sse = float(reference) - yf
    step = yf - y0
    if step == 0.0:
        k = int(np.argmax(np.abs(ya - y0)))
        nan = float("nan")
        return StepMetrics(nan, nan, nan, float(ya[k]), float(tr[k]), sse, yf)
    sgn = 1.0 if step > 0.0 else -1.0
    size = abs(step)
    rel = sgn * (ya - y0)  # progress along the step, in the unit of y

    def first_reaching(frac: float) -> int | None:
        idx = np.nonzero(rel - frac * size >= 0.0)[0]
        return int(idx[0]) if idx.size else None

    i_lo, i_hi = first_reaching(lo), first_reaching(hi)
    rise = float(tr[i_hi] - tr[i_lo]) if i_lo is not None and i_hi is not None else float("nan")

    outside = np.nonzero(np.abs(ya - yf) >= settling_threshold * size)[0]
    settled = 0 if outside.size == 0 else int(outside[-1]) + 1
    settling = float(tr[settled]) if settled < ta.size else float("nan")

    k_peak = int(np.argmax(rel))
    overshoot = max(0.0, 100.0 * (float(rel[k_peak]) - size) / size)
    return StepMetrics(
        overshoot=overshoot,
        rise_time=rise,
        settling_time=settling,
        peak=float(ya[k_peak]),
        peak_time=float(tr[k_peak]),
        steady_state_error=sse,
        final_value=yf,
    )


def _held_sum(weighted: NDArray[np.float64], t: NDArray[np.float64]) -> float:
    """Integral of sampled values held over each sample period (left rectangle rule).

    Sample ``k`` holds over ``[t_k, t_{k+1})``, the last one over the spacing before it, so
    that adjacent stretches of a run add up to the whole.
    """
    if t.size < 2:
        return 0.0
    dt = np.diff(t, append=2.0 * t[-1] - t[-2])
    return float(np.sum(weighted * dt))


def itae(t: ArrayLike, e: ArrayLike) -> float:
    """Return the ITAE, ``sum_k (t_k - t_0) |e_k| (t_{k+1} - t_k)`` (eq. 9).

    The rule of every ITAE in evoctl (the tuning loop's fitness, the step experiments, the
    run's summary and its report): each sample holds over its period, the left rectangle rule.
    It is the sum eq. 9 is evaluated by on the model (``sum_k k Ts |e_k| Ts``), so that an
    ITAE on the plant and one on the model can be set side by side; and since each period
    belongs to exactly one sample, the segments of a run cover it without gaps or overlaps
    (the trapezoid rule on each segment's samples would leave out one period per boundary).

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (s), strictly increasing; the time weight starts at ``t[0]``. The last
        sample holds for the spacing before it.
    e : array_like, shape (n,)
        Error samples (e.g. rad).

    Returns
    -------
    float
        ITAE (unit of e times s^2).
    """
    ta, ea = _series(t, e, "e")
    return _held_sum((ta - ta[0]) * np.abs(ea), ta)


def iae(t: ArrayLike, e: ArrayLike) -> float:
    """Return the IAE, ``sum_k |e_k| (t_{k+1} - t_k)``, by the rule of :func:`itae`.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (s), strictly increasing.
    e : array_like, shape (n,)
        Error samples (e.g. rad).

    Returns
    -------
    float
        IAE (unit of e times s).
    """
    ta, ea = _series(t, e, "e")
    return _held_sum(np.abs(ea), ta)


@dataclass(frozen=True)
class Segment:
    """A stretch of a run between two scenario events, ``[t0, t1)``."""

    name: str
    """Unique within a run (the event and its time)."""
    t0: float
    """Start (s)."""
    t1: float
    """End (s), exclusive."""


def segment_metrics(
    t: ArrayLike,
    error: ArrayLike,
    parts: Sequence[Segment],
    voltages: ArrayLike | None = None,
) -> list[dict[str, float | str]]:
    """ITAE, peak absolute error and mean ``|delta u|`` per segment and axis.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (s), evenly spaced.
    error : array_like, shape (n, 2)
        Tracking errors ``[pitch_ref - pitch, yaw_ref - yaw]`` (rad).
    parts : sequence of Segment
        The stretches, each ``[t0, t1)``.
    voltages : array_like, shape (n, 2), optional
        Voltages ``[v_pitch, v_yaw]`` (V) written at each sample, for ``mean_abs_du_*``.

    Returns
    -------
    list of dict
        One per segment: ``name, t0, t1``; ``itae_pitch, itae_yaw`` (rad s^2, the rule of
        :func:`itae` with the time weight from the segment's start ``t0``);
        ``max_abs_error_pitch_deg, max_abs_error_yaw_deg`` (deg); with ``voltages``,
        ``mean_abs_du_pitch, mean_abs_du_yaw`` (V/sample: the mean of ``|u_k - u_{k-1}|`` over
        the segment's samples, the first sample of the run having no predecessor). A segment
        without samples has zeros.
    """
    ta = np.asarray(t, dtype=np.float64)
    ea = np.abs(np.asarray(error, dtype=np.float64).reshape(-1, 2))
    du = None
    if voltages is not None:
        va = np.asarray(voltages, dtype=np.float64).reshape(-1, 2)
        du = np.vstack([np.full((min(1, va.shape[0]), 2), np.nan), np.abs(np.diff(va, axis=0))])
    # Sorted times (a run's, a simulation's): a segment's samples are one slice, found by
    # bisection, not a mask over the whole run per segment (the same samples in the same order,
    # so the same sums).
    ordered = bool(np.all(ta[1:] >= ta[:-1]))
    out: list[dict[str, float | str]] = []
    for seg in parts:
        sel: slice | NDArray[np.bool_]
        if ordered:
            lo, hi = np.searchsorted(ta, (seg.t0, seg.t1), side="left").tolist()
            sel = slice(lo, max(lo, hi))
        else:
            sel = (ta >= seg.t0) & (ta < seg.t1)
        row: dict[str, float | str] = {"name": seg.name, "t0": seg.t0, "t1": seg.t1}
        tk = ta[sel]
        for axis, column in (("pitch", 0), ("yaw", 1)):
            e = ea[sel, column]
            row[f"itae_{axis}"] = _held_sum((tk - seg.t0) * e, tk) if e.size else 0.0
            row[f"max_abs_error_{axis}_deg"] = float(np.degrees(e.max())) if e.size else 0.0
        if du is not None:
            for axis, column in (("pitch", 0), ("yaw", 1)):
                d = du[sel, column]
                d = d[np.isfinite(d)]
                row[f"mean_abs_du_{axis}"] = float(d.mean()) if d.size else 0.0
        out.append(row)
    return out


__all__ = ["Segment", "StepMetrics", "iae", "itae", "segment_metrics", "step_metrics"]
