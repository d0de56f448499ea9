"""Genetic PID tuning (paper section 3.3): quality, guarantee policy, engine equivalence."""

from __future__ import annotations

import numpy as np
import pytest

from evoctl.control.closed_loop import (
    REFERENCE_SCENARIO,
    ReferenceScenario,
    gains_to_row,
    itae,
    simulate_closed_loop,
)
from evoctl.control.pid import DecoupledGains, PIDGains
from evoctl.control.tune import (
    BOUND_MARGIN,
    DEFAULT_BOUNDS,
    DESIGN_DAMPING,
    FALLBACK_GAINS,
    TuningLoop,
    design_gains,
    kp_scale,
    tune,
    tuning_instance,
)
from evoctl.errors import ConfigError
from evoctl.ga import GeneticAlgorithm
from evoctl.models.linear import LinearModel, from_params
from evoctl.plants.heli2dof import HeliParams, get_params

MODEL = from_params(HeliParams())
BOUNDS = np.array(DEFAULT_BOUNDS)
# The ITAE of eq. 9 alone, on exact angles (no quantisation, noise or control-variation term).
EQ9 = ReferenceScenario(quantization=(0.0, 0.0), noise_std=(0.0, 0.0), du_weight=0.0)


@pytest.fixture(scope="module")
def results():
    return [tune(MODEL, rng=np.random.default_rng(seed)) for seed in range(5)]


def test_defaults_are_table_1(results):
    r = results[0]
    assert r.population.shape == (30, 6) and r.nit == 20
    assert r.history.best.shape == (21,)
    assert r.n_injected == 2 and r.fallback_itae == pytest.approx(
        itae(gains_to_row(FALLBACK_GAINS), MODEL)[0]
    )
    assert r.design_itae == itae(design_gains(MODEL), MODEL)[0]
    assert r.T_C > 0.0 and 30 < r.nfev <= 30 + 20 * 29


def test_tuned_gains_beat_the_initial_population_and_the_fallback(results):
    for r in results:
        best_random = float(np.min(r.initial_fitness[r.n_injected :]))
        assert r.itae < 0.8 * best_random
        assert r.itae < 0.2 * r.fallback_itae
        assert r.itae <= r.design_itae  # guarantee policy: never worse than an injected set
        assert r.validation.passed, r.validation.reasons
        # The reported ITAE is the gains' own (the history's last best and a fresh evaluation).
        assert r.itae == r.history.best[-1] == itae(gains_to_row(r.gains), MODEL)[0]
        assert np.all(np.diff(r.history.best) <= 0.0)  # elitism: never worse


def test_tuned_gains_lie_within_the_bounds_and_behave_on_the_model(results):
    for r in results:
        row = gains_to_row(r.gains)
        assert np.all(row >= BOUNDS[:, 0]) and np.all(row <= BOUNDS[:, 1])
        # Noise-aware: little voltage chatter, paid for with less damping (docs/tuning.md).
        assert max(r.run.mean_du) < 0.4  # steps and pushes included
        assert r.run.pitch.overshoot < 60.0 and r.run.yaw.overshoot < 60.0
        assert r.run.pitch.settling_time < 3.5 and r.run.yaw.settling_time < 3.5


def test_noise_aware_gains_chatter_less_than_eq9_gains():
    # On exact angles the ITAE of eq. 9 drives kp to its bound with derivative action; with
    # the rig's encoders and noise that loop moves its voltages far more per sample.
    plain = tune(MODEL, rng=np.random.default_rng(0), scenario=EQ9)
    aware = tune(MODEL, rng=np.random.default_rng(0))
    rig = simulate_closed_loop(plain.gains, MODEL)
    assert plain.gains.pitch.kp > 0.95 * BOUNDS[0, 1]  # at or next to its bound
    # (The derivative filter already quiets the eq. 9 gains: about 0.6 here, 0.1-0.2 without it.)
    assert max(aware.run.mean_du) < 0.7 * min(rig.mean_du)
    assert aware.itae < rig.itae  # the rig's fitness of the eq. 9 gains


def _engine_run(seed, memo_bounds, generations=20):
    # The same instance through the engine's ask/tell cycle: genes within the widened bounds,
    # the fitness of their clipped gains.
    lo, hi = BOUNDS[:, 0], BOUNDS[:, 1]
    ga = GeneticAlgorithm(
        memo_bounds, population_size=30, rng=np.random.default_rng(seed),
        initial=np.array([gains_to_row(FALLBACK_GAINS), design_gains(MODEL)]),
    )  # fmt: skip
    for _ in range(generations + 1):
        x = ga.ask()
        ga.tell(itae(np.clip(x, lo, hi), MODEL))
    return ga


