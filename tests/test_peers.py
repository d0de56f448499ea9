"""The peer runners (DEAP, PyGAD) of evoctl.peers on a tiny problem."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from evoctl import peers

BOUNDS = np.array([(-5.12, 5.12)] * 3)
INJECTED = [0.3, -0.2, 0.1]


def sphere_1(x: Sequence[float]) -> float:
    return float(sum(v * v for v in x))


def sphere(x: np.ndarray) -> np.ndarray:
    return np.sum(x * x, axis=1)


def test_available_names_both_libraries() -> None:
    flags = peers.available()
    assert set(flags) == {"deap", "pygad"}
    assert all(isinstance(v, bool) for v in flags.values())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_run_deap_keeps_the_injected_individual(seed: int) -> None:
    pytest.importorskip("deap")
    best = peers.run_deap(
        sphere_1, BOUNDS, population_size=10, generations=5, seed=seed, initial=[INJECTED]
    )
    assert math.isfinite(best)
    assert 0.0 <= best <= sphere_1(INJECTED)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_run_pygad_keeps_the_injected_individual(seed: int) -> None:
    pytest.importorskip("pygad")
    best = peers.run_pygad(
        sphere_1, BOUNDS, population_size=10, generations=5, seed=seed, initial=[INJECTED]
    )
    assert math.isfinite(best)
    assert 0.0 <= best <= sphere_1(INJECTED)


def test_run_pygad_batch_fitness_keeps_the_injected_individual() -> None:
    pytest.importorskip("pygad")
    best = peers.run_pygad(
        sphere, BOUNDS, population_size=10, generations=5, seed=3, initial=[INJECTED], batch=True
    )
    assert math.isfinite(best)
    assert 0.0 <= best <= sphere_1(INJECTED)


@pytest.mark.parametrize("runner", ["deap", "pygad"])
def test_runners_are_reproducible_from_the_seed(runner: str) -> None:
    pytest.importorskip(runner)
    run = peers.run_deap if runner == "deap" else peers.run_pygad
    a, b = (run(sphere_1, BOUNDS, population_size=10, generations=5, seed=7) for _ in range(2))
    assert a == b
