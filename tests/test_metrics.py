"""Tests of the response metrics (evoctl.metrics), cross-checked against python-control."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.errors import ConfigError
from evoctl.metrics import Segment, iae, itae, segment_metrics, step_metrics


def _second_order(zeta: float, wn: float, t_end: float = 15.0, n: int = 3001):
    sys = control.tf([wn**2], [1.0, 2.0 * zeta * wn, wn**2])
    t = np.linspace(0.0, t_end, n)
    resp = control.step_response(sys, t)
    return np.asarray(resp.time), np.asarray(resp.outputs).reshape(-1)


@settings(max_examples=30, deadline=None)
@given(
    zeta=st.floats(min_value=0.15, max_value=1.2),
    wn=st.floats(min_value=1.0, max_value=6.0),
)
def test_matches_python_control_step_info(zeta, wn):
    t, y = _second_order(zeta, wn, t_end=8.0 / (zeta * wn) + 5.0, n=4001)
    ref = control.step_info(y, t, yfinal=1.0)
    assert not math.isnan(ref["SettlingTime"])
    m = step_metrics(t, y, 1.0, y_initial=0.0, y_final=1.0)
    assert m.overshoot == pytest.approx(ref["Overshoot"], abs=1e-9)
    assert m.rise_time == pytest.approx(ref["RiseTime"], abs=1e-12)
    assert m.settling_time == pytest.approx(ref["SettlingTime"], abs=1e-12)
    assert m.peak == pytest.approx(ref["Peak"], abs=1e-12)
    assert m.peak_time == pytest.approx(ref["PeakTime"], abs=1e-12)
    assert m.steady_state_error == 0.0


def test_second_order_closed_forms():
    zeta, wn = 0.3, 2.0
    t, y = _second_order(zeta, wn, n=15001)
    m = step_metrics(t, y, 1.0, y_final=1.0)
    wd = wn * math.sqrt(1.0 - zeta**2)
    assert m.overshoot == pytest.approx(
        100.0 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), abs=0.01
    )
    assert m.peak_time == pytest.approx(math.pi / wd, abs=2e-3)
    assert m.peak == pytest.approx(1.0 + m.overshoot / 100.0, abs=1e-12)


@settings(max_examples=30, deadline=None)
@given(
    offset=st.floats(min_value=-5.0, max_value=5.0),
    scale=st.sampled_from([-2.0, -0.5, 0.7, 3.0]),
    t0=st.floats(min_value=0.0, max_value=100.0),
)
def test_invariant_to_offset_sign_and_time_origin(offset, scale, t0):
    t, y = _second_order(0.4, 3.0)
    base = step_metrics(t, y, 1.0, y_initial=0.0, y_final=1.0)
    moved = step_metrics(
        t + t0, offset + scale * y, offset + scale, y_initial=offset, y_final=offset + scale
    )
    assert moved.overshoot == pytest.approx(base.overshoot, abs=1e-6)
    assert moved.rise_time == pytest.approx(base.rise_time, abs=1e-6)
    assert moved.settling_time == pytest.approx(base.settling_time, abs=1e-6)
    assert moved.peak_time == pytest.approx(base.peak_time, abs=1e-6)
    assert moved.peak == pytest.approx(offset + scale * base.peak, abs=1e-9)


def test_steady_state_error_and_default_final_value():
    t = np.linspace(0.0, 10.0, 1001)
    y = 0.9 * (1.0 - np.exp(-2.0 * t))
    m = step_metrics(t, y, 1.0)
    assert m.final_value == y[-1]
    assert m.steady_state_error == pytest.approx(1.0 - y[-1])
    assert m.overshoot == 0.0
    # first-order: 10-90 % rise time ln(9)/a, 2 % settling ln(50)/a
    assert m.rise_time == pytest.approx(math.log(9.0) / 2.0, abs=0.011)
    assert m.settling_time == pytest.approx(math.log(50.0) / 2.0, abs=0.011)


def test_unreached_levels_and_zero_step_give_nan():
    t = np.linspace(0.0, 1.0, 101)
    y = np.where(t < 0.5, 0.0, 0.05)
    m = step_metrics(t, y, 1.0, y_final=1.0)
    assert math.isnan(m.rise_time) and math.isnan(m.settling_time)
    flat = step_metrics(t, np.zeros_like(t), 1.0)
    assert math.isnan(flat.overshoot) and flat.steady_state_error == 1.0


def test_itae_and_iae_closed_forms():
    a = 1.5
    t = np.linspace(0.0, 30.0, 300001)
    e = np.exp(-a * t)
    assert itae(t, e) == pytest.approx(1.0 / a**2, rel=1e-6)
    # each sample holds over its period: the left rectangle rule exceeds the integral by
    # dt/2 (e(0) - e(end)) (Euler-Maclaurin)
    dt = t[1] - t[0]
    assert iae(t, -e) == pytest.approx(1.0 / a + dt / 2.0, rel=1e-7)
    # a constant held over 41 periods of 0.1 s: sum_k (0.1 k) 0.5 0.1 and 41 0.5 0.1
    t = np.linspace(5.0, 9.0, 41)
    assert itae(t, np.full_like(t, -0.5)) == pytest.approx(0.005 * sum(range(41)), rel=1e-12)
    assert iae(t, np.full_like(t, -0.5)) == pytest.approx(41 * 0.05, rel=1e-12)


def test_itae_weights_time_since_first_sample():
    t = np.linspace(0.0, 2.0, 201)
    e = np.sin(3.0 * t)
    assert itae(t + 50.0, e) == pytest.approx(itae(t, e), rel=1e-12)


@pytest.mark.parametrize(
    ("t", "x", "match"),
    [
        ([0.0], [1.0], "at least 2"),
        ([0.0, 1.0], [1.0], "shape"),
        ([0.0, 0.0], [1.0, 1.0], "increasing"),
        ([0.0, 1.0], [1.0, math.nan], "finite"),
    ],
)
def test_bad_inputs(t, x, match):
    with pytest.raises(ConfigError, match=match):
        itae(t, x)
    with pytest.raises(ConfigError, match=match):
        step_metrics(t, x, 1.0)


def test_bad_options():
    t, y = _second_order(0.5, 2.0, n=101)
    with pytest.raises(ConfigError, match="settling_threshold"):
        step_metrics(t, y, 1.0, settling_threshold=0.0)
    with pytest.raises(ConfigError, match="rise_limits"):
        step_metrics(t, y, 1.0, rise_limits=(0.9, 0.1))
    with pytest.raises(ConfigError, match="reference"):
        step_metrics(t, y, math.nan)


def _masked_segment_metrics(t, error, parts, voltages):
    """segment_metrics written with a mask over the whole run per segment (the reference)."""
    ta = np.asarray(t, dtype=np.float64)
    ea = np.abs(np.asarray(error, dtype=np.float64))
    va = np.asarray(voltages, dtype=np.float64)
    du = np.vstack([np.full((min(1, len(va)), 2), np.nan), np.abs(np.diff(va, axis=0))])
    out = []
    for seg in parts:
        mask = (ta >= seg.t0) & (ta < seg.t1)
        tk = ta[mask]
        row = {"name": seg.name, "t0": seg.t0, "t1": seg.t1}
        for axis, c in (("pitch", 0), ("yaw", 1)):
            e = ea[mask, c]
            if e.size >= 2:
                dt = np.diff(tk, append=2.0 * tk[-1] - tk[-2])
                row[f"itae_{axis}"] = float(np.sum((tk - seg.t0) * e * dt))
            else:
                row[f"itae_{axis}"] = 0.0
            row[f"max_abs_error_{axis}_deg"] = float(np.degrees(e.max())) if e.size else 0.0
        for axis, c in (("pitch", 0), ("yaw", 1)):
            d = du[mask, c]
            d = d[np.isfinite(d)]
            row[f"mean_abs_du_{axis}"] = float(d.mean()) if d.size else 0.0
        out.append(row)
    return out


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 300),
    cuts=st.lists(st.integers(-100, 400).map(lambda c: c / 100), min_size=1, max_size=6),
    seed=st.integers(0, 2**32 - 1),
    shuffled=st.booleans(),
)
def test_segment_metrics_equal_the_masked_sums_bit_for_bit(n, cuts, seed, shuffled):
    # Sorted times (with repeats) take slices, unsorted ones a mask: both give exactly the
    # numbers of a mask per segment.
    rng = np.random.default_rng(seed)
    t = np.sort(np.round(rng.uniform(0.0, 3.0, n), 2))
    if shuffled:
        rng.shuffle(t)
    error = rng.normal(size=(n, 2))
    volts = rng.normal(size=(n, 2))
    edges = sorted(cuts)
    ends = [*edges[1:], 5.0]
    parts = [Segment(f"s{i}", a, b) for i, (a, b) in enumerate(zip(edges, ends, strict=True))]
    got = segment_metrics(t, error, parts, volts)
    assert got == _masked_segment_metrics(t, error, parts, volts)
