"""Genetic tuning of the decoupled PID gains on the evolved model (paper section 3.3).

One tuning instance (Table 1: population 30, 20 generations, crossover 0.8, mutation 0.02, one
elite) evolves the six gains ``[kp_p, ki_p, kd_p, kp_y, ki_y, kd_y]`` of eq. 6 within bounds to
minimise the ITAE of eq. 9 in the reference scenario of :mod:`evoctl.control.closed_loop`, then
validates the best gain set (:mod:`evoctl.control.validate`).

Guarantee policy (Lennon and Passino): the running ("live") gains and a known-good fallback
(:data:`FALLBACK_GAINS`, hand-picked, stable on the nominal model and on the nonlinear plant) are
put into the initial population; with elitism the result is never worse than them on the model.
Gains outside the bounds cannot be injected; the result says so. A third known gain set is designed
on each instance's model by pole placement (:func:`design_gains`: kp at its upper bound, kd for a
damping ratio of 1/sqrt(2), Ziegler-Nichols' Ti = 4 Td); it starts the search close to the ITAE
optimum, which at the paper's 20 generations the random population alone rarely reaches.

Representation: a gene is a gain, but the genes range :data:`BOUND_MARGIN` beyond the bounds
and a gene beyond a bound means the bound itself, because the ITAE optimum lies on bounds.

Speed: one instance is one compiled call, the GA's own generation loop
(:class:`evoctl.ga.compiled.CompiledGA`) specialised to this fitness at import: it gives the
result of :class:`evoctl.ga.GeneticAlgorithm`'s ask/tell cycle with the same generator (the
tests check it bit for bit). The fitness is static within an instance: the elite is not rated
again, and offspring whose gains equal a parent's (a pair that did not cross over and did not
mutate) take the parent's fitness instead of being simulated (``memo``). The ITAE kernel
simulates each generation at once, vectorised across candidates.

References
----------
Tan, Cheong and Peng, "A Genetic Approach for Real-Time Identification and Control of a Helicopter
System", section 3.3-3.4, eq. 9 and Table 1. Lennon and Passino, "Genetic adaptive identification
and control", Engineering Applications of Artificial Intelligence 12(2), 1999 (guarantee policy).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from evoctl._jit import njit
from evoctl.control import _closed_loop_kernels as _k
from evoctl.control.closed_loop import (
    GENE_NAMES,
    REFERENCE_SCENARIO,
    ModelRun,
    ReferenceScenario,
    _kernel_args,
    _KernelArgs,
    gains_to_row,
    row_to_gains,
    simulate_closed_loop,
)
from evoctl.control.pid import DecoupledGains, PIDGains
from evoctl.control.validate import (
    DEFAULT_VALIDATION,
    Validation,
    ValidationConfig,
    validate_candidate,
)
from evoctl.errors import ConfigError
from evoctl.ga import History
from evoctl.ga.compiled import CompiledGA, static_loop
from evoctl.ga.operators import as_bounds
from evoctl.models.linear import LinearModel, check_model, from_params
from evoctl.plants.heli2dof import HeliParams

FloatArray = npt.NDArray[np.float64]

DEFAULT_BOUNDS: tuple[tuple[float, float], ...] = (
    (0.0, 300.0),
    (0.0, 5.0),
    (0.0, 1.0),
    (0.0, 300.0),
    (0.0, 5.0),
    (0.0, 1.0),
)
"""Default search bounds ``(low, high)`` of ``[kp_p, ki_p, kd_p, kp_y, ki_y, kd_y]``.

kp up to 300 V/rad, ki up to 5 1/s, kd up to 1 s. On the noise-free model the ITAE keeps
improving with kp (the loop nears bang-bang control within the voltage limits), so the optimum
sits on the kp bound and the bound is a design choice. With 300 V/rad the tuned loops stay under
20 % overshoot on the nonlinear plant in our runs (100 V/rad gives up to 35 %: the saturated
rise then brakes late), while one encoder count (0.088 deg) moves the proportional term by
0.46 V. Set ``bounds`` to change it. The kp bounds are for the nominal input gains: on another
model they scale with :func:`kp_scale`, so they bound the loop gains kp k11 and kp k22.
"""

_WARM_MODEL = LinearModel(1.0, 0.0, 0.0, 1.0, 1.0, 1.0)

BOUND_MARGIN = 0.2
"""How far the genes range beyond the gain bounds, as a fraction of each range.

