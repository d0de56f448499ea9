"""Compiled kernels of the genetic algorithm (numba ``njit`` only, no validation).

Every kernel takes its random numbers as an array of uniforms in [0, 1) drawn by the caller from
its :class:`numpy.random.Generator`, so the caller's generator stays the only source of randomness
(a saved bit-generator state restores a run exactly) and several engines never share a stream.
The public, validating wrappers live in :mod:`evoctl.ga.operators`; the plain-Python oracles of
every kernel live in ``tests/oracles.py``.

Layout of the uniforms of one generation (:func:`generation_step_kernel`): the offspring are bred
in pairs, and pair ``p`` reads the ``5 + 3 G`` uniforms starting at ``p * (5 + 3 G)``:

====================  ==========================================================
offset                use
====================  ==========================================================
0, 1                  first binary tournament (two contestants)
2, 3                  second binary tournament
4                     crossover decision (cross when ``u < crossover_rate``)
5 + g                 BLX-alpha position of gene ``g``, shared by the two children, or
                      (pair not crossed) the perturbation of gene ``g``
5 + G + c G + g       mutation of gene ``g`` of child ``c`` (0 or 1)
====================  ==========================================================

Two economies keep the block small (drawing it is most of the engine's time per generation):
the two children of a pair are the mirror images of each other within the parents' extended
interval, as in DEAP's ``cxBlend`` (each child alone is BLX-alpha distributed); and a gene mutates
when ``u < rate``, its new value then being ``u / rate``, which is uniform on [0, 1) given the
decision, so one uniform serves both.

A pair that is not crossed does not pass on two copies of its parents, whose evaluations would be
wasted on a deterministic fitness: each gene takes, with probability ``1 / G``, a polynomial step
of distribution index :data:`PERTURB_ETA` (Deb and Goyal's mutation), in opposite directions in
the two children, drawn from the crossover's unused uniform (unless the mutation rate is 0,
which turns every random change of a gene off). On Rosenbrock-6 at 30 x 50 this
lowers the median best from 4.05 to 3.52 over 100 seeds (3.35 to 3.14 over seeds 1000-1019),
Rastrigin-6 from 4.31 to 3.62 (``benchmarks/bench_ga.py``).

References
----------
.. [1] D. E. Goldberg and K. Deb, "A comparative analysis of selection schemes used in genetic
   algorithms", Foundations of Genetic Algorithms 1, 1991, pp. 69-93 (tournament selection).
.. [2] L. J. Eshelman and J. D. Schaffer, "Real-coded genetic algorithms and interval-schemata",
   Foundations of Genetic Algorithms 2, 1993, pp. 187-202 (BLX-alpha crossover).
.. [3] Z. Michalewicz, "Genetic Algorithms + Data Structures = Evolution Programs", Springer,
   1992, ch. 6 (uniform mutation of real-coded genes).
.. [4] K. Deb and M. Goyal, "A combined genetic adaptive search (GeneAS) for engineering
   design", Computer Science and Informatics 26(4), 1996, pp. 30-45 (polynomial mutation).
"""

from __future__ import annotations

import numpy as np

from evoctl._jit import njit

__all__ = [
    "blend_crossover_kernel",
    "elite_kernel",
    "first_outside_kernel",
    "generation_step_kernel",
    "n_generation_uniforms",
    "reflect",
    "reflect_kernel",
    "store_fitness_kernel",
    "tournament_kernel",
    "uniform_mutation_kernel",
]


def n_generation_uniforms(population_size: int, n_genes: int, n_elite: int) -> int:
    """Return how many uniforms :func:`generation_step_kernel` reads for one generation."""
    n_pairs = (population_size - n_elite + 1) // 2
    return n_pairs * (5 + 3 * n_genes)


@njit
def reflect(x: float, lower: float, upper: float) -> float:
    """Fold ``x`` into ``[lower, upper]`` by mirroring at the bounds (as often as needed).

    Mirroring keeps a child that overshoots a bound near that bound instead of piling children on
    the bound itself, which pure clipping does (a point mass that collapses the population there).
    """
    if lower <= x <= upper:
        return x
    width = upper - lower
    y = (x - lower) % (2.0 * width)
    if y > width:
        y = 2.0 * width - y
    # The final min/max only absorbs the last-bit rounding of lower + y.
    return min(max(lower + y, lower), upper)


