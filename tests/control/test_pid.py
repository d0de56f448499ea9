"""Tests of the discrete PID of eq. 6-8 (evoctl.control.pid and its kernel)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.control import _kernels
from evoctl.control.pid import (
    PID,
    PITCH_LIMIT_V,
    YAW_LIMIT_V,
    DecoupledGains,
    DecoupledPID,
    PIDGains,
    gravity_ff_voltage,
    integral_state_for,
)
from evoctl.errors import ConfigError
from evoctl.plants.heli2dof import HeliParams
from tests.oracles import pid_retune_oracle, pid_step_oracle

any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
moderate = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
errors = st.one_of(moderate, any_float, st.sampled_from([math.nan, math.inf, -math.inf]))


# --- worked by hand --------------------------------------------------------------------------


def test_sequence_worked_by_hand():
    # kp = 2, ki = 0.5, kd = 0.1, T = 0.1; errors 1, 0.5, -0.25, 0:
    # k=0: z=0,     D=0 (first sample)       u = 2 (1 + 0 + 0)             = 2
    # k=1: z=0.1,   D=(0.5-1)/0.1 = -5       u = 2 (0.5 + 0.05 - 0.5)      = 0.1
    # k=2: z=0.15,  D=(-0.25-0.5)/0.1 = -7.5 u = 2 (-0.25 + 0.075 - 0.75)  = -1.85
    # k=3: z=0.125, D=(0+0.25)/0.1 = 2.5     u = 2 (0 + 0.0625 + 0.25)     = 0.625
    pid = PID(PIDGains(2.0, 0.5, 0.1), 0.1, -100.0, 100.0)
    u = [pid.step(r, 0.0) for r in (1.0, 0.5, -0.25, 0.0)]
    assert u == pytest.approx([2.0, 0.1, -1.85, 0.625], abs=1e-12)
    assert pid.state().z == pytest.approx(0.125, abs=1e-15)


def test_sequence_worked_by_hand_with_saturation():
    # Same gains, limits +-1: k=0 saturates high with e > 0, so z is not integrated; k=2
    # saturates low with e < 0, again no integration.
    # k=0: v = 2                      -> u = 1,   z stays 0
    # k=1: v = 2 (0.5 + 0 - 0.5) = 0  -> u = 0,   z = 0.05
    # k=2: v = 2 (-0.25 + 0.025 - 0.75) = -1.95 -> u = -1, z stays 0.05
    # k=3: v = 2 (0 + 0.025 + 0.25) = 0.55
    pid = PID(PIDGains(2.0, 0.5, 0.1), 0.1, -1.0, 1.0)
    u = [pid.step(r, 0.0) for r in (1.0, 0.5, -0.25, 0.0)]
    assert u == pytest.approx([1.0, 0.0, -1.0, 0.55], abs=1e-12)
    assert pid.state().z == pytest.approx(0.05, abs=1e-15)


def test_error_is_reference_minus_measurement():
    a = PID(PIDGains(3.0, 0.0, 0.0), 0.01, -10.0, 10.0)
    assert a.step(0.5, 0.2) == pytest.approx(3.0 * 0.3)
    assert a.step(0.0, 0.2) == pytest.approx(-0.6)


def test_no_derivative_kick_on_first_sample():
    pid = PID(PIDGains(1.0, 0.0, 1.0), 0.01, -1e6, 1e6)
    assert pid.step(1.0, 0.0) == 1.0  # kd (e(0) - e(-1)) / T would be 100 with e(-1) = 0


def test_derivative_filter_is_first_order():
    # After a unit error step the filtered derivative is (1/(tf+T)) (tf/(tf+T))**j.
    T, tf = 0.01, 0.05
    pid = PID(PIDGains(1.0, 0.0, 1.0), T, -1e9, 1e9, tf=tf)
    pid.step(0.0, 0.0)
    alpha = tf / (tf + T)
    for j in range(20):
        u = pid.step(1.0, 0.0)
        assert u - 1.0 == pytest.approx(alpha**j / (tf + T), rel=1e-12)


# --- kernel against oracle, class against kernel -------------------------------------------


def _run_kernel_and_oracle(gains, es, T, lim, tf, ffs):
    s_k = np.zeros(_kernels.N_STATE)
    _kernels.pid_init(s_k, 0.3, lim[0], lim[1])
    s_o = s_k.tolist()
    for e, ff in zip(es, ffs, strict=True):
        u_k = _kernels.pid_step(s_k, *gains, e, T, lim[0], lim[1], tf, ff)
        u_o = pid_step_oracle(s_o, *gains, e, T, lim[0], lim[1], tf, ff)
        assert u_k == u_o
        assert np.array_equal(s_k, np.array(s_o))


@settings(max_examples=150, deadline=None)
@given(
    gains=st.tuples(moderate, moderate, moderate),
    es=st.lists(errors, min_size=1, max_size=40),
    tf=st.sampled_from([0.0, 0.003, 0.05]),
    ff=st.sampled_from([0.0, 1.5, math.nan]),
)
def test_kernel_matches_oracle(gains, es, tf, ff):
    ffs = [ff if i % 7 == 3 else 0.0 for i in range(len(es))]
    _run_kernel_and_oracle(gains, es, 0.01, (-24.0, 24.0), tf, ffs)


def test_kernel_matches_oracle_long_saturating_run(rng):
    es = list(rng.normal(0.0, 2.0, 3000))
    es[100] = math.nan
    es[101] = math.inf
    _run_kernel_and_oracle((20.0, 2.0, 0.3), es, 0.01, (-24.0, 24.0), 0.02, [0.0] * len(es))


@settings(max_examples=100, deadline=None)
@given(
    old=st.tuples(moderate, moderate, moderate),
    new=st.tuples(moderate, moderate, moderate),
    es=st.lists(moderate, min_size=1, max_size=10),
    e=errors,
    tf=st.sampled_from([0.0, 0.05]),
)
def test_retune_kernel_matches_oracle(old, new, es, e, tf):
    s_k = np.zeros(_kernels.N_STATE)
    _kernels.pid_init(s_k, 0.0, -24.0, 24.0)
    for x in es:
        _kernels.pid_step(s_k, *old, x, 0.01, -24.0, 24.0, tf, 0.0)
    s_o = s_k.tolist()
    r_k = _kernels.pid_retune(s_k, *old, *new, e, 0.01, -24.0, 24.0, tf, 0.0)
    r_o = pid_retune_oracle(s_o, old, new, e, 0.01, -24.0, 24.0, tf, 0.0)
    assert r_k == r_o
    assert np.array_equal(s_k, np.array(s_o))


def test_class_agrees_exactly_with_kernel(rng):
    gains = PIDGains(15.0, 1.2, 0.25)
    pid = PID(gains, 0.01, -24.0, 24.0, tf=0.01, z0=0.4)
    s = np.zeros(_kernels.N_STATE)
    _kernels.pid_init(s, 0.4, -24.0, 24.0)
    ref = rng.normal(0.0, 1.0, 500)
    meas = rng.normal(0.0, 1.0, 500)
    for r, y in zip(ref, meas, strict=True):
        u_kernel = _kernels.pid_step(s, *gains, r - y, 0.01, -24.0, 24.0, 0.01, 0.0)
        assert pid.step(r, y) == u_kernel
    assert np.array_equal(np.array(pid.state()[:4]), s[:4])


# --- properties: never a NaN, always within the limits ------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    gains=st.tuples(finite, finite, finite),
    meas=st.lists(any_float, min_size=1, max_size=30),
    ref=any_float,
    tf=st.sampled_from([0.0, 0.02]),
    ff=any_float,
)
def test_output_finite_and_within_limits(gains, meas, ref, tf, ff):
    pid = PID(PIDGains(*gains), 0.01, -15.0, 24.0, tf=tf)
    for y in meas:
        u = pid.step(ref, y, ff)
        assert math.isfinite(u)
        assert -15.0 <= u <= 24.0
        st_ = pid.state()
        assert all(math.isfinite(v) for v in st_[:4])


@settings(max_examples=100, deadline=None)
@given(
    pitch=st.tuples(finite, finite, finite),
    yaw=st.tuples(finite, finite, finite),
    meas=st.lists(st.tuples(any_float, any_float), min_size=1, max_size=20),
    ref=st.tuples(any_float, any_float),
)
def test_decoupled_output_finite_and_within_limits(pitch, yaw, meas, ref):
    pid = DecoupledPID(DecoupledGains(PIDGains(*pitch), PIDGains(*yaw)), gravity_ff=12.4)
    for y in meas:
        u = pid.step(ref, y)
        assert u.shape == (2,)
        assert np.all(np.isfinite(u))
        assert -PITCH_LIMIT_V <= u[0] <= PITCH_LIMIT_V
        assert -YAW_LIMIT_V <= u[1] <= YAW_LIMIT_V


def test_nan_measurement_holds_last_output_and_state():
    pid = PID(PIDGains(10.0, 1.0, 0.2), 0.01, -24.0, 24.0)
    for y in (0.0, 0.05, 0.1):
        u_good = pid.step(0.5, y)
    before = pid.state()
    for bad in (math.nan, math.inf, -math.inf):
        assert pid.step(0.5, bad) == u_good
        assert pid.state().z == before.z
    # The next good sample is computed without a derivative over the gap.
    u = pid.step(0.5, 0.1)
    assert u == pytest.approx(10.0 * (0.4 + 1.0 * before.z))


def test_hold_before_first_good_sample_is_zero_clipped():
    assert PID(PIDGains(1.0, 1.0, 0.0), 0.01, -24.0, 24.0).step(0.0, math.nan) == 0.0
    assert PID(PIDGains(1.0, 1.0, 0.0), 0.01, 2.0, 24.0).step(0.0, math.nan) == 2.0


# --- anti-windup -----------------------------------------------------------------------------


def test_integral_does_not_wind_up_while_saturated():
    # The plant is stuck (the helicopter on its stop): the error stays at 0.7 rad for 30 s and
    # the output reaches the limit after a while. Without anti-windup z would reach 21 rad s, an
    # integral of 420 V; here the integration stops as soon as the output saturates, so the
    # integral voltage stays at about 24 - kp e = 10 V, and the output leaves saturation at the
    # first sample where the error changes sign.
    gains = PIDGains(20.0, 1.0, 0.0)
    pid = PID(gains, 0.01, -24.0, 24.0)
    u = [pid.step(0.7, 0.0) for _ in range(3000)]
    assert u[0] == pytest.approx(14.0)
    assert all(v == 24.0 for v in u[1000:])
    integral = gains.kp * gains.ki * pid.state().z
    assert integral <= 24.0 - 20.0 * 0.7 + 20.0 * 0.01 * 0.7 + 1e-9
    assert pid.step(0.0, 0.3) == pytest.approx(20.0 * -0.3 + integral)


def test_integral_voltage_clamped_to_limits_when_preloaded_too_high():
    pid = PID(PIDGains(2.0, 1.0, 0.0), 0.01, -24.0, 24.0, z0=100.0)
    pid.step(0.0, 0.0)
    assert 2.0 * 1.0 * pid.state().z == pytest.approx(24.0)


# --- bumpless gain changes -------------------------------------------------------------------


@pytest.mark.parametrize("tf", [0.0, 0.03])
@pytest.mark.parametrize(
    ("old", "new"),
    [
        (PIDGains(10.0, 1.0, 0.2), PIDGains(25.0, 0.4, 0.05)),
        (PIDGains(10.0, 1.0, 0.2), PIDGains(3.0, 5.0, 0.5)),
        (PIDGains(40.0, 2.0, 0.3), PIDGains(15.0, 1.0, 0.1)),
    ],
)
def test_set_gains_is_bumpless_at_the_switch_sample(rng, old, new, tf):
    errs = list(0.3 * np.sin(np.arange(200) * 0.05) + rng.normal(0.0, 0.01, 200))
    switch = 120
    pid = PID(old, 0.01, -24.0, 24.0, tf=tf)
    old_only = PID(old, 0.01, -24.0, 24.0, tf=tf)
    u_new, u_old = [], []
    after_switch = None
    for k, e in enumerate(errs):
        if k == switch:
            pid.set_gains(new)
            assert pid.gains == new
        u_new.append(pid.step(e, 0.0))
        u_old.append(old_only.step(e, 0.0))
        if k == switch:
            after_switch = np.array([float(v) for v in pid.state()])
    assert u_new[:switch] == u_old[:switch]
    # At the switch sample the output is what the old gains would give ...
    assert u_new[switch] == pytest.approx(u_old[switch], abs=1e-9)
    # ... and from the next sample on it follows the new gains' law from the corrected state.
    s = after_switch
    for k in range(switch + 1, len(errs)):
        assert u_new[k] == _kernels.pid_step(s, *new, errs[k], 0.01, -24.0, 24.0, tf, 0.0)
    assert u_new[switch + 1] != pytest.approx(u_old[switch + 1], abs=1e-6)


def test_set_gains_bumpless_when_saturated():
    pid = PID(PIDGains(50.0, 1.0, 0.1), 0.01, -24.0, 24.0)
    for _ in range(50):
        pid.step(1.0, 0.0)
    pid.set_gains(PIDGains(10.0, 1.0, 0.1))
    # The old output was the limit; the integral is set so that the new output is the limit too.
    assert pid.step(1.0, 0.0) == pytest.approx(24.0, abs=1e-9)


def test_set_gains_with_ki_zero_jumps_to_new_pd_output():
    pid = PID(PIDGains(10.0, 2.0, 0.0), 0.01, -24.0, 24.0)
    for _ in range(100):
        pid.step(0.1, 0.0)
    z = pid.state().z
    pid.set_gains(PIDGains(10.0, 0.0, 0.0))
    assert pid.step(0.1, 0.0) == pytest.approx(10.0 * 0.1)
    assert pid.state().z == z  # frozen while ki == 0


def test_set_gains_before_first_sample_takes_effect_directly():
    pid = PID(PIDGains(10.0, 1.0, 0.0), 0.01, -24.0, 24.0, z0=0.5)
    pid.set_gains(PIDGains(4.0, 2.0, 0.0))
    assert pid.state().z == 0.5
    assert pid.step(0.1, 0.0) == pytest.approx(4.0 * (0.1 + 2.0 * 0.5))


def test_set_gains_waits_for_a_good_sample():
    pid = PID(PIDGains(10.0, 1.0, 0.0), 0.01, -24.0, 24.0)
    pid.step(0.1, 0.0)
    u_last = pid.step(0.1, 0.0)
    pid.set_gains(PIDGains(20.0, 1.0, 0.0))
    assert pid.step(0.1, math.nan) == u_last  # fault: hold, switch postponed
    assert pid.step(0.1, 0.0) == pytest.approx(u_last + 10.0 * 0.1 * 0.01, abs=1e-9)


# --- gravity: the integral carries the hover voltage ---------------------------------------


def _fly_pitch(pid: PID, params: HeliParams, ff_amplitude: float, seconds: float):
    """Euler-integrate the pitch axis alone (no yaw coupling) at 1 kHz with the PID at 100 Hz."""
    j_tp = params.J_eq_p + params.m_heli * params.l_cm**2
    theta, rate = math.radians(-40.5), 0.0  # resting on the lower stop
    theta_min = theta
    ref = 0.0
    u = 0.0
    for k in range(int(seconds * 1000)):
        if k % 10 == 0:
            u = pid.step(ref, theta, ff_amplitude * math.cos(ref))
        acc = (
            params.K_pp * u
            - params.B_p * rate
            - params.m_heli * params.g * params.l_cm * math.cos(theta)
        ) / j_tp
        rate += 1e-3 * acc
        theta += 1e-3 * rate
        if theta < theta_min and rate < 0.0:  # inelastic lower stop
            theta, rate = theta_min, 0.0
    return theta


def test_integral_carries_hover_voltage_after_take_off():
    params = HeliParams()
    gains = PIDGains(20.0, 1.0, 0.2)
    pid = PID(gains, 0.01, -PITCH_LIMIT_V, PITCH_LIMIT_V)
    theta = _fly_pitch(pid, params, 0.0, 25.0)
    assert abs(math.degrees(theta)) < 0.1
    hover = gravity_ff_voltage(params)
    assert gains.kp * gains.ki * pid.state().z == pytest.approx(hover, rel=0.01)


def test_with_gravity_feedforward_integral_stays_small():
    params = HeliParams()
    gains = PIDGains(20.0, 1.0, 0.2)
    pid = PID(gains, 0.01, -PITCH_LIMIT_V, PITCH_LIMIT_V)
    theta = _fly_pitch(pid, params, gravity_ff_voltage(params), 25.0)
    assert abs(math.degrees(theta)) < 0.1
    assert abs(gains.kp * gains.ki * pid.state().z) < 0.1


def test_preloaded_integral_gives_hover_voltage_at_once():
    gains = PIDGains(20.0, 1.0, 0.2)
    z0 = integral_state_for(gains, 12.53)
    pid = PID(gains, 0.01, -24.0, 24.0, z0=z0)
    assert pid.step(0.0, 0.0) == pytest.approx(12.53)
    with pytest.raises(ConfigError, match="kp \\* ki"):
        integral_state_for(PIDGains(20.0, 0.0, 0.2), 12.53)


def test_gravity_ff_voltage_default_plant():
    p = HeliParams()
    assert gravity_ff_voltage(p) == pytest.approx(p.m_heli * p.g * p.l_cm / p.K_pp)
    assert 12.0 < gravity_ff_voltage(p) < 12.6


# --- the decoupled pair ------------------------------------------------------------------------


def test_decoupled_axes_are_independent_and_limited():
    gains = DecoupledGains(PIDGains(30.0, 0.0, 0.0), PIDGains(30.0, 0.0, 0.0))
    pid = DecoupledPID(gains)
    assert pid.Ts == 0.01
    u = pid.step([2.0, -2.0], [0.0, 0.0])
    assert u.tolist() == [PITCH_LIMIT_V, -YAW_LIMIT_V]
    single = PID(PIDGains(30.0, 0.0, 0.0), 0.01, -24.0, 24.0)
    u = pid.step([0.1, 0.3], [0.05, 0.0])
    assert u[0] == single.step(0.1, 0.05)
    assert u[1] == pytest.approx(9.0)


def test_decoupled_gravity_feedforward_on_pitch_only():
    gains = DecoupledGains(PIDGains(1.0, 0.0, 0.0), PIDGains(1.0, 0.0, 0.0))
    pid = DecoupledPID(gains, gravity_ff=12.0)
    u = pid.step([0.5, 0.0], [0.5, 0.0])
    assert u[0] == pytest.approx(12.0 * math.cos(0.5))
    assert u[1] == 0.0


def test_decoupled_reset_set_gains_and_state():
    gains = DecoupledGains(PIDGains(10.0, 1.0, 0.1), PIDGains(8.0, 0.5, 0.2))
    pid = DecoupledPID(gains, z0=(1.0, -0.5))
    assert pid.state().pitch.z == 1.0
    assert pid.state().yaw.z == -0.5
    pid.step([0.1, 0.1], [0.0, 0.0])
    new = DecoupledGains(PIDGains(12.0, 1.0, 0.1), PIDGains(9.0, 0.5, 0.2))
    pid.set_gains(new)
    assert pid.gains == new
    pid.reset(z0=(0.0, 0.0))
    assert not pid.state().pitch.primed
    assert pid.state().yaw.z == 0.0


# --- validation --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"gains": PIDGains(math.nan, 1.0, 0.0)}, "gains.kp"),
        ({"gains": PIDGains(1.0, math.inf, 0.0)}, "gains.ki"),
        ({"gains": PIDGains(1.0, 1.0, "x")}, "gains.kd"),  # type: ignore[arg-type]
        ({"Ts": 0.0}, "Ts"),
        ({"Ts": math.nan}, "Ts"),
        ({"u_min": 5.0, "u_max": 5.0}, "u_min"),
        ({"u_max": math.inf}, "u_max"),
        ({"tf": -0.1}, "tf"),
        ({"z0": math.nan}, "z0"),
    ],
)
def test_pid_rejects_bad_arguments(kwargs, field):
    args = {"gains": PIDGains(1.0, 1.0, 0.0), "Ts": 0.01, "u_min": -1.0, "u_max": 1.0}
    args.update(kwargs)
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        PID(**args)


def test_set_gains_rejects_non_finite_and_keeps_old():
    pid = PID(PIDGains(1.0, 1.0, 0.0), 0.01, -1.0, 1.0)
    with pytest.raises(ConfigError, match="gains.kd"):
        pid.set_gains(PIDGains(1.0, 1.0, math.nan))
    assert pid.gains == PIDGains(1.0, 1.0, 0.0)


def test_decoupled_rejects_bad_arguments():
    gains = DecoupledGains(PIDGains(1.0, 1.0, 0.0), PIDGains(1.0, 1.0, 0.0))
    with pytest.raises(ConfigError, match="yaw.ki"):
        DecoupledPID(DecoupledGains(PIDGains(1.0, 1.0, 0.0), PIDGains(1.0, math.nan, 0.0)))
    with pytest.raises(ConfigError, match="pitch_limits"):
        DecoupledPID(gains, pitch_limits=(1.0,))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="gravity_ff"):
        DecoupledPID(gains, gravity_ff=math.nan)
    with pytest.raises(ConfigError, match="DecoupledGains"):
        DecoupledPID(PIDGains(1.0, 1.0, 0.0))  # type: ignore[arg-type]


def test_repr_round_trips():
    pid = PID(PIDGains(1.5, 0.25, 0.125), 0.01, -24.0, 24.0, tf=0.02)
    again = eval(repr(pid), {"PID": PID, "PIDGains": PIDGains})
    assert again.gains == pid.gains and again.limits == pid.limits and again.tf == pid.tf
