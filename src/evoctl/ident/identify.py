"""Genetic identification of the helicopter's linear model (paper section 3.2).

Two entry points over the same criterion (:mod:`evoctl.ident.criterion`, eq. 5) and the same
generation loop (:class:`IdentificationLoop`'s: the engine's ask/tell cycle, or on line with
fixed damping rates the same cycle in one compiled call, :meth:`GeneticAlgorithm.run_compiled`):

- :func:`identify`: offline, from a whole record: preprocess, run the loop's generations on the
  record (a static fitness: the data do not move), then what only offline needs: a polish by a
  local search, rounds that leave out transients the fit does not explain, warnings; it reports
  the model, the criterion, the fit per output (MATLAB ``compare``'s NRMSE) and the wall time
  T_M of the genetic loop. Its default budget (population 60, 150 generations) is larger than
  the paper's on-line instance because an offline run starts from nothing but the search bounds.
- :class:`IdentificationLoop`: on-line, one optimisation instance per data window with the
  paper's Table 1 budget (population 10, 5 generations, crossover 0.8, mutation 0.02); the GA
  population persists across windows, the running model is injected into it every window (the
  guarantee policy of Lennon and Passino), and every generation is re-evaluated on the current
  window (the data move between instances, so an old fitness is stale).

Genes: for the structure ``paper`` the genes are ``k11, k12, k21, k22`` with ``a_p``, ``a_y``
fixed (nominal or given); ``extended`` evolves ``a_p`` and ``a_y`` too. Parameters whose bounds
are positive (by default ``k11``, ``k22``, ``a_p``, ``a_y``) are evolved as logarithms: the
default bounds span two to three decades, to cover real units whose constants are several times
smaller than the nominal ones (docs/plant.md), and linearly a uniform initial population and
BLX crossover would almost never sample the lowest decade. ``k12`` and ``k21`` may have either
sign and stay linear.

Speed: with the damping rates fixed, the projected prediction errors are linear in the gains, so
a window is reduced once to a 6 x 6 factor (O(N)) and each candidate costs O(1)
(:func:`evoctl.ident.criterion_fixed_batch`); a whole paper-sized instance (N = 1000, 60
evaluations) takes about a tenth of a millisecond. The extended structure simulates each
candidate (O(N) each).

References
----------
Tan, Cheong, Peng, sections 3.2 and 3.4, Table 1; W. K. Lennon and K. M. Passino, "Genetic
adaptive identification and control", Eng. Appl. of AI 12(2), 1999.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError, DataFileError
from evoctl.ga.compiled import dynamic_loop
from evoctl.ga.engine import GeneticAlgorithm
from evoctl.ga.heartbeat import check_heartbeat, new_heartbeat
from evoctl.ga.result import History
from evoctl.ident import _kernels, robust
from evoctl.ident._reuse import BasisReuse
from evoctl.ident._reuse import shared as shared_reuse
from evoctl.ident.criterion import (
    MIN_SAMPLES,
    Window,
    exclude_segments,
    prepare_window,
)
from evoctl.ident.fit import FitPercent
from evoctl.ident.preprocess import BandPass
from evoctl.models.discretize import check_sample_time
from evoctl.models.linear import LinearModel, check_model, from_params
from evoctl.models.structures import Structure, get_structure
from evoctl.plants.heli2dof import get_params

FloatArray = npt.NDArray[np.float64]

DEFAULT_BOUNDS: Mapping[str, tuple[float, float]] = MappingProxyType(
    {
        "k11": (0.05, 20.0),
        "k12": (-2.0, 2.0),
        "k21": (-5.0, 5.0),
        "k22": (0.05, 10.0),
        "a_p": (0.1, 50.0),
        "a_y": (0.05, 30.0),
    }
)
"""Default search bounds (rad s^-2 V^-1 for the gains, 1/s for the damping rates): a factor of
about 40 below and 8 above the nominal values, for rigs far from the ``quanser-2006`` numbers."""

ONLINE_POPULATION = 10
"""Population of one on-line instance (Table 1)."""
ONLINE_GENERATIONS = 5
"""Generations of one on-line instance (Table 1, "Evaluation")."""
OFFLINE_POPULATION = 60
"""Default population of :func:`identify` (offline, from the bounds alone)."""
OFFLINE_GENERATIONS = 150
"""Default generations of :func:`identify`."""
CROSSOVER_RATE = 0.8
"""Table 1."""
MUTATION_RATE = 0.02
"""Table 1."""

MAX_ROUNDS = 6
"""Most transients :func:`identify` leaves out, one per new fit."""

_FIELDS = LinearModel._fields

_NO_SEGMENTS = np.empty((0, 2), dtype=np.int64)
"""No excluded segments, for the kernels that take them (S, 2); never written."""

_FACTOR_LOOP = dynamic_loop(_kernels._loop_decode, _kernels._loop_rate)
"""The on-line instance's generations in one compiled call (fixed damping rates: the O(1)
criterion from the window factor)."""


class IdentResult(NamedTuple):
    """Outcome of :func:`identify`."""

    model: LinearModel
    """Identified model (the fixed damping rates included for the ``paper`` structure)."""
    structure: str
    """Name of the structure evolved."""
    criterion: float
    """Eq. 5 at the model: log det of the prediction-error covariance (log rad^4)."""
    fit_percent: FitPercent
    """NRMSE fit per output on the preprocessed data (%)."""
    T_M: float
    """Wall time of the genetic loop (s): preprocessing, window reduction and evolution (the
    one-time loading of the compiled kernels excluded)."""
    nfev: int
    """Criterion evaluations."""
    nit: int
    """Generations bred."""
    history: History
    """Best and mean criterion per generation."""
    polished: bool
    """Whether a local search refined the GA's best (on by default offline)."""
    n_samples: int
    """Samples in the window."""
    ts: float
    """Sampling period (s)."""
    warnings: tuple[str, ...] = ()
    """Why the model may not be trusted (:mod:`evoctl.ident.robust`); empty when all is well."""
    excluded: tuple[tuple[float, float], ...] = ()
    """Time spans (s, from ``t_start``) left out of the fit as unexplained transients."""


