"""Validation of a gain set before it goes live: poles with a margin, hysteresis, bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoctl.control.closed_loop import ReferenceScenario, itae, simulate_closed_loop
from evoctl.control.tune import DEFAULT_BOUNDS
from evoctl.control.validate import (
    DEFAULT_VALIDATION,
    ValidationConfig,
    closed_loop_matrix,
    max_pole_modulus,
    validate_candidate,
)
from evoctl.errors import ConfigError
from evoctl.models.linear import from_params
from evoctl.plants.heli2dof import HeliParams

MODEL = from_params(HeliParams())
GOOD = np.array([300.0, 3.0, 0.04, 250.0, 3.0, 0.08])
BOUNDS = np.array(DEFAULT_BOUNDS)


@pytest.mark.parametrize(
    ("gains", "tf"),
    [
        (GOOD, (0.0, 0.0)),
        (np.array([20.0, 0.4, 0.4, 20.0, 0.0, 0.6]), (0.0, 0.05)),  # yaw without integral
        (np.array([5.0, 1.0, 0.0, 8.0, 0.5, 0.3]), (0.01, 0.02)),
    ],
)
def test_closed_loop_matrix_reproduces_the_unsaturated_simulation(gains, tf):
    # Tiny steps and limits far away: the simulated loop is linear, X[k+1] = M X[k] exactly.
    step = 1e-4
    sc = ReferenceScenario(
        pitch_step=step, yaw_step=step, trim=(0.0, 0.0), pitch_limits=(-1e6, 1e6),
        yaw_limits=(-1e6, 1e6), tf=tf, disturbance=(0.0, 0.0), push=(0.0, 0.0), n_steps=300,
        quantization=(0.0, 0.0), noise_std=(0.0, 0.0),  # exact angles: a linear loop
    )  # fmt: skip
    run = simulate_closed_loop(gains, MODEL, sc)
    m = closed_loop_matrix(gains, MODEL, sc.ts, tf)
    x = np.zeros(m.shape[0])
    x[:2] = -step  # deviation from the new reference; e(-1) = 0, z = 0, d = 0
    for k in range(sc.n_steps):
        np.testing.assert_allclose(x[:2] + step, run.states[k, :2], rtol=0, atol=1e-12 * step)
        x = m @ x


def test_poles_of_a_good_and_of_an_unstable_gain_set():
    assert max_pole_modulus(GOOD, MODEL, 0.01) < 0.995
    unstable = np.array([-20.0, 0.4, 0.4, 20.0, 0.4, 0.6])
    assert max_pole_modulus(unstable, MODEL, 0.01) > 1.0


def test_an_axis_without_integral_has_no_spurious_pole_on_the_unit_circle():
    pd_only = GOOD.copy()
    pd_only[[1, 4]] = 0.0
    assert max_pole_modulus(pd_only, MODEL, 0.01) < 0.995


def test_a_good_candidate_passes():
    v = validate_candidate(GOOD, itae(GOOD, MODEL)[0], MODEL, ts=0.01, bounds=BOUNDS)
    assert v.passed and v.reasons == ()
    assert v.live_itae is None and v.improvement is None
    assert 0.0 < v.max_pole_modulus < 0.995


def test_an_unstable_candidate_fails_poles_and_divergence():
    bad = np.array([-20.0, 0.4, 0.4, 20.0, 0.4, 0.6])
    b = BOUNDS.copy()
    b[0, 0] = -100.0
    f = itae(bad, MODEL)[0]
    assert math.isfinite(f)
    v = validate_candidate(bad, f, MODEL, ts=0.01, bounds=b)
    assert not v.passed
    assert any("pole" in r for r in v.reasons)
    assert any("diverged" in r for r in v.reasons)


def test_hysteresis_needs_a_clear_improvement():
    f = itae(GOOD, MODEL)[0]
    v = validate_candidate(GOOD, f, MODEL, ts=0.01, bounds=BOUNDS, live_itae=1.03 * f)
    assert not v.passed and "does not beat" in v.reasons[0]
    assert v.improvement == pytest.approx(1 - 1 / 1.03)
    v = validate_candidate(GOOD, f, MODEL, ts=0.01, bounds=BOUNDS, live_itae=1.2 * f)
    assert v.passed and v.improvement == pytest.approx(1 - 1 / 1.2)
    strict = ValidationConfig(min_improvement=0.5)
    v = validate_candidate(GOOD, f, MODEL, ts=0.01, bounds=BOUNDS, live_itae=1.2 * f,
                           config=strict)  # fmt: skip
    assert not v.passed


def test_out_of_bounds_and_non_finite_gains_fail():
    out = GOOD.copy()
    out[3] = 400.0
    v = validate_candidate(out, 1.0, MODEL, ts=0.01, bounds=BOUNDS)
    assert not v.passed and "yaw.kp" in v.reasons[0]
    nan = GOOD.copy()
    nan[2] = np.nan
    v = validate_candidate(nan, 1.0, MODEL, ts=0.01, bounds=BOUNDS)
    assert not v.passed and "finite" in v.reasons[0] and math.isnan(v.max_pole_modulus)
    assert v.as_dict()["max_pole_modulus"] is None


def test_the_margin_is_a_setting():
    f = itae(GOOD, MODEL)[0]
    pole = max_pole_modulus(GOOD, MODEL, 0.01)
    tight = ValidationConfig(pole_margin=pole * 0.999)
    assert not validate_candidate(GOOD, f, MODEL, ts=0.01, bounds=BOUNDS, config=tight).passed
    assert DEFAULT_VALIDATION.pole_margin == 0.995


@pytest.mark.parametrize(
    "kwargs",
    [
        {"pole_margin": 0.0},
        {"pole_margin": 1.5},
        {"min_improvement": 1.0},
        {"min_improvement": -0.1},
    ],  # fmt: skip
)
def test_bad_validation_config(kwargs):
    with pytest.raises(ConfigError):
        ValidationConfig(**kwargs)


def test_bad_shapes_are_rejected():
    with pytest.raises(ConfigError, match="shape"):
        validate_candidate(GOOD[:5], 1.0, MODEL, ts=0.01, bounds=BOUNDS)
    with pytest.raises(ConfigError, match="one gain set"):
        closed_loop_matrix(np.zeros((2, 6)), MODEL, 0.01)
