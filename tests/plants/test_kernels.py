"""The compiled plant kernels against their plain-Python oracles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoctl.plants import _kernels
from evoctl.plants.heli2dof import (
    THETA_MAX,
    THETA_MIN,
    V_P_MAX,
    V_Y_MAX,
    HeliParams,
    get_params,
    params_array,
    simulate,
)
from evoctl.plants.sensors import velocity_filter_coefficients
from tests.oracles import (
    encoder_oracle,
    heli_rhs_oracle,
    heli_simulate_oracle,
    velocity_filter_oracle,
)

P = get_params()


def test_rhs_kernel_matches_oracle(rng: np.random.Generator) -> None:
    p = params_array(P)
    for _ in range(100):
        x = rng.uniform(-2, 2, 4)
        u = rng.uniform(-24, 24, 2)
        tau = rng.uniform(-1, 1, 2)
        got = _kernels.derivatives(x, u, p, tau)
        assert np.allclose(got, heli_rhs_oracle(x, u, P, tau), rtol=1e-14, atol=1e-14)


def _random_run(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Irregular time stamps and voltages that visit both stops, with a few non-finite values."""
    t = np.cumsum(rng.uniform(0.004, 0.02, n))
    levels = rng.choice([0.0, 8.0, 12.5, 24.0, 40.0], size=n // 25 + 1)
    v_p = np.repeat(levels, 25)[:n] + rng.normal(0, 0.5, n)
    v_y = rng.uniform(-20, 20, n)
    u = np.column_stack([v_p, v_y])
    u[rng.integers(0, n, 3), 0] = np.nan
    u[rng.integers(0, n, 2), 1] = np.inf
    tau = np.column_stack([rng.normal(0, 0.3, n), rng.normal(0, 0.05, n)])
    return t, u, tau


@pytest.mark.parametrize("lag", [0.0, 0.04])
def test_simulate_kernel_matches_oracle(rng: np.random.Generator, lag: float) -> None:
    t, u, tau = _random_run(rng, 250)
    weak = P._replace(K_pp=0.15, B_y=0.2)
    switch = float(t[120])
    got = simulate(
        P,
        t,
        u,
        tau=tau,
        dt=2e-3,
        motor_lag_tau=lag or None,
        param_schedule=[(switch, weak)],
    )
    p_index = [0 if tk < switch else 1 for tk in t]
    states, applied, bad = heli_simulate_oracle(
        [P, weak],
        p_index,
        t,
        u,
        tau,
        2e-3,
        lag,
        [THETA_MIN, 0.0, 0.0, 0.0],
        THETA_MIN,
        THETA_MAX,
        (V_P_MAX, V_Y_MAX),
    )
    assert got.nonfinite_inputs == bad
    assert np.array_equal(got.applied, np.array(applied))
    assert np.allclose(got.states, np.array(states), rtol=1e-12, atol=1e-12)
    # the run did visit both stops and fly in between
    assert (got.states[:, 0] == THETA_MIN).any() and (got.states[:, 0] == THETA_MAX).any()
    assert ((got.states[:, 0] > THETA_MIN) & (got.states[:, 0] < THETA_MAX)).any()


def test_quantize_kernel_matches_oracle(rng: np.random.Generator) -> None:
    ref = -0.7068583470577035
    for counts in (4096, 8192):
        res = 2 * math.pi / counts
        for angle in rng.uniform(-3, 3, 200):
            assert _kernels.quantize(angle, ref, res) == pytest.approx(
                encoder_oracle(angle, ref, counts), abs=1e-15
            )
        assert _kernels.quantize(ref, ref, res) == ref
    assert _kernels.quantize(0.123, 0.0, 0.0) == 0.123


def test_sensor_kernel_matches_oracle(rng: np.random.Generator) -> None:
    """sample_sensors (direct form II transposed) against the direct form I difference equation."""
    b, a = velocity_filter_coefficients(0.01)
    coef = np.array([b[0], b[1], b[2], a[1], a[2]])
    ref = (0.3, -1.0)
    res = (2 * math.pi / 4096, 2 * math.pi / 8192)
    s = np.array([ref[0], ref[1], res[0], res[1], 0.0, 0.0, 0.0, 0.0])
    w = np.zeros(8)
    y = np.zeros(4)
    angles = np.cumsum(rng.normal(0, 0.02, (300, 2)), axis=0) + ref
    noise = rng.normal(0, 1e-3, (300, 2))
    out = []
    for k in range(300):
        w[0], w[1] = angles[k]
        _kernels.sample_sensors(w, s, coef, noise[k, 0], noise[k, 1], y)
        out.append(y.copy())
    out = np.array(out)
    for j in range(2):
        measured = [
            encoder_oracle(v, ref[j], (4096, 8192)[j]) + noise[k, j]
            for k, v in enumerate(angles[:, j])
        ]
        assert np.allclose(out[:, j], measured, rtol=0, atol=1e-15)
        rates = velocity_filter_oracle([m - ref[j] for m in measured], b, a)
        assert np.allclose(out[:, 2 + j], rates, rtol=1e-11, atol=1e-11)


def test_params_array_order() -> None:
    p = HeliParams(*range(1, 12))
    assert params_array(p).tolist() == [float(v) for v in range(1, 12)]
