"""The peer genetic algorithms (DEAP, PyGAD) set up like evoctl's, for side-by-side benchmarks.

Both are optional (``pip install evoctl[bench]``); :func:`available` says which are installed.
The settings mirror the paper's Table 1 as far as each library allows:

- DEAP: the generation loop of ``eaSimple`` (``selTournament(tournsize=2)``, then ``varAnd``
  with crossover probability 0.8 and mutation probability 1) with ``cxBlend(alpha=0.5)``
  clipped into the bounds (DEAP's own bounds idiom) and ``mutPolynomialBounded(eta=20)`` with a
  per-gene probability of ``1 / G`` (Deb's recommendation) unless given; elitism by hall of fame:
  each generation breeds ``P - 1`` offspring and the ``HallOfFame(1)``'s best joins them, as
  evoctl keeps one elite. Only changed individuals are evaluated, as ``eaSimple`` does, one at a
  time.
- PyGAD: tournament selection with K = 2, one elite, single-point crossover of probability 0.8 (it
  has no blend crossover), random mutation by replacement of probability 0.02 within the bounds.

Each runner takes a per-individual fitness (genes -> float, minimised) and returns the best
fitness found; the caller times it. :func:`run_pygad` also takes a batch fitness
(``batch=True``: population (n, G) -> values (n,)), as PyGAD's ``fitness_batch_size`` allows.
"""

from __future__ import annotations

import importlib.util
import random
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

OneFitness = Callable[[Sequence[float]], float]
"""A per-individual fitness: genes (G,) -> value to minimise."""
BatchFitness = Callable[[np.ndarray], np.ndarray]
"""A batch fitness: genes (n, G) -> values (n,) to minimise."""


def available() -> dict[str, bool]:
    """Which peer libraries are installed: ``{"deap": bool, "pygad": bool}``."""
    return {name: importlib.util.find_spec(name) is not None for name in ("deap", "pygad")}


def run_deap(
    fitness: OneFitness,
    bounds: np.ndarray,
    *,
    population_size: int,
    generations: int,
    seed: int,
    initial: Sequence[Sequence[float]] = (),
    crossover_rate: float = 0.8,
    mutation_rate: float | None = None,
    eta: float = 20.0,
    count: list[int] | None = None,
) -> float:
    """Run DEAP's ``eaSimple`` loop with hall-of-fame elitism and return the best value found.

    Parameters
    ----------
    fitness : callable
        Per-individual fitness, minimised.
    bounds : ndarray, shape (G, 2)
        ``(low, high)`` per gene.
    population_size, generations : int
        As in evoctl's runs.
    seed : int
        Seed of Python's global ``random`` module, which DEAP draws from.
    initial : sequence of gene vectors
        Individuals that replace the first random ones (the guarantee policy).
    crossover_rate : float
        Probability that a pair is crossed (Table 1: 0.8).
    mutation_rate : float or None
        Per-gene probability of the polynomial mutation; None for ``1 / G``.
    eta : float
        Distribution index of the polynomial mutation (20, the usual choice).
    count : list of int, optional
        If given, the number of fitness evaluations is appended to it.

    Returns
    -------
    float
        The hall of fame's best fitness.

    References
    ----------
    K. Deb and M. Goyal, "A combined genetic adaptive search (GeneAS) for engineering design",
    Computer Science and Informatics 26(4), 1996 (polynomial mutation).
    """
    from deap import algorithms, base, creator, tools

    if not hasattr(creator, "EvoctlFitnessMin"):
        creator.create("EvoctlFitnessMin", base.Fitness, weights=(-1.0,))
        creator.create("EvoctlIndividual", list, fitness=creator.EvoctlFitnessMin)
    lows = [float(b) for b in bounds[:, 0]]
    highs = [float(b) for b in bounds[:, 1]]
    indpb = 1.0 / len(lows) if mutation_rate is None else float(mutation_rate)
    random.seed(seed)

    def individual() -> Any:
        return creator.EvoctlIndividual(
            random.uniform(lo, hi) for lo, hi in zip(lows, highs, strict=True)
        )

    def mate(a: list[float], b: list[float]) -> tuple[list[float], list[float]]:
        tools.cxBlend(a, b, alpha=0.5)
        for child in (a, b):
            for i in range(len(child)):
                child[i] = min(max(child[i], lows[i]), highs[i])
        return a, b

    toolbox = base.Toolbox()
    toolbox.register("population", tools.initRepeat, list, individual)
    toolbox.register("evaluate", lambda ind: (fitness(ind),))
    toolbox.register("mate", mate)
    toolbox.register("mutate", tools.mutPolynomialBounded, eta=eta, low=lows, up=highs, indpb=indpb)
    toolbox.register("select", tools.selTournament, tournsize=2)
    population = toolbox.population(n=population_size)
    for ind, genes in zip(population, initial, strict=False):
        ind[:] = list(genes)
    hall = tools.HallOfFame(1)
    n_eval = 0
    for ind in population:
        ind.fitness.values = toolbox.evaluate(ind)
    n_eval += len(population)
    hall.update(population)
    for _ in range(generations):
        # eaSimple's generation (select, varAnd, evaluate the changed), plus the elite.
        offspring = toolbox.select(population, len(population) - 1)
        offspring = algorithms.varAnd(offspring, toolbox, cxpb=crossover_rate, mutpb=1.0)
        changed = [ind for ind in offspring if not ind.fitness.valid]
        for ind in changed:
            ind.fitness.values = toolbox.evaluate(ind)
        n_eval += len(changed)
        offspring.append(toolbox.clone(hall[0]))
        hall.update(offspring)
        population[:] = offspring
    if count is not None:
        count.append(n_eval)
    return float(hall[0].fitness.values[0])


