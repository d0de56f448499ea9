"""Convergence on standard test functions, judged by medians over seeds against thresholds.

The thresholds sit well above the medians measured when they were set (noted per case), and far
below what random search reaches with the same number of evaluations, so they catch a broken
operator without pinning platform-dependent values.
"""

from __future__ import annotations

import numpy as np
import pytest

from evoctl.ga import evolve

SEEDS = range(11)
N_GENES = 6


def sphere(x: np.ndarray) -> np.ndarray:
    return np.sum(x * x, axis=1)


def rosenbrock(x: np.ndarray) -> np.ndarray:
    return np.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=1)


def rastrigin(x: np.ndarray) -> np.ndarray:
    return 10.0 * x.shape[1] + np.sum(x * x - 10.0 * np.cos(2.0 * np.pi * x), axis=1)


CASES = [
    # function, half-width, generations, threshold on the median (median measured: see comment)
    (sphere, 5.12, 100, 1e-2),  # ~1e-4
    (rosenbrock, 2.048, 200, 10.0),  # ~3.6
    (rastrigin, 5.12, 200, 5.0),  # ~1.0
]


@pytest.mark.parametrize(
    ("f", "half", "generations", "threshold"), CASES, ids=lambda c: getattr(c, "__name__", "")
)
def test_median_best_fitness_beats_threshold_and_random_search(
    f, half, generations, threshold
) -> None:
    bounds = [(-half, half)] * N_GENES
    ga, rnd = [], []
    for seed in SEEDS:
        res = evolve(
            f, bounds, population_size=30, generations=generations, rng=np.random.default_rng(seed)
        )
        ga.append(res.fun)
        x = np.random.default_rng(1000 + seed).uniform(-half, half, (res.nfev, N_GENES))
        rnd.append(f(x).min())
    assert np.median(ga) < threshold
    assert np.median(ga) < 0.2 * np.median(rnd)


def test_paper_settings_improve_on_the_initial_population() -> None:
    # Table 1, control-tuning loop: 30 individuals, 20 generations.
    bounds = [(-5.12, 5.12)] * N_GENES
    ratios = []
    for seed in SEEDS:
        res = evolve(
            sphere, bounds, population_size=30, generations=20, rng=np.random.default_rng(seed)
        )
        ratios.append(res.fun / res.history.best[0])
    assert np.median(ratios) < 0.1


def test_not_worse_than_deap_easimple_at_equal_evaluations():
    # DEAP's eaSimple loop as evoctl.peers sets it up (cxBlend 0.5, polynomial bounded mutation,
    # binary tournaments, hall-of-fame elitism) against evoctl's defaults, 30 x 50, 20 seeds.
    # Measured medians when written: Rastrigin-6 evoctl 4.87, DEAP 8.19; Rosenbrock-6 evoctl
    # 3.76, DEAP 3.48 (over 100 seeds 4.05 against 4.11: within the spread of 20 seeds).
    pytest.importorskip("deap")
    from evoctl import peers

    for f, half, slack in ((rastrigin, 5.12, 1.0), (rosenbrock, 2.048, 1.25)):
        bounds = np.array([(-half, half)] * N_GENES)
        ours, theirs, counts = [], [], []
        for seed in range(20):
            res = evolve(
                f, bounds, population_size=30, generations=50, rng=np.random.default_rng(seed)
            )
            ours.append(res.fun)
            theirs.append(
                peers.run_deap(
                    lambda x, f=f: float(f(np.asarray(x)[None, :])[0]),
                    bounds,
                    population_size=30,
                    generations=50,
                    seed=seed,
                    count=counts,
                )
            )
            assert counts[-1] <= res.nfev  # DEAP evaluates only what changed: never more
        assert np.median(ours) <= slack * np.median(theirs), f.__name__
