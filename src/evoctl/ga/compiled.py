"""Compiled generation loops: a whole run of a static fitness in one call, specialised per kernel.

:class:`GeneticAlgorithm` steps from Python (``ask``/``tell``), which costs a few microseconds per
generation; where the fitness is itself a compiled kernel and does not change during the run
(control tuning on a fixed model, eq. 9), the whole run can be one compiled call. A
:class:`CompiledGA` is that run: the engine's breeding and bookkeeping kernels
(:mod:`evoctl.ga._kernels`) in the order of the ask/tell cycle, with the same random draws, so
that it gives the result of :class:`GeneticAlgorithm` with the same generator to the last bit
(``tests/control/test_tune.py`` checks it).

The fitness is two compiled kernels given to :func:`static_loop`:

- ``decode(genes, args, out)``: genes (n, G) -> phenotypes (n, W) (e.g. gains clipped into their
  bounds, or model parameters from logarithmic genes);
- ``rate(phenotypes, args, out)``: phenotypes (m, W) -> fitness (m,), to minimise.

``args`` is one tuple of arrays and numbers, passed through unchanged. The fitness being static,
the elite is not rated again and, with ``memo``, an offspring whose phenotype equals a parent's
(a pair that neither crossed over nor mutated) takes that parent's fitness instead of being
rated. Every evaluated generation increments ``heartbeat[0]``, so that a process watching a
shared heartbeat sees a busy run beat and a stopped or wedged one not.

Why a factory: numba caches neither a kernel that takes another kernel as an argument nor a
closure over one (both were measured to compile again in every process), and compiling the loop
costs seconds. :func:`static_loop` therefore copies the loop's template with ``decode`` and
``rate`` bound as globals, under a name of its own, and compiles that: one cached, fully
specialised loop per fitness, made once when the fitness's module is imported, as fast as a loop
written by hand around that fitness. The cache folder changes with every source change of evoctl
(:mod:`evoctl._jit`), so a changed fitness kernel never meets a stale loop.
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from evoctl._copy import copy1, copy2
from evoctl._jit import njit
from evoctl.errors import ConfigError
from evoctl.ga._kernels import generation_step_kernel, n_generation_uniforms, store_fitness_kernel
from evoctl.ga.heartbeat import check_heartbeat, new_heartbeat
from evoctl.ga.operators import _check_alpha, _check_rate, as_bounds, initial_population
from evoctl.ga.result import History

FloatArray = npt.NDArray[np.float64]

__all__ = ["CompiledGA", "CompiledRun", "dynamic_loop", "static_loop"]


def decode(genes: np.ndarray, args: Any, out: np.ndarray) -> None:  # pragma: no cover
    """Stand in for the fitness's kernel, which :func:`static_loop` binds (template only)."""
    raise TypeError("the loop template's decode: use static_loop(decode, rate)")


def rate(phenotypes: np.ndarray, args: Any, out: np.ndarray) -> None:  # pragma: no cover
    """Stand in for the fitness's kernel, which :func:`static_loop` binds (template only)."""
    raise TypeError("the loop template's rate: use static_loop(decode, rate)")


def _rate_offspring(
    phen: np.ndarray,
    parent_phen: np.ndarray,
    parent_fitness: np.ndarray,
    memo: bool,
    args: Any,
    buf: np.ndarray,
    buf_out: np.ndarray,
    out: np.ndarray,
) -> int:
    # With memo, phenotypes equal to a parent's take its fitness; the others are rated in one
    # batch. Returns how many were rated.
    n, w = phen.shape
    todo = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):
        found = -1
        if memo:
            for j in range(parent_phen.shape[0]):
                same = True
                for c in range(w):
                    if phen[i, c] != parent_phen[j, c]:
                        same = False
                        break
                if same:
                    found = j
                    break
        if found >= 0:
            out[i] = parent_fitness[found]
        else:
            for c in range(w):
                buf[m, c] = phen[i, c]
            todo[m] = i
            m += 1
    if m > 0:
        rate(buf[:m], args, buf_out[:m])
        for r in range(m):
            out[todo[r]] = buf_out[r]
    return m


