"""Quanser's FF+LQR+I baseline: the gain of docs/baseline.md, the control law, its limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoctl.control.lqr import LQR_Q, LQRI, LQRIState, care, lqr_gain, quanser_lqri
from evoctl.control.pid import gravity_ff_voltage
from evoctl.errors import ConfigError
from evoctl.models.linear import from_params
from evoctl.plants.heli2dof import HeliParams, hover_voltages
from evoctl.plants.sensors import Measurement
from tests.oracles import lqri_step_oracle

# docs/baseline.md (python-control lqr, Q = diag(200, 150, 100, 200, 50, 50), R = I).
K_PLANT_MD = np.array(
    [[18.94, 1.98, 7.49, 1.53, 7.03, 0.77], [-2.22, 19.45, -0.45, 11.90, -0.77, 7.03]]
)


def test_gain_matches_plant_md():
    # docs/baseline.md gives two decimals: 3 or 4 significant digits for each entry of size >= 1,
    # and 0.77 / -0.45 / -0.77 to two.
    k = lqr_gain(from_params(HeliParams()))
    assert k.shape == (2, 6)
    np.testing.assert_array_equal(np.round(k, 2), K_PLANT_MD)
    big = np.abs(K_PLANT_MD) >= 1.0
    np.testing.assert_allclose(k[big], K_PLANT_MD[big], rtol=5e-3)


def test_gain_solves_the_riccati_equation_of_the_augmented_model():
    import control

    from evoctl.models.linear import augmented

    a, b, _, _ = augmented(from_params(HeliParams()))
    k = lqr_gain(from_params(HeliParams()))
    # The closed loop A - B K is stable and K = R^-1 B' S with S from the Riccati equation.
    assert np.all(np.linalg.eigvals(a - b @ k).real < 0)
    s = control.care(a, b, np.diag(LQR_Q), np.eye(2))[0]
    np.testing.assert_allclose(k, b.T @ s, rtol=1e-8)


def test_one_step_by_hand():
    k = K_PLANT_MD
    ctl = LQRI(k, 0.01, gravity_ff=12.4, v0=(0.5, -1.0))
    ref = (math.radians(10), math.radians(30))
    meas = Measurement(0.1, 0.2, 0.05, -0.1)
    u = ctl.step(ref, meas)
    e = (ref[0] - 0.1, ref[1] - 0.2)
    x = np.array([e[0], e[1], -0.05, 0.1])
    want = k[:, :4] @ x + np.array([0.5, -1.0]) + np.array([12.4 * math.cos(ref[0]), 0.0])
    want_sat = np.clip(want, [-24, -15], [24, 15])
    np.testing.assert_allclose(u, want_sat, rtol=1e-14)
    # The integrators: v += T (K[:, 4:] e + (u_sat - u) / T_r), clamped to +-5 V.
    dv = k[:, 4:] @ np.array(e) + (want_sat - want) / 1.0
    v = np.clip(np.array([0.5, -1.0]) + 0.01 * dv, -5, 5)
    np.testing.assert_allclose(ctl.state().v, v, rtol=1e-14)


def test_outputs_stay_within_the_limits_and_integrators_within_the_clamp():
    ctl = quanser_lqri()
    for _ in range(2000):  # a large error held for 20 s: saturation and back-calculation
        u = ctl.step((0.5, 3.0), Measurement(-0.7, 0.0, 0.0, 0.0))
        assert -24.0 <= u[0] <= 24.0 and -15.0 <= u[1] <= 15.0
    v = ctl.state().v
    assert all(abs(x) <= 5.0 for x in v)


def test_faulty_readings_hold_the_last_output():
    ctl = quanser_lqri()
    u0 = ctl.step((0.0, 0.0), Measurement(0.0, 0.0, 0.0, 0.0))
    state = ctl.state()
    u = ctl.step((0.0, 0.0), Measurement(float("nan"), 0.0, 0.0, 0.0))
    np.testing.assert_array_equal(u, u0)
    assert ctl.state() == state
    with pytest.raises(ConfigError, match="four readings"):
        ctl.step((0.0, 0.0), (0.0, 0.0))


def test_integrators_for_the_hover_hold_it():
    p = HeliParams()
    ctl = quanser_lqri(p)
    hv = hover_voltages(p)
    ctl.reset(ctl.integrators_for(hv))
    u = ctl.step((0.0, 0.0), Measurement(0.0, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(u, hv, rtol=1e-12)
    assert ctl.gravity_ff == pytest.approx(gravity_ff_voltage(p))


@pytest.mark.parametrize(
    ("args", "kwargs"),
    [
        ((np.zeros((2, 5)),), {}),
        ((K_PLANT_MD, 0.0), {}),
        ((K_PLANT_MD,), {"integrator_limit": 0.0}),
        ((K_PLANT_MD,), {"reset_time": float("inf")}),
        ((K_PLANT_MD,), {"pitch_limits": (5.0, -5.0)}),
    ],
)
def test_bad_settings_are_rejected(args, kwargs):
    with pytest.raises(ConfigError):
        LQRI(*args, **kwargs)


def test_bad_weights_are_rejected():
    with pytest.raises(ConfigError, match="q must"):
        lqr_gain(from_params(HeliParams()), q=(1.0, 2.0))
    with pytest.raises(ConfigError, match="r must"):
        lqr_gain(from_params(HeliParams()), r=(0.0, 1.0))


def test_compiled_step_matches_the_oracle_bit_for_bit():
    # Random gains, limits and readings, with saturation, the integrator clamp and bad readings.
    rng = np.random.default_rng(11)
    for trial in range(20):
        k = rng.normal(0.0, 10.0, (2, 6))
        ts = float(rng.choice([0.001, 0.01, 0.02]))
        ff = float(rng.uniform(0.0, 15.0))
        lo = [-float(rng.uniform(5, 24)), -float(rng.uniform(5, 15))]
        hi = [float(rng.uniform(5, 24)), float(rng.uniform(5, 15))]
        vmax, tr = float(rng.uniform(0.5, 5.0)), float(rng.uniform(0.1, 2.0))
        ctl = LQRI(
            k, ts, gravity_ff=ff, pitch_limits=(lo[0], hi[0]), yaw_limits=(lo[1], hi[1]),
            integrator_limit=vmax, reset_time=tr,
        )  # fmt: skip
        v, u_last = [0.0, 0.0], [0.0, 0.0]
        for step in range(300):
            ref = rng.normal(0.0, 0.5, 2)
            meas = rng.normal(0.0, 0.5 if trial % 2 else 3.0, 4)
            if step % 37 == 5:
                meas[step % 4] = float("nan")
            if step % 53 == 7:
                ref[1] = float("inf")
            want = lqri_step_oracle(k, ts, ff, lo, hi, vmax, tr, v, u_last, ref, meas)
            got = ctl.step(ref, meas)
            assert got.tolist() == want
            assert ctl.state() == LQRIState(tuple(v), tuple(u_last))


@pytest.mark.parametrize("seed", range(6))
def test_riccati_solution_matches_scipy(seed):
    # Plants with every constant moved by up to +-30 %, and random weights.
    from scipy.linalg import solve_continuous_are

    from evoctl.models.linear import augmented

    rng = np.random.default_rng(seed)
    base = HeliParams()
    p = base._replace(**{f: getattr(base, f) * rng.uniform(0.7, 1.3) for f in base._fields})
    q = LQR_Q if seed == 0 else tuple(rng.uniform(1.0, 300.0, 6))
    r = (1.0, 1.0) if seed == 0 else tuple(rng.uniform(0.1, 10.0, 2))
    a, b, _, _ = augmented(from_params(p))
    want = solve_continuous_are(a, b, np.diag(q), np.diag(r))
    got = care(a, b, np.diag(q), np.diag(r))
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())
    k_want = np.linalg.solve(np.diag(r), b.T @ want)
    np.testing.assert_allclose(lqr_gain(from_params(p), q, r), k_want, rtol=1e-10, atol=1e-12)


def test_riccati_refuses_an_unstabilisable_pair():
    # The yaw integrator cannot be reached without any yaw input.
    a = np.zeros((2, 2))
    a[1, 0] = 1.0
    b = np.array([[1.0], [0.0]])
    b2 = np.zeros((2, 1))
    with pytest.raises(ConfigError, match="no LQR gain"):
        care(a, b2, np.eye(2), np.eye(1))
    assert np.all(np.linalg.eigvals(a - b @ (b.T @ care(a, b, np.eye(2), np.eye(1)))).real < 0)