class IdentStep(NamedTuple):
    """Outcome of one on-line instance (:meth:`IdentificationLoop.step`)."""

    model: LinearModel
    """Best model of the population on this window."""
    criterion: float
    """Its eq. 5 value on this window."""
    current_criterion: float
    """Eq. 5 of the injected running model on this window (NaN if none was given)."""
    T_M: float
    """Wall time of the instance (s), preprocessing included."""
    nfev: int
    """Criterion evaluations in the instance."""
    warnings: tuple[str, ...] = ()
    """Why the model may not be trusted (:mod:`evoctl.ident.robust`); a model with a warning is
    never a replacement of the running one."""
    excluded: tuple[tuple[float, float], ...] = ()
    """Time spans (s, from the ``t0`` given to :meth:`IdentificationLoop.step`) left out of the
    criterion as transients the running model does not explain."""
    history: History | None = None
    """Best and mean criterion per generation of this instance (the generation it starts from
    first)."""


class _Coding(NamedTuple):
    """How genes map to model fields: bounds in gene space and which genes are logarithms."""

    structure: Structure
    columns: npt.NDArray[np.int64]  # model column of each gene
    log: npt.NDArray[np.bool_]
    bounds: FloatArray  # (G, 2) in gene space
    fixed: FloatArray  # (6,) model used for the non-evolved fields
    genes: tuple[tuple[int, bool, float, float], ...]  # (column, log, low, high) of each gene


def _check_bounds(
    bounds: Mapping[str, tuple[float, float]] | None,
) -> dict[str, tuple[float, float]]:
    out = dict(DEFAULT_BOUNDS)
    if bounds is not None:
        if not isinstance(bounds, Mapping):
            raise ConfigError(
                f"bounds must be a mapping of field name to (low, high), got {bounds!r}"
            )
        for name, pair in bounds.items():
            if name not in _FIELDS:
                raise ConfigError(f"bounds: unknown parameter {name!r}; allowed: {list(_FIELDS)}")
            try:
                lo, hi = (float(v) for v in pair)
            except (TypeError, ValueError):
                raise ConfigError(
                    f"bounds[{name!r}] must be a pair (low, high), got {pair!r}"
                ) from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ConfigError(f"bounds[{name!r}] must be finite with low < high, got {pair!r}")
            if name in ("a_p", "a_y") and lo <= 0.0:
                raise ConfigError(f"bounds[{name!r}]: damping rates must stay > 0, got low {lo}")
            out[name] = (lo, hi)
    return out


def _coding(
    structure: str | Structure,
    bounds: Mapping[str, tuple[float, float]] | None,
    fixed: LinearModel,
    log_genes: bool,
) -> _Coding:
    s = get_structure(structure)
    b = _check_bounds(bounds)
    cols = np.array(s.columns, dtype=np.int64)
    gene_bounds = np.empty((s.n_genes, 2))
    log = np.zeros(s.n_genes, dtype=np.bool_)
    for g, name in enumerate(s.genes):
        lo, hi = b[name]
        if log_genes and lo > 0.0:
            log[g] = True
            gene_bounds[g] = (math.log(lo), math.log(hi))
        else:
            gene_bounds[g] = (lo, hi)
    f = np.array(check_model(fixed), dtype=np.float64)
    for name in ("a_p", "a_y"):
        if name not in s.genes and not f[_FIELDS.index(name)] > 0.0:
            raise ConfigError(f"fixed {name} must be > 0 (1/s), got {f[_FIELDS.index(name)]}")
    low, high = gene_bounds[:, 0].tolist(), gene_bounds[:, 1].tolist()
    genes = tuple(zip(cols.tolist(), log.tolist(), low, high, strict=True))
    return _Coding(s, cols, log, gene_bounds, f, genes)


def _models(coding: _Coding, genes: FloatArray) -> FloatArray:
    """Decode a population of genes (P, G) into models (P, 6)."""
    if not genes.flags.writeable:  # one signature of the kernel (each costs a compile and a load)
        genes = genes.copy()
    return _kernels._decode(genes, coding.columns, coding.log, coding.fixed)


def _genes(coding: _Coding, model: LinearModel, *, checked: bool = False) -> FloatArray:
    """Genes (G,) of a model, clipped into the bounds (an injected model may lie outside).

    ``checked``: ``model`` already comes from :func:`check_model` (six floats).
    """
    m = model if checked else check_model(model)
    g = np.empty(len(coding.genes))
    for i, (col, is_log, lo, hi) in enumerate(coding.genes):
        v = m[col]
        if is_log:
            v = math.log(v) if v > 0.0 else lo  # a sign the bounds exclude: the lowest
        g[i] = min(max(v, lo), hi)
    return g


def _fast(coding: _Coding) -> bool:
    """Tell whether the damping rates are fixed, so that the O(1) factor path applies."""
    return not ({"a_p", "a_y"} & set(coding.structure.genes))