A gene beyond a bound means the bound itself (gain = clip(gene)). The ITAE optimum lies on bounds
(the highest kp, often ki = 0 on an axis), where the engine's reflecting operators rarely put an
individual exactly; with the margin about 14 % of each gene's draws land on a bound.
"""

DESIGN_DAMPING = 1.0 / math.sqrt(2.0)
"""Damping ratio of the closed-loop pole pair that :func:`design_gains` places."""

DESIGN_TI_OVER_TD = 4.0
"""Ratio Ti / Td of the designed gains (Ziegler and Nichols' ratio): ki = 1 / (4 kd)."""

FALLBACK_GAINS = DecoupledGains(PIDGains(20.0, 0.4, 0.4), PIDGains(20.0, 0.4, 0.6))
"""Hand-picked gains that are stable on the nominal model and on the nonlinear plant.

Close to the diagonal of Quanser's LQR+I gain in the ideal form (pitch 18.9 V/rad, ki 0.37 1/s,
kd 0.40 s; yaw 19.5 V/rad, 0.36 1/s, 0.61 s), rounded.
"""


def design_gains(model: LinearModel, bounds: npt.ArrayLike = DEFAULT_BOUNDS) -> FloatArray | None:
    """Design decoupled PID gains on the linear model by pole placement, within the bounds.

    Each axis alone is ``k / (s (s + a))`` (pitch: ``k11``, ``a_p``; yaw: ``k22``, ``a_y``;
    the cross-coupling is left out). With ``kp`` at its upper bound (on the noise-free model the
    ITAE keeps improving with kp, see :data:`DEFAULT_BOUNDS`), the PD part places the poles of
    ``s^2 + (a + k kp kd) s + k kp`` at the natural frequency ``wn = sqrt(k kp)`` (rad/s) and
    the damping ratio :data:`DESIGN_DAMPING`: ``kd = (2 zeta wn - a) / (k kp)`` (s, at least 0).
    The integral time follows Ziegler and Nichols' ratio ``Ti = 4 Td``, with ``Td`` at least
    ``1 / wn`` so that an axis damped enough without derivative still gets a finite ``ki``:
    ``ki = 1 / (4 max(kd, 1 / wn))`` (1/s). Every gain is then clipped into its bounds.

    Parameters
    ----------
    model : LinearModel
        The (evolved) linear model.
    bounds : array_like, shape (6, 2)
        Search bounds of ``[kp_p, ki_p, kd_p, kp_y, ki_y, kd_y]``.

    Returns
    -------
    ndarray, shape (6,) or None
        The gain set, or None when an axis cannot be designed (input gain ``k * kp <= 0`` or not
        finite, e.g. an upper kp bound of 0).

    References
    ----------
    Astrom and Hagglund, *Advanced PID Control* (2006), sections 6.2 (pole placement) and 6.3
    (Ziegler-Nichols: Ti = 4 Td). Tan, Cheong and Peng, eq. 6 (the ideal form).
    """
    m = check_model(model)
    b = check_bounds(bounds)
    row = np.empty(len(GENE_NAMES))
    for axis, (k, a) in enumerate(((m.k11, m.a_p), (m.k22, m.a_y))):
        kp = float(b[3 * axis, 1])
        gain = k * kp
        if not (math.isfinite(gain) and gain > 0.0):
            return None
        wn = math.sqrt(gain)
        kd = max((2.0 * DESIGN_DAMPING * wn - a) / gain, 0.0)
        ki = 1.0 / (DESIGN_TI_OVER_TD * max(kd, 1.0 / wn))
        row[3 * axis : 3 * axis + 3] = (kp, ki, kd)
    out = np.clip(row, b[:, 0], b[:, 1])
    return out if bool(np.all(np.isfinite(out))) else None


@dataclass(frozen=True, eq=False)
class TuneResult:
    """Outcome of one tuning instance.

    Attributes
    ----------
    gains : DecoupledGains
        The best gain set found (ideal form, eq. 6).
    itae : float
        Its ITAE in the reference scenario.
    T_C : float
        Wall time of the genetic loop (s), the paper's T_C (eq. 10).
    validation : Validation
        Whether ``gains`` may go live, and why not.
    run : ModelRun
        ``gains`` run through the reference scenario on the model (trajectory, step metrics).
    history : History
        Best and mean fitness per generation (initial population first).
    nfev : int
        Gain sets simulated (copies of a parent and the elite are not simulated again).
    nit : int
        Generations bred.
    population : ndarray, shape (P, 6)
        Final population of genes (gains: clipped into the bounds).
    population_fitness : ndarray, shape (P,)
        Its fitness.
    initial_fitness : ndarray, shape (P,)
        Fitness of the initial population; rows ``0 .. n_injected - 1`` were injected.
    n_injected : int
        Known gain sets injected into the initial population (live, fallback, designed; in
        this order).
    live_itae : float or None
        ITAE of the live gains on this model, None when none were given.
    fallback_itae : float or None
        ITAE of the fallback gains, None when there was no fallback.
    notes : tuple of str
        Remarks, e.g. live gains outside the bounds that could not be injected.
    design_itae : float or None
        ITAE of the gains designed on the model (:func:`design_gains`), None when none were.
    """

    gains: DecoupledGains
    itae: float
    T_C: float
    validation: Validation
    run: ModelRun
    history: History
    nfev: int
    nit: int
    population: FloatArray
    population_fitness: FloatArray
    initial_fitness: FloatArray
    n_injected: int
    live_itae: float | None
    fallback_itae: float | None
    notes: tuple[str, ...]
    design_itae: float | None = None


@njit
def _decode_gains(genes: np.ndarray, args: tuple[np.ndarray, ...], out: np.ndarray) -> None:
    # Genes beyond a bound mean the bound itself (see the module docstring); args[0] holds the
    # gain bounds (6, 2).
    gain_bounds = args[0]
    n, g = genes.shape
    for i in range(n):
        for c in range(g):
            x = genes[i, c]
            lo = gain_bounds[c, 0]
            hi = gain_bounds[c, 1]
            out[i, c] = lo if x < lo else (hi if x > hi else x)


@njit
def _rate_itae(gains: np.ndarray, args: tuple[np.ndarray, ...], out: np.ndarray) -> None:
    # Eq. 9 of each gain set in the reference scenario: args = (gain bounds, plant, scenario,
    # noise), as _fitness_args builds them.
    _k.itae_batch_kernel(gains, args[1], args[2], args[3], out)


_TUNING_LOOP = static_loop(_decode_gains, _rate_itae)
"""The GA's compiled generation loop specialised to the ITAE fitness (made once, at import)."""


def _fitness_args(gain_bounds: FloatArray, args: _KernelArgs) -> tuple[FloatArray, ...]:
    return (gain_bounds, args.plant, args.scen, args.noise)


_NOMINAL_MODEL = from_params(HeliParams())


def kp_scale(model: LinearModel) -> FloatArray:
    """Factors on the gain bounds for ``model``: the kp bounds scale with 1 / input gain.

    Parameters
    ----------
    model : LinearModel

    Returns
    -------
    ndarray, shape (6,)
        ``[k11_nom / k11, 1, 1, k22_nom / k22, 1, 1]`` with each ratio clipped to [0.25, 4]
        (1 where the model's input gain is not positive), the nominal gains being those of the
        ``quanser-2006`` preset. With these the bounds limit the loop gains ``kp k11`` and
        ``kp k22`` rather than kp itself.
    """
    out = np.ones(len(GENE_NAMES))
    pairs = ((0, model.k11, _NOMINAL_MODEL.k11), (3, model.k22, _NOMINAL_MODEL.k22))
    for column, gain, nominal in pairs:
        if gain > 0.0:
            out[column] = min(max(nominal / gain, 0.25), 4.0)
    return out


GAIN_LIMITS: tuple[float, float, float] = (2000.0, 100.0, 10.0)
"""Largest upper bound a user may give for kp (V/rad), ki (1/s) and kd (s), on each axis.

Far beyond any useful gain of the rig (:data:`DEFAULT_BOUNDS` stops at 300, 5 and 1): at
kp = 2000 V/rad one encoder count of pitch (0.088 deg) already moves the voltage by 3 V, and
the amplifiers saturate at +-24 V. A bound beyond it is a typing error, not a design choice.
"""


def check_bounds(bounds: npt.ArrayLike) -> FloatArray:
    """Return gain bounds as an array (6, 2), or raise :class:`ConfigError` naming the gain.

    Parameters
    ----------
    bounds : array_like, shape (6, 2)
        ``(low, high)`` of ``[kp_p, ki_p, kd_p, kp_y, ki_y, kd_y]``: finite, ``0 <= low < high``
        (a negative gain is positive feedback) and ``high`` at most the gain's limit of
        :data:`GAIN_LIMITS`.

    Returns
    -------
    ndarray, shape (6, 2)
    """
    try:
        b = np.array(bounds, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"bounds must be an array (6, 2) of (low, high) numbers: {exc}") from None
    if b.shape != (len(GENE_NAMES), 2):
        raise ConfigError(
            f"bounds must give (low, high) for the 6 gains {list(GENE_NAMES)}, got shape {b.shape}"
        )
    for name, row, limit in zip(GENE_NAMES, b, GAIN_LIMITS * 2, strict=True):
        low, high = float(row[0]), float(row[1])
        if not (math.isfinite(low) and math.isfinite(high)):
            raise ConfigError(f"bound of {name}: both bounds must be finite, got {low!r}:{high!r}")
        if not low < high:
            raise ConfigError(
                f"bound of {name}: the lower bound must be below the upper, got {low!r}:{high!r}"
            )
        if low < 0.0:
            raise ConfigError(
                f"bound of {name}: the lower bound must be >= 0 (a negative gain is positive "
                f"feedback), got {low!r}"
            )
        if high > limit:
            raise ConfigError(
                f"bound of {name}: the upper bound must be at most {limit:g}, got {high!r}"
            )
    return as_bounds(b)


def _within(row: FloatArray, bounds: FloatArray) -> bool:
    return bool(np.all((bounds[:, 0] <= row) & (row <= bounds[:, 1])))


class TuningLoop:
    """The control-tuning loop of the paper, one instance per call of :meth:`run`.

    The loop keeps its random generator and its last population from one instance to the next:
    on line, each instance starts from the previous population (the gains evolved so far) plus
    the live gains and the fallback, and rates them all on the new model.

    Parameters
    ----------
    rng : numpy.random.Generator
        The only source of randomness.
    population_size : int
        P (Table 1: 30).
    generations : int
        Generations per instance (Table 1: 20).
    bounds : array_like, shape (6, 2)
        Search bounds (:data:`DEFAULT_BOUNDS`).
    fallback : DecoupledGains or None
        Known-good gains injected into every instance (:data:`FALLBACK_GAINS`); None for none.
    design : bool
        Inject the gains designed on each instance's model (:func:`design_gains`, default True).
    scenario : ReferenceScenario
        The reference scenario of the fitness; its ``trim`` is replaced per instance when
        :meth:`run` is given one.
    validation : ValidationConfig
        Thresholds of the go-live checks.
    crossover_rate, mutation_rate : float
        Table 1: 0.8 and 0.02.
    n_elite : int
        Individuals kept unchanged each generation (the paper: 1).
    blend_alpha : float
        BLX-alpha extension of the crossover (the engine's default 0.5).
    bound_margin : float
        The genes range beyond each bound by this fraction of the range and map onto the bound
        (:data:`BOUND_MARGIN`); 0 makes the genes the gains.
    memo : bool
        Take a parent's fitness for an offspring that is an exact copy of it (default True; the
        result is identical either way, only faster).
    clock : callable
        Clock (s) for ``T_C``.
    """

    def __init__(
        self,
        *,
        rng: np.random.Generator,
        population_size: int = 30,
        generations: int = 20,
        bounds: npt.ArrayLike = DEFAULT_BOUNDS,
        fallback: DecoupledGains | None = FALLBACK_GAINS,
        design: bool = True,
        scenario: ReferenceScenario = REFERENCE_SCENARIO,
        validation: ValidationConfig = DEFAULT_VALIDATION,
        crossover_rate: float = 0.8,
        mutation_rate: float = 0.02,
        n_elite: int = 1,
        blend_alpha: float = 0.5,
        bound_margin: float = BOUND_MARGIN,
        memo: bool = True,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng must be a numpy.random.Generator, got {rng!r}")
        for name, value, low in (
            ("population_size", population_size, 2),
            ("generations", generations, 0),
        ):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
                raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
        if not isinstance(scenario, ReferenceScenario):
            raise ConfigError(f"scenario must be a ReferenceScenario, got {scenario!r}")
        if not isinstance(validation, ValidationConfig):
            raise ConfigError(f"validation must be a ValidationConfig, got {validation!r}")
        self._bounds = check_bounds(bounds)
        if (
            isinstance(bound_margin, bool)
            or not isinstance(bound_margin, int | float)
            or not 0.0 <= bound_margin <= 1.0
        ):
            raise ConfigError(f"bound_margin must be a number in [0, 1], got {bound_margin!r}")
        width = self._bounds[:, 1] - self._bounds[:, 0]
        self._gene_bounds = np.column_stack(
            [self._bounds[:, 0] - bound_margin * width, self._bounds[:, 1] + bound_margin * width]
        )
        self._fallback: FloatArray | None = None
        if fallback is not None:
            self._fallback = gains_to_row(fallback)
        self._design = bool(design)
        self._rng = rng
        self._size = int(population_size)
        self._generations = int(generations)
        self._scenario = scenario
        self._validation = validation
        self._ga = CompiledGA(
            _TUNING_LOOP,
            width=len(GENE_NAMES),
            population_size=self._size,
            crossover_rate=crossover_rate,
            mutation_rate=mutation_rate,
            n_elite=n_elite,
            blend_alpha=blend_alpha,
            memo=memo,
        )
        self._clock = clock
        self._population: FloatArray | None = None
        # Load (or compile) the loop for its argument types before any T_C is timed: the first
        # call of a cached numba kernel in a process reads it from disk.
        warm = _kernel_args(_WARM_MODEL, self._scenario)
        self._ga.warm_up(self._gene_bounds, _fitness_args(self._bounds, warm))

    @property
    def population(self) -> FloatArray | None:
        """The last population (P, 6), a copy; None before the first instance."""
        return None if self._population is None else self._population.copy()

    @property
    def bounds(self) -> FloatArray:
        """Search bounds (6, 2), a copy."""
        return self._bounds.copy()

    def run(
        self,
        model: LinearModel,
        *,
        live: DecoupledGains | None = None,
        trim: tuple[float, float] | None = None,
        heartbeat: npt.NDArray[np.int64] | None = None,
    ) -> TuneResult:
        """Run one tuning instance on ``model`` and validate its best gain set.

        Parameters
        ----------
        model : LinearModel
            The evolved linear model.
        live : DecoupledGains, optional
            The gains running now: injected (guarantee policy) and the reference of the
            hysteresis check.
        trim : tuple of float, optional
            Trim voltages ``(Vp, Vy)`` (V) around which the model holds, e.g. the mean voltages
            of the data window; the scenario's trim by default.
        heartbeat : ndarray of int64, optional
            Element 0 is incremented after every evaluated generation
            (:func:`evoctl.ga.heartbeat.check_heartbeat`), e.g. a counter in shared memory that
            a watching process reads.

        Returns
        -------
        TuneResult
        """
        model = check_model(model)
        scenario = self._scenario
        if trim is not None:
            scenario = _replace_trim(scenario, trim)
        args = _kernel_args(model, scenario)
        # The kp bounds hold for the nominal input gains; on a model whose thrust gain is lower
        # they widen in proportion, so that a retune can win back the lost loop gain. The
        # population is kept in nominal units between instances.
        scale = kp_scale(model)
        bounds = self._bounds * scale[:, None]
        gene_bounds = self._gene_bounds * scale[:, None]
        notes: list[str] = []
        injected: list[FloatArray] = []
        live_row = None if live is None else gains_to_row(live)
        if live_row is not None:
            if _within(live_row, bounds):
                injected.append(live_row)
            else:
                notes.append("live gains lie outside the search bounds: not injected")
        if self._fallback is not None:
            if _within(self._fallback, bounds):
                injected.append(self._fallback)
            else:
                notes.append("fallback gains lie outside the search bounds: not injected")
        design_row = design_gains(model, bounds) if self._design else None
        if design_row is not None:
            injected.append(design_row)
        elif self._design:
            notes.append("no gains could be designed on the model (input gain <= 0): none injected")
        injected = injected[: self._size]
        rows = list(injected)
        if self._population is not None:
            room = self._size - len(rows)
            rows.extend(self._population[:room] * scale)
        initial = np.array(rows) if rows else None

        t0 = self._clock()
        evolved = self._ga.run(
            gene_bounds,
            _fitness_args(bounds, args),
            generations=self._generations,
            rng=self._rng,
            initial=initial,
            heartbeat=heartbeat,
        )
        t_c = self._clock() - t0

        pop, fit, best = evolved.population, evolved.fitness, evolved.best
        self._population = pop / scale
        best_x = np.clip(pop[best], bounds[:, 0], bounds[:, 1])
        best_fun = float(fit[best])
        gains = row_to_gains(best_x)
        live_itae = None
        if live_row is not None:
            live_itae = float(_evaluate(live_row[None, :], args)[0])
        fallback_itae = None
        if self._fallback is not None:
            fallback_itae = float(_evaluate(self._fallback[None, :], args)[0])
        design_itae = None
        if design_row is not None:
            design_itae = float(_evaluate(design_row[None, :], args)[0])
        validation = validate_candidate(
            best_x,
            best_fun,
            model,
            ts=scenario.ts,
            bounds=bounds,
            tf=scenario.tf,
            live_itae=live_itae,
            config=self._validation,
        )
        return TuneResult(
            gains=gains,
            itae=best_fun,
            T_C=float(t_c),
            validation=validation,
            run=simulate_closed_loop(gains, model, scenario),
            history=evolved.history,
            nfev=evolved.nfev,
            nit=evolved.nit,
            population=pop,
            population_fitness=fit,
            initial_fitness=evolved.initial_fitness,
            n_injected=len(injected),
            live_itae=live_itae,
            fallback_itae=fallback_itae,
            notes=tuple(notes),
            design_itae=design_itae,
        )


def _evaluate(x: FloatArray, args: _KernelArgs) -> FloatArray:
    out = np.empty(x.shape[0])
    _k.itae_batch_kernel(np.ascontiguousarray(x), args.plant, args.scen, args.noise, out)
    return out


def _replace_trim(scenario: ReferenceScenario, trim: tuple[float, float]) -> ReferenceScenario:
    return replace(scenario, trim=trim)


def tune(
    model: LinearModel,
    *,
    rng: np.random.Generator,
    population_size: int = 30,
    generations: int = 20,
    bounds: npt.ArrayLike = DEFAULT_BOUNDS,
    live: DecoupledGains | None = None,
    fallback: DecoupledGains | None = FALLBACK_GAINS,
    design: bool = True,
    scenario: ReferenceScenario = REFERENCE_SCENARIO,
    validation: ValidationConfig = DEFAULT_VALIDATION,
    trim: tuple[float, float] | None = None,
    crossover_rate: float = 0.8,
    mutation_rate: float = 0.02,
    n_elite: int = 1,
) -> TuneResult:
    """Tune the decoupled PID gains on a linear model with the genetic algorithm (one instance).

    Parameters
    ----------
    model : LinearModel
        The (evolved) linear model.
    rng : numpy.random.Generator
        The only source of randomness.
    population_size, generations : int
        Table 1: 30 and 20.
    bounds : array_like, shape (6, 2)
        Search bounds of ``[kp_p, ki_p, kd_p, kp_y, ki_y, kd_y]`` (:data:`DEFAULT_BOUNDS`).
    live : DecoupledGains, optional
        Gains running now (injected; reference of the hysteresis check).
    fallback : DecoupledGains or None
        Known-good gains injected too (:data:`FALLBACK_GAINS`).
    design : bool
        Inject the gains designed on the model too (:func:`design_gains`).
    scenario : ReferenceScenario
        The reference scenario of the fitness (:mod:`evoctl.control.closed_loop`).
    validation : ValidationConfig
        Thresholds of the go-live checks.
    trim : tuple of float, optional
        Trim voltages (V) replacing the scenario's.
    crossover_rate, mutation_rate : float
        Table 1: 0.8 and 0.02.
    n_elite : int
        Elitism (the paper: 1).

    Returns
    -------
    TuneResult
        Best gains, ITAE, ``T_C``, validation, step metrics on the model, history.

    Examples
    --------
    >>> import numpy as np
    >>> from evoctl.models import from_params
    >>> from evoctl.plants.heli2dof import HeliParams
    >>> res = tune(from_params(HeliParams()), rng=np.random.default_rng(0))
    >>> bool(res.itae < res.fallback_itae)
    True
    """
    loop = TuningLoop(
        rng=rng,
        population_size=population_size,
        generations=generations,
        bounds=bounds,
        fallback=fallback,
        design=design,
        scenario=scenario,
        validation=validation,
        crossover_rate=crossover_rate,
        mutation_rate=mutation_rate,
        n_elite=n_elite,
    )
    return loop.run(model, live=live, trim=trim)


def start_gains(
    model: LinearModel,
    *,
    rng: np.random.Generator,
    fallback: DecoupledGains = FALLBACK_GAINS,
    population_size: int = 30,
    generations: int = 20,
    bounds: npt.ArrayLike = DEFAULT_BOUNDS,
    scenario: ReferenceScenario = REFERENCE_SCENARIO,
) -> tuple[DecoupledGains, TuneResult]:
    """Tune on the prior model before a run starts, so that the take-off flies evolved gains.

    One tuning instance (Table 1 by default) costs about a millisecond, so a run need not wait
    for its first data window to fly evolved gains: it tunes on the model it starts with (the
    nominal one). The gains are used only if they pass the go-live validation; otherwise
    ``fallback`` flies, as before.

    Parameters
    ----------
    model : LinearModel
        The prior model.
    rng : numpy.random.Generator
        The only source of randomness (a run derives it from its seed: deterministic).
    fallback : DecoupledGains
        Gains for the case that validation fails; injected into the search as well.
    population_size, generations : int
        The tuning budget (Table 1: 30 and 20).
    bounds : array_like, shape (6, 2)
        Search bounds (:data:`DEFAULT_BOUNDS`).
    scenario : ReferenceScenario
        Fitness scenario (the reference scenario by default).

    Returns
    -------
    gains : DecoupledGains
        The tuned gains if validated, else ``fallback``.
    result : TuneResult
        The instance (its ``validation`` says which).
    """
    res = tune(
        model,
        rng=rng,
        population_size=population_size,
        generations=generations,
        bounds=bounds,
        fallback=fallback,
        scenario=scenario,
    )
    return (res.gains if res.validation.passed else fallback), res


def tuning_instance(model: LinearModel, rng: np.random.Generator) -> float:
    """Run one tuning instance at the paper's setting and return its wall time T_C (s).

    Table 1 (population 30, 20 generations, crossover 0.8, mutation 0.02), the reference
    scenario (N = 400 samples), default bounds and fallback. For benchmarks: the validation and
    the step metrics after the loop are not part of T_C.
    """
    return tune(model, rng=rng).T_C


__all__ = [
    "BOUND_MARGIN",
    "kp_scale",
    "DEFAULT_BOUNDS",
    "DESIGN_DAMPING",
    "DESIGN_TI_OVER_TD",
    "FALLBACK_GAINS",
    "GAIN_LIMITS",
    "TuneResult",
    "TuningLoop",
    "check_bounds",
    "design_gains",
    "start_gains",
    "tune",
    "tuning_instance",
]
