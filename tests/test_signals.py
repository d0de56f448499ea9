"""Tests of the excitation and reference signals (evoctl.signals)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from evoctl.errors import ConfigError
from evoctl.signals import _max_len_seq, chirp, multisine, prbs, step_reference

TAU = 2.0 * math.pi

amplitudes = st.floats(min_value=0.0, max_value=50.0)
lengths = st.integers(min_value=1, max_value=3000)


# --- PRBS ------------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(n=lengths, amplitude=amplitudes, clock=st.integers(1, 50), seed=st.integers(0, 2**32))
def test_prbs_length_levels_and_determinism(n, amplitude, clock, seed):
    x = prbs(n, amplitude=amplitude, clock=clock, rng=np.random.default_rng(seed))
    assert x.shape == (n,) and x.dtype == np.float64
    assert set(np.unique(x)) <= {-amplitude, amplitude}
    again = prbs(n, amplitude=amplitude, clock=clock, rng=np.random.default_rng(seed))
    assert np.array_equal(x, again)
    # each bit is held for `clock` samples
    bits = x.reshape(-1)[: (n // clock) * clock].reshape(-1, clock) if n >= clock else x[None, :]
    assert np.all(bits == bits[:, :1])


def test_prbs_full_period_is_balanced_and_white():
    # A maximum-length sequence of 2**nb - 1 bits has one more 1 than 0, and its periodic
    # autocorrelation is -1/N off the zero lag.
    nb = 9
    period = 2**nb - 1
    x = prbs(period, amplitude=1.0, nbits=nb, rng=np.random.default_rng(3))
    assert x.sum() == 1.0
    for lag in (1, 2, 17, 100):
        assert np.dot(x, np.roll(x, lag)) == -1.0


def test_prbs_seed_changes_phase():
    a = prbs(500, amplitude=1.0, rng=np.random.default_rng(1))
    b = prbs(500, amplitude=1.0, rng=np.random.default_rng(2))
    assert not np.array_equal(a, b)


def test_prbs_clock_shapes_the_spectrum():
    # With Ts = 0.01 s and clock = 10 the spectrum is sinc^2(f clock Ts): about 90 % of the power
    # below the first null at 1 / (clock Ts) = 10 Hz, -3 dB at 4.4 Hz.
    x = prbs(2**14, amplitude=1.0, clock=10, rng=np.random.default_rng(5))
    f = np.fft.rfftfreq(x.size, 0.01)
    p = np.abs(np.fft.rfft(x)) ** 2
    assert p[(f > 0.0) & (f < 10.0)].sum() > 0.85 * p[f > 0.0].sum()
    low = p[(f > 0.3) & (f < 1.0)].mean()
    assert 0.45 * low < p[(f > 3.5) & (f < 4.0)].mean() < 0.8 * low
    assert p[(f > 9.8) & (f < 10.2)].mean() < 0.01 * low


# --- multisine -------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(min_value=200, max_value=3000),
    amplitude=amplitudes,
    f_low=st.floats(min_value=0.5, max_value=10.0),
    width=st.floats(min_value=1.0, max_value=30.0),
)
def test_multisine_length_and_peak(n, amplitude, f_low, width):
    f_high = min(f_low + width, 50.0)
    x = multisine(n, 0.01, w_low=TAU * f_low, w_high=TAU * f_high, amplitude=amplitude)
    assert x.shape == (n,)
    assert np.max(np.abs(x)) <= amplitude
    assert np.max(np.abs(x)) == pytest.approx(amplitude, rel=1e-12)
    assert np.array_equal(
        x, multisine(n, 0.01, w_low=TAU * f_low, w_high=TAU * f_high, amplitude=amplitude)
    )


def test_multisine_flat_spectrum_in_band_only():
    n, ts = 1000, 0.01
    x = multisine(n, ts, w_low=TAU * 0.3, w_high=TAU * 5.0, amplitude=1.0)
    f = np.fft.rfftfreq(n, ts)
    mag = np.abs(np.fft.rfft(x))
    band = (f >= 0.3 - 1e-9) & (f <= 5.0 + 1e-9)
    assert np.count_nonzero(band) == 48  # 0.3, 0.4, ..., 5.0 Hz
    assert np.ptp(mag[band]) < 1e-9 * mag[band].max()
    assert mag[~band].max() < 1e-9 * mag[band].max()
    # Schroeder phases: low crest factor (zero phases would give sqrt(2 K) = 9.8)
    assert np.max(np.abs(x)) / np.sqrt(np.mean(x**2)) < 2.2


def test_multisine_period_and_nyquist_harmonic():
    x = multisine(1000, 0.01, w_low=TAU * 0.5, w_high=TAU * 5.0, amplitude=0.7, period=200)
    assert np.allclose(x[:200], x[200:400]) and np.allclose(x[:200], x[800:])
    # harmonics up to Nyquist: the Nyquist bin has the same amplitude as the others
    y = multisine(100, 0.01, w_low=TAU * 45.0, w_high=TAU * 50.0, amplitude=1.0)
    k = np.arange(100)
    direct = sum(
        np.cos(2.0 * np.pi * h * k / 100 - np.pi * i * (i - 1) / 6)
        for i, h in enumerate(range(45, 51), start=1)
    )
    assert np.allclose(y, direct / np.max(np.abs(direct)), atol=1e-12)


def test_multisine_band_without_harmonic_is_rejected():
    with pytest.raises(ConfigError, match="harmonic"):
        multisine(100, 0.01, w_low=TAU * 0.1, w_high=TAU * 0.5, amplitude=1.0)  # f0 = 1 Hz


# --- chirp -----------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(min_value=2, max_value=3000),
    amplitude=amplitudes,
    method=st.sampled_from(["linear", "logarithmic"]),
)
def test_chirp_length_and_bounds(n, amplitude, method):
    x = chirp(n, 0.01, w_start=TAU * 0.3, w_end=TAU * 5.0, amplitude=amplitude, method=method)
    assert x.shape == (n,)
    assert np.max(np.abs(x)) <= amplitude
    assert abs(x[0]) < 1e-12 * max(amplitude, 1.0)


def test_chirp_sweeps_from_start_to_end_frequency():
    x = chirp(6000, 0.01, w_start=TAU * 0.3, w_end=TAU * 5.0, amplitude=1.0, method="linear")

    def local_frequency(segment):
        crossings = np.count_nonzero(np.diff(np.signbit(segment)))
        return crossings / 2.0 / (segment.size * 0.01)

    assert local_frequency(x[:600]) == pytest.approx(0.3 + 4.7 * 0.05, abs=0.1)
    assert local_frequency(x[-300:]) == pytest.approx(5.0 - 4.7 * 0.025, abs=0.2)


# --- piecewise-constant references --------------------------------------------------------


def test_step_reference_levels_and_times():
    r = step_reference(500, 0.01, [1.0, 3.0, 3.0, 4.5], [0.2, -0.1, 0.3, 0.0], initial=0.05)
    assert r.shape == (500,)
    assert np.all(r[:100] == 0.05)
    assert np.all(r[100:300] == 0.2)
    assert np.all(r[300:450] == 0.3)  # the later of two changes at the same time wins
    assert np.all(r[450:] == 0.0)


@settings(max_examples=50, deadline=None)
@given(
    n=lengths,
    levels=st.lists(st.floats(-1.0, 1.0), min_size=0, max_size=6),
    data=st.data(),
)
def test_step_reference_takes_only_given_levels(n, levels, data):
    times = sorted(
        data.draw(st.lists(st.floats(0.0, 40.0), min_size=len(levels), max_size=len(levels)))
    )
    r = step_reference(n, 0.01, times, levels, initial=2.0)
    assert r.shape == (n,)
    assert set(np.unique(r)) <= {*levels, 2.0}


# --- validation --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: prbs(0, amplitude=1.0, rng=np.random.default_rng(0)), "n"),
        (lambda: prbs(10, amplitude=-1.0, rng=np.random.default_rng(0)), "amplitude"),
        (lambda: prbs(10, amplitude=1.0, clock=0, rng=np.random.default_rng(0)), "clock"),
        (lambda: prbs(10, amplitude=1.0, nbits=40, rng=np.random.default_rng(0)), "nbits"),
        (lambda: multisine(10, 0.0, w_low=TAU * 1.0, w_high=TAU * 2.0, amplitude=1.0), "Ts"),
        (lambda: multisine(10, 0.01, w_low=TAU * 3.0, w_high=TAU * 2.0, amplitude=1.0), "w_low"),
        (lambda: multisine(10, 0.01, w_low=TAU * 1.0, w_high=TAU * 60.0, amplitude=1.0), "w_high"),
        (
            lambda: multisine(10, 0.01, w_low=TAU * 1.0, w_high=TAU * 2.0, amplitude=math.inf),
            "amplitude",
        ),
        (lambda: chirp(1, 0.01, w_start=TAU * 1.0, w_end=TAU * 2.0, amplitude=1.0), "n"),
        (lambda: chirp(10, 0.01, w_start=TAU * 1.0, w_end=TAU * 80.0, amplitude=1.0), "w_end"),
        (
            lambda: chirp(
                10, 0.01, w_start=TAU * 1.0, w_end=TAU * 2.0, amplitude=1.0, method="cubic"
            ),
            "method",
        ),
        (lambda: step_reference(10, 0.01, [1.0], [1.0, 2.0]), "same length"),
        (lambda: step_reference(10, 0.01, [2.0, 1.0], [1.0, 2.0]), "non-decreasing"),
        (lambda: step_reference(10, 0.01, [1.0], [math.nan]), "finite"),
    ],
)
def test_bad_arguments_name_the_field(call, field):
    with pytest.raises(ConfigError, match=field):
        call()


# --- oracles: scipy.signal (a test-only dependency of these numpy implementations) -------------


@settings(max_examples=80, deadline=None)
@given(
    nbits=st.integers(2, 32),
    length=st.integers(0, 5000),
    seed=st.integers(0, 2**32),
)
def test_max_len_seq_equals_scipy_bit_for_bit(nbits, length, seed):
    scipy_signal = pytest.importorskip("scipy.signal")
    state = np.random.default_rng(seed).integers(0, 2, size=nbits).astype(np.int8)
    state[seed % nbits] = 1  # never the all-zero register
    expected, _ = scipy_signal.max_len_seq(nbits, state=state.copy(), length=length)
    assert np.array_equal(_max_len_seq(nbits, state, length), expected)


def test_max_len_seq_long_sequence_equals_scipy():
    # many doubling steps of the block recurrence, on a register with taps close to its length
    scipy_signal = pytest.importorskip("scipy.signal")
    state = np.ones(19, dtype=np.int8)
    expected, _ = scipy_signal.max_len_seq(19, state=state.copy(), length=300_000)
    assert np.array_equal(_max_len_seq(19, state, 300_000), expected)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(2, 4000),
    f_start=st.floats(0.05, 50.0),
    f_end=st.floats(0.05, 50.0),
    method=st.sampled_from(["linear", "logarithmic"]),
)
@example(n=3, f_start=0.05000000000000001, f_end=0.05, method="logarithmic")
@example(n=400, f_start=1.0, f_end=1.0 + 1e-12, method="logarithmic")
def test_chirp_equals_scipy_chirp(n, f_start, f_end, method):
    scipy_signal = pytest.importorskip("scipy.signal")
    ts = 0.01
    t = np.arange(n) * ts
    w0, w1 = TAU * f_start, TAU * f_end
    log_r = math.log(w1 / w0)
    if method == "logarithmic" and abs(log_r) < 1e-6:
        # scipy's r**s - 1 cancels here; the series of w0 t1 (r**s - 1) / ln r in ln r instead
        s = t / t[-1]
        expected = np.sin(w0 * t[-1] * (s + log_r * s**2 / 2 + log_r**2 * s**3 / 6))
    else:
        expected = scipy_signal.chirp(t, f0=f_start, t1=t[-1], f1=f_end, method=method, phi=-90.0)
    x = chirp(n, ts, w_start=w0, w_end=w1, amplitude=1.0, method=method)
    # the phase reaches w t1 ~ 2e4 rad: a few ulps of it
    assert np.allclose(x, expected, rtol=0.0, atol=1e-9)


# --- the deprecated Hz keywords ----------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(200, 3000),
    f_low=st.floats(0.5, 10.0),
    width=st.floats(1.0, 30.0),
)
def test_multisine_hz_keywords_warn_and_give_the_same_signal(n, f_low, width):
    f_high = min(f_low + width, 50.0)
    new = multisine(n, 0.01, w_low=TAU * f_low, w_high=TAU * f_high, amplitude=1.0)
    with pytest.warns(DeprecationWarning) as caught:
        old = multisine(n, 0.01, f_low=f_low, f_high=f_high, amplitude=1.0)
    assert sorted(str(w.message).split()[0] for w in caught) == ["f_high", "f_low"]
    assert np.array_equal(old, new)


def test_chirp_hz_keywords_warn_and_give_the_same_signal():
    new = chirp(500, 0.01, w_start=TAU * 0.3, w_end=TAU * 5.0, amplitude=0.5)
    with pytest.warns(DeprecationWarning) as caught:
        old = chirp(500, 0.01, f_start=0.3, f_end=5.0, amplitude=0.5)
    assert sorted(str(w.message).split()[0] for w in caught) == ["f_end", "f_start"]
    assert np.array_equal(old, new)


def test_rad_s_and_hz_keywords_together_are_refused():
    with pytest.raises(ConfigError, match="not both"):
        multisine(100, 0.01, w_low=2.0, f_low=0.3, w_high=30.0, amplitude=1.0)
