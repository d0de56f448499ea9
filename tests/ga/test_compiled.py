"""The compiled generation loop: the engine's ask/tell result, one specialisation per fitness."""

from __future__ import annotations

import numpy as np
import pytest

from evoctl._jit import njit
from evoctl.errors import ConfigError
from evoctl.ga import GeneticAlgorithm
from evoctl.ga.compiled import CompiledGA, dynamic_loop, static_loop
from evoctl.ga.engine import AskTellError

BOUNDS = np.array([(-3.0, 3.0)] * 4)
CLIP = 1.0


@njit
def _clip(genes, args, out):
    # A phenotype that several genotypes share: genes beyond +-args[0] mean the limit.
    lim = args[0]
    for i in range(genes.shape[0]):
        for g in range(genes.shape[1]):
            out[i, g] = min(max(genes[i, g], -lim), lim)


@njit
def _sphere(x, args, out):
    for i in range(x.shape[0]):
        s = 0.0
        for g in range(x.shape[1]):
            d = x[i, g] - args[1]
            s += d * d
        out[i] = s


@njit
def _abs_sum(x, args, out):
    for i in range(x.shape[0]):
        s = 0.0
        for g in range(x.shape[1]):
            s += abs(x[i, g] - args[1])
        out[i] = s


SPHERE = static_loop(_clip, _sphere)
ABS_SUM = static_loop(_clip, _abs_sum)  # same argument types: a collision would show
DYNAMIC_SPHERE = dynamic_loop(_clip, _sphere)


def _numpy(kind: str, x: np.ndarray, shift: float) -> np.ndarray:
    d = np.clip(x, -CLIP, CLIP) - shift
    return (d * d).sum(axis=1) if kind == "sphere" else np.abs(d).sum(axis=1)


# "abs" compiles a second loop of the same argument types (a collision of the two would show):
# about 2 s of compilation, in the slow set.
@pytest.mark.parametrize("kind", ["sphere", pytest.param("abs", marks=pytest.mark.slow)])
@pytest.mark.parametrize("memo", [True, False])
@pytest.mark.parametrize("seed", [0, 1])
def test_a_compiled_run_is_the_engines_ask_tell_run(kind: str, memo: bool, seed: int) -> None:
    shift = 0.3
    initial = np.full((1, 4), 0.5)
    settings = {"n_elite": 2, "crossover_rate": 0.7, "mutation_rate": 0.1}
    ga = GeneticAlgorithm(BOUNDS, population_size=12, rng=np.random.default_rng(seed),
                          initial=initial, **settings)  # fmt: skip
    for _ in range(15 + 1):
        ga.tell(_numpy(kind, np.asarray(ga.ask()), shift))
    loop = SPHERE if kind == "sphere" else ABS_SUM
    compiled = CompiledGA(loop, width=4, population_size=12, memo=memo, **settings)
    beat = np.zeros(1, dtype=np.int64)
    r = compiled.run(BOUNDS, (CLIP, shift), generations=15, rng=np.random.default_rng(seed),
                     initial=initial, heartbeat=beat)  # fmt: skip
    np.testing.assert_allclose(r.population, ga.population, rtol=0, atol=0)
    np.testing.assert_allclose(r.fitness, ga.fitness, rtol=1e-13)
    np.testing.assert_allclose(r.history.best, ga.history.best, rtol=1e-13)
    assert r.best == int(np.argmin(r.fitness)) and r.nit == 15
    assert beat[0] == 16  # the initial population and 15 bred generations
    if memo:
        assert 12 <= r.nfev < 12 + 15 * 10
    else:
        assert r.nfev == 12 + 15 * 10


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match="n_elite"):
        CompiledGA(SPHERE, width=4, population_size=3, n_elite=3)
    with pytest.raises(ConfigError, match="crossover_rate"):
        CompiledGA(SPHERE, width=4, population_size=5, crossover_rate=1.5)
    ok = CompiledGA(SPHERE, width=4, population_size=5)
    with pytest.raises(ConfigError, match="generations"):
        ok.run(BOUNDS, (CLIP, 0.0), generations=-1, rng=np.random.default_rng(0))
    with pytest.raises(ConfigError, match="heartbeat"):
        ok.run(BOUNDS, (CLIP, 0.0), generations=1, rng=np.random.default_rng(0),
               heartbeat=np.zeros(1, dtype=np.int32))  # fmt: skip


def _window_shift(k: int) -> float:
    # A fitness that moves between instances, as a data window does.
    return 0.3 + 0.05 * k


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_run_compiled_is_the_engines_ask_tell_cycle(seed: int) -> None:
    # Instances of 5 generations on a moving fitness, with injections before each, run by
    # ask/tell on one engine and by run_compiled on another: the same draws, population,
    # fitness, history and state after every instance, and a resumed engine goes on the same.
    settings = {"population_size": 10, "n_elite": 1, "mutation_rate": 0.05}
    a = GeneticAlgorithm(BOUNDS, rng=np.random.default_rng(seed), dynamic_fitness=True,
                         history_limit=6, **settings)  # fmt: skip
    b = GeneticAlgorithm(BOUNDS, rng=np.random.default_rng(seed), dynamic_fitness=True,
                         history_limit=6, **settings)  # fmt: skip
    for ga in (a, b):
        ga.tell(_numpy("sphere", np.asarray(ga.ask()), _window_shift(0)))
    beat = np.zeros(1, dtype=np.int64)
    for k in range(1, 7):
        shift = _window_shift(k)
        newcomers = np.full((k % 3, 4), 0.1 * k)
        if newcomers.shape[0]:
            a.inject(newcomers)
            b.inject(newcomers)
        for _ in range(5):
            a.tell(_numpy("sphere", np.asarray(a.ask()), shift))
        h = b.run_compiled(DYNAMIC_SPHERE, (CLIP, shift), 5, width=4, heartbeat=beat)
        assert h.best.shape == (6,)
        np.testing.assert_array_equal(h.best, a.history.best)
        np.testing.assert_array_equal(b.population, a.population)
        np.testing.assert_array_equal(b.fitness, a.fitness)
        assert (b.best.fun, b.nit, b.nfev) == (a.best.fun, a.nit, a.nfev)
        np.testing.assert_array_equal(b.best.x, a.best.x)
        if k == 3:  # exact resume from the compiled engine's state
            b = GeneticAlgorithm.from_state(b.get_state())
    assert beat[0] == 6 * 5
    assert a.get_state()["rng"] == b.get_state()["rng"]


def test_run_compiled_needs_a_rated_dynamic_engine() -> None:
    fresh = GeneticAlgorithm(BOUNDS, population_size=6, rng=np.random.default_rng(0),
                             dynamic_fitness=True)  # fmt: skip
    with pytest.raises(AskTellError, match="run_compiled"):
        fresh.run_compiled(DYNAMIC_SPHERE, (CLIP, 0.0), 2, width=4)
    static = GeneticAlgorithm(BOUNDS, population_size=6, rng=np.random.default_rng(0))
    static.tell(_numpy("sphere", np.asarray(static.ask()), 0.0))
    with pytest.raises(AskTellError, match="run_compiled"):
        static.run_compiled(DYNAMIC_SPHERE, (CLIP, 0.0), 2, width=4)
