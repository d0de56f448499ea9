"""Tracking metrics of a recorded run: per-segment ITAE and peak errors, adaptation latency.

These are computed after the run from the sample log (time-major arrays), so they cost the loop
nothing. A segment starts at a scenario event and ends at the next one; the adaptation latency of
a plant change is how long the tracking error stays above its level before the change.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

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


@dataclass(frozen=True)
class Segment:
    """A part of the scenario between two events."""

    name: str
    t0: float
    """Start (s)."""
    t1: float
    """End (s)."""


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
        In time order, covering ``[0, duration)`` without gaps.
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
    return [Segment(name, t0, t1) for (t0, name), t1 in zip(starts, ends, strict=True)]


def segment_metrics(
    t: FloatArray, error: FloatArray, parts: Sequence[Segment]
) -> list[dict[str, float | str]]:
    """ITAE (time from each segment's start) and peak absolute error per segment and axis.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times (s).
    error : ndarray, shape (n, 2)
        Tracking errors ``[pitch_ref - pitch, yaw_ref - yaw]`` (rad).
    parts : sequence of Segment

    Returns
    -------
    list of dict
        ``name, t0, t1, itae_pitch, itae_yaw`` (rad s^2), ``max_abs_error_pitch_deg``,
        ``max_abs_error_yaw_deg``.
    """
    out: list[dict[str, float | str]] = []
    ts = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    for seg in parts:
        mask = (t >= seg.t0) & (t < seg.t1)
        row: dict[str, float | str] = {"name": seg.name, "t0": seg.t0, "t1": seg.t1}
        for axis, column in (("pitch", 0), ("yaw", 1)):
            e = np.abs(error[mask, column])
            tau = t[mask] - seg.t0
            row[f"itae_{axis}"] = float(np.sum(tau * e) * ts) if e.size else 0.0
            row[f"max_abs_error_{axis}_deg"] = float(np.degrees(e.max())) if e.size else 0.0
        out.append(row)
    return out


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
    """Time after each plant change until the tracking error is back at its earlier level.

    The error is ``|e_pitch| + |e_yaw|`` smoothed by a causal moving average over ``smooth_s``;
    its level before a change is its mean over the ``before_s`` seconds before it; the latency is
    the last time before the next scenario event (or the end) at which the smoothed error exceeds
    ``max(factor x level, floor_deg)``, minus the time of the change (0 if it never does).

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
        level = float(s[before].mean()) if before.any() else 0.0
        threshold = max(factor * level, math.radians(floor_deg))
        after = np.flatnonzero((t >= event.t) & (t < t_end) & (s > threshold))
        out.append(float(t[after[-1]] - event.t + ts) if after.size else 0.0)
    return out
