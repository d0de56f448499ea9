import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import cont2discrete

from evoctl.errors import ConfigError
from evoctl.models import (
    LinearModel,
    discretize,
    discretize_batch,
    from_params,
    state_space,
    to_control,
)
from evoctl.models._kernels import _zoh_coefficients
from evoctl.plants.heli2dof import HeliParams
from tests.oracles import zoh_discretize_oracle

NOMINAL = from_params(HeliParams())


def _assert_close(x, y, rtol=1e-9):
    # relative to each entry, with an absolute floor relative to the largest one for zeros
    scale = max(float(np.max(np.abs(y))), 1e-300)
    np.testing.assert_allclose(x, y, rtol=rtol, atol=1e-14 * scale)


@pytest.mark.parametrize("ts", [1e-3, 0.01, 0.05, 0.5])
@pytest.mark.parametrize(
    "model",
    [
        NOMINAL,
        LinearModel(1.5, -0.2, 0.4, 2.0, 0.0, 1e-4),  # undamped and nearly undamped axes
        LinearModel(-3.0, 0.1, -0.05, 0.3, 40.0, 0.02),
        LinearModel(0.5, 0.5, 0.5, 0.5, -0.3, 2.0),  # an unstable axis is representable
    ],
)
def test_discretize_matches_python_control_c2d(model, ts):
    ad, bd = discretize(model, ts)
    ref = control.c2d(to_control(model), ts, "zoh")
    assert ad.shape == (4, 4) and bd.shape == (4, 2)
    assert ad.dtype == np.float64 and bd.dtype == np.float64
    _assert_close(ad, ref.A)
    _assert_close(bd, ref.B)


def test_discretize_matches_scipy_cont2discrete():
    ad, bd = discretize(NOMINAL, 0.01)
    ref = cont2discrete(state_space(NOMINAL), 0.01, method="zoh")
    _assert_close(ad, ref[0])
    _assert_close(bd, ref[1])


def test_zoh_coefficients_are_continuous_across_the_series_switch():
    # the closed form and the Taylor series meet at |a T| = 0.1
    for a in (0.1 - 1e-12, 0.1 + 1e-12, -0.1 + 1e-12, -0.1 - 1e-12):
        e, beta, gamma = _zoh_coefficients(a, 1.0)
        assert e == pytest.approx(np.exp(-a), rel=1e-15)
        assert beta == pytest.approx((1 - np.exp(-a)) / a, rel=1e-13)
        # gamma in extended precision: (a - 1 + exp(-a)) / a^2 from its series
        terms = [(-a) ** n / np.prod(np.arange(1, n + 3, dtype=float)) for n in range(20)]
        assert gamma == pytest.approx(sum(terms), rel=1e-14)
    assert _zoh_coefficients(0.0, 0.3) == (1.0, 0.3, pytest.approx(0.045, rel=1e-15))


_finite = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)
# scipy's expm (the oracle) loses entries next to tiny ones such as 1e-300: keep |a| >= 1e-10 or 0
# here, and test the tiny rates against the undamped limit below.
_rate = st.one_of(st.floats(-2.0, 60.0), st.floats(-1e-6, 1e-6), st.just(0.0)).filter(
    lambda a: a == 0.0 or abs(a) >= 1e-10
)


@settings(max_examples=60, deadline=None)
@given(
    ks=st.lists(_finite, min_size=4, max_size=4),
    a_p=_rate,
    a_y=_rate,
    ts=st.floats(1e-4, 0.2),
)
def test_discretize_batch_agrees_with_the_oracle(ks, a_p, a_y, ts):
    models = np.array([[*ks, a_p, a_y], [*ks[::-1], a_y, a_p]])
    ad, bd = discretize_batch(models, ts)
    ad_ref, bd_ref = zoh_discretize_oracle(models, ts)
    assert ad.shape == (2, 4, 4) and bd.shape == (2, 4, 2)
    _assert_close(ad, ad_ref)
    _assert_close(bd, bd_ref)


@pytest.mark.parametrize("tiny", [1e-300, -1e-300, 5e-324, 1e-14])
def test_tiny_damping_rates_give_the_undamped_limit(tiny):
    ad, bd = discretize(LinearModel(1.0, 2.0, 3.0, 4.0, tiny, tiny), 0.125)
    ad0, bd0 = discretize(LinearModel(1.0, 2.0, 3.0, 4.0, 0.0, 0.0), 0.125)
    np.testing.assert_allclose(ad, ad0, rtol=1e-13, atol=0.0)
    np.testing.assert_allclose(bd, bd0, rtol=1e-13, atol=0.0)
    # the undamped axis: a double integrator
    np.testing.assert_array_equal(ad0[:2, 2:], 0.125 * np.eye(2))
    np.testing.assert_allclose(
        bd0, [[0.0078125, 0.015625], [0.0234375, 0.03125], [0.125, 0.25], [0.375, 0.5]], rtol=1e-15
    )


def test_discretize_batch_of_a_population_equals_one_by_one(rng):
    models = np.column_stack([rng.normal(size=(50, 4)), rng.uniform(0.0, 20.0, size=(50, 2))])
    ad, bd = discretize_batch(models, 0.01)
    for i in range(50):
        ad_i, bd_i = discretize(LinearModel(*models[i]), 0.01)
        np.testing.assert_array_equal(ad[i], ad_i)
        np.testing.assert_array_equal(bd[i], bd_i)


def test_discretize_batch_accepts_an_empty_population():
    ad, bd = discretize_batch(np.zeros((0, 6)), 0.01)
    assert ad.shape == (0, 4, 4) and bd.shape == (0, 4, 2)


@pytest.mark.parametrize("ts", [0.0, -0.01, float("nan"), float("inf"), "0.01", True])
def test_bad_sample_time_is_rejected(ts):
    with pytest.raises(ConfigError, match="Ts"):
        discretize(NOMINAL, ts)
    with pytest.raises(ConfigError, match="Ts"):
        discretize_batch(np.array([NOMINAL]), ts)


@pytest.mark.parametrize(
    ("models", "match"),
    [
        (np.zeros((3, 5)), "shape"),
        (np.zeros(6), "shape"),
        (np.array([[1, 2, 3, 4, np.nan, 6]]), "a_p"),
        ([["a"] * 6], "numeric"),
    ],
)
def test_bad_population_is_rejected(models, match):
    with pytest.raises(ConfigError, match=match):
        discretize_batch(models, 0.01)