def _fitness(
    coding: _Coding, window: Window, factor: FloatArray | None = None
) -> Callable[[FloatArray], FloatArray]:
    """Batch fitness genes (P, G) -> eq. 5 (P,) on one window.

    ``factor``, if given, is the window's factor at the fixed damping rates (fixed-rate
    structures only), already computed by the caller.
    """
    if _fast(coding):
        if factor is None:
            ap = float(coding.fixed[4])
            ay = float(coding.fixed[5])
            b = window.basis
            factor = _kernels._window_factor(
                window.uf, window.yf, window.ts, b.q0, b.h, b.starts, ap, ay
            )

        def fast(genes: FloatArray) -> FloatArray:
            return _kernels._criterion_batch_factor(factor, _models(coding, genes))

        return fast

    def sim(genes: FloatArray) -> FloatArray:
        b = window.basis
        return _kernels._criterion_batch_sim(
            window.uf, window.yf, window.ts, b.q0, b.h, b.starts, _models(coding, genes)
        )

    return sim


def _check_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _fixed_model(fixed: LinearModel | None) -> LinearModel:
    return from_params(get_params()) if fixed is None else check_model(fixed)


def identify(
    u: npt.ArrayLike,
    y: npt.ArrayLike,
    ts: float,
    *,
    rng: np.random.Generator,
    structure: str | Structure = "paper",
    population_size: int = OFFLINE_POPULATION,
    generations: int = OFFLINE_GENERATIONS,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    fixed: LinearModel | None = None,
    band: BandPass | None = None,
    initial: LinearModel | None = None,
    log_genes: bool = True,
    polish: bool = True,
    exclude_transients: bool = True,
    crossover_rate: float = CROSSOVER_RATE,
    mutation_rate: float = MUTATION_RATE,
    callback: Callable[[int, float], Any] | None = None,
    t_start: float = 0.0,
) -> IdentResult:
    """Identify the linear helicopter model from a record by the genetic algorithm.

    Parameters
    ----------
    u : array_like, shape (N, 2)
        Motor voltages ``[V_p, V_y]`` (V), held over each sample.
    y : array_like, shape (N, 2)
        Angles ``[pitch, yaw]`` (rad) at the sample times.
    ts : float
        Sampling period (s).
    rng : numpy.random.Generator
        The GA's only source of randomness.
    structure : {"paper", "extended"} or Structure
        ``paper``: evolve ``k11..k22`` with ``a_p``, ``a_y`` taken from ``fixed``;
        ``extended``: evolve all six.
    population_size, generations : int
        GA budget; offline defaults 60 and 150 (the paper's on-line instance is 10 and 5).
    bounds : mapping of str to (float, float), optional
        Search bounds per parameter name, overriding :data:`DEFAULT_BOUNDS`.
    fixed : LinearModel, optional
        Values of the parameters not evolved; default the nominal ``quanser-2006`` model.
    band : BandPass, optional
        Preprocessing band-pass; 0.3-5 Hz, 4th order by default.
    initial : LinearModel, optional
        A model put into the initial population (e.g. the previous identification).
    log_genes : bool
        Evolve parameters with positive bounds as logarithms (default True).
    polish : bool
        Refine the GA's best with a Nelder-Mead search on the same criterion, restarted once
        from its own result (default True: every seed then reaches the same optimum; False
        gives the paper's pure GA).
    exclude_transients : bool
        Leave transients the first fit does not explain out of the criterion and fit again
        (:mod:`evoctl.ident.robust`; the worst one per round, up to :data:`MAX_ROUNDS`).
        Default True.
    crossover_rate, mutation_rate : float
        Table 1's 0.8 and 0.02 by default.
    callback : callable(generation, best_criterion), optional
        Called after every evaluated generation (e.g. a progress bar).
    t_start : float
        Time (s) of the first sample, for the spans in the warnings.

    Returns
    -------
    IdentResult

    Raises
    ------
    ConfigError
        For bad data shapes, values, window length, bounds or options, and for data with a
        constant input or output (nothing to identify from).
    """
    pop = _check_int(population_size, "population_size", 2)
    gens = _check_int(generations, "generations", 0)
    coding = _coding(structure, bounds, _fixed_model(fixed), bool(log_genes))
    if band is None:
        band = BandPass(Ts=check_sample_time(ts))
    window = prepare_window(u, y, ts, band=band)
    errors, excitation_notes = robust.excitation_problems(window)
    if errors:
        raise ConfigError("; ".join(errors))
    _warm_up(coding, window, pop, band)  # also designs the filter once: band caches its sections
    t0 = time.perf_counter()
    window = prepare_window(u, y, ts, band=band, basis=window.basis)
    fit_window = window
    segments: list[tuple[int, int]] = []
    init = None if initial is None else _genes(coding, initial)[None, :]
    nfev = nit = 0
    history: History | None = None
    x_best = np.empty(0)
    fun = math.inf
    for _ in range(MAX_ROUNDS + 1 if exclude_transients else 1):
        if segments and not _fast(coding):
            # Simulating every candidate against the segments' nuisance rows costs O(N K) each;
            # the damping rates are searched on the profile (gains by least squares) instead.
            x_best, fun, used_fev = _profile_fit(coding, fit_window, x_best)
            nfev += used_fev
        else:
            x_best, fun, used_history, used_nit, used_fev = _evolve(
                coding,
                fit_window,
                pop,
                gens,
                rng,
                crossover_rate,
                mutation_rate,
                init,
                polish,
                callback if history is None else None,
                band,
            )
            nfev += used_fev
            nit += used_nit
            history = used_history if history is None else history
        if not exclude_transients:
            break
        model = _model_of(coding, x_best)
        poor = np.any(robust.fit_of(fit_window, model, segments) < robust.POOR_FIT_PERCENT)
        new = robust.find_transients(
            fit_window,
            model,
            excluded=segments,
            worst_only=True,
            ratio_limit=robust.POOR_FIT_RATIO if poor else robust.TRANSIENT_RATIO,
        )
        if not new:
            break
        segments = robust.merge_segments(segments + new)
        fit_window = exclude_segments(window, segments)
        init = x_best[None, :]  # the next round starts from this fit
    t_m = time.perf_counter() - t0
    model = _model_of(coding, x_best)
    fit = robust.fit_of(fit_window, model, segments)
    warnings = robust.model_warnings(
        window,
        model,
        excluded=segments,
        t0=float(t_start),
        fit=fit,
        bound_notes=_bound_notes(coding, x_best),
        excitation_notes=excitation_notes,
    )
    assert history is not None
    return IdentResult(
        model=model,
        structure=coding.structure.name,
        criterion=float(fun),
        fit_percent=FitPercent(float(fit[0]), float(fit[1])),
        T_M=t_m,
        nfev=nfev,
        nit=nit,
        history=history,
        polished=bool(polish),
        n_samples=int(window.uf.shape[0]),
        ts=float(window.ts),
        warnings=tuple(warnings),
        excluded=_spans(segments, float(t_start), float(window.ts)),
    )


