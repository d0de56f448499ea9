"""The GA benchmark runs in its smoke mode, so that it cannot rot."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_ga.py"


def _load():
    spec = importlib.util.spec_from_file_location("bench_ga", BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_ga_smoke(capsys: pytest.CaptureFixture[str]) -> None:
    bench = _load()
    report = bench.main(["--smoke", "--json"])
    out = capsys.readouterr().out
    assert json.loads(out) == json.loads(json.dumps(report))
    libraries = {r["library"] for r in report["comparison"]}
    assert "evoctl" in libraries
    expected = {"evoctl"} | {n for n, (probe, _) in bench.LIBRARIES.items() if probe() is not None}
    assert libraries == expected
    for r in report["comparison"]:
        assert r["time"]["median_s"] > 0 and math.isfinite(r["median_best"])
    overhead = report["engine_overhead_per_generation"]
    assert overhead["ask_tell"]["median_s"] > 0


def test_bench_ga_prints_tables(capsys: pytest.CaptureFixture[str]) -> None:
    bench = _load()
    bench.main(["--smoke", "--plain"])
    out = capsys.readouterr().out
    assert "evoctl time" in out and "engine overhead per generation" in out


def test_harness_summaries() -> None:
    bench = _load()  # puts benchmarks/ on sys.path
    import _harness

    t = _harness.summarize([3.0, 1.0, 2.0, 4.0, 5.0])
    assert (t.median, t.n) == (3.0, 5) and 1.0 < t.p10 < t.p90 < 5.0
    assert _harness.format_seconds(2.5e-6) == "2.5 us"
    calls = []
    timing = _harness.time_callable(lambda: calls.append(1), repeat=3, warmup=2, number=4)
    assert len(calls) == 2 + 3 * 4 and timing.n == 3
    assert bench.PROBLEMS