@njit
def reflect_kernel(x: np.ndarray, bounds: np.ndarray, out: np.ndarray) -> None:
    """Reflect every gene of ``x`` (n, G) into its ``bounds`` (G, 2), into ``out``."""
    n, n_genes = x.shape
    for i in range(n):
        for g in range(n_genes):
            out[i, g] = reflect(x[i, g], bounds[g, 0], bounds[g, 1])


@njit
def _contestant(u: float, n: int) -> int:
    # u < 1, but u * n can round up to n for n near 2**53 / n; clamp for safety.
    return min(int(u * n), n - 1)


@njit
def _tournament(fitness: np.ndarray, u0: float, u1: float) -> int:
    # Binary tournament with replacement; the first contestant wins ties.
    n = fitness.shape[0]
    i = _contestant(u0, n)
    j = _contestant(u1, n)
    return i if fitness[i] <= fitness[j] else j


@njit
def tournament_kernel(fitness: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
    """Binary tournaments: ``out[k]`` is the fitter of contestants drawn by ``u[k, 0:2]``."""
    for k in range(out.shape[0]):
        out[k] = _tournament(fitness, u[k, 0], u[k, 1])


@njit
def _blend_pair(a: float, b: float, alpha: float, u: float) -> tuple[float, float]:
    # BLX-alpha with gamma uniform on [-alpha, 1 + alpha]: the first child is uniform on
    # [min - alpha d, max + alpha d], d = |a - b|, and the second is its mirror image.
    gamma = (1.0 + 2.0 * alpha) * u - alpha
    return a + gamma * (b - a), b - gamma * (b - a)


@njit
def blend_crossover_kernel(
    parents_a: np.ndarray,
    parents_b: np.ndarray,
    bounds: np.ndarray,
    alpha: float,
    u: np.ndarray,
    out_a: np.ndarray,
    out_b: np.ndarray,
) -> None:
    """BLX-alpha crossover of pairs (n, G), reflected into ``bounds`` (G, 2); ``u`` is (n, G)."""
    n, n_genes = parents_a.shape
    for i in range(n):
        for g in range(n_genes):
            ca, cb = _blend_pair(parents_a[i, g], parents_b[i, g], alpha, u[i, g])
            out_a[i, g] = reflect(ca, bounds[g, 0], bounds[g, 1])
            out_b[i, g] = reflect(cb, bounds[g, 0], bounds[g, 1])


@njit
def _mutate(x: float, low: float, high: float, rate: float, u: float) -> float:
    # Given u < rate, u / rate is uniform on [0, 1): one uniform decides and places.
    if u < rate:
        return min(low + (u / rate) * (high - low), high)
    return x


PERTURB_ETA = 100.0
"""Distribution index of the polynomial perturbation of a pair that is not crossed (large: steps
of about a hundredth of the range; chosen by ``benchmarks/bench_ga.py``, eta 50-200 measure
alike)."""


@njit
def _polynomial(x: float, low: float, high: float, eta: float, v: float) -> float:
    # Deb's polynomial bounded mutation (DEAP's mutPolynomialBounded) at the uniform v: below
    # 0.5 a step towards low, above it towards high, both within the bounds.
    width = high - low
    power = 1.0 / (eta + 1.0)
    if v < 0.5:
        xy = 1.0 - (x - low) / width
        val = 2.0 * v + (1.0 - 2.0 * v) * xy ** (eta + 1.0)
        dq = val**power - 1.0
    else:
        xy = 1.0 - (high - x) / width
        val = 2.0 * (1.0 - v) + 2.0 * (v - 0.5) * xy ** (eta + 1.0)
        dq = 1.0 - val**power
    return min(max(x + dq * width, low), high)


@njit
def _perturb_pair(
    a: float, b: float, low: float, high: float, n_genes: int, v: float
) -> tuple[float, float]:
    # A pair that is not crossed: with probability 1 / G (v < 1 / G) the gene takes a polynomial
    # step, in opposite directions in the two children (v G and 1 - v G, uniform on [0, 1)).
    if v * n_genes < 1.0:
        w = v * n_genes
        return (
            _polynomial(a, low, high, PERTURB_ETA, w),
            _polynomial(b, low, high, PERTURB_ETA, 1.0 - w),
        )
    return a, b


@njit
def uniform_mutation_kernel(
    x: np.ndarray, bounds: np.ndarray, rate: float, u: np.ndarray, out: np.ndarray
) -> None:
    """Uniform mutation: gene ``g`` is redrawn uniformly in ``bounds[g]`` when ``u < rate``."""
    n, n_genes = x.shape
    for i in range(n):
        for g in range(n_genes):
            out[i, g] = _mutate(x[i, g], bounds[g, 0], bounds[g, 1], rate, u[i, g])


@njit
def elite_kernel(fitness: np.ndarray, out: np.ndarray) -> None:
    """Write the indices of the ``out.shape[0]`` fittest into ``out``, best first (ties: lower)."""
    n = fitness.shape[0]
    for k in range(out.shape[0]):
        best = -1
        for i in range(n):
            taken = False
            for m in range(k):
                if out[m] == i:
                    taken = True
                    break
            if not taken and (best < 0 or fitness[i] < fitness[best]):
                best = i
        out[k] = best


@njit
def generation_step_kernel(
    population: np.ndarray,
    fitness: np.ndarray,
    bounds: np.ndarray,
    crossover_rate: float,
    mutation_rate: float,
    alpha: float,
    u: np.ndarray,
    out_population: np.ndarray,
    out_fitness: np.ndarray,
    elite: np.ndarray,
) -> None:
    """Breed one generation: elitism, tournaments, BLX-alpha or perturbation, uniform mutation.

    Rows ``0 .. E - 1`` of ``out_population`` (E = ``elite.shape[0]``) receive the elite, best
    first, and ``out_fitness`` their fitness; the other rows receive offspring, with fitness NaN
    (not yet evaluated). ``fitness`` must hold no NaN (the caller maps NaN to +inf). The uniforms
    ``u`` follow the layout of the module docstring; ``elite`` (E,) is a scratch buffer.
    """
    n, n_genes = population.shape
    n_elite = elite.shape[0]
    elite_kernel(fitness, elite)
    for k in range(n_elite):
        for g in range(n_genes):
            out_population[k, g] = population[elite[k], g]
        out_fitness[k] = fitness[elite[k]]

    stride = 5 + 3 * n_genes
    n_pairs = (n - n_elite + 1) // 2
    perturb = mutation_rate > 0.0  # a zero rate turns every random change of a gene off
    for p in range(n_pairs):
        base = p * stride
        ia = _tournament(fitness, u[base], u[base + 1])
        ib = _tournament(fitness, u[base + 2], u[base + 3])
        cross = u[base + 4] < crossover_rate
        row_a = n_elite + 2 * p
        row_b = row_a + 1
        has_b = row_b < n
        for g in range(n_genes):
            low = bounds[g, 0]
            high = bounds[g, 1]
            a = population[ia, g]
            b = population[ib, g]
            if cross:
                a, b = _blend_pair(a, b, alpha, u[base + 5 + g])
                a = reflect(a, low, high)
                b = reflect(b, low, high)
            elif perturb:
                a, b = _perturb_pair(a, b, low, high, n_genes, u[base + 5 + g])
            m = base + 5 + n_genes + g
            out_population[row_a, g] = _mutate(a, low, high, mutation_rate, u[m])
            if has_b:
                out_population[row_b, g] = _mutate(b, low, high, mutation_rate, u[m + n_genes])
        out_fitness[row_a] = np.nan
        if has_b:
            out_fitness[row_b] = np.nan


@njit
def store_fitness_kernel(
    fitness: np.ndarray, start: int, values: np.ndarray
) -> tuple[int, float, float]:
    """Store ``values`` into ``fitness[start:]`` with NaN as +inf; return best index, best, mean.

    The mean is over the finite entries (NaN when none is finite), so that one failed evaluation
    does not hide the progress of the others in a history plot.
    """
    for i in range(values.shape[0]):
        v = values[i]
        fitness[start + i] = np.inf if np.isnan(v) else v
    best = 0
    total = 0.0
    count = 0
    for i in range(fitness.shape[0]):
        f = fitness[i]
        if f < fitness[best]:
            best = i
        if np.isfinite(f):
            total += f
            count += 1
    mean = total / count if count > 0 else np.nan
    return best, fitness[best], mean


@njit
def first_outside_kernel(x: np.ndarray, bounds: np.ndarray) -> int:
    """Row-major index ``i * G + g`` of the first gene of ``x`` (n, G) not within its bounds.

    A gene is within ``bounds[g]`` = (low, high) when ``low <= x[i, g] <= high``: NaN never is,
    and with finite bounds neither is an infinity. Returns -1 when every gene is within.
    """
    n, n_genes = x.shape
    for i in range(n):
        for g in range(n_genes):
            v = x[i, g]
            if not (v >= bounds[g, 0] and v <= bounds[g, 1]):
                return i * n_genes + g
    return -1
