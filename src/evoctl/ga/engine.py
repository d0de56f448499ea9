"""The real-coded genetic algorithm: a stepping class (ask/tell) and the :func:`evolve` facade.

One generation (paper section 3.4, Table 1): the ``n_elite`` fittest survive unchanged (elitism);
binary tournaments fill the mating pool; pairs cross over with probability ``crossover_rate`` by
BLX-alpha, children reflected into the bounds; each gene mutates with probability
``mutation_rate`` by uniform mutation. The whole step is one compiled call on preallocated buffers
(:func:`evoctl.ga._kernels.generation_step_kernel`), fed with one block of uniforms drawn from the
caller's generator, so the engine adds a few microseconds per generation to the fitness time.

References
----------
.. [1] K. C. Tan, C. Y. Cheong and Y. Peng, "A Genetic Approach for Real-Time Identification and
   Control of a Helicopter System", section 3.4 and Table 1.
.. [2] W. K. Lennon and K. M. Passino, "Genetic adaptive identification and control",
   Engineering Applications of Artificial Intelligence 12(2), 1999, pp. 185-200; and
   "Intelligent control for brake systems", IEEE Trans. Control Systems Technology 7(2), 1999
   (the general genetic adaptive controller, whose populations hold known individuals as a
   guarantee policy).
.. [3] D. E. Goldberg and K. Deb, "A comparative analysis of selection schemes used in genetic
   algorithms", Foundations of Genetic Algorithms 1, 1991, pp. 69-93.
.. [4] L. J. Eshelman and J. D. Schaffer, "Real-coded genetic algorithms and interval-schemata",
   Foundations of Genetic Algorithms 2, 1993, pp. 187-202.
.. [5] Z. Michalewicz, "Genetic Algorithms + Data Structures = Evolution Programs", Springer,
   1992, ch. 6.
"""

from __future__ import annotations

import collections
import copy
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import ArrayLike, NDArray

from evoctl.errors import ConfigError, EvoctlError
from evoctl.ga import _kernels
from evoctl.ga.heartbeat import check_heartbeat, new_heartbeat
from evoctl.ga.operators import (
    Sampling,
    _check_alpha,
    _check_rate,
    _check_rng,
    as_bounds,
    checked_in_bounds,
    initial_population,
)
from evoctl.ga.result import EvolveResult, GenerationInfo, History, Individual
from evoctl.ga.termination import MaxGenerations, Termination

__all__ = ["AskTellError", "FitnessFunction", "GeneticAlgorithm", "evolve"]

FitnessFunction = Callable[[NDArray[np.float64]], ArrayLike]
"""A batch fitness: population (n, G) -> fitness (n,) to minimise (NaN counts as +inf)."""

Callback = Callable[[GenerationInfo], Any]

_STATE_FORMAT = "evoctl.ga.GeneticAlgorithm/1"


class AskTellError(EvoctlError, RuntimeError):
    """``ask`` and ``tell`` were called out of order."""