def _evolve(
    coding: _Coding,
    window: Window,
    pop: int,
    gens: int,
    rng: np.random.Generator,
    crossover_rate: float,
    mutation_rate: float,
    init: FloatArray | None,
    polish: bool,
    callback: Callable[[int, float], Any] | None,
    band: BandPass,
) -> tuple[FloatArray, float, History, int, int]:
    """Run one instance of the loop on ``window``, then the polish.

    Returns the best genes, their criterion, the history, the generations and the evaluations.
    """
    fitness = _fitness(coding, window)
    loop = IdentificationLoop._one_record(
        coding,
        window,
        band,
        rng=rng,
        population_size=pop,
        generations=gens,
        crossover_rate=crossover_rate,
        mutation_rate=mutation_rate,
        initial=init,
    )
    history = loop._generations_on(fitness, new_heartbeat(), callback)
    ga = loop.ga
    x_best, fun = ga.best.x, float(ga.best.fun)
    extra = 0
    if polish:
        x_best, fun, extra = _polish(fitness, coding, x_best, fun)
    return x_best, fun, history, ga.nit, ga.nfev + extra


def _profile_fit(coding: _Coding, window: Window, x0: FloatArray) -> tuple[FloatArray, float, int]:
    """Fit the extended structure on ``window`` by a search over the damping rates alone.

    For fixed ``a_p``, ``a_y`` the window reduces to its 6 x 6 factor and the gains of each
    output follow by least squares (then refined on eq. 5 itself at the best rates), so the
    search is two-dimensional: Nelder-Mead on the log rates from ``x0``'s. Returns the genes,
    their criterion and the number of criterion evaluations.
    """
    import scipy.optimize

    genes = coding.structure.genes
    ai = [genes.index("a_p"), genes.index("a_y")]
    lo, hi = coding.bounds[:, 0], coding.bounds[:, 1]
    b = window.basis

    def gains_at(xa: FloatArray) -> tuple[FloatArray, FloatArray, float]:
        x = x0.copy()
        x[ai] = np.clip(xa, lo[ai], hi[ai])
        m = _models(coding, x[None, :])[0]
        r = _kernels._window_factor(
            window.uf, window.yf, window.ts, b.q0, b.h, b.starts, m[4], m[5]
        )
        k = np.empty(4)
        k[:2] = np.linalg.lstsq(r[:, 0:2], r[:, 2], rcond=None)[0]
        k[2:] = np.linalg.lstsq(r[:, 3:5], r[:, 5], rcond=None)[0]
        return r, k, float(_kernels._criterion_batch_factor(r, k[None, :])[0])

    res = scipy.optimize.minimize(
        lambda xa: gains_at(xa)[2],
        x0[ai],
        method="Nelder-Mead",
        options={"xatol": 1e-5, "fatol": 1e-8, "maxfev": 300},
    )
    r, k, _ = gains_at(res.x)

    def on_factor(kk: FloatArray) -> float:
        return float(_kernels._criterion_batch_factor(r, kk[None, :])[0])

    inner = scipy.optimize.minimize(
        on_factor, k, method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-12}
    )
    k = inner.x
    x = x0.copy()
    x[ai] = np.clip(res.x, lo[ai], hi[ai])
    m = _models(coding, x[None, :])[0]
    m[:4] = k
    xg = _genes(coding, LinearModel(*(float(v) for v in m)))
    return xg, float(_fitness(coding, window)(xg[None, :])[0]), int(res.nfev + inner.nfev + 1)


def _model_of(coding: _Coding, x: FloatArray) -> LinearModel:
    return LinearModel(*_models(coding, x[None, :])[0].tolist())


def _bound_notes(coding: _Coding, x: FloatArray, model: LinearModel | None = None) -> list[str]:
    """Bound warnings of genes ``x``; ``model``: their decoded model, if already at hand."""
    m = _model_of(coding, x) if model is None else model
    values = [m[c] for c in coding.columns.tolist()]
    return robust.bound_warnings(coding.structure.genes, x, coding.bounds, values)


