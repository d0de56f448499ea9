"""A run's scenario as segments for the metrics, and the adaptation latency of plant changes.

These are computed after the run from the sample log (time-major arrays), so they cost the loop
nothing. A segment starts at a scenario event and ends at the next one; its numbers come from
:func:`evoctl.metrics.segment_metrics` (the summary and the report use the same segments and the
same function). The adaptation latency of a plant change is how long the tracking error stays
outside the band it kept in the seconds before the change.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from evoctl.metrics import Segment, segment_metrics
from evoctl.runtime.scenario import (
    DisturbanceEvent,
    Event,
    FaultEvent,
    PlantEvent,
    Scenario,
    SetEvent,
)

FloatArray = NDArray[np.float64]

__all__ = ["Segment", "adaptation_latencies", "segment_metrics", "segments"]


def _event_name(event: Event) -> str:
    if isinstance(event, SetEvent):
        parts = []
        if event.pitch_ref is not None:
            parts.append(f"pitch {math.degrees(event.pitch_ref):g} deg")
        if event.yaw_ref is not None:
            parts.append(f"yaw {math.degrees(event.yaw_ref):g} deg")
        return "set " + ", ".join(parts)
    if isinstance(event, DisturbanceEvent):
        return f"disturbance {event.axis} {event.torque:+g} N m"
    if isinstance(event, FaultEvent):
        return f"fault {event.target} {event.kind}"
    return "plant " + ", ".join(f"{name} x{factor:g}" for name, factor in event.scales)


def segments(scenario: Scenario, duration: float) -> list[Segment]:
    """Split ``[0, duration)`` at the scenario's events; the first segment is the take-off.

    Parameters
    ----------
    scenario : Scenario
    duration : float
        Length of the run (s); events at or after it are left out.

    Returns
    -------
    list of Segment
        In time order, covering ``[0, duration)`` without gaps. The first is named
        ``takeoff``, the others by their events and start time (``set pitch 10 deg at 20 s``),
        so that names are unique.
    """
    starts: list[tuple[float, str]] = [(0.0, "takeoff")]
    for event in scenario.events:
        if event.t >= duration:
            break
        name = _event_name(event)
        if event.t <= starts[-1][0] + 1e-9:
            if starts[-1][0] > 0.0:  # events at the same time share a segment
                starts[-1] = (starts[-1][0], starts[-1][1] + "; " + name)
            continue
        starts.append((event.t, name))
    ends = [t for t, _ in starts[1:]] + [duration]
    return [
        Segment(name if t0 == 0.0 else f"{name} at {t0:g} s", t0, t1)
        for (t0, name), t1 in zip(starts, ends, strict=True)
    ]


def _smoothed(x: FloatArray, width: int) -> FloatArray:
    kernel = np.ones(width) / width
    return np.convolve(x, kernel, mode="full")[: x.size]  # causal moving average


def adaptation_latencies(
    t: FloatArray,
    error: FloatArray,
    scenario: Scenario,
    *,
    before_s: float = 5.0,
    smooth_s: float = 0.5,
    factor: float = 1.5,
    floor_deg: float = 0.2,
) -> list[float]:
    """Time after each plant change until the tracking error is back in its earlier band.

    The error is ``|e_pitch| + |e_yaw|`` smoothed by a causal moving average over ``smooth_s``.
    Its band before a change is ``max(factor x peak, floor_deg)``, where ``peak`` is the largest
    smoothed error over the ``before_s`` seconds before the change; the latency is the last time
    before the next scenario event (or the end) at which the smoothed error is outside the band,
    minus the time of the change (0 if it never is).

    This is the settling time of control textbooks (the time after which a response stays
    within a tolerance band, Astrom and Murray, *Feedback Systems*, 2008, sec. 5.3) with the band
    set by the error the loop kept before the change. The band has to contain the error's own
    fluctuation: at hover that error is mostly encoder quantisation (0.088 deg per count on
    pitch), sensor noise and the excitation dither, and the peak of its 0.5 s average over 5 s
    is 1.3-1.55 times its mean (``plant-change`` seeds 0-9). A band of 1.5 times the mean (the
    earlier rule) is crossed by that noise now and then, so the "last exit" became the last
    noise excursion before the next event: 15.2 and 18 s on seeds 0 and 1, whose error was
    back at its pre-change level 0.7 s after the change. ``floor_deg`` (about two pitch encoder
    counts) keeps the band open on a noise-free simulation.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times (s).
    error : ndarray, shape (n, 2)
        Tracking errors (rad).
    scenario : Scenario
    before_s, smooth_s, factor, floor_deg : float
        As above.

    Returns
    -------
    list of float
        One latency (s) per plant event within the run.
    """
    if t.size < 2:
        return []
    ts = float(np.median(np.diff(t)))
    s = _smoothed(np.abs(error).sum(axis=1), max(1, round(smooth_s / ts)))
    times = [e.t for e in scenario.events]
    out: list[float] = []
    for event in scenario.events:
        if not isinstance(event, PlantEvent) or event.t >= t[-1]:
            continue
        later = [x for x in times if x > event.t]
        t_end = later[0] if later else float(t[-1]) + ts
        before = (t >= event.t - before_s) & (t < event.t)
        peak = float(s[before].max()) if before.any() else 0.0
        threshold = max(factor * peak, math.radians(floor_deg))
        after = np.flatnonzero((t >= event.t) & (t < t_end) & (s > threshold))
        out.append(float(t[after[-1]] - event.t + ts) if after.size else 0.0)
    return out