def _static_loop(
    population: np.ndarray,
    bounds: np.ndarray,
    width: int,
    n_elite: int,
    crossover_rate: float,
    mutation_rate: float,
    alpha: float,
    uniforms: np.ndarray,
    memo: bool,
    args: Any,
    fitness: np.ndarray,
    initial_fitness: np.ndarray,
    hist_best: np.ndarray,
    hist_mean: np.ndarray,
    heartbeat: np.ndarray,
) -> tuple[int, int]:
    # The engine's cycle X = ask(); tell(f(X)) with a static fitness: the same kernels in the
    # same order as GeneticAlgorithm.ask/tell. `population` (P, G) holds the initial genes on
    # entry and the final ones on exit, `fitness` (P,) their fitness; `uniforms` (generations,
    # n) are the engine's per-generation draws; phenotypes are (P, width).
    # Returns (index of the best, phenotypes rated).
    n = population.shape[0]
    cur_pop = population.copy()
    nxt_pop = np.empty_like(cur_pop)
    cur_phen = np.empty((n, width))
    nxt_phen = np.empty((n, width))
    cur_fit = np.empty(n)
    nxt_fit = np.empty(n)
    elite = np.empty(n_elite, dtype=np.int64)
    buf = np.empty((n, width))
    buf_out = np.empty(n)
    vals = np.empty(n)
    decode(cur_pop, args, cur_phen)
    rate(cur_phen, args, vals)
    nfev = n
    copy1(initial_fitness, vals)
    # np.int64(0), not 0: a literal would compile store_fitness_kernel for a type of its own
    # (numba types a constant argument as Literal[int](0)) beside the int64 of n_elite and tell().
    best, fun, mean = store_fitness_kernel(cur_fit, np.int64(0), vals)  # type: ignore[arg-type]
    hist_best[0] = fun
    hist_mean[0] = mean
    heartbeat[0] += 1
    m = n - n_elite
    for gen in range(uniforms.shape[0]):
        generation_step_kernel(
            cur_pop, cur_fit, bounds, crossover_rate, mutation_rate, alpha, uniforms[gen],
            nxt_pop, nxt_fit, elite,
        )  # fmt: skip
        decode(nxt_pop, args, nxt_phen)
        nfev += _rate_offspring(
            nxt_phen[n_elite:], cur_phen, cur_fit, memo, args, buf, buf_out, vals[:m]
        )
        best, fun, mean = store_fitness_kernel(nxt_fit, n_elite, vals[:m])
        hist_best[gen + 1] = fun
        hist_mean[gen + 1] = mean
        heartbeat[0] += 1
        cur_pop, nxt_pop = nxt_pop, cur_pop
        cur_phen, nxt_phen = nxt_phen, cur_phen
        cur_fit, nxt_fit = nxt_fit, cur_fit
    copy2(population, cur_pop)
    copy1(fitness, cur_fit)
    return best, nfev


def _dynamic_loop(
    cur_pop: np.ndarray,
    nxt_pop: np.ndarray,
    cur_fit: np.ndarray,
    nxt_fit: np.ndarray,
    bounds: np.ndarray,
    width: int,
    n_elite: int,
    crossover_rate: float,
    mutation_rate: float,
    alpha: float,
    uniforms: np.ndarray,
    pending: np.ndarray,
    args: Any,
    hist_best: np.ndarray,
    hist_mean: np.ndarray,
    heartbeat: np.ndarray,
) -> int:
    # The engine's cycle X = ask(); tell(f(X)) of an evaluated engine with a dynamic fitness
    # (every individual rated again each generation): the kernels of GeneticAlgorithm.ask/tell
    # in their order. `cur_pop`/`cur_fit` are the engine's current buffers, `nxt_*` its other
    # ones; generation g breeds from one into the other, so after the loop the result is in
    # `cur_*` for an even number of generations and in `nxt_*` for an odd one. `pending` (k, G)
    # takes the last k rows of the first generation bred (ask's injection). Returns the index of
    # the best in the last generation (0 when no generation runs).
    n = cur_pop.shape[0]
    phen = np.empty((n, width))
    vals = np.empty(n)
    elite = np.empty(n_elite, dtype=np.int64)
    k = pending.shape[0]
    best = 0
    for gen in range(uniforms.shape[0]):
        generation_step_kernel(
            cur_pop, cur_fit, bounds, crossover_rate, mutation_rate, alpha, uniforms[gen],
            nxt_pop, nxt_fit, elite,
        )  # fmt: skip
        if gen == 0 and k > 0:
            copy2(nxt_pop[n - k :], pending)
            nxt_fit[n - k :] = np.nan
        decode(nxt_pop, args, phen)
        rate(phen, args, vals)
        # np.int64(0), not 0: as in the static loop
        best, fun, mean = store_fitness_kernel(nxt_fit, np.int64(0), vals)  # type: ignore[arg-type]
        hist_best[gen] = fun
        hist_mean[gen] = mean
        heartbeat[0] += 1
        cur_pop, nxt_pop = nxt_pop, cur_pop
        cur_fit, nxt_fit = nxt_fit, cur_fit
    return best


