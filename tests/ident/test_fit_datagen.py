"""Fit percentage, empirical frequency response, gene decoding and closed-loop data generation."""

from __future__ import annotations

import numpy as np
import pytest

from evoctl.errors import ConfigError
from evoctl.ident import (
    _kernels,
    closed_loop_data,
    empirical_frequency_response,
    fit_percent,
    nrmse_fit,
    prepare_window,
)
from evoctl.models import LinearModel, frequency_response, from_params
from evoctl.plants.heli2dof import get_params
from tests.oracles import ident_decode_oracle, ident_simulate_oracle

TRUE = from_params(get_params())


@pytest.fixture(scope="module")
def record():
    return closed_loop_data(rng=np.random.default_rng(11), noise_std=(1e-3, 1e-3))


def test_nrmse_fit_definition(rng):
    y = rng.standard_normal((200, 2))
    y_hat = y + 0.1 * rng.standard_normal((200, 2))
    ref = 100 * (1 - np.linalg.norm(y - y_hat, axis=0) / np.linalg.norm(y - y.mean(0), axis=0))
    np.testing.assert_allclose(nrmse_fit(y, y_hat), ref, rtol=1e-12)
    np.testing.assert_allclose(nrmse_fit(y, y), 100.0)
    np.testing.assert_allclose(nrmse_fit(y, np.tile(y.mean(0), (200, 1))), 0.0, atol=1e-12)


def test_fit_percent_ranks_models(record):
    w = prepare_window(record.u, record.y, record.ts)
    good = fit_percent(w, record.true_model)
    bad = fit_percent(w, record.true_model._replace(k11=1.5 * record.true_model.k11))
    assert good.pitch > 95 and good.yaw > 95
    assert bad.pitch < good.pitch
    assert abs(bad.yaw - good.yaw) < 1e-9  # k11 acts on the pitch only


def test_empirical_frequency_response_of_a_linear_system(rng):
    # Open loop, two independent white inputs through the linear model: H1 is unbiased.
    n, ts = 20000, 0.01
    u = rng.standard_normal((n, 2))
    y = np.empty((n, 2))
    y[:, 0] = ident_simulate_oracle(TRUE.a_p, ts, TRUE.k11 * u[:, 0] + TRUE.k12 * u[:, 1])
    y[:, 1] = ident_simulate_oracle(TRUE.a_y, ts, TRUE.k21 * u[:, 0] + TRUE.k22 * u[:, 1])
    est = empirical_frequency_response(u, y, ts, segment_s=10.0)
    sel = (est.f > 0.3) & (est.f < 5.0)
    g = frequency_response(TRUE, 2 * np.pi * est.f[sel], ts=ts)
    for i, j in ((0, 0), (1, 0), (1, 1)):
        rel = np.abs(est.g[sel, i, j] - g[:, i, j]) / np.abs(g[:, i, j])
        assert np.median(rel) < 0.05, (i, j)
    assert np.all(est.coherence[sel] > 0.9)


def test_empirical_frequency_response_errors():
    with pytest.raises(ConfigError, match="shape"):
        empirical_frequency_response(np.ones((100, 3)), np.ones((100, 3)), 0.01)
    with pytest.raises(ConfigError, match="segment"):
        empirical_frequency_response(np.ones((100, 2)), np.ones((100, 2)), 0.01, segment_s=5.0)


def test_decode_matches_oracle(rng):
    genes = rng.standard_normal((5, 4))
    cols = np.array([0, 3, 4, 5], dtype=np.int64)
    log = np.array([True, False, True, True])
    fixed = np.array(TRUE)
    np.testing.assert_allclose(
        _kernels._decode(genes, cols, log, fixed),
        ident_decode_oracle(genes, cols, log, fixed),
        rtol=1e-15,
    )


def test_closed_loop_data_shapes_truth_and_hover(record):
    n = 1000
    assert record.u.shape == (n, 2) and record.y.shape == (n, 2) and record.t.shape == (n,)
    assert record.ts == 0.01
    assert isinstance(record.true_model, LinearModel)
    np.testing.assert_allclose(np.array(record.true_model), np.array(TRUE), rtol=1e-6)
    # Around the hover voltages, excited by about +-1 V, pitch within a few degrees of 0.
    assert 11.0 < record.u[:, 0].mean() < 14.0
    assert np.max(np.abs(record.y[:, 0])) < np.radians(10)
    assert np.std(np.diff(record.u[:, 0])) > 0.1  # the excitation shows in the voltages
    assert record.y[0, 0] != 0.0 or record.y[0, 1] != 0.0  # the record starts in motion


def test_closed_loop_data_is_seeded():
    a = closed_loop_data(rng=np.random.default_rng(3), duration=2.0, noise_std=(1e-3, 0))
    b = closed_loop_data(rng=np.random.default_rng(3), duration=2.0, noise_std=(1e-3, 0))
    c = closed_loop_data(rng=np.random.default_rng(4), duration=2.0, noise_std=(1e-3, 0))
    np.testing.assert_array_equal(a.y, b.y)
    assert not np.array_equal(a.y, c.y)


def test_multisine_inputs_are_nearly_uncorrelated():
    d = closed_loop_data(rng=np.random.default_rng(0), excitation="multisine", settle=0.0)
    assert abs(np.corrcoef(d.u.T)[0, 1]) < 0.3


def test_closed_loop_data_errors():
    rng = np.random.default_rng(0)
    with pytest.raises(ConfigError, match="excitation"):
        closed_loop_data(rng=rng, excitation="noise")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="duration"):
        closed_loop_data(rng=rng, duration=-1.0)