def _spans(
    segments: list[tuple[int, int]], t0: float, ts: float
) -> tuple[tuple[float, float], ...]:
    return tuple((t0 + a * ts, t0 + b * ts) for a, b in segments)


def _warm_up(coding: _Coding, window: Window, population_size: int, band: BandPass) -> None:
    """Load the compiled kernels (from numba's cache) before the clock of T_M starts.

    The first call of each kernel in a process costs milliseconds of loading; T_M is meant to
    measure the genetic loop, as it runs on line where the kernels are loaded once.
    """
    loop = IdentificationLoop._one_record(
        coding,
        window,
        band,
        rng=np.random.default_rng(0),
        population_size=population_size,
        generations=1,
        crossover_rate=CROSSOVER_RATE,
        mutation_rate=MUTATION_RATE,
        initial=None,
    )
    loop._generations_on(_fitness(coding, window), new_heartbeat())


def _polish(
    fitness: Callable[[FloatArray], FloatArray], coding: _Coding, x0: FloatArray, f0: float
) -> tuple[FloatArray, float, int]:
    """Nelder-Mead from the GA's best in gene space, kept within the bounds, restarted once.

    The restart rebuilds the simplex around the first result: a simplex that collapsed in a
    narrow valley (k11 against a_p) stops short of the minimum, a fresh one goes on. Returns
    the genes, their criterion and the number of criterion evaluations.
    """
    import scipy.optimize

    lo = coding.bounds[:, 0]
    hi = coding.bounds[:, 1]

    def f(x: FloatArray) -> float:
        return float(fitness(np.clip(x, lo, hi)[None, :])[0])

    x, fx, count = x0, f0, 0
    for _ in range(2):
        res = scipy.optimize.minimize(
            f, x, method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-12, "maxfev": 4000}
        )
        xn = np.clip(res.x, lo, hi)
        fn = f(xn)
        count += int(res.nfev) + 1
        if fn < fx:
            x, fx = xn, fn
    return x, fx, count


def uniform_sample_time(t: npt.ArrayLike, *, source: str = "data") -> float:
    """Return the sampling period (s) of strictly increasing times ``t``, which must be uniform.

    Raises
    ------
    DataFileError
        If fewer than two samples are given or a step differs from the median by more than 1 %.
    """
    ta = np.asarray(t, dtype=np.float64)
    if ta.ndim != 1 or ta.shape[0] < 2:
        raise DataFileError(f"{source}: column 't' needs at least two samples")
    d = np.diff(ta)
    ts = float(np.median(d))
    bad = np.abs(d - ts) > 0.01 * ts
    if not ts > 0 or np.any(bad):
        k = int(np.argmax(bad))
        raise DataFileError(
            f"{source}: column 't' must be uniformly sampled (identification assumes one period "
            f"Ts); step {k + 1} is {d[k]!r} s against a median of {ts!r} s"
        )
    return ts