def _bind(template: Callable[..., Any], name: str, kernels: dict[str, Any]) -> Any:
    # A copy of `template` whose globals name the given kernels, under a qualified name of its
    # own (numba's cache index is keyed on it).
    scope = dict(template.__globals__)
    scope.update(kernels)
    fn = types.FunctionType(template.__code__, scope, template.__name__)
    fn.__qualname__ = f"{template.__qualname__}__{name}"
    fn.__module__ = template.__module__
    return fn


def _loop_name(decode: Any, rate: Any) -> str:
    """Return a name for the loop of the kernels ``decode`` and ``rate`` (their import paths)."""
    return "__".join(
        f"{k.py_func.__module__}.{k.py_func.__qualname__}".replace(".", "_") for k in (decode, rate)
    )


def static_loop(decode: Any, rate: Any) -> Any:
    """Compile the static-fitness generation loop for the kernels ``decode`` and ``rate``.

    Call it once per fitness, at import time of the fitness's module, and hand the result to
    :class:`CompiledGA` (see the module docstring for the kernels' signatures).

    Parameters
    ----------
    decode, rate : numba dispatcher
        Compiled kernels (:func:`evoctl._jit.njit`).

    Returns
    -------
    numba dispatcher
        The loop; its arguments are those of :meth:`CompiledGA.run`'s call to it.
    """
    name = _loop_name(decode, rate)
    kernels = {"decode": decode, "rate": rate}
    offspring = njit(_bind(_rate_offspring, name, kernels))
    return njit(_bind(_static_loop, name, {**kernels, "_rate_offspring": offspring}))


def dynamic_loop(decode: Any, rate: Any) -> Any:
    """Compile the dynamic-fitness generation loop for the kernels ``decode`` and ``rate``.

    The loop that :meth:`evoctl.ga.GeneticAlgorithm.run_compiled` runs: generations of an
    engine made with ``dynamic_fitness=True`` (every individual rated again each generation, on
    data that moved since the last), in one compiled call with the engine's draws. Call it once
    per fitness, at import time of the fitness's module (see the module docstring for the
    kernels' signatures).

    Parameters
    ----------
    decode, rate : numba dispatcher
        Compiled kernels (:func:`evoctl._jit.njit`).

    Returns
    -------
    numba dispatcher
    """
    name = _loop_name(decode, rate)
    return njit(_bind(_dynamic_loop, name, {"decode": decode, "rate": rate}))


class CompiledRun(NamedTuple):
    """Outcome of :meth:`CompiledGA.run`."""

    population: FloatArray
    """Final population of genes (P, G), the elite first."""
    fitness: FloatArray
    """Its fitness (P,)."""
    initial_fitness: FloatArray
    """Fitness of the initial population (P,); injected individuals first."""
    best: int
    """Row of the best individual."""
    history: History
    """Best and mean fitness per generation (initial population first)."""
    nfev: int
    """Phenotypes rated (the elite and copies of a parent are not rated again)."""
    nit: int
    """Generations bred."""


