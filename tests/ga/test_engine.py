"""The GA engine: ask/tell, elitism, injected individuals, dynamic fitness, state, facade."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from evoctl.errors import ConfigError
from evoctl.ga import (
    AskTellError,
    GenerationInfo,
    GeneticAlgorithm,
    MaxGenerations,
    TargetFitness,
    evolve,
)

BOUNDS = [(-5.12, 5.12)] * 6


def sphere(x: np.ndarray) -> np.ndarray:
    return np.sum(x * x, axis=1)


def rastrigin(x: np.ndarray) -> np.ndarray:
    return 10.0 * x.shape[1] + np.sum(x * x - 10.0 * np.cos(2.0 * np.pi * x), axis=1)


class Counting:
    """A batch fitness that records the rows it is given."""

    def __init__(self, f):
        self.f = f
        self.calls: list[int] = []

    def __call__(self, x: np.ndarray) -> np.ndarray:
        self.calls.append(x.shape[0])
        return self.f(x)


def _run(seed: int, **kw) -> object:
    kw.setdefault("population_size", 20)
    kw.setdefault("generations", 15)
    return evolve(rastrigin, BOUNDS, rng=np.random.default_rng(seed), **kw)


# -- determinism ----------------------------------------------------------------------------------


def test_same_seed_same_result() -> None:
    a, b = _run(3), _run(3)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.fun == b.fun and a.nfev == b.nfev and a.nit == b.nit
    np.testing.assert_array_equal(a.history.best, b.history.best)
    np.testing.assert_array_equal(a.history.mean, b.history.mean)
    np.testing.assert_array_equal(a.population, b.population)
    c = _run(4)
    assert not np.array_equal(a.population, c.population)


def test_two_engines_do_not_share_randomness() -> None:
    # Interleaving two engines does not change either: each draws only from its own generator.
    solo = _run(7)
    ga1 = GeneticAlgorithm(BOUNDS, population_size=20, rng=np.random.default_rng(7))
    ga2 = GeneticAlgorithm(BOUNDS, population_size=20, rng=np.random.default_rng(8))
    for _ in range(16):
        ga1.tell(rastrigin(ga1.ask()))
        ga2.tell(sphere(ga2.ask()))
    np.testing.assert_array_equal(ga1.population, solo.population)


# -- elitism and evaluation counts --------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_elitism_makes_best_fitness_non_increasing(seed: int) -> None:
    res = _run(seed, generations=40, n_elite=1 + seed % 3, mutation_rate=0.3)
    assert np.all(np.diff(res.history.best) <= 0)
    assert res.fun == res.history.best[-1] == res.history.best.min()
    assert res.fun == res.population_fitness.min() == rastrigin(res.x[None])[0]


def test_static_fitness_evaluates_only_offspring() -> None:
    f = Counting(sphere)
    res = evolve(
        f, BOUNDS, population_size=12, generations=5, n_elite=2, rng=np.random.default_rng(0)
    )
    assert f.calls == [12] + [10] * 5
    assert res.nfev == 12 + 5 * 10 and res.nit == 5
    assert res.history.best.shape == res.history.mean.shape == (6,)


def test_population_fitness_matches_population() -> None:
    res = _run(1)
    np.testing.assert_allclose(res.population_fitness, rastrigin(res.population))
    assert np.all((res.population >= -5.12) & (res.population <= 5.12))
    # The elite comes first: the best of the generation before the last (an offspring of the
    # last generation may have beaten it since).
    assert res.population_fitness[0] == res.history.best[-2]
    assert res.fun == res.population_fitness.min()


# -- injected individuals (guarantee policy) ---------------------------------------------------


@pytest.mark.parametrize("seed", range(6))
def test_result_never_worse_than_injected_individuals(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    known = rng.uniform(-0.3, 0.3, (2, 6))  # good points of a rugged landscape
    res = evolve(
        rastrigin,
        BOUNDS,
        population_size=10,
        generations=5,
        initial=known,
        rng=np.random.default_rng(seed),
        mutation_rate=0.5,
    )
    assert res.fun <= rastrigin(known).min()
    assert np.all(res.history.best <= rastrigin(known).min())


def test_injected_individuals_are_evaluated_unchanged() -> None:
    known = np.array([[0.1] * 6, [-0.2] * 6])
    ga = GeneticAlgorithm(BOUNDS, population_size=8, rng=np.random.default_rng(0), initial=known)
    np.testing.assert_array_equal(ga.ask()[:2], known)


def test_out_of_bound_injections_are_rejected() -> None:
    with pytest.raises(ConfigError, match=r"initial\[0, 5\] = 6.0 is outside bounds\[5\]"):
        GeneticAlgorithm(
            BOUNDS, population_size=8, rng=np.random.default_rng(0), initial=[[0, 0, 0, 0, 0, 6.0]]
        )
    ga = GeneticAlgorithm(BOUNDS, population_size=8, rng=np.random.default_rng(0))
    with pytest.raises(ConfigError, match="outside bounds"):
        ga.inject([[9.0] * 6])


def test_inject_mid_run_replaces_offspring_not_the_elite() -> None:
    ga = GeneticAlgorithm(BOUNDS, population_size=8, rng=np.random.default_rng(0), n_elite=2)
    ga.tell(sphere(ga.ask()))
    elite_before = ga.population[np.argsort(ga.fitness)[:2]]
    known = np.array([[0.01] * 6, [0.02] * 6])
    ga.inject(known)
    x = ga.ask()  # the offspring rows, injected individuals last
    np.testing.assert_array_equal(x[-2:], known)
    np.testing.assert_array_equal(ga.population[:2], elite_before)
    ga.tell(sphere(x))
    assert ga.best.fun <= sphere(known).min()
    with pytest.raises(ConfigError, match="at most 6 fit"):
        ga.inject(np.zeros((7, 6)))


# -- dynamic fitness ----------------------------------------------------------------------------


def test_dynamic_fitness_re_evaluates_the_elite() -> None:
    # The fitness grows by 1000 each generation: a reused (stale) elite fitness would keep the
    # first generation's low value for ever.
    window = {"t": 0}

    def drifting(x: np.ndarray) -> np.ndarray:
        return sphere(x) + 1000.0 * window["t"]

    def advance(info: GenerationInfo) -> None:
        window["t"] += 1

    f = Counting(drifting)
    res = evolve(
        f,
        BOUNDS,
        population_size=10,
        generations=6,
        dynamic_fitness=True,
        callback=advance,
        rng=np.random.default_rng(0),
    )
    assert f.calls == [10] * 7 and res.nfev == 70
    assert np.all(np.diff(res.history.best) > 0)
    assert np.all(res.population_fitness >= 6000.0)
    assert res.fun == pytest.approx(drifting(res.x[None])[0] - 1000.0)  # window moved once more


def test_dynamic_fitness_with_injection_each_window_keeps_the_guarantee() -> None:
    rng = np.random.default_rng(1)
    ga = GeneticAlgorithm(BOUNDS, population_size=10, rng=rng, dynamic_fitness=True)
    for t in range(12):
        centre = np.full(6, np.sin(t / 3.0))  # the optimum moves with the data window
        running = np.clip(centre + 0.1, -5.12, 5.12)[None]  # the gains now in use

        def fitness(x: np.ndarray, c: np.ndarray = centre) -> np.ndarray:
            return sphere(x - c)

        if t > 0:
            ga.inject(running)
        x = ga.ask()
        assert x.shape == (10, 6)
        ga.tell(fitness(x))
        if t > 0:
            assert ga.best.fun <= fitness(running)[0]
        assert ga.best.fun == pytest.approx(fitness(ga.best.x[None])[0])


# -- NaN fitness --------------------------------------------------------------------------------


def test_nan_fitness_counts_as_worst() -> None:
    def half_nan(x: np.ndarray) -> np.ndarray:
        f = sphere(x)
        f[x[:, 0] > 0] = np.nan
        return f

    res = evolve(half_nan, BOUNDS, population_size=20, generations=10, rng=np.random.default_rng(2))
    assert np.isfinite(res.fun) and res.x[0] <= 0
    assert not np.isnan(res.population_fitness).any()
    assert np.all(np.isfinite(res.history.mean))
    res = evolve(
        lambda x: np.full(len(x), np.nan),
        BOUNDS,
        population_size=6,
        generations=3,
        rng=np.random.default_rng(2),
    )
    assert res.fun == np.inf and np.isnan(res.history.mean).all()


# -- ask/tell protocol --------------------------------------------------------------------------


def test_ask_is_repeatable_and_read_only() -> None:
    ga = GeneticAlgorithm(BOUNDS, population_size=6, rng=np.random.default_rng(0))
    x = ga.ask()
    assert ga.ask() is x
    with pytest.raises(ValueError, match="read-only"):
        x[0, 0] = 1.0
    ga.tell(sphere(x))
    assert ga.ask().shape == (5, 6)


def test_tell_checks_order_and_shape() -> None:
    ga = GeneticAlgorithm(BOUNDS, population_size=6, rng=np.random.default_rng(0))
    with pytest.raises(AskTellError, match="preceding ask"):
        ga.tell(np.zeros(6))
    with pytest.raises(AskTellError, match="evaluated"):
        _ = ga.best
    x = ga.ask()
    with pytest.raises(ConfigError, match=r"shape \(6,\) for the 6 individuals asked.*\(6, 1\)"):
        ga.tell(sphere(x)[:, None])
    ga.tell(sphere(x))
    assert ga.nit == 0 and ga.nfev == 6
    ga.tell(sphere(ga.ask()))
    assert ga.nit == 1 and ga.nfev == 11


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"population_size": 1}, "population_size must be an integer >= 2"),
        ({"population_size": 10.0}, "population_size"),
        ({"n_elite": 0}, "n_elite must be an integer >= 1"),
        ({"n_elite": 10}, "n_elite must be < population_size"),
        ({"crossover_rate": 1.2}, "crossover_rate"),
        ({"mutation_rate": -0.1}, "mutation_rate"),
        ({"blend_alpha": -0.5}, "alpha"),
        ({"rng": 3}, "numpy.random.Generator"),
        ({"sampling": "grid"}, "sampling"),
    ],
)
def test_constructor_validates(kw: dict, match: str) -> None:
    args = {"population_size": 10, "rng": np.random.default_rng(0)} | kw
    with pytest.raises(ConfigError, match=match):
        GeneticAlgorithm(BOUNDS, **args)


def test_evolve_validates_bounds_and_generations() -> None:
    with pytest.raises(ConfigError, match=r"bounds\[1\]"):
        evolve(
            sphere, [(0, 1), (1, 0)], population_size=4, generations=2, rng=np.random.default_rng(0)
        )
    with pytest.raises(ConfigError, match="termination"):
        evolve(sphere, BOUNDS, population_size=4, generations=None, rng=np.random.default_rng(0))
    with pytest.raises(ConfigError, match="generations"):
        evolve(sphere, BOUNDS, population_size=4, generations=-1, rng=np.random.default_rng(0))


def test_zero_generations_evaluates_the_initial_population() -> None:
    res = evolve(
        sphere,
        BOUNDS,
        population_size=7,
        generations=0,
        rng=np.random.default_rng(0),
        sampling="latin",
    )
    assert res.nit == 0 and res.nfev == 7 and res.history.best.shape == (1,)
    assert res.fun == sphere(res.population).min()


# -- state --------------------------------------------------------------------------------------


@pytest.mark.parametrize("dynamic", [False, True])
@pytest.mark.parametrize("pause_between_ask_and_tell", [False, True])
def test_saved_state_continues_exactly(dynamic: bool, pause_between_ask_and_tell: bool) -> None:
    def make() -> GeneticAlgorithm:
        return GeneticAlgorithm(
            BOUNDS,
            population_size=9,
            rng=np.random.default_rng(11),
            n_elite=2,
            dynamic_fitness=dynamic,
        )

    reference = make()
    for _ in range(12):
        reference.tell(rastrigin(reference.ask()))

    ga = make()
    for _ in range(5):
        ga.tell(rastrigin(ga.ask()))
    if pause_between_ask_and_tell:
        ga.ask()
    state = pickle.loads(pickle.dumps(ga.get_state()))
    restored = GeneticAlgorithm.from_state(state)
    if pause_between_ask_and_tell:
        restored.tell(rastrigin(restored.ask()))
    while restored.nit < 11:
        restored.tell(rastrigin(restored.ask()))
    np.testing.assert_array_equal(restored.population, reference.population)
    np.testing.assert_array_equal(restored.fitness, reference.fitness)
    np.testing.assert_array_equal(restored.history.best, reference.history.best)
    assert restored.nfev == reference.nfev and restored.best.fun == reference.best.fun


def test_state_keeps_pending_injections_and_rejects_garbage() -> None:
    ga = GeneticAlgorithm(BOUNDS, population_size=6, rng=np.random.default_rng(0))
    ga.tell(sphere(ga.ask()))
    ga.inject(np.full((1, 6), 0.5))
    restored = GeneticAlgorithm.from_state(ga.get_state())
    np.testing.assert_array_equal(restored.ask()[-1], np.full(6, 0.5))
    with pytest.raises(ConfigError, match="get_state"):
        GeneticAlgorithm.from_state({"population": []})
    bad = ga.get_state()
    del bad["rng"]
    with pytest.raises(ConfigError, match="incomplete or malformed"):
        GeneticAlgorithm.from_state(bad)


# -- runs across data windows -------------------------------------------------------------------


def test_consecutive_runs_report_their_own_counts() -> None:
    ga = GeneticAlgorithm(BOUNDS, population_size=10, rng=np.random.default_rng(0))
    first = ga.run(sphere, MaxGenerations(4))
    assert (first.nit, first.nfev, first.history.best.shape) == (4, 10 + 4 * 9, (5,))
    second = ga.run(sphere, MaxGenerations(3))
    assert (second.nit, second.nfev, second.history.best.shape) == (3, 27, (4,))
    assert second.history.best[0] == first.fun
    assert ga.nit == 7 and ga.history.best.shape == (8,)
    third = ga.run(sphere, TargetFitness(np.inf))
    assert third.nit == 0 and third.nfev == 0


def test_callback_sees_each_generation_and_can_stop() -> None:
    seen: list[GenerationInfo] = []

    def hook(info: GenerationInfo) -> bool:
        seen.append(info)
        return info.nit == 3

    res = evolve(
        sphere,
        BOUNDS,
        population_size=8,
        generations=10,
        callback=hook,
        rng=np.random.default_rng(0),
    )
    assert [i.nit for i in seen] == [0, 1, 2, 3]
    assert res.nit == 3 and res.message == "stopped by the callback"
    assert [i.progress for i in seen] == [0.0, 0.1, 0.2, 0.3]
    assert all(i.best_fun == b for i, b in zip(seen, res.history.best, strict=True))
    assert seen[-1].nfev == res.nfev

    def raising(info: GenerationInfo) -> None:
        if info.nit == 2:
            raise StopIteration

    res = evolve(
        sphere,
        BOUNDS,
        population_size=8,
        generations=10,
        callback=raising,
        rng=np.random.default_rng(0),
    )
    assert res.nit == 2 and "callback" in res.message


def test_elapsed_uses_the_given_clock() -> None:
    ticks = iter(np.arange(0.0, 1000.0, 0.5))
    res = evolve(
        sphere,
        BOUNDS,
        population_size=8,
        generations=2,
        rng=np.random.default_rng(0),
        clock=lambda: float(next(ticks)),
    )
    # One reading at the start, one per evaluated generation (3), one at the end.
    assert res.elapsed == pytest.approx(0.5 * 4)


def test_a_history_limit_keeps_the_last_generations_and_changes_nothing_else() -> None:
    def make(limit: int | None) -> GeneticAlgorithm:
        return GeneticAlgorithm(
            BOUNDS, population_size=8, rng=np.random.default_rng(5), history_limit=limit
        )

    full, short = make(None), make(3)
    runs_full = [full.run(rastrigin, MaxGenerations(4)) for _ in range(3)]
    runs_short = [short.run(rastrigin, MaxGenerations(4)) for _ in range(3)]
    for a, b in zip(runs_full, runs_short, strict=True):  # each run reports all of its own
        np.testing.assert_array_equal(a.history.best, b.history.best)
        np.testing.assert_array_equal(a.history.mean, b.history.mean)
        assert a.fun == b.fun
    assert full.history.best.shape == (13,) and short.history.best.shape == (3,)
    np.testing.assert_array_equal(short.history.best, full.history.best[-3:])
    restored = GeneticAlgorithm.from_state(pickle.loads(pickle.dumps(short.get_state())))
    np.testing.assert_array_equal(restored.history.mean, short.history.mean)
    restored.tell(rastrigin(restored.ask()))
    assert restored.history.best.shape == (3,)
    with pytest.raises(ConfigError, match="history_limit"):
        make(0)


def test_run_beats_the_heartbeat_once_per_evaluated_generation() -> None:
    beat = np.zeros(1, dtype=np.int64)
    ga = GeneticAlgorithm(BOUNDS, population_size=6, rng=np.random.default_rng(0))
    ga.run(sphere, MaxGenerations(4), heartbeat=beat)
    assert beat[0] == 5  # the initial population and 4 bred generations
    ga.run(sphere, MaxGenerations(2), heartbeat=beat)
    assert beat[0] == 7
    for bad in (np.zeros(1), np.zeros((1, 1), dtype=np.int64), [0]):
        with pytest.raises(ConfigError, match="heartbeat"):
            ga.run(sphere, MaxGenerations(1), heartbeat=bad)  # type: ignore[arg-type]