@pytest.mark.parametrize("memo", [True, False])
def test_compiled_instance_equals_the_engine_ask_tell_cycle(memo):
    width = BOUNDS[:, 1] - BOUNDS[:, 0]
    gene_bounds = np.column_stack(
        [BOUNDS[:, 0] - BOUND_MARGIN * width, BOUNDS[:, 1] + BOUND_MARGIN * width]
    )
    ga = _engine_run(7, gene_bounds)
    r = TuningLoop(rng=np.random.default_rng(7), memo=memo).run(MODEL)
    np.testing.assert_array_equal(r.population, ga.population)
    np.testing.assert_array_equal(r.population_fitness, ga.fitness)
    np.testing.assert_array_equal(r.history.best, ga.history.best)
    assert r.itae == ga.best.fun
    np.testing.assert_array_equal(gains_to_row(r.gains), np.clip(ga.best.x, *BOUNDS.T))


def test_memo_skips_copies_without_changing_the_result():
    a = TuningLoop(rng=np.random.default_rng(3), memo=True).run(MODEL)
    b = TuningLoop(rng=np.random.default_rng(3), memo=False).run(MODEL)
    assert a.gains == b.gains and a.itae == b.itae
    assert b.nfev == 30 + 20 * 29 and a.nfev < b.nfev


def test_same_seed_same_result_and_zero_margin_works():
    a = tune(MODEL, rng=np.random.default_rng(11))
    b = tune(MODEL, rng=np.random.default_rng(11))
    assert a.gains == b.gains and a.itae == b.itae
    c = TuningLoop(rng=np.random.default_rng(11), bound_margin=0.0).run(MODEL)
    assert np.all(c.population >= BOUNDS[:, 0]) and np.all(c.population <= BOUNDS[:, 1])


def test_live_gains_are_injected_and_set_the_hysteresis():
    first = tune(MODEL, rng=np.random.default_rng(0))
    again = tune(MODEL, rng=np.random.default_rng(1), live=first.gains)
    assert again.n_injected == 3 and again.live_itae == pytest.approx(first.itae)
    assert again.itae <= first.itae  # guarantee policy: never worse than the live gains
    assert again.validation.live_itae == again.live_itae
    if again.itae > 0.95 * first.itae:
        assert not again.validation.passed  # not a clear improvement: keep the live gains


def test_live_gains_outside_the_bounds_are_not_injected():
    live = DecoupledGains(PIDGains(500.0, 1.0, 0.1), PIDGains(20.0, 0.4, 0.6))
    r = tune(MODEL, rng=np.random.default_rng(0), live=live, generations=2)
    assert r.n_injected == 2 and any("outside" in n for n in r.notes)
    assert r.live_itae is not None  # still the reference of the hysteresis check


def test_the_loop_carries_its_population_across_instances():
    loop = TuningLoop(rng=np.random.default_rng(5), generations=5)
    first = loop.run(MODEL)
    assert np.array_equal(loop.population, first.population)
    # A changed plant (re-identified, weaker thrust): the next instance starts from the evolved
    # population, rated again on the new model.
    weak = from_params(get_params("reidentified"))
    second = loop.run(weak, live=first.gains)
    # The kp bounds (and the carried kp genes) widen with the weaker input gain.
    scale = kp_scale(weak)
    assert scale[0] > 1.0 and scale[3] > 1.0 and np.all(scale[[1, 2, 4, 5]] == 1.0)
    carried = first.population[: 30 - second.n_injected] * scale
    bounds = BOUNDS * scale[:, None]
    assert second.n_injected == 3
    np.testing.assert_array_equal(
        second.initial_fitness[second.n_injected :], itae(np.clip(carried, *bounds.T), weak)
    )
    assert second.gains.pitch.kp <= bounds[0, 1]


def test_kp_bounds_scale_with_the_input_gain():
    np.testing.assert_array_equal(kp_scale(MODEL), np.ones(6))
    half = MODEL._replace(k11=MODEL.k11 / 2, k22=MODEL.k22 * 2)
    np.testing.assert_allclose(kp_scale(half), [2.0, 1, 1, 0.5, 1, 1])
    assert kp_scale(MODEL._replace(k11=-1.0))[0] == 1.0  # nothing to scale by
    assert kp_scale(MODEL._replace(k11=MODEL.k11 / 100))[0] == 4.0  # clipped


