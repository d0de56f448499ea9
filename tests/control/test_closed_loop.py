"""The ITAE fitness of eq. 9 on the linear model: batch kernel, oracle, pid_step loop, scenario."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.control import _closed_loop_kernels as K
from evoctl.control.closed_loop import (
    DIVERGED,
    REFERENCE_SCENARIO,
    ReferenceScenario,
    batch_fitness,
    check_population,
    gains_to_row,
    itae,
    noise_array,
    plant_coefficients,
    row_to_gains,
    scenario_array,
    simulate_closed_loop,
)
from evoctl.control.pid import DERIVATIVE_FILTER, DecoupledGains, PIDGains
from evoctl.control.tune import FALLBACK_GAINS
from evoctl.errors import ConfigError
from evoctl.models.discretize import discretize
from evoctl.models.linear import LinearModel, from_params
from evoctl.plants.heli2dof import HeliParams, hover_voltages
from tests.oracles import closed_loop_itae_oracle

MODEL = from_params(HeliParams())
HIGH = np.array([300.0, 5.0, 1.0, 300.0, 5.0, 1.0])
# The same events spread over the paper's 10 s window.
LONG = replace(REFERENCE_SCENARIO, n_steps=1000, disturbance_time=5.0, push_times=(6.5, 8.0))


def _oracle(gains, model, sc):
    arr = scenario_array(sc)
    return closed_loop_itae_oracle(
        [float(g) for g in gains],
        tuple(model),
        sc.ts,
        sc.n_steps,
        (sc.pitch_step, sc.yaw_step),
        sc.deviation_limits,
        sc.tf,
        sc.weights,
        (arr[K.S_BOUND_P], arr[K.S_BOUND_Y]),
        sc.check_every,
        int(arr[K.S_K_DIST]),
        sc.disturbance,
        sc.quantization,
        noise_array(sc).tolist(),
        sc.du_weight,
        [
            (axis, sc.push[axis], int(arr[k0]), int(arr[k0 + 1]))
            for axis, k0 in ((0, K.S_K_PUSH_P0), (1, K.S_K_PUSH_Y0))
        ],
    )


def _population(rng, n):
    # Random gains in the search box, plus rows that diverge (negative gains) and an axis
    # without integral action, so that every branch of the law is exercised.
    pop = rng.uniform(0.0, 1.0, size=(n, 6)) * HIGH
    pop[0] = gains_to_row(FALLBACK_GAINS)
    pop[1] = [-50.0, 1.0, 0.1, 50.0, 1.0, 0.2]  # pitch pushes the wrong way: diverges
    pop[2] = [80.0, 0.0, 0.05, 80.0, 1.0, 0.1]  # no integral on pitch
    pop[3] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # no control at all
    return pop


@pytest.mark.parametrize(
    "scenario",
    [
        REFERENCE_SCENARIO,
        ReferenceScenario(tf=(0.02, 0.0)),
        ReferenceScenario(disturbance=(0.0, 0.0), trim=(10.0, 2.0), n_steps=600),
        ReferenceScenario(quantization=(0.0, 0.0), noise_std=(0.0, 0.0), du_weight=0.0),
        ReferenceScenario(noise_std=(1e-3, 2e-3), noise_seed=7, du_weight=2.5),
    ],
    ids=["reference", "filter", "no-disturbance", "eq9-exact-sensors", "noisy-heavy-du"],
)
def test_batch_kernel_agrees_with_oracle(rng, scenario):
    pop = _population(rng, 10)
    got = itae(pop, MODEL, scenario)
    for i, row in enumerate(pop):
        want = _oracle(row, MODEL, scenario)
        assert got[i] == pytest.approx(want, rel=1e-9), i
    assert got[1] >= DIVERGED  # the wrong-signed pitch loop is charged as diverged
    assert np.all(got[[0, 2, 3]] < DIVERGED)


@pytest.mark.parametrize("n", [1, 5, 31, 32, 33, 70])
@pytest.mark.parametrize("tf", [(0.0, 0.0), (0.0, 0.03)])
@pytest.mark.parametrize("sensors", ["rig", "exact"])
def test_batch_kernel_equals_pid_step_loop_to_the_bit(rng, n, tf, sensors):
    # The batch kernel inlines pid_step's law; simulate_closed_loop calls pid_step itself.
    exact = {"quantization": (0.0, 0.0), "noise_std": (0.0, 0.0), "du_weight": 0.0}
    scenario = ReferenceScenario(tf=tf, **(exact if sensors == "exact" else {}))
    pop = _population(rng, max(n, 4))[:n]
    got = itae(pop, MODEL, scenario)
    for i, row in enumerate(pop):
        if got[i] >= DIVERGED:
            continue
        assert got[i] == simulate_closed_loop(row, MODEL, scenario).itae


def test_order_of_the_population_does_not_matter(rng):
    # Diverged candidates are moved out of their lanes; the others must not notice.
    pop = _population(rng, 45)
    pop[10:20, 0] *= -1.0  # more diverging rows, spread over the population
    f = itae(pop, MODEL)
    perm = rng.permutation(pop.shape[0])
    np.testing.assert_array_equal(itae(pop[perm], MODEL), f[perm])
    for i in (5, 12, 44):
        assert itae(pop[i], MODEL)[0] == f[i]


def test_unstable_candidates_get_finite_bad_fitness_never_nan():
    pop = np.array(
        [
            [-300.0, 5.0, 1.0, -300.0, 5.0, 1.0],
            [1e300, 1e300, 1e300, 1e300, 1e300, 1e300],
            [-1e300, 1e-300, -1e300, 1e-300, 1e300, -1e300],
            [300.0, 5.0, -1.0, 300.0, 5.0, -1.0],  # negative derivative gain: oscillates away
        ]
    )
    f = itae(pop, MODEL)
    assert np.all(np.isfinite(f)) and np.all(f <= 2 * DIVERGED)
    assert f[0] >= DIVERGED and f[3] >= DIVERGED  # unstable loops are stopped and charged
    # Absurd gains saturate every sample: a relay loop that stays bounded but is very bad.
    good = itae(gains_to_row(FALLBACK_GAINS), MODEL)[0]
    assert np.all(f[1:3] > 10 * good)


def test_diverged_fitness_ranks_by_survival():
    n = REFERENCE_SCENARIO.n_steps
    assert K.diverged_fitness(50, n) > K.diverged_fitness(n - 50, n) > DIVERGED
    # A slowly diverging candidate is found later than a fast one, so it ranks better.
    fast = itae([-300.0, 0.0, 0.0, 10.0, 0.0, 0.5], MODEL, LONG)[0]
    slow = itae([-2.0, 0.0, 0.0, 10.0, 0.0, 0.5], MODEL, LONG)[0]
    assert DIVERGED <= slow < fast


def test_an_open_loop_unstable_model_stays_finite():
    model = LinearModel(2.0, 0.1, 0.2, 0.8, -2000.0, -1500.0)  # negative damping, violently
    f = itae(_population(np.random.default_rng(3), 8), model)
    assert np.all(np.isfinite(f)) and np.all(f >= DIVERGED)


def test_fallback_gains_track_the_reference_scenario():
    # (In 10 s: the soft fallback needs more than the default's 2.8 s after the load step.)
    run = simulate_closed_loop(FALLBACK_GAINS, MODEL, LONG)
    assert run.itae < 20.0
    assert abs(run.states[-1, 0] - REFERENCE_SCENARIO.pitch_step) < math.radians(0.5)
    assert abs(run.states[-1, 1] - REFERENCE_SCENARIO.yaw_step) < math.radians(0.5)
    assert 0.0 < run.pitch.overshoot < 40.0 and 0.0 < run.yaw.overshoot < 40.0
    # Voltages are absolute: the trim plus the deviation, within the amplifier limits.
    assert np.all(run.voltages[:, 0] <= 24.0 + 1e-12) and np.all(run.voltages[:, 0] >= -24.0)
    assert np.all(np.abs(run.voltages[:, 1]) <= 15.0 + 1e-12)
    assert run.voltages[0, 0] == pytest.approx(24.0)  # the derivative kick of the step saturates


def test_itae_definition_on_a_trajectory():
    # Fitness = sum_k t_k (|e_p| / 10 deg + |e_y| / 30 deg) Ts on the true angles
    # + w_du Ts sum_k |dV|, from the run's own trajectory and voltages.
    run = simulate_closed_loop(FALLBACK_GAINS, MODEL)
    sc = REFERENCE_SCENARIO
    e = np.abs(run.reference[:, :2] - run.states[:, :2]) / [sc.pitch_step, sc.yaw_step]
    itae_part = float(np.sum(run.t * e.sum(axis=1)) * sc.ts)
    dv = np.diff(np.vstack([np.array(sc.trim), run.voltages]), axis=0)
    du_part = sc.du_weight * sc.ts * float(np.abs(dv).sum())
    assert run.itae == pytest.approx(itae_part + du_part, rel=1e-9)
    assert np.allclose(run.mean_du, np.abs(dv).mean(axis=0))
    exact = ReferenceScenario(quantization=(0.0, 0.0), noise_std=(0.0, 0.0), du_weight=0.0)
    run = simulate_closed_loop(FALLBACK_GAINS, MODEL, exact)
    e = np.abs(run.reference[:, :2] - run.states[:, :2]) / [sc.pitch_step, sc.yaw_step]
    assert run.itae == pytest.approx(float(np.sum(run.t * e.sum(axis=1)) * sc.ts), rel=1e-12)


def test_the_noise_is_seeded_and_shared_and_the_variation_punishes_chatter():
    sc = REFERENCE_SCENARIO
    np.testing.assert_array_equal(noise_array(sc), noise_array(ReferenceScenario()))
    assert noise_array(sc).std() == pytest.approx(math.radians(0.02), rel=0.1)
    assert not np.array_equal(noise_array(sc), noise_array(ReferenceScenario(noise_seed=1)))
    # A high derivative gain turns counts and noise into voltage chatter at hover: the same
    # gains with a tenth of kd move the voltages far less per sample once the steps settled.
    high = np.array([300.0, 3.0, 0.15, 300.0, 3.0, 0.15])
    low = high.copy()
    low[[2, 5]] = 0.01
    # (Unfiltered derivative, eq. 6; the filter test below covers the default.)
    quiet = ReferenceScenario(
        pitch_step=1e-9, yaw_step=1e-9, disturbance=(0.0, 0.0), push=(0.0, 0.0), tf=(0.0, 0.0)
    )
    du_high = simulate_closed_loop(high, MODEL, quiet).mean_du
    du_low = simulate_closed_loop(low, MODEL, quiet).mean_du
    assert du_high[0] > 5 * du_low[0] and du_high[1] > 5 * du_low[1] and du_low[0] > 0.1
    # ... and the exact-sensor model sees no chatter at all.
    exact = replace(quiet, quantization=(0.0, 0.0), noise_std=(0.0, 0.0))
    assert max(simulate_closed_loop(high, MODEL, exact).mean_du) < 1e-6


def test_the_disturbance_needs_integral_action():
    with_i = np.array([300.0, 3.0, 0.04, 300.0, 3.0, 0.08])  # gains like the tuned ones
    without_i = with_i.copy()
    without_i[[1, 4]] = 0.0
    # The ITAE of eq. 9 alone, with exact sensors.
    eq9 = ReferenceScenario(
        quantization=(0.0, 0.0), noise_std=(0.0, 0.0), du_weight=0.0, push=(0.0, 0.0)
    )
    quiet = replace(eq9, disturbance=(0.0, 0.0))
    # Without the load step the integral only costs on the (integrating) model ...
    assert itae(without_i, MODEL, quiet)[0] < itae(with_i, MODEL, quiet)[0]
    # ... with it, a loop without integral keeps an offset that the time weight punishes.
    assert itae(without_i, MODEL, eq9)[0] > 3 * itae(with_i, MODEL, eq9)[0]


def test_plant_coefficients_are_the_zoh_matrices():
    ad, bd = discretize(MODEL, 0.01)
    c = plant_coefficients(MODEL, 0.01)
    want = [ad[0, 2], ad[2, 2], bd[0, 0], bd[0, 1], bd[2, 0], bd[2, 1]]
    want += [ad[1, 3], ad[3, 3], bd[1, 0], bd[1, 1], bd[3, 0], bd[3, 1]]
    np.testing.assert_array_equal(c, want)


def test_scenario_defaults_and_deviation_limits():
    sc = REFERENCE_SCENARIO
    hv = hover_voltages(HeliParams())
    assert sc.n_steps == 400 and sc.ts == 0.01 and sc.duration == pytest.approx(4.0)
    assert sc.pitch_step == pytest.approx(math.radians(10)) and sc.yaw_step == math.radians(30)
    lo_p, hi_p, lo_y, hi_y = sc.deviation_limits
    assert (lo_p, hi_p) == pytest.approx((-24 - hv.v_pitch, 24 - hv.v_pitch))
    assert (lo_y, hi_y) == pytest.approx((-15 - hv.v_yaw, 15 - hv.v_yaw))
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.n_steps = 10  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"n_steps": 0}, "n_steps"),
        ({"ts": -0.01}, "Ts"),
        ({"pitch_step": 0.0}, "pitch_step"),
        ({"yaw_step": float("nan")}, "yaw_step"),
        ({"trim": (30.0, 0.0)}, "trim"),
        ({"pitch_limits": (5.0, -5.0)}, "pitch_limits"),
        ({"tf": (-0.1, 0.0)}, "tf"),
        ({"divergence_factor": 1.0}, "divergence_factor"),
        ({"disturbance_time": -1.0}, "disturbance_time"),
        ({"check_every": 0}, "check_every"),
        ({"push_times": (-1.0, 1.0)}, "push_times"),
        ({"push_duration": -0.5}, "push_duration"),
        ({"push": (float("inf"), 0.0)}, "push"),
    ],
)
def test_bad_scenarios_are_rejected(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        ReferenceScenario(**kwargs)


def test_bad_populations_are_rejected():
    with pytest.raises(ConfigError, match="shape"):
        check_population(np.zeros((3, 5)))
    with pytest.raises(ConfigError, match="yaw.ki"):
        check_population([[1.0, 1.0, 1.0, 1.0, np.nan, 1.0]])
    with pytest.raises(ConfigError, match="shape"):
        batch_fitness(MODEL)(np.zeros(6))
    with pytest.raises(ConfigError, match="single gain set"):
        row_to_gains(np.zeros((2, 6)))


def test_gains_rows_round_trip():
    g = DecoupledGains(PIDGains(1.0, 2.0, 3.0), PIDGains(4.0, 5.0, 6.0))
    assert row_to_gains(gains_to_row(g)) == g
    np.testing.assert_array_equal(gains_to_row(g), [1, 2, 3, 4, 5, 6])


def test_batch_fitness_equals_itae(rng):
    pop = _population(rng, 12)
    np.testing.assert_array_equal(batch_fitness(MODEL)(pop), itae(pop, MODEL))


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False),
        min_size=6,
        max_size=6,
    )
)
def test_any_finite_gains_give_a_finite_non_negative_fitness(values):
    f = itae(np.array(values), MODEL, ReferenceScenario(n_steps=200))
    assert f.shape == (1,) and math.isfinite(f[0]) and f[0] >= 0.0


def test_a_push_is_a_torque_on_its_own_axis():
    # Without control (zero gains) a pitch push moves pitch only and a yaw push yaw only; the
    # load step on the motor voltages moves both (the coupling k12, k21 of the input matrix).
    quiet = ReferenceScenario(
        pitch_step=1e-9, yaw_step=1e-9, disturbance=(0.0, 0.0), quantization=(0.0, 0.0),
        noise_std=(0.0, 0.0), push_times=(1.0, 1.0),
    )  # fmt: skip
    zero = np.zeros(6)
    pitch_only = simulate_closed_loop(zero, MODEL, replace(quiet, push=(2.0, 0.0))).states
    yaw_only = simulate_closed_loop(zero, MODEL, replace(quiet, push=(0.0, 4.0))).states
    load = simulate_closed_loop(zero, MODEL, replace(quiet, disturbance=(1.0, 0.0))).states
    assert np.all(pitch_only[:, 1] == 0.0) and pitch_only[-1, 0] > 0.0
    assert np.all(yaw_only[:, 0] == 0.0) and yaw_only[-1, 1] > 0.0
    assert load[-1, 0] > 0.0 and load[-1, 1] > 0.0
    # Before the push nothing moves; the pitch push's velocity change over its 0.5 s is the
    # model's response to 2 V on the pitch motor alone: k11 * 2 V * (1 - exp(-a_p T)) / a_p.
    assert np.all(pitch_only[:100] == 0.0)
    dv = MODEL.k11 * 2.0 * (1.0 - math.exp(-MODEL.a_p * 0.5)) / MODEL.a_p
    assert pitch_only[150, 2] == pytest.approx(dv, rel=1e-9)


def test_the_pushes_ask_for_stiff_loops():
    # The same loops with a tenth of the gains on one axis reject that axis' push worse.
    sc = ReferenceScenario(disturbance=(0.0, 0.0), du_weight=0.0)
    base = np.array([150.0, 2.0, 0.05, 150.0, 2.0, 0.1])
    soft_yaw = base.copy()
    soft_yaw[3] = 15.0
    with_push = itae(np.vstack([base, soft_yaw]), MODEL, sc)
    without = itae(np.vstack([base, soft_yaw]), MODEL, replace(sc, push=(0.0, 0.0)))
    assert with_push[1] - without[1] > 2.0 * (with_push[0] - without[0]) > 0.0


def test_the_derivative_filter_quiets_the_same_gains():
    # At hover with the rig's sensors the default filter moves the voltages of a high-kd gain set
    # less per sample than eq. 6's raw difference, and the filtered loop is still rated finite.
    high = np.array([300.0, 3.0, 0.15, 300.0, 3.0, 0.15])
    quiet = ReferenceScenario(
        pitch_step=1e-9, yaw_step=1e-9, disturbance=(0.0, 0.0), push=(0.0, 0.0)
    )
    assert quiet.tf == DERIVATIVE_FILTER and min(DERIVATIVE_FILTER) > 0.0
    raw = simulate_closed_loop(high, MODEL, replace(quiet, tf=(0.0, 0.0))).mean_du
    filtered = simulate_closed_loop(high, MODEL, quiet).mean_du
    assert filtered[0] < 0.5 * raw[0] and filtered[1] < 0.5 * raw[1]