class IdentificationLoop:
    """The on-line genetic identification loop: one optimisation instance per data window.

    Parameters
    ----------
    ts : float
        Sampling period (s).
    rng : numpy.random.Generator
        The only source of randomness; the loop owns it from now on.
    structure : {"paper", "extended"} or Structure
    fixed : LinearModel, optional
        Parameters not evolved (the damping rates for ``paper``); default nominal.
    population_size, generations : int
        Table 1: 10 and 5.
    bounds : mapping, optional
        Search bounds per parameter (see :data:`DEFAULT_BOUNDS`).
    band : BandPass, optional
        Preprocessing band-pass.
    log_genes : bool
        Positive parameters evolved as logarithms.
    crossover_rate, mutation_rate : float
        Table 1: 0.8, 0.02.
    immigrants : int
        Offspring of each instance's first generation replaced by *local immigrants*: the best
        genome plus Gaussian steps of ``immigrant_spread`` times each gene's range (default 2;
        0 gives the plain GA of the paper). The population of 10 loses its diversity within a
        few instances, after which BLX crossover barely moves; the immigrants keep it searching
        near the best, which lets the loop follow a plant that differs from the initial model
        (measured in docs/identification.md). The evaluation count per instance is unchanged.
    immigrant_spread : float
        Standard deviation of the immigrants' steps as a fraction of the gene ranges (default
        0.01, about 6 % of a parameter for the default log-scaled bounds).

    Notes
    -----
    Each :meth:`step` preprocesses the window, reduces it (paper structure) and runs
    ``generations`` generations; the first one is bred with the fitness of the previous window
    and all of them are evaluated on this one. The running model, when given, replaces one
    offspring of the first generation. The state persists between windows and survives
    :meth:`get_state` / :meth:`from_state` (e.g. across processes).
    """

    def __init__(
        self,
        ts: float,
        *,
        rng: np.random.Generator,
        structure: str | Structure = "paper",
        fixed: LinearModel | None = None,
        population_size: int = ONLINE_POPULATION,
        generations: int = ONLINE_GENERATIONS,
        bounds: Mapping[str, tuple[float, float]] | None = None,
        band: BandPass | None = None,
        log_genes: bool = True,
        crossover_rate: float = CROSSOVER_RATE,
        mutation_rate: float = MUTATION_RATE,
        immigrants: int = 2,
        immigrant_spread: float = 0.01,
    ) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng must be a numpy.random.Generator, got {rng!r}")
        self._ts = check_sample_time(ts)
        if band is None:
            band = BandPass(Ts=self._ts)
        elif not isinstance(band, BandPass) or not math.isclose(band.Ts, self._ts, rel_tol=1e-12):
            raise ConfigError(f"band must be a BandPass made for Ts = {self._ts} s, got {band!r}")
        self._band = band
        self._coding = _coding(structure, bounds, _fixed_model(fixed), bool(log_genes))
        self._generations = _check_int(generations, "generations", 0)
        size = _check_int(population_size, "population_size", 2)
        self._immigrants = _check_int(immigrants, "immigrants", 0)
        if self._immigrants > size - 2:
            raise ConfigError(
                f"immigrants must be <= population_size - 2 = {size - 2}, got {immigrants!r}"
            )
        spread = float(immigrant_spread)
        if not (math.isfinite(spread) and spread > 0.0):
            raise ConfigError(
                f"immigrant_spread must be a finite number > 0, got {immigrant_spread!r}"
            )
        self._spread = spread
        # Two independent streams: the engine owns one, the immigrants draw from the other.
        ga_rng, self._imm_rng = rng.spawn(2)
        self._ga = GeneticAlgorithm(
            self._coding.bounds,
            population_size=size,
            rng=ga_rng,
            crossover_rate=crossover_rate,
            mutation_rate=mutation_rate,
            dynamic_fitness=True,
            # One instance's generations: the state stays the same size window after window.
            history_limit=self._generations + 1,
        )
        self._reuse: BasisReuse | None = None
        self._bounds_arg = None if bounds is None else dict(bounds)
        self._log = bool(log_genes)
        self._derive()

    def _derive(self) -> None:
        """Set what every instance uses and the settings fix: the filter, the immigrants' steps.

        Computed once here with the operations an instance would repeat, so the same numbers.
        """
        self._sos = np.array(self._band.sos, dtype=np.float64)  # contiguous, for the kernels
        self._min_samples = max(MIN_SAMPLES, self._band.min_samples)
        b = self._coding.bounds
        self._imm_step = self._spread * (b[:, 1] - b[:, 0])
        self._low = b[:, 0].copy()
        self._high = b[:, 1].copy()
        self._fixed_rates = _fast(self._coding)
        self._ap_ay = (float(self._coding.fixed[4]), float(self._coding.fixed[5]))
        self._chunk = robust.chunk_size(self._ts)

    @classmethod
    def _one_record(
        cls,
        coding: _Coding,
        window: Window,
        band: BandPass,
        *,
        rng: np.random.Generator,
        population_size: int,
        generations: int,
        crossover_rate: float,
        mutation_rate: float,
        initial: FloatArray | None,
    ) -> IdentificationLoop:
        """Make the loop as :func:`identify` runs it: one instance on one whole record.

        The data do not move, so the fitness is static (the elite is not rated again); there
        are no immigrants, and the engine draws from ``rng`` itself and keeps its whole
        history. ``initial`` (k, G) are genes put into the initial population.
        """
        self = cls.__new__(cls)
        self._ts = float(window.ts)
        self._band = band
        self._coding = coding
        self._generations = generations
        self._immigrants = 0
        self._spread = 0.01
        self._imm_rng = rng
        self._ga = GeneticAlgorithm(
            coding.bounds,
            population_size=population_size,
            rng=rng,
            crossover_rate=crossover_rate,
            mutation_rate=mutation_rate,
            initial=initial,
        )
        self._reuse = None
        self._bounds_arg = None
        self._log = bool(np.any(coding.log))
        self._derive()
        return self

    @property
    def structure(self) -> str:
        """Name of the structure evolved."""
        return self._coding.structure.name

    @property
    def ga(self) -> GeneticAlgorithm:
        """The engine (for inspection; stepping it directly bypasses the window handling)."""
        return self._ga

    def step(
        self,
        u: npt.ArrayLike,
        y: npt.ArrayLike,
        current: LinearModel | None = None,
        *,
        t0: float = 0.0,
        heartbeat: npt.NDArray[np.int64] | None = None,
    ) -> IdentStep:
        """Run one optimisation instance on a window of data.

        Parameters
        ----------
        u : array_like, shape (N, 2)
            Voltages ``[V_p, V_y]`` (V) of the window.
        y : array_like, shape (N, 2)
            Angles ``[pitch, yaw]`` (rad) of the window.
        current : LinearModel, optional
            The model in use; injected into the population and rated on this window. Segments
            where it leaves a transient it does not explain are left out of the criterion
            (:mod:`evoctl.ident.robust`), for the population and the rating alike.
        t0 : float
            Time (s) of the window's first sample, for the spans in the warnings.
        heartbeat : ndarray of int64, optional
            Element 0 is incremented after every evaluated generation
            (:func:`evoctl.ga.heartbeat.check_heartbeat`).

        Returns
        -------
        IdentStep
        """
        clock = time.perf_counter()
        beat = new_heartbeat() if heartbeat is None else check_heartbeat(heartbeat)
        window, columns, sums = self._window(u, y)
        reuse = self._store(window.uf.shape[0])
        if window.basis is not reuse.basis:  # from prepare_window: the same numbers
            window = window._replace(basis=reuse.basis)
        errors, excitation_notes = robust.excitation_problems(window, sums)
        fixed = self._coding.fixed
        ap, ay = self._ap_ay
        size = self._chunk
        if current is not None:
            current = check_model(current)
        cur = fixed if current is None else np.array(current, dtype=np.float64)
        # The fixed-rate structure: the window's projected regressors give the factor and the
        # residual of every model with the fixed rates (the error is linear in the gains). One
        # compiled call gives them with the running model's residual and its chunk ratios.
        projected = factor = e0 = ratio0 = None
        if self._fixed_rates:
            qp, qy = reuse.rates(window, (), ap, ay)
            same_rates = current is not None and cur[4] == fixed[4] and cur[5] == fixed[5]
            # The factor is skipped where the running model's residual has a transient.
            limit = robust.TRANSIENT_RATIO if same_rates and not errors else math.inf
            projected, factor, e0, ratio0 = _kernels._online_projection(
                columns, window.ts, window.basis.q0, qp, qy, ap, ay,
                cur if same_rates else fixed, size, limit,
            )  # fmt: skip
            if not same_rates:
                e0 = ratio0 = None
        segments: list[tuple[int, int]] = []
        if current is not None and not errors:
            if e0 is None:
                e0 = self._residual(reuse, window, columns, (), cur, projected)
            segments = robust.find_transients(window, current, e=e0, ratio=ratio0)
        fit_window = reuse.exclude(window, segments)
        if projected is not None and segments:
            qp, qy = reuse.rates(fit_window, segments, ap, ay)
            projected = _kernels._projected_given(
                columns, window.ts, fit_window.basis.q0, qp, qy, ap, ay
            )
            factor = _kernels._factor_of(projected)
        elif projected is not None and factor is not None and not factor.shape[0]:
            factor = _kernels._factor_of(projected)
        fitness = _fitness(self._coding, fit_window, factor)
        ga = self._ga
        cur_fit = math.nan
        newcomers = []
        if current is not None:
            g = _genes(self._coding, current, checked=True)[None, :]
            cur_fit = float(fitness(g)[0])
            newcomers.append(g)
        nfev0 = ga.nfev
        if self._immigrants and ga.nfev:
            z = self._imm_rng.standard_normal((self._immigrants, self._low.shape[0]))
            imm = _kernels._immigrants(ga.best.x, self._imm_step, z, self._low, self._high)
            newcomers.append(imm)
        if newcomers:
            ga.inject(np.concatenate(newcomers) if len(newcomers) > 1 else newcomers[0])
        history = self._generations_on(fitness, beat, factor=factor)
        best = ga.best
        model = _model_of(self._coding, best.x)
        params = np.array(model, dtype=np.float64)
        fit = ratio = None
        if projected is not None:
            # The evolved model has the fixed rates: residual, chunk ratios and fit, with the
            # segments left out, in one call.
            seg = np.array(segments, dtype=np.int64) if segments else _NO_SEGMENTS
            e, ratio, fit = _kernels._online_check(projected, params, window.yf, size, seg)
        else:
            e = self._residual(reuse, fit_window, columns, segments, params, projected)
        if not errors:
            # The evolved model may see a transient the running one hid in a larger misfit.
            found = robust.find_transients(fit_window, model, excluded=segments, e=e, ratio=ratio)
            if found:
                segments = robust.merge_segments(segments + found)
                fit = None
        if fit is None:
            fit = robust.fit_of(fit_window, model, segments, e=e)
        warnings = robust.model_warnings(
            window,
            model,
            excluded=segments,
            t0=float(t0),
            fit=fit,
            bound_notes=_bound_notes(self._coding, best.x, model),
            excitation_notes=errors + excitation_notes,
        )
        return IdentStep(
            model=model,
            criterion=float(best.fun),
            current_criterion=cur_fit,
            T_M=time.perf_counter() - clock,
            nfev=ga.nfev - nfev0 + (0 if current is None else 1),
            warnings=tuple(warnings),
            excluded=_spans(segments, float(t0), self._ts),
            history=history,
        )

    def rate(self, u: npt.ArrayLike, y: npt.ArrayLike, model: LinearModel) -> float:
        """Return eq. 5 of ``model`` on a window of data, without an optimisation instance.

        The number :func:`evoctl.ident.criterion_batch` gives on :func:`prepare_window` of the
        data with this loop's band (the same kernels on the same values), without validating
        again the window that this loop prepares itself; the loop's population and streams do
        not change. ``u``, ``y``: (N, 2) as for :meth:`step` (V, rad); the criterion in log
        rad^4.
        """
        window = self._window(u, y)[0]
        b = window.basis
        m = np.array(check_model(model), dtype=np.float64).reshape(1, 6)
        fun = _kernels._criterion_batch_sim(window.uf, window.yf, window.ts, b.q0, b.h, b.starts, m)
        return float(fun[0])

    def _window(
        self, u: npt.ArrayLike, y: npt.ArrayLike
    ) -> tuple[Window, FloatArray, FloatArray | None]:
        """:func:`prepare_window` with this loop's band, its columns and excitation sums.

        Returns the window, its data as :func:`_kernels._columns` gives them and
        :func:`_kernels._excitation_sums` (None when not computed). Float64 data of a valid
        shape take one compiled call; anything else, and data that are not finite, go through
        :func:`prepare_window` (the same window, or its error).
        """
        if (
            isinstance(u, np.ndarray)
            and isinstance(y, np.ndarray)
            and u.dtype == np.float64
            and y.dtype == np.float64
            and u.ndim == 2
            and u.shape == y.shape
            and u.shape[1] == 2
            and u.shape[0] >= self._min_samples
        ):
            # Any layout as it is (the learner's are column views of its window rows): the
            # kernel reads each element once, a contiguous copy first would read it twice.
            finite, columns, uf, yf, sums = _kernels._online_window(u, y, self._sos)
            if finite:
                store = self._store(u.shape[0])
                return Window(uf, yf, self._sos, self._ts, store.basis), columns, sums
        known = None if self._reuse is None else self._reuse.basis
        window = prepare_window(u, y, self._ts, band=self._band, basis=known)
        return window, _kernels._columns(window.uf, window.yf), None

    def _store(self, n: int) -> BasisReuse:
        """Return the process's basis store for windows of ``n`` samples (:mod:`._reuse`)."""
        reuse = self._reuse
        if reuse is None or reuse.basis.h.shape[0] != n:
            reuse = self._reuse = shared_reuse(self._sos, self._ts, n)
        return reuse

    def _residual(
        self,
        reuse: BasisReuse,
        window: Window,
        columns: FloatArray,
        segments: Sequence[tuple[int, int]],
        model: FloatArray,
        projected: FloatArray | None = None,
    ) -> FloatArray:
        """:func:`robust.residual` of ``model`` (6,) on ``window`` (``segments`` excluded).

        ``columns`` are the window's data as :func:`_kernels._columns` gives them; the
        rate-dependent rows come from ``reuse``. ``projected``: the window's projected
        regressors (:func:`_kernels._projected_given`) at the loop's fixed damping rates; a
        model with those rates takes its residual from them.
        """
        fixed = self._coding.fixed
        if projected is not None and model[4] == fixed[4] and model[5] == fixed[5]:
            return _kernels._residuals_of(projected, model)
        qp, qy = reuse.rates(window, segments, model[4], model[5])
        return _kernels._residuals_given(columns, window.ts, window.basis.q0, qp, qy, model)

    def _generations_on(
        self,
        fitness: Callable[[FloatArray], FloatArray],
        heartbeat: npt.NDArray[np.int64],
        callback: Callable[[int, float], Any] | None = None,
        factor: FloatArray | None = None,
    ) -> History:
        """Run one instance's generations on ``fitness``; return their best and mean criterion.

        The generation loop of the on-line and the offline identification alike. A fresh
        engine first rates its initial population; later instances breed at once.
        ``heartbeat[0]`` is incremented and ``callback`` (generation, best criterion) called
        after every evaluated generation. With ``factor``, the window factor that ``fitness``
        rates with (fixed damping rates, on line), the generations bred run in one compiled
        call (:meth:`GeneticAlgorithm.run_compiled`, the same draws and results as the
        engine's ask/tell cycle, which the Python loop here runs otherwise).
        """
        ga = self._ga
        n_gen = self._generations + (0 if ga.nfev else 1)
        best = np.empty(n_gen)
        mean = np.empty(n_gen)
        compiled = factor is not None and callback is None and ga.dynamic_fitness
        for k in range(n_gen):
            if compiled and ga.nfev:
                c = self._coding
                args = (c.columns, c.log, c.fixed, factor)
                h = ga.run_compiled(_FACTOR_LOOP, args, n_gen - k, width=6, heartbeat=heartbeat)
                best[k:] = h.best[1:]
                mean[k:] = h.mean[1:]
                break
            x = ga.ask()
            best[k], mean[k] = ga.tell(fitness(np.asarray(x)))
            heartbeat[0] += 1
            if callback is not None:
                callback(k, float(best[k]))
        return History(best, mean)

    def get_state(self) -> dict[str, Any]:
        """Picklable state (GA state included) for :meth:`from_state`."""
        c = self._coding
        return {
            "ts": self._ts,
            "band": (self._band.low_hz, self._band.high_hz, self._band.order),
            "structure": c.structure.name,
            "structure_genes": c.structure.genes,
            "fixed": c.fixed.copy(),
            "generations": self._generations,
            "bounds": self._bounds_arg,
            "log_genes": self._log,
            "immigrants": self._immigrants,
            "immigrant_spread": self._spread,
            "immigrant_rng": copy.deepcopy(self._imm_rng.bit_generator.state),
            "ga": self._ga.get_state(),
        }

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> IdentificationLoop:
        """Rebuild a loop from :meth:`get_state`; it continues exactly as the original would."""
        try:
            self = cls.__new__(cls)
            self._ts = float(state["ts"])
            lo, hi, order = state["band"]
            self._band = BandPass(low_hz=lo, high_hz=hi, order=order, Ts=self._ts)
            s = Structure(str(state["structure"]), tuple(state["structure_genes"]))
            fixed = LinearModel(*(float(v) for v in state["fixed"]))
            self._bounds_arg = state["bounds"]
            self._log = bool(state["log_genes"])
            self._coding = _coding(s, self._bounds_arg, fixed, self._log)
            self._generations = int(state["generations"])
            self._ga = GeneticAlgorithm.from_state(state["ga"])
            self._immigrants = int(state["immigrants"])
            self._spread = float(state["immigrant_spread"])
            rng_state = state["immigrant_rng"]
            bit_generator = getattr(np.random, rng_state["bit_generator"])()
            bit_generator.state = rng_state
            self._imm_rng = np.random.Generator(bit_generator)
            self._reuse = None
            self._derive()
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(
                f"identification loop state is incomplete or malformed: {exc!r}"
            ) from None
        return self


__all__ = [
    "CROSSOVER_RATE",
    "DEFAULT_BOUNDS",
    "MUTATION_RATE",
    "OFFLINE_GENERATIONS",
    "OFFLINE_POPULATION",
    "ONLINE_GENERATIONS",
    "ONLINE_POPULATION",
    "IdentResult",
    "IdentStep",
    "IdentificationLoop",
    "identify",
    "uniform_sample_time",
]