def test_designed_gains_place_the_poles_of_each_axis():
    g = design_gains(MODEL)
    assert g is not None
    for axis, (k, a) in enumerate(((MODEL.k11, MODEL.a_p), (MODEL.k22, MODEL.a_y))):
        kp, ki, kd = g[3 * axis : 3 * axis + 3]
        assert kp == BOUNDS[3 * axis, 1]  # the fastest loop the bounds allow
        # PD loop on k / (s (s + a)): s^2 + (a + k kp kd) s + k kp.
        poles = np.roots([1.0, a + k * kp * kd, k * kp])
        wn = np.sqrt(k * kp)
        np.testing.assert_allclose(np.abs(poles), wn, rtol=1e-9)
        np.testing.assert_allclose(-poles.real / np.abs(poles), DESIGN_DAMPING, rtol=1e-9)
        # Ziegler-Nichols: Ti = 4 Td, clipped into the ki bound (pitch: 6.2 1/s -> 5 1/s).
        assert ki == pytest.approx(min(1.0 / (4.0 * kd), BOUNDS[3 * axis + 1, 1]))
    assert itae(g, MODEL, EQ9)[0] < 0.1 * itae(gains_to_row(FALLBACK_GAINS), MODEL, EQ9)[0]


def test_designed_gains_respect_the_bounds_and_degenerate_models():
    b = BOUNDS.copy()
    b[:, 1] = (50.0, 0.5, 0.01, 50.0, 0.5, 0.01)
    g = design_gains(MODEL, b)
    assert g is not None and np.all(g >= b[:, 0]) and np.all(g <= b[:, 1])
    b[0] = (0.0, 10.0)
    flipped = MODEL._replace(k11=-MODEL.k11)  # a thrust the wrong way: nothing to design on
    assert design_gains(flipped, b) is None
    r = tune(flipped, rng=np.random.default_rng(0), bounds=b, generations=1)
    # Neither the fallback (kp 20 V/rad) nor a designed set lies within these bounds.
    assert r.n_injected == 0 and r.design_itae is None and any("designed" in n for n in r.notes)
    off = tune(MODEL, rng=np.random.default_rng(0), design=False, generations=1)
    assert off.n_injected == 1 and off.design_itae is None


def test_the_trim_moves_the_voltage_limits():
    # A trim close to the upper pitch limit leaves little room to pitch up: a worse ITAE.
    nominal = tune(MODEL, rng=np.random.default_rng(2), generations=5, scenario=EQ9)
    tight = tune(MODEL, rng=np.random.default_rng(2), generations=5, trim=(22.0, 0.0), scenario=EQ9)
    assert tight.itae > nominal.itae
    with pytest.raises(ConfigError, match="trim"):
        tune(MODEL, rng=np.random.default_rng(2), trim=(30.0, 0.0))


def test_user_bounds_are_respected():
    b = BOUNDS.copy()
    b[0] = (0.0, 50.0)
    b[3] = (0.0, 50.0)
    r = tune(MODEL, rng=np.random.default_rng(4), bounds=b, generations=5)
    assert r.gains.pitch.kp <= 50.0 and r.gains.yaw.kp <= 50.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"bounds": np.zeros((5, 2))}, "bounds"),
        ({"bounds": [(1.0, 0.0)] * 6}, "bound"),
        ({"population_size": 1}, "population_size"),
        ({"generations": -1}, "generations"),
        ({"n_elite": 30}, "n_elite"),
        ({"bound_margin": 2.0}, "bound_margin"),
        ({"mutation_rate": 1.5}, "mutation_rate"),
    ],
)
def test_bad_settings_are_rejected(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        TuningLoop(rng=np.random.default_rng(0), **kwargs)


def test_rng_must_be_a_generator():
    with pytest.raises(ConfigError, match="rng"):
        tune(MODEL, rng=0)  # type: ignore[arg-type]


def test_tuning_instance_times_one_instance():
    t = tuning_instance(MODEL, np.random.default_rng(0))
    assert isinstance(t, float) and t > 0.0


def test_a_strange_model_still_gives_finite_results():
    model = LinearModel(0.3, 0.2, 0.5, 0.1, 0.0, 20.0)  # strong cross-coupling, no pitch damping
    r = tune(model, rng=np.random.default_rng(0), generations=5)
    assert np.all(np.isfinite(r.population_fitness)) and np.isfinite(r.itae)
    assert r.itae <= r.fallback_itae
    assert REFERENCE_SCENARIO.n_steps == r.run.t.shape[0]
