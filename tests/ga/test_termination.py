"""Termination criteria: progress values, composition, and how they stop a run."""

from __future__ import annotations

import numpy as np
import pytest

from evoctl.errors import ConfigError
from evoctl.ga import (
    AllOf,
    AnyOf,
    GenerationInfo,
    MaxEvaluations,
    MaxGenerations,
    Stall,
    TargetFitness,
    TimeBudget,
    evolve,
)

BOUNDS = [(-5.0, 5.0)] * 4


def sphere(x: np.ndarray) -> np.ndarray:
    return np.sum(x * x, axis=1)


def info(nit: int = 0, best: float = 1.0, nfev: int = 0) -> GenerationInfo:
    return GenerationInfo(nit, nfev, best, best, np.zeros(1), 0.0)


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_max_generations_progress() -> None:
    tr = MaxGenerations(4).start()
    assert [tr.update(info(k)) for k in range(5)] == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert "4" in tr.reason()
    assert MaxGenerations(0).start().update(info(0)) == 1.0


def test_max_evaluations_progress() -> None:
    tr = MaxEvaluations(100).start()
    assert tr.update(info(nfev=30)) == 0.3 and tr.update(info(nfev=130)) == 1.0


def test_target_fitness_progress_is_the_fraction_of_the_way() -> None:
    tr = TargetFitness(0.0).start()
    assert tr.update(info(0, 10.0)) == 0.0
    assert tr.update(info(1, 4.0)) == pytest.approx(0.6)
    assert tr.update(info(2, 1e-300)) < 1.0  # not met: never reports 1
    assert tr.update(info(3, 0.0)) == 1.0


def test_stall_counts_generations_without_improvement() -> None:
    tr = Stall(3, tol=0.1).start()
    bests = [5.0, 4.0, 3.95, 3.95, 3.92, 2.0, 2.0, 2.0, 2.0]
    progress = [tr.update(info(k, b)) for k, b in enumerate(bests)]
    assert progress == pytest.approx([0, 0, 1 / 3, 2 / 3, 1.0, 0, 1 / 3, 2 / 3, 1.0])


def test_time_budget_uses_its_clock() -> None:
    clock = FakeClock()
    clock.now = 100.0
    tr = TimeBudget(2.0, clock=clock).start()
    clock.now = 101.0
    assert tr.update(info()) == 0.5
    clock.now = 102.5
    assert tr.update(info()) == 1.0


def test_anticipating_time_budget_stops_before_overrunning() -> None:
    clock = FakeClock()
    tr = TimeBudget(1.0, clock=clock, anticipate=True).start()
    clock.now = 0.3  # one generation took 0.3 s: 0.6 s expected after the next
    assert tr.update(info()) == pytest.approx(0.6)
    clock.now = 0.6
    assert tr.update(info()) == pytest.approx(0.9)
    clock.now = 0.8  # 0.2 s per generation now: 1.0 s after the next, which would overrun
    assert tr.update(info()) == 1.0


def test_composition_takes_max_or_min_and_flattens() -> None:
    any_of = MaxGenerations(10) | TargetFitness(0.0) | Stall(5)
    assert isinstance(any_of, AnyOf) and len(any_of.parts) == 3
    all_of = MaxGenerations(2) & MaxGenerations(4)
    assert isinstance(all_of, AllOf)
    tr_any, tr_all = any_of.start(), all_of.start()
    assert tr_any.update(info(2, 5.0)) == pytest.approx(0.2)
    assert tr_all.update(info(2)) == pytest.approx(0.5)
    assert tr_all.update(info(4)) == 1.0
    assert tr_any.update(info(3, 0.0)) == 1.0
    assert tr_any.reason() == "target fitness (0) reached"
    assert MaxGenerations(3) | TargetFitness(1.0) == MaxGenerations(3) | TargetFitness(1.0)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: MaxGenerations(-1), "MaxGenerations.n"),
        (lambda: MaxGenerations(2.5), "MaxGenerations.n"),
        (lambda: MaxEvaluations(True), "MaxEvaluations.n"),
        (lambda: Stall(0), "Stall.n"),
        (lambda: Stall(3, tol=-1.0), "Stall.tol"),
        (lambda: TimeBudget(0.0), "TimeBudget.seconds"),
        (lambda: TargetFitness(float("nan")), "TargetFitness.value"),
        (lambda: AnyOf(MaxGenerations(1), 3), "termination criterion"),
        (lambda: AllOf(), "at least one"),
    ],
)
def test_invalid_criteria_are_rejected(make, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        make()


def test_run_stops_at_the_first_criterion_met() -> None:
    res = evolve(
        sphere,
        BOUNDS,
        population_size=20,
        generations=500,
        termination=TargetFitness(0.5),
        rng=np.random.default_rng(0),
    )
    assert res.fun <= 0.5 < res.history.best[-2]
    assert res.message == "target fitness (0.5) reached" and 0 < res.nit < 500

    res = evolve(
        sphere,
        BOUNDS,
        population_size=20,
        generations=None,
        termination=Stall(4),
        rng=np.random.default_rng(0),
        mutation_rate=0.0,
        crossover_rate=0.0,
    )
    assert res.message == "no improvement for 4 generations"
    assert np.all(res.history.best[-5:] == res.history.best[-1])

    res = evolve(
        sphere,
        BOUNDS,
        population_size=20,
        generations=7,
        termination=Stall(1000),
        rng=np.random.default_rng(0),
    )
    assert res.nit == 7 and "generations (7)" in res.message


def test_time_budget_stops_a_run_on_a_fake_clock() -> None:
    clock = FakeClock()

    def slow(x: np.ndarray) -> np.ndarray:
        clock.now += 0.001  # each evaluation of the population takes 1 ms
        return sphere(x)

    res = evolve(
        slow,
        BOUNDS,
        population_size=10,
        generations=None,
        rng=np.random.default_rng(0),
        termination=TimeBudget(0.0105, clock=clock),
        clock=clock,
    )
    assert res.nit == 10 and res.message.startswith("time budget")
    assert res.elapsed == pytest.approx(0.011)

    clock.now = 0.0
    res = evolve(
        slow,
        BOUNDS,
        population_size=10,
        generations=None,
        rng=np.random.default_rng(0),
        termination=TimeBudget(0.0105, clock=clock, anticipate=True),
    )
    assert res.nit == 9  # a 10th generation would have ended at 11 ms


def test_progress_reaches_the_callback_in_order() -> None:
    progress: list[float] = []
    evolve(
        sphere,
        BOUNDS,
        population_size=10,
        generations=8,
        rng=np.random.default_rng(0),
        termination=MaxEvaluations(10 + 4 * 9),
        callback=lambda i: progress.append(i.progress),
    )
    assert progress[-1] == 1.0 and len(progress) == 5
    assert all(0.0 <= p <= 1.0 for p in progress) and progress == sorted(progress)
