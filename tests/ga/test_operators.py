"""Properties of the checked GA operators: bounds, shapes, determinism, selection pressure."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.errors import ConfigError
from evoctl.ga import GeneticAlgorithm
from evoctl.ga import operators as op

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True)


@st.composite
def boxes(draw: st.DrawFn, max_genes: int = 6) -> np.ndarray:
    n_genes = draw(st.integers(1, max_genes))
    low = np.array(draw(st.lists(st.floats(-1e3, 1e3), min_size=n_genes, max_size=n_genes)))
    width = np.array(draw(st.lists(st.floats(1e-3, 1e3), min_size=n_genes, max_size=n_genes)))
    return np.column_stack([low, low + width])


def _inside(x: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.all((x >= b[:, 0]) & (x <= b[:, 1])))


# -- bounds ---------------------------------------------------------------------------------------


def test_as_bounds_accepts_pairs_and_arrays() -> None:
    b = op.as_bounds([(0, 1), (-2, 3)])
    assert b.shape == (2, 2) and b.dtype == np.float64
    np.testing.assert_array_equal(op.as_bounds(np.array([[0.0, 1.0]])), [[0.0, 1.0]])


@pytest.mark.parametrize(
    ("bounds", "match"),
    [
        ([(0, 1), (2, 2)], r"bounds\[1\].*low must be < high"),
        ([(0, 1), (3, 2)], r"bounds\[1\].*low must be < high"),
        ([(0, np.inf)], r"bounds\[0\].*finite"),
        ([(np.nan, 1)], r"bounds\[0\].*finite"),
        ([0, 1], r"shape \(n_genes, 2\)"),
        ([], r"shape \(n_genes, 2\)"),
        ([(0, 1, 2)], r"shape \(n_genes, 2\)"),
        ([("a", "b")], r"numbers"),
    ],
)
def test_as_bounds_rejects_bad_bounds(bounds: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        op.as_bounds(bounds)  # type: ignore[arg-type]


def test_check_in_bounds_names_row_and_gene() -> None:
    b = [(0, 1), (0, 1)]
    assert op.check_in_bounds([0.5, 1.0], b).shape == (1, 2)
    with pytest.raises(ConfigError, match=r"initial\[1, 0\] = 2.0 is outside bounds\[0\]"):
        op.check_in_bounds([[0.5, 0.5], [2.0, 0.5]], b, name="initial")
    with pytest.raises(ConfigError, match=r"\[0, 1\]"):
        op.check_in_bounds([[0.5, np.nan]], b)
    with pytest.raises(ConfigError, match=r"shape \(n, 2\)"):
        op.check_in_bounds([[0.5, 0.5, 0.5]], b)


# -- initial population -------------------------------------------------------------------------


@SETTINGS
@given(b=boxes(), size=st.integers(1, 40), seed=st.integers(0, 2**32 - 1))
def test_initial_population_in_bounds_and_deterministic(
    b: np.ndarray, size: int, seed: int
) -> None:
    for sampling in ("uniform", "latin"):
        x = op.initial_population(b, size, np.random.default_rng(seed), sampling=sampling)
        assert x.shape == (size, b.shape[0])
        assert _inside(x, b)
        y = op.initial_population(b, size, np.random.default_rng(seed), sampling=sampling)
        np.testing.assert_array_equal(x, y)


def test_latin_hypercube_has_one_individual_per_stratum(rng: np.random.Generator) -> None:
    b = np.array([[0.0, 1.0], [-5.0, 5.0], [10.0, 30.0]])
    x = op.initial_population(b, 17, rng, sampling="latin")
    strata = np.floor((x - b[:, 0]) / (b[:, 1] - b[:, 0]) * 17).astype(int)
    for g in range(3):
        assert sorted(strata[:, g]) == list(range(17))


def test_initial_population_puts_injected_first_and_checks_them(rng: np.random.Generator) -> None:
    b = [(0, 1)] * 3
    known = np.array([[0.1, 0.2, 0.3], [0.9, 0.8, 0.7]])
    x = op.initial_population(b, 5, rng, initial=known)
    np.testing.assert_array_equal(x[:2], known)
    with pytest.raises(ConfigError, match="more than the population size"):
        op.initial_population(b, 1, rng, initial=known)
    with pytest.raises(ConfigError, match=r"initial\[0, 2\]"):
        op.initial_population(b, 5, rng, initial=[[0.5, 0.5, 1.5]])
    with pytest.raises(ConfigError, match="sampling"):
        op.initial_population(b, 5, rng, sampling="sobol")  # type: ignore[arg-type]


def test_operators_require_a_generator() -> None:
    with pytest.raises(ConfigError, match="numpy.random.Generator"):
        op.binary_tournament([1.0, 2.0], 3, 42)  # type: ignore[arg-type]


# -- reflection and crossover ---------------------------------------------------------------------


@SETTINGS
@given(b=boxes(), seed=st.integers(0, 2**32 - 1))
def test_reflect_into_bounds(b: np.ndarray, seed: int) -> None:
    rng = np.random.default_rng(seed)
    width = b[:, 1] - b[:, 0]
    x = b[:, 0] + rng.uniform(-3, 4, (20, b.shape[0])) * width
    y = op.reflect_into_bounds(x, b)
    assert y.shape == x.shape
    assert _inside(y, b)
    inside = (x >= b[:, 0]) & (x <= b[:, 1])
    np.testing.assert_array_equal(y[inside], x[inside])


@SETTINGS
@given(b=boxes(), seed=st.integers(0, 2**32 - 1), alpha=st.floats(0, 1))
def test_blend_crossover_children_in_bounds_and_deterministic(
    b: np.ndarray, seed: int, alpha: float
) -> None:
    parents = op.initial_population(b, 16, np.random.default_rng(seed))
    pa, pb = parents[:8], parents[8:]
    ca, cb = op.blend_crossover(pa, pb, b, np.random.default_rng(seed + 1), alpha=alpha)
    assert ca.shape == cb.shape == pa.shape
    assert _inside(ca, b) and _inside(cb, b)
    da, db = op.blend_crossover(pa, pb, b, np.random.default_rng(seed + 1), alpha=alpha)
    np.testing.assert_array_equal(ca, da)
    np.testing.assert_array_equal(cb, db)


def test_blend_crossover_alpha_zero_stays_between_parents(rng: np.random.Generator) -> None:
    b = [(-1, 1)] * 4
    pa = op.initial_population(b, 50, rng)
    pb = op.initial_population(b, 50, rng)
    ca, cb = op.blend_crossover(pa, pb, b, rng, alpha=0.0)
    lo, hi = np.minimum(pa, pb), np.maximum(pa, pb)
    for c in (ca, cb):
        assert np.all((c >= lo - 1e-12) & (c <= hi + 1e-12))
    np.testing.assert_allclose(ca + cb, pa + pb)  # mirror-image children


def test_blend_crossover_spreads_like_blx_alpha(rng: np.random.Generator) -> None:
    # Far from the bounds, children are uniform on [min - alpha d, max + alpha d].
    n = 20000
    pa, pb = np.full((n, 1), -1.0), np.full((n, 1), 1.0)
    ca, _ = op.blend_crossover(pa, pb, [(-100, 100)], rng, alpha=0.5)
    assert ca.min() >= -2.0 and ca.max() <= 2.0
    assert ca.min() < -1.99 and ca.max() > 1.99
    assert np.mean(ca) == pytest.approx(0.0, abs=0.05)
    assert np.var(ca) == pytest.approx(16 / 12, rel=0.05)  # uniform on [-2, 2]


def test_children_do_not_collapse_onto_a_bound(rng: np.random.Generator) -> None:
    # Parents hugging the lower bound: BLX overshoots it for many children; pure clipping would
    # put all of those exactly on the bound, reflection spreads them just inside.
    n = 5000
    pa = np.full((n, 1), 0.0)
    pb = np.full((n, 1), 0.1)
    ca, cb = op.blend_crossover(pa, pb, [(0.0, 1.0)], rng, alpha=0.5)
    children = np.concatenate([ca, cb]).ravel()
    assert np.all(children >= 0.0)
    assert np.count_nonzero(children == 0.0) <= 1
    assert np.count_nonzero(children < 0.05) > 0.3 * children.size


# -- mutation -------------------------------------------------------------------------------------


@SETTINGS
@given(b=boxes(), seed=st.integers(0, 2**32 - 1), rate=st.floats(0, 1))
def test_uniform_mutation_in_bounds(b: np.ndarray, seed: int, rate: float) -> None:
    x = op.initial_population(b, 12, np.random.default_rng(seed))
    y = op.uniform_mutation(x, b, np.random.default_rng(seed + 1), rate=rate)
    assert y.shape == x.shape and _inside(y, b)
    np.testing.assert_array_equal(
        y, op.uniform_mutation(x, b, np.random.default_rng(seed + 1), rate=rate)
    )


def test_uniform_mutation_rate(rng: np.random.Generator) -> None:
    b = [(0, 1)] * 10
    x = op.initial_population(b, 2000, rng)
    np.testing.assert_array_equal(op.uniform_mutation(x, b, rng, rate=0.0), x)
    y = op.uniform_mutation(x, b, rng, rate=0.02)
    assert np.mean(y != x) == pytest.approx(0.02, abs=0.003)
    assert np.all(op.uniform_mutation(x, b, rng, rate=1.0) != x)
    with pytest.raises(ConfigError, match=r"rate must be a probability in \[0, 1\]"):
        op.uniform_mutation(x, b, rng, rate=1.5)


def test_mutated_genes_are_uniform_in_bounds(rng: np.random.Generator) -> None:
    x = np.full((40000, 1), 0.5)
    y = op.uniform_mutation(x, [(-3.0, 1.0)], rng, rate=0.25)
    mutated = y[y != 0.5]
    assert mutated.size == pytest.approx(10000, rel=0.05)
    hist, _ = np.histogram(mutated, bins=8, range=(-3.0, 1.0))
    assert hist.min() > 0.85 * mutated.size / 8


# -- selection ------------------------------------------------------------------------------------


def test_binary_tournament_selection_pressure(rng: np.random.Generator) -> None:
    # With replacement, the individual of rank r (0 = best) of P wins with probability
    # (2 (P - r) - 1) / P**2.
    p = 5
    fitness = np.array([3.0, 0.0, 4.0, 1.0, 2.0])  # ranks 3, 0, 4, 1, 2
    winners = op.binary_tournament(fitness, 100000, rng)
    freq = np.bincount(winners, minlength=p) / winners.size
    ranks = np.argsort(np.argsort(fitness))
    np.testing.assert_allclose(freq, (2 * (p - ranks) - 1) / p**2, atol=0.005)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 30))
def test_binary_tournament_winner_is_the_fitter_contestant(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    fitness = rng.normal(size=n)
    fitness[rng.random(n) < 0.5] = np.nan
    winners = op.binary_tournament(fitness, 50, np.random.default_rng(seed + 1))
    assert winners.shape == (50,)
    # The contestants are int(u * P) of the documented pair of uniforms per tournament.
    u = np.random.default_rng(seed + 1).random((50, 2))
    contestants = np.minimum((u * n).astype(int), n - 1)
    ranked = np.where(np.isnan(fitness), np.inf, fitness)
    for w, (i, j) in zip(winners, contestants, strict=True):
        assert w in (i, j)
        assert ranked[w] == min(ranked[i], ranked[j])  # NaN never beats a number


def test_elite_indices(rng: np.random.Generator) -> None:
    f = np.array([2.0, np.nan, -1.0, 2.0, 0.0])
    assert op.elite_indices(f, 3).tolist() == [2, 4, 0]
    assert op.elite_indices(f, 5).tolist() == [2, 4, 0, 3, 1]
    with pytest.raises(ConfigError, match="n_elite"):
        op.elite_indices(f, 6)


# -- one generation -------------------------------------------------------------------------------


@SETTINGS
@given(
    b=boxes(),
    seed=st.integers(0, 2**32 - 1),
    size=st.integers(2, 25),
    data=st.data(),
)
def test_generation_step_properties(
    b: np.ndarray, seed: int, size: int, data: st.DataObject
) -> None:
    n_elite = data.draw(st.integers(1, size - 1))
    rng = np.random.default_rng(seed)
    pop = op.initial_population(b, size, rng)
    fit = rng.normal(size=size)
    new = op.generation_step(pop, fit, b, np.random.default_rng(seed), n_elite=n_elite)
    assert new.shape == pop.shape
    assert _inside(new, b)
    elite = np.argsort(fit, kind="stable")[:n_elite]
    np.testing.assert_array_equal(new[:n_elite], pop[elite])
    again = op.generation_step(pop, fit, b, np.random.default_rng(seed), n_elite=n_elite)
    np.testing.assert_array_equal(new, again)


def test_generation_step_without_variation_only_copies_winners(rng: np.random.Generator) -> None:
    b = [(0, 1)] * 3
    pop = op.initial_population(b, 12, rng)
    fit = rng.normal(size=12)
    new = op.generation_step(pop, fit, b, rng, crossover_rate=0.0, mutation_rate=0.0)
    rows = {tuple(r) for r in pop}
    assert all(tuple(r) in rows for r in new)
    worst = tuple(pop[np.argmax(fit)])
    assert sum(tuple(r) == worst for r in new) <= 11  # cannot win a tournament unless drawn twice


def test_generation_step_matches_the_engine() -> None:
    b = [(-1.0, 2.0)] * 4
    ga = GeneticAlgorithm(b, population_size=9, rng=np.random.default_rng(5), n_elite=2)
    x0 = ga.ask().copy()
    f0 = (x0**2).sum(axis=1)
    ga.tell(f0)
    rng = np.random.default_rng(5)
    op.initial_population(b, 9, rng)  # advance a twin generator past the initial population
    expected = op.generation_step(x0, f0, b, rng, n_elite=2)
    ga.ask()
    np.testing.assert_array_equal(ga.population, expected)


def test_generation_step_validates(rng: np.random.Generator) -> None:
    b = [(0, 1)] * 2
    pop = op.initial_population(b, 4, rng)
    with pytest.raises(ConfigError, match=r"fitness must have shape \(4,\)"):
        op.generation_step(pop, [1.0, 2.0], b, rng)
    with pytest.raises(ConfigError, match="n_elite"):
        op.generation_step(pop, np.zeros(4), b, rng, n_elite=4)
    with pytest.raises(ConfigError, match="crossover_rate"):
        op.generation_step(pop, np.zeros(4), b, rng, crossover_rate=-0.1)
    with pytest.raises(ConfigError, match="alpha"):
        op.generation_step(pop, np.zeros(4), b, rng, alpha=-1)
    with pytest.raises(ConfigError, match=r"population\[0, 0\]"):
        op.generation_step(pop + 5, np.zeros(4), b, rng)
