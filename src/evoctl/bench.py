"""Timings of the two genetic loops at the paper's settings (``evoctl bench``).

One optimisation instance of each loop (paper eq. 10, Table 1):

- identification, ``T_M``: population 10, 5 generations, a window of N = 1000 samples at
  Ts = 0.01 s of closed-loop hover data (PRBS excitation, quantised encoders, 1 mrad noise), the
  running model injected, as :class:`evoctl.ident.IdentificationLoop` does on line
  (preprocessing included);
- control tuning, ``T_C``: population 30, 20 generations, the ITAE of the reference scenario
  (N = 400 samples, 4 s) on the nominal linear model (:func:`evoctl.control.tune.tune`).

Each is the median of ``repeat`` instances after ``warmup`` instances that load the compiled
kernels. The paper reports T_M = 20 s and T_C = 30 s (MATLAB, Pentium III 933 MHz). Where DEAP or
PyGAD are installed (``pip install evoctl[bench]``), the same instance is timed with them, each
calling evoctl's criterion kernel once per individual (the fastest a per-individual fitness can
be in those libraries), in this process. The peers' identification window is preprocessed before
their clock starts, while evoctl's T_M includes the preprocessing: the comparison favours them.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from evoctl import peers
from evoctl.control.closed_loop import batch_fitness
from evoctl.control.tune import BOUND_MARGIN, DEFAULT_BOUNDS, FALLBACK_GAINS, tune
from evoctl.ident import IdentificationLoop, closed_loop_data, criterion_fixed_batch
from evoctl.ident.criterion import prepare_window, window_factor
from evoctl.ident.identify import DEFAULT_BOUNDS as IDENT_BOUNDS
from evoctl.models import LinearModel, from_params
from evoctl.plants.heli2dof import get_params

PAPER_T_M = 20.0
"""The paper's identification time per instance (s)."""
PAPER_T_C = 30.0
"""The paper's control-tuning time per instance (s)."""

IDENT_POPULATION, IDENT_GENERATIONS = 10, 5
TUNE_POPULATION, TUNE_GENERATIONS = 30, 20
WINDOW = 1000


@dataclass(frozen=True)
class Timing:
    """Median and spread of repeated timings of one case (s)."""

    case: str
    loop: str
    median: float
    p10: float
    p90: float
    repeat: int


def _summary(case: str, loop: str, samples: Sequence[float]) -> Timing:
    a = np.asarray(samples, dtype=np.float64)
    return Timing(
        case,
        loop,
        float(np.median(a)),
        float(np.percentile(a, 10)),
        float(np.percentile(a, 90)),
        a.size,
    )


def _repeat(run: Callable[[int], float], repeat: int, warmup: int) -> list[float]:
    for k in range(warmup):
        run(repeat + k)  # seeds apart from the timed runs'
    return [run(k) for k in range(repeat)]


def _wall(run: Callable[[int], object]) -> Callable[[int], float]:
    def timed(k: int) -> float:
        t0 = time.perf_counter()
        run(k)
        return time.perf_counter() - t0

    return timed