class GeneticAlgorithm:
    """A real-coded genetic algorithm stepped by ``ask`` and ``tell``, minimising.

    Parameters
    ----------
    bounds : array_like, shape (G, 2), or sequence of (low, high)
        Bounds of the G genes; finite, low < high. Every individual stays within them.
    population_size : int
        P >= 2 (the paper: 10 for identification, 30 for control tuning).
    rng : numpy.random.Generator
        The only source of randomness: the same generator state gives the same run.
    crossover_rate : float
        Probability that a pair of parents crosses over (paper: 0.8).
    mutation_rate : float
        Per-gene probability of uniform mutation (paper: 0.02).
    n_elite : int
        Number of fittest individuals that survive unchanged, 1 <= n_elite < P (paper: 1).
    blend_alpha : float
        BLX-alpha extension, >= 0 (0.5, as recommended by Eshelman and Schaffer).
    initial : array_like, shape (k, G), optional
        Known individuals (k <= P) put unchanged into the initial population (Lennon and
        Passino's guarantee policy): with elitism the best fitness never gets worse than theirs.
        They must lie within the bounds: out-of-bound individuals are rejected with a
        :class:`~evoctl.errors.ConfigError`, not clipped, since a clipped individual is not the
        one the caller vouched for.
    sampling : {"uniform", "latin"}
        How the rest of the initial population is drawn (see
        :func:`evoctl.ga.operators.initial_population`).
    dynamic_fitness : bool
        Say True when the fitness changes between generations (a live data window moves): then
        every individual, the elite included, is evaluated again each generation, and
        :meth:`ask` always returns the whole population. With False the elite's fitness is kept
        and :meth:`ask` returns only the P - n_elite offspring after the first generation.
    history_limit : int, optional
        Keep the best and mean fitness of the last ``history_limit`` generations only (>= 1),
        e.g. one on-line instance's, so that an engine stepped for hours (and its
        :meth:`get_state`) stays small; None (default) keeps every generation's.

    Notes
    -----
    The cycle is ``X = ask(); tell(fitness(X))``. The first :meth:`ask` returns the initial
    population; each later one breeds a new generation from the last told one. ``ask`` returns a
    read-only view into the engine's buffers, valid until the next ``ask`` breeds; copy it to keep
    it. Calling ``ask`` again before ``tell`` returns the same rows. NaN fitness counts as +inf:
    it never wins a tournament nor becomes the best.

    Examples
    --------
    >>> import numpy as np
    >>> ga = GeneticAlgorithm([(-5, 5)] * 3, population_size=20, rng=np.random.default_rng(1))
    >>> for _ in range(50):
    ...     X = ga.ask()
    ...     ga.tell((X**2).sum(axis=1))
    >>> bool(ga.best.fun < 0.5)
    True
    """

    def __init__(
        self,
        bounds: ArrayLike,
        *,
        population_size: int,
        rng: np.random.Generator,
        crossover_rate: float = 0.8,
        mutation_rate: float = 0.02,
        n_elite: int = 1,
        blend_alpha: float = 0.5,
        initial: ArrayLike | None = None,
        sampling: Sampling = "uniform",
        dynamic_fitness: bool = False,
        history_limit: int | None = None,
    ) -> None:
        b = as_bounds(bounds)
        rng = _check_rng(rng)
        size = _check_int(population_size, "population_size", 2)
        n_elite = _check_int(n_elite, "n_elite", 1)
        if n_elite >= size:
            raise ConfigError(
                f"n_elite must be < population_size ({size}) so that offspring exist, got {n_elite}"
            )
        population = initial_population(b, size, rng, sampling=sampling, initial=initial)
        self._setup(
            b,
            population,
            rng,
            _check_rate(crossover_rate, "crossover_rate"),
            _check_rate(mutation_rate, "mutation_rate"),
            n_elite,
            _check_alpha(blend_alpha),
            bool(dynamic_fitness),
            _check_limit(history_limit),
        )

    def _setup(
        self,
        bounds: NDArray[np.float64],
        population: NDArray[np.float64],
        rng: np.random.Generator,
        crossover_rate: float,
        mutation_rate: float,
        n_elite: int,
        blend_alpha: float,
        dynamic_fitness: bool,
        history_limit: int | None,
    ) -> None:
        size, n_genes = population.shape
        self._bounds = np.ascontiguousarray(bounds, dtype=np.float64)
        self._rng = rng
        self._pc = crossover_rate
        self._pm = mutation_rate
        self._n_elite = n_elite
        self._alpha = blend_alpha
        self._dynamic = dynamic_fitness
        self._size = size
        # Double buffers: a generation is bred from buffer `cur` into the other one.
        self._pops = (np.empty((size, n_genes)), np.empty((size, n_genes)))
        self._fits = (np.full(size, np.nan), np.full(size, np.nan))
        self._pops[0][:] = population
        self._cur = 0
        self._u = np.empty(_kernels.n_generation_uniforms(size, n_genes, n_elite))
        self._elite = np.empty(n_elite, dtype=np.int64)
        # Read-only views handed out by ask(): (buffer, first row) -> view.
        self._views: dict[tuple[int, int], NDArray[np.float64]] = {}
        for k in (0, 1):
            for start in (0, n_elite):
                v = self._pops[k][start:]
                v.flags.writeable = False
                self._views[(k, start)] = v
        self._start = 0  # first row of the rows asked for
        self._evaluated = False  # has the initial population been told?
        self._awaiting = False  # has ask() handed out rows that tell() has not answered?
        self._nit = 0
        self._nfev = 0
        self._best_index = 0
        self._history_limit = history_limit
        self._hist_best: collections.deque[float] = collections.deque(maxlen=history_limit)
        self._hist_mean: collections.deque[float] = collections.deque(maxlen=history_limit)
        self._pending = np.empty((0, n_genes))

    # -- stepping -----------------------------------------------------------------------------

    def ask(self) -> NDArray[np.float64]:
        """Return the individuals to evaluate next, a read-only array (n, G).

        The first call returns the initial population (n = P). Each later call breeds a new
        generation and returns all of it when ``dynamic_fitness`` is true, else only its
        P - n_elite offspring (rows ``n_elite ..`` of :attr:`population`). Individuals queued by
        :meth:`inject` take the place of the last rows.
        """
        if self._awaiting:
            return self._views[(self._cur, self._start)]
        if self._evaluated:
            self._rng.random(out=self._u)
            nxt = 1 - self._cur
            _kernels.generation_step_kernel(
                self._pops[self._cur],
                self._fits[self._cur],
                self._bounds,
                self._pc,
                self._pm,
                self._alpha,
                self._u,
                self._pops[nxt],
                self._fits[nxt],
                self._elite,
            )
            self._cur = nxt
            self._start = 0 if self._dynamic else self._n_elite
            self._best_index = 0  # the elite, best first, with its last known fitness
        if self._pending.shape[0]:
            k = self._pending.shape[0]
            self._pops[self._cur][self._size - k :] = self._pending
            self._fits[self._cur][self._size - k :] = np.nan
            self._pending = self._pending[:0]
        self._awaiting = True
        return self._views[(self._cur, self._start)]

    def tell(self, fitness: ArrayLike) -> tuple[float, float]:
        """Record the fitness (n,) of the individuals returned by the last :meth:`ask`.

        NaN values are stored as +inf. Raises :class:`AskTellError` without a pending ``ask``
        and :class:`~evoctl.errors.ConfigError` when the shape is not (n,). Returns the best and
        the mean fitness of the population now (its entry in :attr:`history`).
        """
        if not self._awaiting:
            raise AskTellError("tell() needs a preceding ask(): there is no population to rate")
        f = np.asarray(fitness, dtype=np.float64)
        n = self._size - self._start
        if f.shape != (n,):
            raise ConfigError(
                f"fitness must return shape ({n},) for the {n} individuals asked, "
                f"got shape {f.shape}"
            )
        # Contiguous (a copy only of a strided view, e.g. a column): one signature to compile.
        f = np.ascontiguousarray(f)
        best, fun, mean = _kernels.store_fitness_kernel(self._fits[self._cur], self._start, f)
        self._best_index = best
        self._hist_best.append(fun)
        self._hist_mean.append(mean)
        self._nfev += n
        if self._evaluated:
            self._nit += 1
        self._evaluated = True
        self._awaiting = False
        return fun, mean

    def inject(self, individuals: ArrayLike) -> None:
        """Queue known individuals (k, G) to replace offspring of the next generation.

        They take the last k rows of the population that the next breeding :meth:`ask` returns
        (the elite is never displaced), are evaluated with it, and then compete like any other
        individual: after that ``tell``, the best fitness is no worse than theirs. An on-line loop
        injects the running model or gains each window. Before the first evaluation they replace
        rows of the initial population. Out-of-bound individuals are rejected, not clipped.
        """
        inj = checked_in_bounds(individuals, self._bounds, name="individuals")
        room = self._size - (self._n_elite if self._evaluated else 0)
        total = self._pending.shape[0] + inj.shape[0]
        if total > room:
            raise ConfigError(
                f"cannot inject {total} individuals: at most {room} fit "
                f"(population_size {self._size} minus n_elite {self._n_elite})"
            )
        self._pending = np.concatenate([self._pending, inj])

    def run_compiled(
        self,
        loop: Any,
        args: tuple[Any, ...],
        generations: int,
        *,
        width: int,
        heartbeat: npt.NDArray[np.int64] | None = None,
    ) -> History:
        """Breed and rate ``generations`` generations in one compiled call.

        ``generations`` cycles of :meth:`ask` and :meth:`tell` with the fitness that ``loop``
        was made for (:func:`evoctl.ga.compiled.dynamic_loop`), with the same random draws and
        the same state afterwards to the last bit: a run may go on either way, and
        :meth:`get_state` resumes it exactly. Only for an engine with ``dynamic_fitness`` that
        has rated its initial population and awaits no :meth:`tell`; queued individuals
        (:meth:`inject`) take their places in the first generation bred.

        Parameters
        ----------
        loop : numba dispatcher
            From :func:`evoctl.ga.compiled.dynamic_loop`.
        args : tuple
            Passed to the fitness kernels.
        generations : int
            Generations to breed and rate (>= 0).
        width : int
            Columns of a phenotype (the decode kernel's output).
        heartbeat : ndarray of int64, optional
            Element 0 is incremented after every evaluated generation.

        Returns
        -------
        History
            Best and mean fitness per generation, the one the run started from first.
        """
        if not (self._dynamic and self._evaluated and not self._awaiting):
            raise AskTellError(
                "run_compiled needs a dynamic-fitness engine that has rated its initial "
                "population and awaits no tell()"
            )
        beat = new_heartbeat() if heartbeat is None else check_heartbeat(heartbeat)
        gens = int(generations)
        # One draw of all generations' uniforms: the stream ask() reads in pieces.
        uniforms = self._rng.random((gens, self._u.shape[0]))
        pending = self._pending if gens else self._pending[:0]
        hist_best = np.empty(gens + 1)
        hist_mean = np.empty(gens + 1)
        hist_best[0] = self._hist_best[-1] if self._hist_best else np.nan
        hist_mean[0] = self._hist_mean[-1] if self._hist_mean else np.nan
        cur = self._cur
        best = loop(
            self._pops[cur], self._pops[1 - cur], self._fits[cur], self._fits[1 - cur],
            self._bounds, int(width), self._n_elite, self._pc, self._pm, self._alpha, uniforms,
            pending, args, hist_best[1:], hist_mean[1:], beat,
        )  # fmt: skip
        if gens:
            self._pending = self._pending[:0]
            self._cur = cur ^ (gens & 1)
            self._start = 0
            self._best_index = int(best)
            self._nit += gens
            self._nfev += gens * self._size
            self._hist_best.extend(hist_best[1:].tolist())
            self._hist_mean.extend(hist_mean[1:].tolist())
        return History(hist_best, hist_mean)

    def run(
        self,
        fitness: FitnessFunction,
        termination: Termination,
        *,
        callback: Callback | None = None,
        clock: Callable[[], float] = time.perf_counter,
        heartbeat: npt.NDArray[np.int64] | None = None,
    ) -> EvolveResult:
        """Evolve until ``termination`` is met or ``callback`` asks to stop.

        A fresh engine first evaluates its initial population (an engine left between ``ask`` and
        ``tell`` first evaluates the pending rows). Termination and callback are checked after
        every evaluated generation, the first one included. The counts of the result (``nit``,
        ``nfev``, ``history``) cover this run only; ``history[0]`` is the generation it started
        from. Several runs can follow each other, e.g. one per data window.

        Parameters
        ----------
        fitness : callable (n, G) -> (n,)
            Batch fitness to minimise.
        termination : Termination
            When to stop; e.g. ``MaxGenerations(20) | TimeBudget(0.005)``.
        callback : callable(GenerationInfo), optional
            Called once per evaluated generation, with the progress of ``termination``; a
            callback that returns True (or raises StopIteration) stops the run.
        clock : callable() -> float
            Clock (s) for ``elapsed``.
        heartbeat : ndarray of int64, optional
            Element 0 is incremented after every evaluated generation
            (:func:`evoctl.ga.heartbeat.check_heartbeat`), e.g. a counter in shared memory that
            a watching process reads.

        Returns
        -------
        EvolveResult
        """
        beat = new_heartbeat() if heartbeat is None else check_heartbeat(heartbeat)
        if not isinstance(termination, Termination):
            raise ConfigError(
                "termination must be a Termination, e.g. MaxGenerations(20), "
                f"got {type(termination).__name__}"
            )
        t0 = clock()
        tracker = termination.start()
        nit0, nfev0 = self._nit, self._nfev
        # This run's history, from the generation it starts from (the engine may keep less).
        best_h = list(self._hist_best)[-1:]
        mean_h = list(self._hist_mean)[-1:]

        def step() -> None:
            self.tell(fitness(self.ask()))
            best_h.append(self._hist_best[-1])
            mean_h.append(self._hist_mean[-1])
            beat[0] += 1

        if self._awaiting or not self._evaluated:
            step()
        fits = self._fits
        while True:
            cur_fit = fits[self._cur]
            best = self._best_index
            info = GenerationInfo(
                self._nit - nit0,
                self._nfev - nfev0,
                float(cur_fit[best]),
                self._hist_mean[-1],
                self._pops[self._cur][best].copy(),
                clock() - t0,
            )
            progress = tracker.update(info)
            stop = progress >= 1.0
            message = tracker.reason() if stop else ""
            if callback is not None:
                try:
                    wants_stop = callback(info._replace(progress=progress))
                except StopIteration:
                    wants_stop = True
                if wants_stop and not stop:
                    stop, message = True, "stopped by the callback"
            if stop:
                break
            step()
        return EvolveResult(
            x=info.best_x,
            fun=info.best_fun,
            history=History(np.array(best_h, dtype=np.float64), np.array(mean_h, dtype=np.float64)),
            nfev=self._nfev - nfev0,
            nit=self._nit - nit0,
            elapsed=clock() - t0,
            message=message,
            population=self._pops[self._cur].copy(),
            population_fitness=self._fits[self._cur].copy(),
        )

    # -- inspection ---------------------------------------------------------------------------

    @property
    def best(self) -> Individual:
        """The best individual of the last evaluated population and its fitness.

        Between a breeding :meth:`ask` and its :meth:`tell` this is the elite's first row with
        its last known fitness.
        """
        if not self._evaluated:
            raise AskTellError("no population has been evaluated yet: ask() and tell() first")
        return Individual(
            self._pops[self._cur][self._best_index].copy(),
            float(self._fits[self._cur][self._best_index]),
        )

    @property
    def population(self) -> NDArray[np.float64]:
        """The current population (P, G), a copy; rows ``0 .. n_elite-1`` hold the elite."""
        return self._pops[self._cur].copy()

    @property
    def fitness(self) -> NDArray[np.float64]:
        """Fitness (P,) of :attr:`population`, a copy; NaN marks rows not evaluated yet."""
        return self._fits[self._cur].copy()

    @property
    def history(self) -> History:
        """Best and mean fitness of every evaluated generation since construction.

        Of the last ``history_limit`` generations only, when the engine was given one.
        """
        n = len(self._hist_best)  # fromiter: a third of np.array's time on a deque
        return History(
            np.fromiter(self._hist_best, dtype=np.float64, count=n),
            np.fromiter(self._hist_mean, dtype=np.float64, count=n),
        )

    @property
    def bounds(self) -> NDArray[np.float64]:
        """Gene bounds (G, 2), a copy."""
        return self._bounds.copy()

    @property
    def population_size(self) -> int:
        """P."""
        return self._size

    @property
    def n_genes(self) -> int:
        """G."""
        return int(self._bounds.shape[0])

    @property
    def nit(self) -> int:
        """Generations bred and evaluated since construction."""
        return self._nit

    @property
    def nfev(self) -> int:
        """Individuals evaluated since construction."""
        return self._nfev

    @property
    def dynamic_fitness(self) -> bool:
        """Whether every individual is evaluated again each generation."""
        return self._dynamic

    # -- state --------------------------------------------------------------------------------

    def get_state(self) -> dict[str, Any]:
        """Return the complete state as a plain picklable dict of numbers, arrays and dicts.

        :meth:`from_state` of it continues exactly as this engine would, including the random
        stream (the generator's ``bit_generator.state`` is part of it).
        """
        cur = self._cur
        return {
            "format": _STATE_FORMAT,
            "bounds": self._bounds.copy(),
            "crossover_rate": self._pc,
            "mutation_rate": self._pm,
            "n_elite": self._n_elite,
            "blend_alpha": self._alpha,
            "dynamic_fitness": self._dynamic,
            "population": self._pops[cur].copy(),
            "fitness": self._fits[cur].copy(),
            "start": self._start,
            "evaluated": self._evaluated,
            "awaiting": self._awaiting,
            "nit": self._nit,
            "nfev": self._nfev,
            "best_index": self._best_index,
            "history_best": np.array(self._hist_best, dtype=np.float64),
            "history_mean": np.array(self._hist_mean, dtype=np.float64),
            "history_limit": self._history_limit,
            "pending": self._pending.copy(),
            "rng": copy.deepcopy(self._rng.bit_generator.state),
        }

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> GeneticAlgorithm:
        """Rebuild an engine from :meth:`get_state`, with a new generator in the saved state."""
        if not isinstance(state, Mapping) or state.get("format") != _STATE_FORMAT:
            raise ConfigError(f"state must be a dict from get_state() with format {_STATE_FORMAT}")
        try:
            rng_state = state["rng"]
            bit_generator = getattr(np.random, rng_state["bit_generator"])()
            bit_generator.state = rng_state
            population = np.array(state["population"], dtype=np.float64)
            self = cls.__new__(cls)
            self._setup(
                as_bounds(state["bounds"]),
                population,
                np.random.Generator(bit_generator),
                float(state["crossover_rate"]),
                float(state["mutation_rate"]),
                int(state["n_elite"]),
                float(state["blend_alpha"]),
                bool(state["dynamic_fitness"]),
                _check_limit(state.get("history_limit")),
            )
            self._fits[0][:] = np.asarray(state["fitness"], dtype=np.float64)
            self._start = int(state["start"])
            if self._start not in (0, self._n_elite):
                raise ValueError(f"start must be 0 or n_elite, got {self._start}")
            self._evaluated = bool(state["evaluated"])
            self._awaiting = bool(state["awaiting"])
            self._nit = int(state["nit"])
            self._nfev = int(state["nfev"])
            self._best_index = int(state["best_index"])
            self._hist_best.extend(float(v) for v in state["history_best"])
            self._hist_mean.extend(float(v) for v in state["history_mean"])
            self._pending = np.array(state["pending"], dtype=np.float64).reshape(
                -1, population.shape[1]
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ConfigError(f"state is incomplete or malformed: {exc!r}") from None
        return self

    def __repr__(self) -> str:
        return (
            f"GeneticAlgorithm(n_genes={self.n_genes}, population_size={self._size}, "
            f"n_elite={self._n_elite}, crossover_rate={self._pc}, mutation_rate={self._pm}, "
            f"dynamic_fitness={self._dynamic}, nit={self._nit})"
        )


def _check_limit(value: Any) -> int | None:
    return None if value is None else _check_int(value, "history_limit", 1)


def _check_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def evolve(
    fitness: FitnessFunction,
    bounds: ArrayLike,
    *,
    population_size: int,
    generations: int | None,
    rng: np.random.Generator,
    crossover_rate: float = 0.8,
    mutation_rate: float = 0.02,
    n_elite: int = 1,
    blend_alpha: float = 0.5,
    initial: ArrayLike | None = None,
    sampling: Sampling = "uniform",
    dynamic_fitness: bool = False,
    termination: Termination | None = None,
    callback: Callback | None = None,
    clock: Callable[[], float] = time.perf_counter,
) -> EvolveResult:
    """Minimise a batch fitness over a box with a real-coded genetic algorithm.

    The one-call form of :class:`GeneticAlgorithm` (see it for the operators and the parameters
    shared with it).

    Parameters
    ----------
    fitness : callable (n, G) -> (n,)
        Evaluates a whole population at once; NaN counts as +inf.
    bounds : array_like, shape (G, 2), or sequence of (low, high)
    population_size : int
    generations : int or None
        Generations to breed after the initial one; None for no limit (then ``termination`` is
        required).
    rng : numpy.random.Generator
    crossover_rate, mutation_rate, n_elite, blend_alpha, initial, sampling, dynamic_fitness
        As for :class:`GeneticAlgorithm`; the defaults are the paper's Table 1.
    termination : Termination, optional
        More stopping criteria, combined with ``MaxGenerations(generations)`` by ``|``.
    callback : callable(GenerationInfo), optional
        Progress hook called once per evaluated generation; returning True stops the run.
    clock : callable() -> float
        Clock (s) of ``elapsed``.

    Returns
    -------
    EvolveResult
        ``x``, ``fun``, ``history`` (best and mean per generation), ``nfev``, ``nit``,
        ``elapsed``, ``message``, ``population``, ``population_fitness``.

    Examples
    --------
    >>> import numpy as np
    >>> res = evolve(lambda X: (X**2).sum(axis=1), [(-5, 5)] * 3, population_size=30,
    ...              generations=60, rng=np.random.default_rng(0))
    >>> bool(res.fun < 0.1), res.nit, res.history.best.shape
    (True, 60, (61,))
    """
    if generations is None:
        if termination is None:
            raise ConfigError("generations=None needs a termination criterion (no limit at all)")
        criterion = termination
    else:
        criterion = MaxGenerations(_check_int(generations, "generations", 0))
        if termination is not None:
            criterion = criterion | termination
    ga = GeneticAlgorithm(
        bounds,
        population_size=population_size,
        rng=rng,
        crossover_rate=crossover_rate,
        mutation_rate=mutation_rate,
        n_elite=n_elite,
        blend_alpha=blend_alpha,
        initial=initial,
        sampling=sampling,
        dynamic_fitness=dynamic_fitness,
    )
    return ga.run(fitness, criterion, callback=callback, clock=clock)
