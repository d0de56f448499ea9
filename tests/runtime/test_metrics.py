"""Per-segment tracking metrics and adaptation latency of a recorded run."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from evoctl.runtime.metrics import adaptation_latencies, segment_metrics, segments
from evoctl.runtime.scenario import load_scenario, parse_scenario


def _scenario():
    return parse_scenario(
        {
            "duration": 30.0,
            "events": [
                {"t": 0.0, "set": {"pitch_ref_deg": 0.0, "yaw_ref_deg": 0.0}},
                {"t": 10.0, "plant": {"K_pp_scale": 0.7}},
                {"t": 20.0, "set": {"pitch_ref_deg": 5.0}},
            ],
        },
        "test",
    )


def test_segments_cover_the_run_and_are_named_by_their_event():
    parts = segments(_scenario(), 30.0)
    assert [(p.t0, p.t1) for p in parts] == [(0.0, 10.0), (10.0, 20.0), (20.0, 30.0)]
    assert parts[0].name.startswith("takeoff")
    assert "K_pp x0.7" in parts[1].name and "pitch 5 deg" in parts[2].name


def test_every_builtin_scenario_splits_into_contiguous_segments():
    for name in ("takeoff", "setpoints", "disturbances", "plant-change", "paper"):
        sc = load_scenario(name)
        parts = segments(sc, sc.duration)
        assert parts[0].t0 == 0.0 and parts[-1].t1 == sc.duration
        assert all(a.t1 == b.t0 for a, b in zip(parts, parts[1:], strict=False))


def test_segment_metrics_match_a_hand_computed_itae():
    t = np.arange(0.0, 30.0, 0.01)
    error = np.zeros((t.size, 2))
    error[(t >= 10.0) & (t < 20.0), 0] = math.radians(2.0)  # 2 deg pitch error in segment 2
    rows = segment_metrics(t, error, segments(_scenario(), 30.0))
    assert rows[0]["itae_pitch"] == 0.0 and rows[2]["max_abs_error_pitch_deg"] == 0.0
    # integral of tau * e over 10 s: e * 10^2 / 2
    assert rows[1]["itae_pitch"] == pytest.approx(math.radians(2.0) * 50.0, rel=2e-3)
    assert rows[1]["max_abs_error_pitch_deg"] == pytest.approx(2.0)


def test_adaptation_latency_is_the_time_the_error_stays_raised():
    t = np.arange(0.0, 30.0, 0.01)
    error = np.full((t.size, 2), math.radians(0.05))
    raised = (t >= 10.0) & (t < 14.0)
    error[raised, 0] = math.radians(3.0)
    (latency,) = adaptation_latencies(t, error, _scenario())
    assert 4.0 <= latency <= 4.6  # 4 s raised, plus the 0.5 s causal smoothing


def test_noise_at_the_pre_change_level_is_not_counted_as_adaptation():
    """Stationary noise on both sides of the change: only the raised stretch counts.

    Independent check on the same samples: the smoothed noise crosses 1.5 times its pre-change
    mean until 17 s (a band on the mean, the earlier rule, reports that last crossing), while it
    stays within 1.5 times its pre-change peak from 10.6 s on.
    """
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 30.0, 0.01)
    # a slow drift (correlation time 0.5 s) and white noise, read through a 0.088 deg encoder
    drift = lfilter([0.02], [1.0, -0.98], rng.standard_normal(t.size)) * math.sqrt(99.0)
    pitch = np.radians(0.088 * np.round(0.3 * drift / 0.088 + rng.standard_normal(t.size)))
    pitch[(t >= 10.0) & (t < 10.5)] = math.radians(3.0)
    error = np.column_stack([pitch, np.zeros(t.size)])
    smooth = np.convolve(np.abs(pitch), np.ones(50) / 50)[: t.size]
    before = (t >= 5.0) & (t < 10.0)
    late = (t >= 11.0) & (t < 20.0)
    crossing = t[late & (smooth > 1.5 * smooth[before].mean())]
    assert crossing.size and crossing[-1] > 17.0
    assert smooth[late].max() < 1.5 * smooth[before].max()
    (latency,) = adaptation_latencies(t, error, _scenario())
    assert 0.5 <= latency <= 1.1  # 0.5 s raised, plus the 0.5 s causal smoothing


def test_no_latency_when_the_change_does_not_show():
    t = np.arange(0.0, 30.0, 0.01)
    error = np.full((t.size, 2), math.radians(0.05))
    assert adaptation_latencies(t, error, _scenario()) == [0.0]


def test_segment_names_are_unique_when_events_repeat():
    sc = parse_scenario(
        {
            "duration": 30.0,
            "events": [
                {"t": 5.0, "disturbance": {"axis": "pitch", "torque": 0.1, "duration": 0.5}},
                {"t": 15.0, "disturbance": {"axis": "pitch", "torque": 0.1, "duration": 0.5}},
            ],
        },
        "repeat",
    )
    names = [p.name for p in segments(sc, 30.0)]
    assert len(set(names)) == len(names) == 3
    assert names[1].endswith("at 5 s") and names[2].endswith("at 15 s")


def test_mean_abs_du_counts_changes_within_each_segment():
    t = np.arange(0.0, 30.0, 0.01)
    volts = np.zeros((t.size, 2))
    volts[:, 0] = np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0)  # 2 V per sample, pitch only
    volts[t >= 20.0, 0] = 3.0  # one step of 2 V at 20 s, then constant
    rows = segment_metrics(t, np.zeros((t.size, 2)), segments(_scenario(), 30.0), volts)
    assert rows[0]["mean_abs_du_pitch"] == pytest.approx(2.0)  # the first sample has none
    assert rows[1]["mean_abs_du_pitch"] == pytest.approx(2.0)
    # 1000 samples from 20 s: one change from -1 V (at 19.99 s) to 3 V, 999 without
    assert rows[2]["mean_abs_du_pitch"] == pytest.approx(4.0 / 1000)
    assert all(r["mean_abs_du_yaw"] == 0.0 for r in rows)