def run_pygad(
    fitness: OneFitness | BatchFitness,
    bounds: np.ndarray,
    *,
    population_size: int,
    generations: int,
    seed: int,
    initial: Sequence[Sequence[float]] = (),
    crossover_rate: float = 0.8,
    mutation_rate: float = 0.02,
    batch: bool = False,
) -> float:
    """Run PyGAD on ``fitness`` and return the best value found (parameters as :func:`run_deap`).

    ``seed`` seeds PyGAD's own generators and the initial population. With ``batch=True``,
    ``fitness`` is a :data:`BatchFitness` (genes (n, G) -> values (n,)) and PyGAD rates the
    population in batches of ``population_size`` (``fitness_batch_size``); otherwise it is a
    :data:`OneFitness` called once per individual.
    """
    import pygad

    n_genes = bounds.shape[0]
    call: Callable[..., Any] = fitness

    def rate_batch(_ga: Any, solutions: Any, _indices: Any) -> np.ndarray:
        genes = np.asarray(solutions, dtype=np.float64).reshape(-1, n_genes)
        return -np.asarray(call(genes), dtype=np.float64)  # PyGAD maximises

    def rate_one(_ga: Any, solution: Any, _index: Any) -> float:
        return -float(call(solution))  # PyGAD maximises

    init = np.random.default_rng(seed).uniform(
        bounds[:, 0], bounds[:, 1], size=(population_size, bounds.shape[0])
    )
    for row, genes in zip(init, initial, strict=False):
        row[:] = genes
    ga = pygad.GA(
        num_generations=generations,
        num_parents_mating=population_size,
        fitness_func=rate_batch if batch else rate_one,
        fitness_batch_size=population_size if batch else None,
        initial_population=init,
        gene_space=[{"low": float(lo), "high": float(hi)} for lo, hi in bounds],
        parent_selection_type="tournament",
        K_tournament=2,
        keep_elitism=1,
        crossover_type="single_point",
        crossover_probability=crossover_rate,
        mutation_type="random",
        mutation_probability=mutation_rate,
        mutation_by_replacement=True,
        random_seed=seed,
        suppress_warnings=True,
    )
    ga.run()
    return float(-np.max(ga.last_generation_fitness))


__all__ = ["BatchFitness", "OneFitness", "available", "run_deap", "run_pygad"]
