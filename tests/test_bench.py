"""The timings of evoctl.bench: shape and labels only (speed is measured in benchmarks/)."""

from __future__ import annotations

import math

from evoctl import bench, peers


def _check(t: bench.Timing, case: str, loop: str) -> None:
    assert (t.case, t.loop, t.repeat) == (case, loop, 2)
    assert math.isfinite(t.median) and t.median > 0
    assert t.p10 <= t.median <= t.p90


def test_time_identification() -> None:
    _check(bench.time_identification(repeat=2, warmup=1), "evoctl", "identification")


def test_time_tuning() -> None:
    _check(bench.time_tuning(repeat=2, warmup=1), "evoctl", "tuning")


def test_time_peers_covers_each_installed_library_and_both_loops() -> None:
    timings = bench.time_peers(repeat=2, warmup=1)
    installed = peers.available()
    expected = {
        (label, loop)
        for name, label in (("deap", "DEAP"), ("pygad", "PyGAD"))
        if installed[name]
        for loop in ("identification", "tuning")
    }
    assert {(t.case, t.loop) for t in timings} == expected
    assert len(timings) == len(expected)
    for t in timings:
        _check(t, t.case, t.loop)