class CompiledGA:
    """The genetic algorithm of :class:`evoctl.ga.GeneticAlgorithm` as one compiled run.

    Parameters
    ----------
    loop : numba dispatcher
        From :func:`static_loop` (the fitness).
    width : int
        W, columns of a phenotype.
    population_size : int
        P >= 2.
    crossover_rate, mutation_rate : float
        Probabilities in [0, 1] (Table 1: 0.8 and 0.02).
    n_elite : int
        1 <= n_elite < P.
    blend_alpha : float
        BLX-alpha extension, >= 0.
    memo : bool
        Take a parent's fitness for an offspring with the same phenotype (the result is the same
        either way, only faster).
    """

    def __init__(
        self,
        loop: Any,
        *,
        width: int,
        population_size: int,
        crossover_rate: float = 0.8,
        mutation_rate: float = 0.02,
        n_elite: int = 1,
        blend_alpha: float = 0.5,
        memo: bool = True,
    ) -> None:
        for name, value, low in (("population_size", population_size, 2), ("width", width, 1)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
                raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
        if (
            isinstance(n_elite, bool)
            or not isinstance(n_elite, int | np.integer)
            or not 1 <= n_elite < population_size
        ):
            raise ConfigError(
                f"n_elite must be an integer in [1, population_size), got {n_elite!r}"
            )
        self._loop = loop
        self._width = int(width)
        self._size = int(population_size)
        self._pc = _check_rate(crossover_rate, "crossover_rate")
        self._pm = _check_rate(mutation_rate, "mutation_rate")
        self._n_elite = int(n_elite)
        self._alpha = _check_alpha(blend_alpha)
        self._memo = bool(memo)
        self._spare_beat = new_heartbeat()

    @property
    def population_size(self) -> int:
        """P."""
        return self._size

    def warm_up(self, bounds: npt.ArrayLike, args: tuple[Any, ...]) -> None:
        """Load (or compile) the loop for these argument types, e.g. before a timed run.

        The first call of a cached kernel in a process reads it from disk (milliseconds).
        """
        b = as_bounds(bounds)
        n_u = n_generation_uniforms(2, b.shape[0], 1)
        pop = b[:, 0][None, :].repeat(2, axis=0)
        self._loop(
            pop, b, self._width, 1, self._pc, self._pm, self._alpha, np.empty((0, n_u)),
            self._memo, args, np.empty(2), np.empty(2), np.empty(1), np.empty(1),
            self._spare_beat,
        )  # fmt: skip

    def run(
        self,
        bounds: npt.ArrayLike,
        args: tuple[Any, ...],
        *,
        generations: int,
        rng: np.random.Generator,
        initial: npt.ArrayLike | None = None,
        heartbeat: npt.NDArray[np.int64] | None = None,
    ) -> CompiledRun:
        """Evolve a fresh population for ``generations`` generations on the static fitness.

        Parameters
        ----------
        bounds : array_like, shape (G, 2)
            Gene bounds.
        args : tuple
            Passed to the fitness kernels.
        generations : int
            Generations bred after the initial one (>= 0).
        rng : numpy.random.Generator
            Draws the initial population, then every generation's uniforms, as
            :class:`GeneticAlgorithm` would.
        initial : array_like, shape (k, G), optional
            Known individuals put unchanged into the initial population (within the bounds).
        heartbeat : ndarray of int64, optional
            Element 0 is incremented after every evaluated generation
            (:func:`evoctl.ga.heartbeat.check_heartbeat`).

        Returns
        -------
        CompiledRun
        """
        if isinstance(generations, bool) or not isinstance(generations, int | np.integer):
            raise ConfigError(f"generations must be an integer >= 0, got {generations!r}")
        if generations < 0:
            raise ConfigError(f"generations must be an integer >= 0, got {generations!r}")
        beat = self._spare_beat if heartbeat is None else check_heartbeat(heartbeat)
        gens = int(generations)
        pop = initial_population(bounds, self._size, rng, initial=initial)  # checks both
        b = np.ascontiguousarray(bounds, dtype=np.float64)
        n_u = n_generation_uniforms(self._size, b.shape[0], self._n_elite)
        uniforms = rng.random((gens, n_u))
        fit = np.empty(self._size)
        init_fit = np.empty(self._size)
        hist_best = np.empty(gens + 1)
        hist_mean = np.empty(gens + 1)
        best, nfev = self._loop(
            pop, b, self._width, self._n_elite, self._pc, self._pm, self._alpha, uniforms,
            self._memo, args, fit, init_fit, hist_best, hist_mean, beat,
        )  # fmt: skip
        return CompiledRun(
            population=pop,
            fitness=fit,
            initial_fitness=init_fit,
            best=int(best),
            history=History(hist_best, hist_mean),
            nfev=int(nfev),
            nit=gens,
        )