def _ident_windows(seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    data = closed_loop_data(rng=np.random.default_rng(seed), noise_std=(1e-3, 1e-3), duration=30.0)
    return data.u, data.y, data.ts


def time_identification(*, repeat: int = 30, warmup: int = 3, seed: int = 0) -> Timing:
    """Time ``T_M`` of on-line identification instances on successive windows.

    Parameters
    ----------
    repeat, warmup : int
        Timed instances, and untimed ones before them.
    seed : int
        Seed of the data and of the genetic algorithm.

    Returns
    -------
    Timing
    """
    u, y, ts = _ident_windows(seed)
    loop = IdentificationLoop(
        ts,
        rng=np.random.default_rng(seed),
        population_size=IDENT_POPULATION,
        generations=IDENT_GENERATIONS,
    )
    current = [from_params(get_params())]
    hop = 100  # one new second of data per instance

    def run(k: int) -> float:
        start = (k % ((u.shape[0] - WINDOW) // hop)) * hop
        step = loop.step(u[start : start + WINDOW], y[start : start + WINDOW], current=current[0])
        current[0] = step.model
        return step.T_M

    return _summary("evoctl", "identification", _repeat(run, repeat, warmup))


def time_tuning(*, repeat: int = 30, warmup: int = 3, seed: int = 0) -> Timing:
    """Time ``T_C`` of tuning instances on the nominal linear model (parameters as above)."""
    model = from_params(get_params())

    def run(k: int) -> float:
        return tune(model, rng=np.random.default_rng(seed + 1000 + k)).T_C

    return _summary("evoctl", "tuning", _repeat(run, repeat, warmup))


def _ident_peer_fitness(seed: int) -> tuple[Callable[[Sequence[float]], float], np.ndarray]:
    u, y, ts = _ident_windows(seed)
    nominal = from_params(get_params())
    window = prepare_window(u[:WINDOW], y[:WINDOW], ts)
    factor = window_factor(window, nominal.a_p, nominal.a_y)
    row = np.empty((1, 4))

    def fitness(genes: Sequence[float]) -> float:
        row[0] = genes
        return float(criterion_fixed_batch(factor, row)[0])

    bounds = np.array([IDENT_BOUNDS[name] for name in ("k11", "k12", "k21", "k22")], dtype=float)
    return fitness, bounds


def _tune_peer_fitness(model: LinearModel) -> tuple[Callable[[Sequence[float]], float], np.ndarray]:
    batch = batch_fitness(model)
    gains = np.array(DEFAULT_BOUNDS, dtype=float)
    span = gains[:, 1] - gains[:, 0]
    genes = np.column_stack([gains[:, 0] - BOUND_MARGIN * span, gains[:, 1] + BOUND_MARGIN * span])
    row = np.empty((1, 6))

    def fitness(x: Sequence[float]) -> float:
        row[0] = np.clip(x, gains[:, 0], gains[:, 1])  # evoctl's gene-to-gain mapping
        return float(batch(row)[0])

    return fitness, genes


def time_peers(*, repeat: int = 10, warmup: int = 1, seed: int = 0) -> list[Timing]:
    """Time the same instances with each installed peer library (DEAP, PyGAD).

    Each peer calls evoctl's criterion kernel once per individual (module docstring).
    """
    out: list[Timing] = []
    installed = peers.available()
    ident_fitness, ident_bounds = _ident_peer_fitness(seed)
    tune_fitness, tune_bounds = _tune_peer_fitness(from_params(get_params()))
    fallback = [*FALLBACK_GAINS.pitch, *FALLBACK_GAINS.yaw]
    runners: dict[str, Callable[..., float]] = {"deap": peers.run_deap, "pygad": peers.run_pygad}
    for name, runner in runners.items():
        if not installed[name]:
            continue

        def ident(k: int, runner: Callable[..., float] = runner) -> float:
            return runner(
                ident_fitness,
                ident_bounds,
                population_size=IDENT_POPULATION,
                generations=IDENT_GENERATIONS,
                seed=k,
            )

        def tuning(k: int, runner: Callable[..., float] = runner) -> float:
            return runner(
                tune_fitness,
                tune_bounds,
                population_size=TUNE_POPULATION,
                generations=TUNE_GENERATIONS,
                seed=k,
                initial=[fallback],
            )

        label = "DEAP" if name == "deap" else "PyGAD"
        out.append(_summary(label, "identification", _repeat(_wall(ident), repeat, warmup)))
        out.append(_summary(label, "tuning", _repeat(_wall(tuning), repeat, warmup)))
    return out


__all__ = [
    "PAPER_T_C",
    "PAPER_T_M",
    "Timing",
    "time_identification",
    "time_peers",
    "time_tuning",
]
