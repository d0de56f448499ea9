"""What the genetic algorithm reports: per-generation information and the result of a run."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["EvolveResult", "GenerationInfo", "History", "Individual"]


class Individual(NamedTuple):
    """One individual and its fitness."""

    x: NDArray[np.float64]
    """Genes, shape (G,) (a copy)."""
    fun: float
    """Fitness (minimised); +inf stands for a NaN or infinite evaluation."""


class History(NamedTuple):
    """Fitness per evaluated generation; entry 0 is the generation the run started from."""

    best: NDArray[np.float64]
    """Best fitness of each generation, shape (nit + 1,)."""
    mean: NDArray[np.float64]
    """Mean of the finite fitness values of each generation, shape (nit + 1,) (NaN if none)."""


class GenerationInfo(NamedTuple):
    """What a termination criterion and a progress callback see after each generation."""

    nit: int
    """Generations bred in this run so far (0 after the initial evaluation)."""
    nfev: int
    """Individuals evaluated in this run so far."""
    best_fun: float
    """Best fitness of the current population."""
    mean_fun: float
    """Mean of its finite fitness values."""
    best_x: NDArray[np.float64]
    """Genes of the best individual, shape (G,) (a copy)."""
    elapsed: float
    """Time since the run started (s), on the run's clock."""
    progress: float = float("nan")
    """Progress of the termination criterion, in [0, 1] (NaN while it is being computed)."""


@dataclass(frozen=True)
class EvolveResult:
    """The outcome of :func:`evoctl.ga.evolve` or :meth:`evoctl.ga.GeneticAlgorithm.run`.

    Without ``dynamic_fitness``, elitism makes ``fun`` the best fitness ever evaluated. With it,
    ``x`` and ``fun`` are the best of the last generation, on the last fitness.
    """

    x: NDArray[np.float64]
    """Genes of the best individual of the last generation, shape (G,)."""
    fun: float
    """Its fitness."""
    history: History
    """Best and mean fitness per generation, each of shape (nit + 1,)."""
    nfev: int
    """Number of individuals evaluated (rows passed to the fitness function)."""
    nit: int
    """Number of generations bred (the initial evaluation is not counted)."""
    elapsed: float
    """Duration of the run (s)."""
    message: str
    """Why the run stopped."""
    population: NDArray[np.float64]
    """The last population, shape (P, G), elite first."""
    population_fitness: NDArray[np.float64]
    """Its fitness, shape (P,)."""
