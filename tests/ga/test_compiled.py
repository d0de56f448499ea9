"""The compiled generation loop: the engine's ask/tell result, one specialisation per fitness."""

from __future__ import annotations

import numpy as np
import pytest

from evoctl._jit import njit
from evoctl.errors import ConfigError
from evoctl.ga import GeneticAlgorithm
from evoctl.ga.compiled import CompiledGA, static_loop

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


def _numpy(kind: str, x: np.ndarray, shift: float) -> np.ndarray:
    d = np.clip(x, -CLIP, CLIP) - shift
    return (d * d).sum(axis=1) if kind == "sphere" else np.abs(d).sum(axis=1)


@pytest.mark.parametrize("kind", ["sphere", "abs"])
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
