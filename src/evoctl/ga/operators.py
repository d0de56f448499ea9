"""Genetic operators on real-coded populations, checked and callable one by one.

Each function validates its inputs, raises :class:`evoctl.errors.ConfigError` naming the faulty
argument, draws its random numbers from ``rng`` and calls the compiled kernel of
:mod:`evoctl.ga._kernels`. :class:`evoctl.ga.GeneticAlgorithm` calls the kernels directly, with
inputs checked once; :func:`generation_step` here gives the same result for the same generator
state.

Populations are arrays (n_individuals, n_genes); bounds are arrays (n_genes, 2) of (low, high).

References
----------
.. [1] D. E. Goldberg and K. Deb, "A comparative analysis of selection schemes used in genetic
   algorithms", Foundations of Genetic Algorithms 1, 1991, pp. 69-93.
.. [2] L. J. Eshelman and J. D. Schaffer, "Real-coded genetic algorithms and interval-schemata",
   Foundations of Genetic Algorithms 2, 1993, pp. 187-202.
.. [3] Z. Michalewicz, "Genetic Algorithms + Data Structures = Evolution Programs", Springer,
   1992, ch. 6.
.. [4] M. D. McKay, R. J. Beckman and W. J. Conover, "A comparison of three methods for selecting
   values of input variables in the analysis of output from a computer code", Technometrics
   21(2), 1979, pp. 239-245 (Latin hypercube sampling).
.. [5] K. Deb and M. Goyal, "A combined genetic adaptive search (GeneAS) for engineering
   design", Computer Science and Informatics 26(4), 1996, pp. 30-45 (polynomial mutation).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from evoctl.errors import ConfigError
from evoctl.ga import _kernels

__all__ = [
    "as_bounds",
    "binary_tournament",
    "blend_crossover",
    "check_in_bounds",
    "checked_in_bounds",
    "elite_indices",
    "generation_step",
    "initial_population",
    "reflect_into_bounds",
    "uniform_mutation",
]

FloatArray = NDArray[np.float64]
Sampling = Literal["uniform", "latin"]


def as_bounds(bounds: ArrayLike | Sequence[tuple[float, float]]) -> FloatArray:
    """Validate gene bounds and return them as a float array (G, 2) of (low, high).

    Parameters
    ----------
    bounds : array_like, shape (G, 2), or sequence of (low, high)
        Lower and upper bound of each gene, in the gene's own unit. Both finite, low < high.

    Returns
    -------
    numpy.ndarray, shape (G, 2)
        A new float64 array.

    Raises
    ------
    ConfigError
        When the shape is not (G, 2) with G >= 1, or a bound is not finite, or low >= high; the
        message names the gene.
    """
    try:
        b = np.array(bounds, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            f"bounds must be an array (n_genes, 2) of (low, high) numbers: {exc}"
        ) from None
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise ConfigError(
            f"bounds must have shape (n_genes, 2) with n_genes >= 1, got shape {b.shape}"
        )
    for g in range(b.shape[0]):
        low, high = b[g]
        if not (np.isfinite(low) and np.isfinite(high)):
            raise ConfigError(f"bounds[{g}] = ({low}, {high}): both bounds must be finite")
        if not low < high:
            raise ConfigError(f"bounds[{g}] = ({low}, {high}): low must be < high")
    return b


def _population(x: ArrayLike, n_genes: int, name: str) -> FloatArray:
    try:
        a = np.array(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a numeric array (n, {n_genes}): {exc}") from None
    if a.ndim == 1 and a.shape[0] == n_genes:
        a = a.reshape(1, n_genes)
    if a.ndim != 2 or a.shape[1] != n_genes:
        raise ConfigError(f"{name} must have shape (n, {n_genes}), got shape {a.shape}")
    return a


def check_in_bounds(x: ArrayLike, bounds: ArrayLike, *, name: str = "individuals") -> FloatArray:
    """Return ``x`` as a float array (n, G) after checking that every gene is within its bounds.

    A single individual of shape (G,) is accepted and returned as (1, G).

    Raises
    ------
    ConfigError
        When the shape is wrong, or a gene is NaN, infinite or outside its bounds; the message
        names the row, the gene and the bounds. Out-of-bound individuals are rejected rather than
        clipped: a clipped individual is a different point, whose fitness nobody has vouched for.
    """
    return checked_in_bounds(x, as_bounds(bounds), name=name)


def checked_in_bounds(x: ArrayLike, bounds: FloatArray, *, name: str = "individuals") -> FloatArray:
    """:func:`check_in_bounds` with ``bounds`` already validated by :func:`as_bounds`.

    For callers that hold validated bounds (an engine checking what is injected into it), so
    that the bounds are not validated again on every call.
    """
    b = bounds
    a = _population(x, b.shape[0], name)
    # One compiled pass (the bounds are finite: a comparison also rejects NaN and infinities).
    k = _kernels.first_outside_kernel(a, b)
    if k >= 0:
        i, g = divmod(k, b.shape[0])
        raise ConfigError(
            f"{name}[{i}, {g}] = {a[i, g]} is outside bounds[{g}] = "
            f"({b[g, 0]}, {b[g, 1]}) (or not finite); out-of-bound individuals are rejected, "
            "not clipped"
        )
    return a


def _check_rng(rng: Any) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(
            f"rng must be a numpy.random.Generator (e.g. numpy.random.default_rng(seed)), "
            f"got {type(rng).__name__}"
        )
    return rng


def _check_rate(value: float, name: str) -> float:
    v = float(value)
    if not 0.0 <= v <= 1.0:
        raise ConfigError(f"{name} must be a probability in [0, 1], got {value}")
    return v


def _check_alpha(alpha: float) -> float:
    a = float(alpha)
    if not (np.isfinite(a) and a >= 0.0):
        raise ConfigError(f"alpha (BLX-alpha extension) must be finite and >= 0, got {alpha}")
    return a


def _fitness(fitness: ArrayLike, n: int | None = None) -> FloatArray:
    f = np.array(fitness, dtype=np.float64)
    if f.ndim != 1 or f.shape[0] < 1 or (n is not None and f.shape[0] != n):
        want = f"({n},)" if n is not None else "(n,) with n >= 1"
        raise ConfigError(f"fitness must have shape {want}, got shape {f.shape}")
    f[np.isnan(f)] = np.inf  # NaN ranks worst, never wins a tournament
    return f


def initial_population(
    bounds: ArrayLike,
    size: int,
    rng: np.random.Generator,
    *,
    sampling: Sampling = "uniform",
    initial: ArrayLike | None = None,
) -> FloatArray:
    """Draw an initial population within the bounds, with optional injected individuals first.

    Parameters
    ----------
    bounds : array_like, shape (G, 2)
        Gene bounds, see :func:`as_bounds`.
    size : int
        Population size P >= 1.
    rng : numpy.random.Generator
        Source of randomness.
    sampling : {"uniform", "latin"}
        ``"uniform"``: independent uniform genes; ``"latin"``: a Latin hypercube [4]_ (each gene's
        range cut into P strata, one individual per stratum), which spreads a small population.
    initial : array_like, shape (k, G), optional
        Known individuals (k <= P) placed in rows ``0 .. k-1`` unchanged; they must lie within
        the bounds (see :func:`check_in_bounds`). The random rows are drawn all the same, so the
        rest of the run does not depend on k.

    Returns
    -------
    numpy.ndarray, shape (P, G)
    """
    b = as_bounds(bounds)
    _check_rng(rng)
    size = int(size)
    if size < 1:
        raise ConfigError(f"population size must be >= 1, got {size}")
    n_genes = b.shape[0]
    low, high = b[:, 0], b[:, 1]
    if sampling == "uniform":
        unit = rng.random((size, n_genes))
    elif sampling == "latin":
        strata = np.column_stack([rng.permutation(size) for _ in range(n_genes)])
        unit = (strata + rng.random((size, n_genes))) / size
    else:
        raise ConfigError(f"sampling must be 'uniform' or 'latin', got {sampling!r}")
    pop = low + unit * (high - low)
    # Rounding can land exactly on high; the population must stay within [low, high].
    np.minimum(pop, high, out=pop)
    if initial is not None:
        inj = check_in_bounds(initial, b, name="initial")
        if inj.shape[0] > size:
            raise ConfigError(
                f"initial holds {inj.shape[0]} individuals, more than the population size {size}"
            )
        pop[: inj.shape[0]] = inj
    return pop


def reflect_into_bounds(x: ArrayLike, bounds: ArrayLike) -> FloatArray:
    """Fold every gene into its bounds by mirroring at them (as often as needed).

    A gene ``low - d`` becomes ``low + d``; a gene ``high + d`` becomes ``high - d``; genes
    within the bounds are unchanged. Unlike clipping, this puts no probability mass on the bounds
    themselves, so bounded offspring do not collapse onto a bound.

    Parameters
    ----------
    x : array_like, shape (n, G)
        Finite genes.
    bounds : array_like, shape (G, 2)

    Returns
    -------
    numpy.ndarray, shape (n, G)
    """
    b = as_bounds(bounds)
    a = _population(x, b.shape[0], "x")
    if not np.isfinite(a).all():
        raise ConfigError("x must be finite to be reflected into the bounds")
    out = np.empty_like(a)
    _kernels.reflect_kernel(a, b, out)
    return out


def binary_tournament(fitness: ArrayLike, n: int, rng: np.random.Generator) -> NDArray[np.int64]:
    """Select ``n`` individuals by binary tournament (Goldberg and Deb [1]_), minimising.

    Each tournament draws two contestants uniformly with replacement; the one of lower fitness
    wins (the first drawn wins ties). NaN fitness counts as +inf.

    Parameters
    ----------
    fitness : array_like, shape (P,)
        Fitness to minimise.
    n : int
        Number of tournaments (size of the mating pool).
    rng : numpy.random.Generator

    Returns
    -------
    numpy.ndarray of int64, shape (n,)
        Indices of the winners into the population.
    """
    f = _fitness(fitness)
    _check_rng(rng)
    n = int(n)
    if n < 0:
        raise ConfigError(f"n (number of tournaments) must be >= 0, got {n}")
    u = rng.random((n, 2))
    out = np.empty(n, dtype=np.int64)
    _kernels.tournament_kernel(f, u, out)
    return out


def blend_crossover(
    parents_a: ArrayLike,
    parents_b: ArrayLike,
    bounds: ArrayLike,
    rng: np.random.Generator,
    *,
    alpha: float = 0.5,
) -> tuple[FloatArray, FloatArray]:
    """BLX-alpha crossover (Eshelman and Schaffer [2]_), children reflected into the bounds.

    For each gene of a pair of parents with values ``a``, ``b``, a ``gamma`` is drawn uniformly on
    ``[-alpha, 1 + alpha]`` and the children are ``a + gamma (b - a)`` and ``b - gamma (b - a)``:
    each is uniform on ``[min(a, b) - alpha d, max(a, b) + alpha d]``, ``d = |a - b|``, and the
    second is the mirror image of the first (the form of DEAP's ``cxBlend``). Both are then
    folded into the gene's bounds by :func:`reflect_into_bounds`.

    Parameters
    ----------
    parents_a, parents_b : array_like, shape (n, G)
        The pairs of parents, row by row, within the bounds.
    bounds : array_like, shape (G, 2)
    rng : numpy.random.Generator
    alpha : float
        Extension of the parents' interval on each side, as a fraction of its length (>= 0);
        0.5 is the value Eshelman and Schaffer recommend.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray), each of shape (n, G)
        The two children of each pair.
    """
    b = as_bounds(bounds)
    a_ = check_in_bounds(parents_a, b, name="parents_a")
    b_ = check_in_bounds(parents_b, b, name="parents_b")
    if a_.shape != b_.shape:
        raise ConfigError(
            f"parents_a and parents_b must have the same shape, got {a_.shape} and {b_.shape}"
        )
    _check_rng(rng)
    alpha = _check_alpha(alpha)
    u = rng.random(a_.shape)
    out_a = np.empty_like(a_)
    out_b = np.empty_like(b_)
    _kernels.blend_crossover_kernel(a_, b_, b, alpha, u, out_a, out_b)
    return out_a, out_b


def uniform_mutation(
    population: ArrayLike, bounds: ArrayLike, rng: np.random.Generator, *, rate: float
) -> FloatArray:
    """Uniform mutation (Michalewicz [3]_): each gene, with probability ``rate``, is redrawn.

    A mutated gene is drawn uniformly within its bounds; the others are copied. One uniform
    ``u`` per gene does both: the gene mutates when ``u < rate`` and becomes
    ``low + (u / rate) (high - low)``.

    Parameters
    ----------
    population : array_like, shape (n, G)
    bounds : array_like, shape (G, 2)
    rng : numpy.random.Generator
    rate : float
        Per-gene mutation probability in [0, 1] (the paper's Table 1 uses 0.02).

    Returns
    -------
    numpy.ndarray, shape (n, G)
        A new array; ``population`` is not modified.
    """
    b = as_bounds(bounds)
    x = _population(population, b.shape[0], "population")
    _check_rng(rng)
    rate = _check_rate(rate, "rate")
    u = rng.random(x.shape)
    out = np.empty_like(x)
    _kernels.uniform_mutation_kernel(x, b, rate, u, out)
    return out


def elite_indices(fitness: ArrayLike, n_elite: int) -> NDArray[np.int64]:
    """Return the indices of the ``n_elite`` lowest fitness values, best first (ties: lower index).

    NaN fitness counts as +inf.
    """
    f = _fitness(fitness)
    n_elite = int(n_elite)
    if not 0 <= n_elite <= f.shape[0]:
        raise ConfigError(f"n_elite must be in [0, {f.shape[0]}], got {n_elite}")
    out = np.empty(n_elite, dtype=np.int64)
    _kernels.elite_kernel(f, out)
    return out


def generation_step(
    population: ArrayLike,
    fitness: ArrayLike,
    bounds: ArrayLike,
    rng: np.random.Generator,
    *,
    n_elite: int = 1,
    crossover_rate: float = 0.8,
    mutation_rate: float = 0.02,
    alpha: float = 0.5,
) -> FloatArray:
    """Breed the next generation of a real-coded GA (one generation of the paper's section 3.4).

    Algorithm::

        elite   <- the n_elite fittest of population, unchanged, in rows 0 .. n_elite-1
        repeat until the population is full:
            a, b <- two binary-tournament winners                 (Goldberg and Deb [1]_)
            with probability crossover_rate: children <- BLX-alpha(a, b), reflected into the
                                                      bounds       (Eshelman and Schaffer [2]_)
            otherwise:                        children <- a and b, each gene with
                                                      probability 1/G moved by opposite
                                                      polynomial steps (eta 100, Deb [5]_;
                                                      none when mutation_rate is 0)
            each gene of each child, with probability mutation_rate, is redrawn uniformly
                                                      within its bounds   (Michalewicz [3]_)

    Parameters
    ----------
    population : array_like, shape (P, G)
        Current population, within the bounds.
    fitness : array_like, shape (P,)
        Its fitness, to minimise; NaN counts as +inf.
    bounds : array_like, shape (G, 2)
    rng : numpy.random.Generator
    n_elite : int
        Number of fittest individuals copied unchanged, 1 <= n_elite < P.
    crossover_rate, mutation_rate : float
        Probabilities in [0, 1]; the paper's Table 1 uses 0.8 and 0.02 (per gene).
    alpha : float
        BLX-alpha extension, >= 0.

    Returns
    -------
    numpy.ndarray, shape (P, G)
        The next population; rows ``0 .. n_elite-1`` are the elite, best first.
    """
    b = as_bounds(bounds)
    pop = check_in_bounds(population, b, name="population")
    n, n_genes = pop.shape
    f = _fitness(fitness, n)
    _check_rng(rng)
    n_elite = int(n_elite)
    if not 1 <= n_elite < n:
        raise ConfigError(f"n_elite must be in [1, {n - 1}] for a population of {n}, got {n_elite}")
    pc = _check_rate(crossover_rate, "crossover_rate")
    pm = _check_rate(mutation_rate, "mutation_rate")
    alpha = _check_alpha(alpha)
    u = rng.random(_kernels.n_generation_uniforms(n, n_genes, n_elite))
    out = np.empty_like(pop)
    out_f = np.empty(n)
    elite = np.empty(n_elite, dtype=np.int64)
    _kernels.generation_step_kernel(pop, f, b, pc, pm, alpha, u, out, out_f, elite)
    return out
