"""The nonlinear helicopter: reference values, physics against solve_ivp, signs, stops, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from evoctl.errors import ConfigError
from evoctl.models import from_params
from evoctl.plants.heli2dof import (
    PRESETS,
    THETA_MAX,
    THETA_MIN,
    V_P_MAX,
    V_Y_MAX,
    Heli2DOF,
    HeliParams,
    derivatives,
    get_params,
    hover_voltages,
    simulate,
)
from evoctl.plants.sensors import IDEAL_SENSORS
from tests.oracles import heli_rhs_oracle

P = get_params()


def agrees(value: float, published: str) -> bool:
    """``value`` rounds to ``published`` (within half a unit of its last digit)."""
    decimals = len(published.split(".")[1]) if "." in published else 0
    return abs(value - float(published)) <= 0.5 * 10.0**-decimals * (1 + 1e-9)


# --- reference values (docs/plant.md, "Linear model" and "Parameters") ----------------------


@pytest.mark.parametrize(
    ("name", "published"),
    [
        ("k11", "2.3613"),
        ("k12", "0.07871"),
        ("k21", "0.24015"),
        ("k22", "0.78955"),
        ("a_p", "9.2602"),
        ("a_y", "3.4872"),
    ],
)
def test_linear_coefficients_match_plant_md(name: str, published: str) -> None:
    value = getattr(from_params(P), name)
    assert agrees(value, published), (name, value, published)
    # and to 4 significant digits
    assert float(f"{value:.4g}") == float(f"{float(published):.4g}")


def test_linear_coefficients_follow_their_definitions() -> None:
    p = get_params("reidentified")
    c = from_params(p)
    j_tp = p.J_eq_p + p.m_heli * p.l_cm**2
    j_ty = p.J_eq_y + p.m_heli * p.l_cm**2
    assert c.k11 == pytest.approx(p.K_pp / j_tp, rel=1e-15)
    assert c.k12 == pytest.approx(p.K_py / j_tp, rel=1e-15)
    assert c.k21 == pytest.approx(p.K_yp / j_ty, rel=1e-15)
    assert c.k22 == pytest.approx(p.K_yy / j_ty, rel=1e-15)
    assert c.a_p == pytest.approx(p.B_p / j_tp, rel=1e-15)
    assert c.a_y == pytest.approx(p.B_y / j_ty, rel=1e-15)


def test_hover_voltages_match_plant_md() -> None:
    h = hover_voltages(P)
    assert agrees(h.v_pitch, "12.53")
    assert agrees(h.v_yaw, "-3.81")


@pytest.mark.parametrize("preset", sorted(PRESETS))
@pytest.mark.parametrize("theta", [0.0, -0.4, 0.3])
def test_hover_voltages_are_an_equilibrium(preset: str, theta: float) -> None:
    p = get_params(preset)
    h = hover_voltages(p, theta)
    xdot = derivatives([theta, 1.0, 0.0, 0.0], [h.v_pitch, h.v_yaw], p)
    assert np.allclose(xdot, 0.0, atol=1e-13)


def test_hover_voltages_reject_singular_balances() -> None:
    with pytest.raises(ConfigError, match="undefined"):
        hover_voltages(get_params(K_py=0.0816, K_yp=0.18))  # K_pp K_yy = K_py K_yp
    with pytest.raises(ConfigError, match="theta"):
        hover_voltages(P, math.nan)


def test_presets_are_valid_and_flyable() -> None:
    assert "quanser-2006" in PRESETS and PRESETS["quanser-2006"] == HeliParams()
    for name in PRESETS:
        p = get_params(name)
        h = hover_voltages(p)
        assert 0.0 < h.v_pitch < V_P_MAX and abs(h.v_yaw) < V_Y_MAX
    re = get_params("reidentified")
    assert re.K_pp <= P.K_pp / 3 and re.B_p <= P.B_p / 3 and re.K_yy <= P.K_yy / 3


def test_get_params_overrides() -> None:
    p = get_params("reidentified", K_pp=0.06)
    assert p.K_pp == 0.06 and p.B_p == PRESETS["reidentified"].B_p
    with pytest.raises(ConfigError, match="allowed"):
        get_params("nope")
    with pytest.raises(ConfigError, match="allowed"):
        get_params(K_xx=1.0)


# --- the right-hand side -----------------------------------------------------------------------


def test_derivatives_match_oracle(rng: np.random.Generator) -> None:
    for _ in range(200):
        x = rng.uniform([-1.2, -10, -5, -5], [1.2, 10, 5, 5])
        u = rng.uniform(-30, 30, size=2)
        tau = rng.uniform(-1, 1, size=2)
        p = HeliParams(*(v * rng.uniform(0.5, 2.0) for v in P))
        got = derivatives(x, u, p, tau)
        assert got.shape == (4,) and got.dtype == np.float64
        assert np.allclose(got, heli_rhs_oracle(x, u, p, tau), rtol=1e-13, atol=1e-13)


def test_derivatives_defaults_and_no_limits() -> None:
    x = np.array([0.1, 0.0, 0.2, -0.3])
    assert np.array_equal(derivatives(x, [1.0, 2.0], P), derivatives(x, [1.0, 2.0], P, [0, 0]))
    # derivatives is the free rhs: no saturation, no stop
    big = derivatives(x, [100.0, 0.0], P)
    assert big[2] > derivatives(x, [V_P_MAX, 0.0], P)[2]
    below = derivatives([THETA_MIN - 0.1, 0, -1.0, 0], [0.0, 0.0], P)
    assert below[0] == -1.0 and below[2] < 0.0


def test_derivatives_validates_shapes() -> None:
    with pytest.raises(ConfigError, match="x must have shape"):
        derivatives([0.0, 0.0, 0.0], [0.0, 0.0], P)
    with pytest.raises(ConfigError, match="u must have shape"):
        derivatives([0.0] * 4, [0.0], P)
    with pytest.raises(ConfigError, match="tau must have shape"):
        derivatives([0.0] * 4, [0.0, 0.0], P, [0.0])


# --- RK4 against an adaptive reference solver ----------------------------------------------------


def _reference_free(p: HeliParams, t: np.ndarray, u: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """solve_ivp (DOP853) interval by interval over the zero-order-held inputs, no stops."""
    xs = [x0]
    x = x0
    for k in range(len(t) - 1):
        sol = solve_ivp(
            lambda _t, y, k=k: derivatives(y, u[k], p),
            (t[k], t[k + 1]),
            x,
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
        )
        x = sol.y[:, -1]
        xs.append(x)
    return np.array(xs)


def _reference_takeoff(p: HeliParams, t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """solve_ivp from rest on the lower stop: yaw alone while the pitch rests, then free flight.

    The rest phase ends where the pitch acceleration of the free equations turns positive (an
    event); the inputs must not bring the pitch back to a stop.
    """
    x = np.array([THETA_MIN, 0.0, 0.0, 0.0])
    on_stop = True
    xs = [x]
    for k in range(len(t) - 1):
        t0, t1 = t[k], t[k + 1]
        if on_stop and derivatives(x, u[k], p)[2] > 0.0:
            on_stop = False
        if on_stop:

            def lift(_t, y, k=k):
                return derivatives([THETA_MIN, y[0], 0.0, y[1]], u[k], p)[2]

            lift.terminal = True
            lift.direction = 1.0
            sol = solve_ivp(
                lambda _t, y, k=k: derivatives([THETA_MIN, y[0], 0.0, y[1]], u[k], p)[[1, 3]],
                (t0, t1),
                x[[1, 3]],
                method="DOP853",
                rtol=1e-12,
                atol=1e-12,
                events=lift,
            )
            x = np.array([THETA_MIN, sol.y[0, -1], 0.0, sol.y[1, -1]])
            if sol.status == 1:
                on_stop = False
                t0 = sol.t_events[0][0]
        if not on_stop and t0 < t1:
            sol = solve_ivp(
                lambda _t, y, k=k: derivatives(y, u[k], p),
                (t0, t1),
                x,
                method="DOP853",
                rtol=1e-12,
                atol=1e-12,
            )
            x = sol.y[:, -1]
            assert THETA_MIN < x[0] < THETA_MAX
        xs.append(x)
    return np.array(xs)


def test_rk4_matches_solve_ivp_in_free_flight() -> None:
    ts = 0.01
    t = np.arange(1001) * ts  # 10 s
    u = np.column_stack(
        [11.0 + 1.0 * np.sin(2 * np.pi * 0.3 * t), -2.0 + 1.5 * np.sin(2 * np.pi * 0.2 * t)]
    )
    x0 = np.array([-0.45, 0.0, 0.0, 0.0])
    sim = simulate(P, t, u, x0=x0).states
    ref = _reference_free(P, t, u, x0)
    assert np.all(sim[:, 0] > THETA_MIN + 0.05) and np.all(sim[:, 0] < THETA_MAX - 0.05)
    assert np.max(np.abs(sim[:, 0] - ref[:, 0])) < 1e-6
    assert np.max(np.abs(sim[:, 1] - ref[:, 1])) < 1e-6
    assert np.ptp(sim[:, 1]) > 0.5  # the yaw really moved


def test_rk4_matches_solve_ivp_through_takeoff() -> None:
    ts = 0.01
    t = np.arange(1001) * ts  # 10 s
    vp = np.minimum(11.5, 11.5 * t / 8.0)
    u = np.column_stack([vp, -0.9 * P.K_yp / P.K_yy * vp])
    sim = simulate(P, t, u).states
    ref = _reference_takeoff(P, t, u)
    rest = sim[:, 0] == THETA_MIN
    assert rest[:300].all() and not rest[-100:].any()  # rested, then took off and rose
    assert sim[-1, 0] > THETA_MIN + 0.2
    assert np.max(np.abs(sim[:, 0] - ref[:, 0])) < 1e-6
    assert np.max(np.abs(sim[:, 1] - ref[:, 1])) < 1e-6


# --- signs --------------------------------------------------------------------------------------


def test_positive_pitch_voltage_raises_nose_and_turns_yaw_positive() -> None:
    plant = Heli2DOF(P, sensors=IDEAL_SENSORS)
    for _ in range(50):
        plant.step((15.0, 0.0), 0.01)
    theta, psi, _, psi_dot = plant.state
    assert theta > THETA_MIN + 0.1
    assert psi > 0.0 and psi_dot > 0.0  # the reaction torque, through K_yp > 0
    # at hover, one more volt on the pitch motor accelerates pitch up and yaw positive
    h = hover_voltages(P)
    xdot = derivatives([0.0, 0.0, 0.0, 0.0], [h.v_pitch + 1.0, h.v_yaw], P)
    assert xdot[2] == pytest.approx(from_params(P).k11) and xdot[3] > 0.0
    assert derivatives([0.0, 0.0, 0.0, 0.0], [h.v_pitch, h.v_yaw + 1.0], P)[3] > 0.0


# --- stops ------------------------------------------------------------------------------------


def _hold(p: HeliParams, v: tuple[float, float], seconds: float, x0=None) -> np.ndarray:
    n = round(seconds / 0.01) + 1
    return simulate(p, np.arange(n) * 0.01, np.tile(v, (n, 1)), x0=x0).states


def test_stops_hold_and_impacts_are_inelastic() -> None:
    up = _hold(P, (V_P_MAX, 0.0), 5.0)
    assert np.all(up[:, 0] >= THETA_MIN) and np.all(up[:, 0] <= THETA_MAX)
    assert up[-1, 0] == THETA_MAX and up[-1, 2] == 0.0
    at_top = np.flatnonzero(up[:, 0] == THETA_MAX)
    assert np.all(np.diff(at_top) == 1)  # once there it stays: no bounce
    down = _hold(P, (0.0, 0.0), 3.0, x0=[THETA_MAX, 0.0, 0.0, 0.0])
    assert np.all(down[:, 0] >= THETA_MIN)
    landed = np.flatnonzero(down[:, 0] == THETA_MIN)
    assert landed.size and np.all(np.diff(landed) == 1)
    assert np.all(down[landed, 2] == 0.0)


@pytest.mark.parametrize("factor", [0.99, 1.01])
def test_leaves_a_stop_exactly_when_the_net_torque_lifts_it(factor: float) -> None:
    p = get_params(K_yp=0.0)  # no yaw motion, so no centrifugal term
    threshold = p.m_heli * p.g * p.l_cm * math.cos(THETA_MIN) / p.K_pp
    low = _hold(p, (factor * threshold, 0.0), 2.0)
    high = _hold(p, (factor * threshold, 0.0), 2.0, x0=[THETA_MAX, 0.0, 0.0, 0.0])
    if factor < 1.0:
        assert np.all(low[:, 0] == THETA_MIN) and np.all(low[:, 2] == 0.0)
        assert high[-1, 0] < THETA_MAX - 0.1  # too weak to stay at the top
    else:
        assert low[-1, 0] > THETA_MIN + 0.01
        assert np.all(high[:, 0] == THETA_MAX)


# --- amplifier and non-finite inputs ----------------------------------------------------------


def test_saturation_holds() -> None:
    t = np.arange(201) * 0.01
    ref = simulate(P, t, np.tile((V_P_MAX, -V_Y_MAX), (201, 1)))
    over = simulate(P, t, np.tile((80.0, -999.0), (201, 1)))
    assert np.array_equal(ref.states, over.states)
    assert np.all(over.applied == (V_P_MAX, -V_Y_MAX))
    plant = Heli2DOF(P)
    plant.step((1e9, 16.0), 0.01)
    assert plant.applied_voltages == (V_P_MAX, V_Y_MAX)


def test_nonfinite_voltages_act_as_zero_and_are_counted() -> None:
    t = np.arange(101) * 0.01
    u = np.tile((12.0, 3.0), (101, 1))
    u_bad = u.copy()
    u_bad[10:20, 0] = np.nan
    u_bad[30, 1] = np.inf
    u_zero = u.copy()
    u_zero[10:20, 0] = 0.0
    u_zero[30, 1] = 0.0
    bad = simulate(P, t, u_bad)
    assert bad.nonfinite_inputs == 11
    assert np.all(np.isfinite(bad.states)) and np.all(np.isfinite(bad.applied))
    assert np.array_equal(bad.states, simulate(P, t, u_zero).states)
    plant = Heli2DOF(P)
    plant.step((math.nan, 1.0), 0.01)
    plant.step((-math.inf, math.nan), 0.01)
    assert plant.nonfinite_inputs == 3 and plant.applied_voltages == (0.0, 0.0)
    assert np.all(np.isfinite(plant.state))
    plant.reset()
    assert plant.nonfinite_inputs == 0


# --- the stateful plant against the batch replay ----------------------------------------------


def test_stepping_matches_batch_simulate(rng: np.random.Generator) -> None:
    n = 300
    t = np.arange(n) * 0.01
    u = np.column_stack([rng.uniform(0, 24, n), rng.uniform(-10, 10, n)])
    batch = simulate(P, t, u, motor_lag_tau=0.05)
    plant = Heli2DOF(P, sensors=IDEAL_SENSORS, motor_lag_tau=0.05)
    states = [plant.state]
    for k in range(n - 1):
        plant.step(u[k], t[k + 1] - t[k])
        states.append(plant.state)
    assert np.array_equal(np.array(states), batch.states)
    assert plant.time == pytest.approx(t[-1], rel=1e-12)


def test_parameter_change_during_a_run() -> None:
    n = 400
    t = np.arange(n) * 0.01
    u = np.tile((13.0, -3.9), (n, 1))
    weak = P._replace(K_pp=0.7 * P.K_pp)
    scheduled = simulate(P, t, u, param_schedule=[(2.0, weak)])
    plant = Heli2DOF(P, sensors=IDEAL_SENSORS)
    states = [plant.state]
    for k in range(n - 1):
        if t[k] >= 2.0 and plant.params is not weak:
            plant.set_params(weak)
        plant.step(u[k], t[k + 1] - t[k])
        states.append(plant.state)
    assert np.array_equal(np.array(states), scheduled.states)
    nominal = simulate(P, t, u)
    assert np.array_equal(nominal.states[:201], scheduled.states[:201])
    assert scheduled.states[-1, 0] < nominal.states[-1, 0] - 0.1  # less thrust, lower nose
    with pytest.raises(ConfigError):
        plant.set_params(P._replace(B_p=-1.0))
    with pytest.raises(ConfigError, match="switch times"):
        simulate(P, t, u, param_schedule=[(2.0, weak), (1.0, P)])


def test_disturbance_torques() -> None:
    n = 201
    t = np.arange(n) * 0.01
    u = np.zeros((n, 2))
    tau = np.tile((3.0, 0.2), (n, 1))
    batch = simulate(P, t, u, tau=tau)
    assert batch.states[-1, 0] > THETA_MIN + 0.1 and batch.states[-1, 1] > 0.05
    plant = Heli2DOF(P, sensors=IDEAL_SENSORS)
    plant.apply_disturbance(3.0, 0.2)
    assert plant.disturbance == (3.0, 0.2)
    for k in range(n - 1):
        plant.step((0.0, 0.0), t[k + 1] - t[k])
    assert np.array_equal(plant.state, batch.states[-1])
    with pytest.raises(ConfigError, match="finite"):
        simulate(P, t, u, tau=np.full((n, 2), np.nan))


def test_motor_lag_delays_thrust() -> None:
    tau_m = 0.1
    plant = Heli2DOF(P, sensors=IDEAL_SENSORS, motor_lag_tau=tau_m)
    for _ in range(10):
        plant.step((V_P_MAX, 0.0), 0.01)
    assert plant.motor_voltages[0] == pytest.approx(V_P_MAX * (1 - math.exp(-1.0)), rel=1e-9)
    lagged = plant.state[0]
    instant = Heli2DOF(P, sensors=IDEAL_SENSORS)
    for _ in range(10):
        instant.step((V_P_MAX, 0.0), 0.01)
    assert THETA_MIN <= lagged < instant.state[0]
    assert instant.motor_voltages == (V_P_MAX, 0.0)


# --- argument checks ----------------------------------------------------------------------------


def test_simulate_validates_arguments() -> None:
    t = np.arange(5) * 0.01
    u = np.zeros((5, 2))
    with pytest.raises(ConfigError, match="strictly increasing"):
        simulate(P, [0.0, 0.1, 0.1], np.zeros((3, 2)))
    with pytest.raises(ConfigError, match="finite"):
        simulate(P, [0.0, np.nan], np.zeros((2, 2)))
    with pytest.raises(ConfigError, match="u must have shape"):
        simulate(P, t, np.zeros((4, 2)))
    with pytest.raises(ConfigError, match="outside the stops"):
        simulate(P, t, u, x0=[1.0, 0, 0, 0])
    with pytest.raises(ConfigError, match="internal steps"):
        simulate(P, [0.0, 1e7], np.zeros((2, 2)))
    with pytest.raises(ConfigError, match="dt"):
        simulate(P, t, u, dt=0.0)
    with pytest.raises(ConfigError, match="motor_lag_tau"):
        simulate(P, t, u, motor_lag_tau=-1.0)
    one = simulate(P, [0.0], [[5.0, 5.0]])
    assert one.states.shape == (1, 4) and one.states[0, 0] == THETA_MIN


def test_plant_validates_arguments(rng: np.random.Generator) -> None:
    from evoctl.plants.sensors import SensorConfig

    with pytest.raises(ConfigError, match="rng"):
        Heli2DOF(P, sensors=SensorConfig(noise_std=(0.01, 0.0)))
    with pytest.raises(ConfigError, match="dt"):
        Heli2DOF(P, dt=-1e-3)
    plant = Heli2DOF(P, rng=rng)
    with pytest.raises(ConfigError, match="outside the stops"):
        plant.reset(theta0=THETA_MAX + 0.01)
    m = plant.reset(theta0=0.1, psi0=2.0)
    assert m == (0.1, 2.0, 0.0, 0.0) and plant.time == 0.0
    for bad in (0.0, -0.01, math.inf, math.nan):
        with pytest.raises(ConfigError, match="duration"):
            plant.step((1.0, 1.0), bad)
    with pytest.raises(ConfigError, match="tau_y"):
        plant.apply_disturbance(0.0, math.nan)
