"""The det criterion (eq. 5) and its kernels against the plain-Python oracles."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.errors import ConfigError
from evoctl.ident import _kernels
from evoctl.ident.criterion import (
    BAD_CRITERION,
    DET_FLOOR,
    criterion_batch,
    criterion_fixed_batch,
    log_det_criterion,
    make_window,
    prediction_error,
    prepare_window,
    window_factor,
)
from evoctl.ident.preprocess import BandPass, preprocess
from tests.oracles import (
    ident_criterion_oracle,
    ident_segment_rows_oracle,
    ident_simulate_oracle,
    ident_sosfilt_oracle,
    ident_zoh_oracle,
)

TS = 0.01
TRUE = np.array([2.3613, 0.07871, 0.24015, 0.78955, 9.2602, 3.4872])
BAND = BandPass(Ts=TS)
SOS = np.array(BAND.sos)


def _linear_data(n, rng, noise=1e-3, model=TRUE):
    """Data of the linear model itself, started in motion and with a trim acceleration."""
    u = 12.0 + rng.standard_normal((n, 2))  # a trim voltage on top of the excitation
    y = np.zeros((n, 2))
    for ch, (a, ka, kb, x0, v0, c) in enumerate(
        ((model[4], model[0], model[1], 0.1, 0.3, -28.0), (model[5], model[2], model[3], -1, 2, -3))
    ):
        # The trim c cancels most of the constant acceleration k . 12 V, as gravity would.
        drive = ka * u[:, 0] + kb * u[:, 1] + c
        y[:, ch] = ident_simulate_oracle(a, TS, drive, x0=(x0, v0))
    return u, y + noise * rng.standard_normal((n, 2))


@pytest.fixture(scope="module")
def data():
    return _linear_data(400, np.random.default_rng(7))


@pytest.fixture(scope="module")
def window(data):
    return prepare_window(*data, TS)


@pytest.mark.parametrize("a", [0.0, 1e-4, 0.05, 0.9, 3.4872, 9.2602, 50.0])
def test_zoh_coefficients_match_expm(a):
    got = _kernels._zoh_coeffs(a, TS)
    ref = ident_zoh_oracle(a, TS)
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=0)


def test_simulate_matches_oracle(rng):
    u = rng.standard_normal(300)
    out = np.empty(300)
    _kernels._simulate(3.4872, TS, u, out)
    np.testing.assert_allclose(out, ident_simulate_oracle(3.4872, TS, u), rtol=1e-12, atol=1e-15)


def test_sosfilt_matches_oracle_and_scipy(rng):
    x = rng.standard_normal((3, 500))
    got = _kernels._sosfilt_rows(SOS, x)
    for j in range(3):
        np.testing.assert_allclose(got[j], ident_sosfilt_oracle(SOS, x[j]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[j], scipy.signal.sosfilt(SOS, x[j]), rtol=0, atol=1e-13)


def test_prepare_window_equals_preprocess(data):
    u, y = data
    w = prepare_window(u, y, TS)
    ref_u, ref_y = preprocess(u, y, TS, BAND)
    np.testing.assert_allclose(w.uf, ref_u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(w.yf, ref_y, rtol=0, atol=1e-12)


def _population(rng, p=8, fixed_a=True):
    pop = TRUE * (1.0 + 0.2 * rng.standard_normal((p, 6)))
    pop[:, 4:] = np.abs(pop[:, 4:])
    if fixed_a:
        pop[:, 4:] = TRUE[4:]
    pop[0] = TRUE
    return pop


def test_batch_kernel_matches_oracle(data, window, rng):
    u, y = data
    pop = _population(rng, 6, fixed_a=False)
    got = criterion_batch(window, pop)
    ref = [ident_criterion_oracle(u.tolist(), y.tolist(), TS, SOS.tolist(), m) for m in pop]
    np.testing.assert_allclose(got, ref, rtol=1e-9)


def test_fast_path_matches_batch_kernel_and_oracle(data, window, rng):
    u, y = data
    pop = _population(rng, 8)
    fast = criterion_fixed_batch(window_factor(window, TRUE[4], TRUE[5]), pop[:, :4])
    sim = criterion_batch(window, pop)
    np.testing.assert_allclose(fast, sim, rtol=1e-11)
    ref = [ident_criterion_oracle(u.tolist(), y.tolist(), TS, SOS.tolist(), m) for m in pop[:3]]
    np.testing.assert_allclose(fast[:3], ref, rtol=1e-9)


def test_projection_removes_initial_state_and_trim(window):
    # The data start in motion with a trim acceleration: with the true model the projected error
    # is only the (filtered) noise, far below the 1e-3 rad of the raw noise.
    e = prediction_error(window, TRUE)
    assert np.all(np.std(e, axis=0) < 1e-3)
    fit = criterion_batch(window, np.array([TRUE, TRUE * [1.05, 1, 1, 1, 1, 1]]))
    assert fit[0] < fit[1]


def test_log_det_criterion_of_errors_matches_batch(window):
    e = prediction_error(window, TRUE)
    assert math.isclose(log_det_criterion(e), criterion_batch(window, TRUE[None])[0], rel_tol=1e-12)


def test_degenerate_candidates_are_finite_and_bad(window):
    pop = np.array([TRUE, [1e200, 0, 0, 1e200, 9.0, 3.0]])
    fast = criterion_fixed_batch(window_factor(window, 9.0, 3.0), pop[:, :4])
    sim = criterion_batch(window, pop)
    for v in (fast, sim):
        assert np.all(np.isfinite(v))
        assert v[1] == BAD_CRITERION
        assert v[0] < v[1]


def test_perfect_fit_is_floored_not_minus_inf():
    u, y = _linear_data(400, np.random.default_rng(3), noise=0.0)
    w = prepare_window(u, y, TS)
    v = criterion_fixed_batch(window_factor(w, TRUE[4], TRUE[5]), TRUE[None, :4])[0]
    assert math.isfinite(v)
    assert v >= math.log(DET_FLOOR)


def test_silent_input_gives_finite_criterion():
    rng = np.random.default_rng(4)
    u, y = _linear_data(400, rng)
    u[:, 1] = 0.0  # the yaw motor is not excited: k12 and k22 are not identifiable
    w = prepare_window(u, y, TS)
    v = criterion_fixed_batch(window_factor(w, TRUE[4], TRUE[5]), TRUE[None, :4])
    assert np.all(np.isfinite(v))


@settings(max_examples=25, deadline=None)
@given(
    k=st.lists(st.floats(-20, 20), min_size=4, max_size=4),
)
def test_fast_path_agrees_with_simulation_for_any_gains(window, k):
    pop = np.array([[*k, TRUE[4], TRUE[5]]])
    fast = criterion_fixed_batch(window_factor(window, TRUE[4], TRUE[5]), pop)
    sim = criterion_batch(window, pop)
    np.testing.assert_allclose(fast, sim, rtol=1e-9)


def test_errors_name_the_problem(window, data):
    u, y = data
    with pytest.raises(ConfigError, match="shape"):
        criterion_batch(window, np.ones((3, 5)))
    with pytest.raises(ConfigError, match="a_p"):
        window_factor(window, -1.0, 3.0)
    with pytest.raises(ConfigError, match="too short"):
        prepare_window(u[:50], y[:50], TS)
    with pytest.raises(ConfigError, match="finite"):
        bad = y.copy()
        bad[5, 0] = np.nan
        prepare_window(u, bad, TS)
    with pytest.raises(ConfigError, match="damping rates"):
        criterion_fixed_batch(window_factor(window, 9.0, 3.0), TRUE[None])
    with pytest.raises(ConfigError, match="same shape"):
        make_window(window.uf, window.yf[:-1], SOS, TS)


def _projector(rows):
    """Orthogonal projector onto the span of ``rows`` (m, n), by SVD with a rank cut."""
    u, sv, _ = np.linalg.svd(np.asarray(rows).T, full_matrices=False)
    u = u[:, sv > 1e-10 * sv[0]]
    return u @ u.T


@pytest.mark.parametrize(
    "segments",
    [[(5, 5)], [(0, 23)], [(40, 140)], [(10, 60), (200, 399)], [(300, 399)], [(61, 70), (71, 90)]],
)
def test_segment_basis_spans_the_oracle_rows(window, segments):
    # The kernel filters each distinct row shape once and shifts it; the oracle builds and
    # filters every row with scipy. Same span, orthonormal rows (dependent ones zero).
    n = window.uf.shape[0]
    q0 = window.basis.q0
    q = _kernels._segment_basis(SOS, n, q0, np.array(segments, dtype=np.int64))
    raw = ident_segment_rows_oracle(SOS, n, segments)
    assert q.shape == (q0.shape[0] + raw.shape[0], n)
    np.testing.assert_array_equal(q[: q0.shape[0]], q0)
    norms = np.linalg.norm(q, axis=1)
    live = q[norms > 0]
    np.testing.assert_allclose(live @ live.T, np.eye(live.shape[0]), atol=1e-12)
    np.testing.assert_allclose(_projector(live), _projector(np.vstack([q0, raw])), atol=1e-8)


def test_dots3_and_excitation_sums_match_plain_sums(rng):
    for n in (1, 3, 4, 7, 1000, 1001):
        a, b, c, x = rng.standard_normal((4, n))
        assert _kernels._dots3(a, b, c, x) == (
            _kernels._dot(a, x),
            _kernels._dot(b, x),
            _kernels._dot(c, x),
        )  # the same partial sums, bit for bit
        uf, yf = rng.standard_normal((2, n, 2))
        got = _kernels._excitation_sums(uf, yf)
        exp = [uf[:, 0] @ uf[:, 0], uf[:, 1] @ uf[:, 1], uf[:, 0] @ uf[:, 1]]
        exp += [yf[:, 0] @ yf[:, 0], yf[:, 1] @ yf[:, 1]]
        np.testing.assert_allclose(got, exp, rtol=1e-12, atol=1e-12 * n)
