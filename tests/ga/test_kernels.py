"""The compiled GA kernels agree with their plain-Python oracles on the same uniforms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.ga import _kernels as K
from tests.oracles import (
    ga_blend_pair_oracle,
    ga_elite_oracle,
    ga_first_outside_oracle,
    ga_generation_step_oracle,
    ga_mutate_oracle,
    ga_perturb_pair_oracle,
    ga_polynomial_oracle,
    ga_reflect_oracle,
    ga_store_fitness_oracle,
    ga_tournament_oracle,
)

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True)


def _bounds(rng: np.random.Generator, n_genes: int) -> np.ndarray:
    low = rng.uniform(-10, 10, n_genes)
    return np.column_stack([low, low + rng.uniform(0.1, 20, n_genes)])


def _population(rng: np.random.Generator, bounds: np.ndarray, n: int) -> np.ndarray:
    return bounds[:, 0] + rng.random((n, bounds.shape[0])) * (bounds[:, 1] - bounds[:, 0])


@SETTINGS
@given(
    x=st.floats(-1e3, 1e3),
    low=st.floats(-10, 10),
    width=st.floats(1e-3, 10),
)
def test_reflect_matches_oracle(x: float, low: float, width: float) -> None:
    high = low + width
    y = K.reflect(x, low, high)
    assert low <= y <= high
    assert math.isclose(y, ga_reflect_oracle(x, low, high), rel_tol=0, abs_tol=1e-9 * (1 + abs(x)))
    if low <= x <= high:
        assert y == x


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40), ties=st.booleans())
def test_tournament_matches_oracle(seed: int, n: int, ties: bool) -> None:
    rng = np.random.default_rng(seed)
    fitness = rng.integers(0, 3, n).astype(float) if ties else rng.normal(size=n)
    u = rng.random((25, 2))
    out = np.empty(25, dtype=np.int64)
    K.tournament_kernel(fitness, u, out)
    assert out.tolist() == ga_tournament_oracle(fitness.tolist(), u.tolist())


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n_genes=st.integers(1, 8), alpha=st.floats(0, 2))
def test_blend_crossover_matches_oracle(seed: int, n_genes: int, alpha: float) -> None:
    rng = np.random.default_rng(seed)
    b = _bounds(rng, n_genes)
    pa, pb = _population(rng, b, 7), _population(rng, b, 7)
    u = rng.random((7, n_genes))
    ca, cb = np.empty_like(pa), np.empty_like(pb)
    K.blend_crossover_kernel(pa, pb, b, alpha, u, ca, cb)
    for i in range(7):
        for g in range(n_genes):
            oa, ob = ga_blend_pair_oracle(pa[i, g], pb[i, g], b[g, 0], b[g, 1], alpha, u[i, g])
            assert ca[i, g] == pytest.approx(oa, rel=1e-12, abs=1e-12)
            assert cb[i, g] == pytest.approx(ob, rel=1e-12, abs=1e-12)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), rate=st.floats(0, 1))
def test_uniform_mutation_matches_oracle(seed: int, rate: float) -> None:
    rng = np.random.default_rng(seed)
    b = _bounds(rng, 4)
    x = _population(rng, b, 9)
    u = rng.random(x.shape)
    out = np.empty_like(x)
    K.uniform_mutation_kernel(x, b, rate, u, out)
    expected = [
        [ga_mutate_oracle(x[i, g], b[g, 0], b[g, 1], rate, u[i, g]) for g in range(4)]
        for i in range(9)
    ]
    assert out.tolist() == expected


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 30), data=st.data())
def test_elite_matches_oracle(seed: int, n: int, data: st.DataObject) -> None:
    rng = np.random.default_rng(seed)
    fitness = rng.integers(0, 4, n).astype(float)  # many ties
    fitness[rng.random(n) < 0.2] = np.inf
    k = data.draw(st.integers(1, n))
    out = np.empty(k, dtype=np.int64)
    K.elite_kernel(fitness, out)
    assert out.tolist() == ga_elite_oracle(fitness.tolist(), k)


@SETTINGS
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 25),
    n_genes=st.integers(1, 6),
    pc=st.sampled_from([0.0, 0.8, 1.0]),
    pm=st.sampled_from([0.0, 0.02, 0.5, 1.0]),
    data=st.data(),
)
def test_generation_step_matches_oracle(
    seed: int, n: int, n_genes: int, pc: float, pm: float, data: st.DataObject
) -> None:
    rng = np.random.default_rng(seed)
    n_elite = data.draw(st.integers(1, n - 1))
    b = _bounds(rng, n_genes)
    pop = _population(rng, b, n)
    fit = rng.normal(size=n)
    u = rng.random(K.n_generation_uniforms(n, n_genes, n_elite))
    out, out_f = np.empty_like(pop), np.empty(n)
    K.generation_step_kernel(pop, fit, b, pc, pm, 0.5, u, out, out_f, np.empty(n_elite, np.int64))
    exp_pop, exp_fit = ga_generation_step_oracle(
        pop.tolist(), fit.tolist(), b.tolist(), n_elite, pc, pm, 0.5, u.tolist(), K.PERTURB_ETA
    )
    np.testing.assert_allclose(out, exp_pop, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(out_f, exp_fit)


@SETTINGS
@given(
    low=st.floats(-10, 10),
    width=st.floats(1e-3, 10),
    t=st.floats(0, 1),
    v=st.floats(0, 1, exclude_max=True),
    eta=st.sampled_from([1.0, 20.0, K.PERTURB_ETA]),
)
def test_polynomial_matches_oracle(
    low: float, width: float, t: float, v: float, eta: float
) -> None:
    high = low + width
    x = min(low + t * width, high)
    y = K._polynomial(x, low, high, eta, v)
    assert low <= y <= high
    assert math.isclose(y, ga_polynomial_oracle(x, low, high, eta, v), rel_tol=1e-12, abs_tol=1e-12)
    # Below 0.5 a step down, above it a step up (never across the parent).
    assert (y <= x) if v < 0.5 else (y >= x)


@SETTINGS
@given(
    seed=st.integers(0, 2**32 - 1),
    n_genes=st.integers(1, 8),
    v=st.floats(0, 1, exclude_max=True),
)
def test_perturb_pair_matches_oracle(seed: int, n_genes: int, v: float) -> None:
    rng = np.random.default_rng(seed)
    b = _bounds(rng, 1)[0]
    a0, b0 = _population(rng, b[None, :], 2)[:, 0]
    got = K._perturb_pair(a0, b0, b[0], b[1], n_genes, v)
    exp = ga_perturb_pair_oracle(a0, b0, b[0], b[1], n_genes, K.PERTURB_ETA, v)
    np.testing.assert_allclose(got, exp, rtol=1e-12, atol=1e-12)
    if v * n_genes >= 1.0:
        assert got == (a0, b0)  # untouched: the pair passes on as it is


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 20), data=st.data())
def test_store_fitness_matches_oracle(seed: int, n: int, data: st.DataObject) -> None:
    rng = np.random.default_rng(seed)
    start = data.draw(st.integers(0, n - 1))
    fitness = rng.normal(size=n)
    values = rng.normal(size=n - start)
    values[rng.random(n - start) < 0.3] = np.nan
    if data.draw(st.booleans()):
        values[:] = np.nan
        fitness[:start] = np.inf
    expected = ga_store_fitness_oracle(fitness.tolist(), start, values.tolist())
    best, fun, mean = K.store_fitness_kernel(fitness, start, values)
    assert fitness.tolist() == expected[0]
    assert (best, fun) == (expected[1], expected[2])
    assert (math.isnan(mean) and math.isnan(expected[3])) or mean == expected[3]


@SETTINGS
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 6),
    n_genes=st.integers(1, 5),
    special=st.sampled_from([None, math.nan, math.inf, -math.inf, "low", "high", "out"]),
)
def test_first_outside_matches_oracle(seed: int, n: int, n_genes: int, special: object) -> None:
    rng = np.random.default_rng(seed)
    bounds = _bounds(rng, n_genes)
    x = _population(rng, bounds, n)
    if special is not None:
        i, g = rng.integers(0, n), rng.integers(0, n_genes)
        low, high = bounds[g]
        x[i, g] = {"low": low, "high": high, "out": high + 1e-9 * (1 + abs(high))}.get(
            special,  # type: ignore[call-overload]
            special,
        )
    expected = ga_first_outside_oracle(x.tolist(), bounds.tolist())
    assert K.first_outside_kernel(x, bounds) == expected
    if special in ("low", "high"):
        assert expected == -1  # a gene on its bound is within
