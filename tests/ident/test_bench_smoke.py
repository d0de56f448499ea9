"""The identification benchmark runs in its smoke mode, so that it cannot rot."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_ident.py"


def _load():
    sys.path.insert(0, str(BENCH.parent))  # for its _harness import
    try:
        spec = importlib.util.spec_from_file_location("bench_ident", BENCH)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCH.parent))
    return module


@pytest.mark.slow  # the benchmark script end to end (seconds of CPU)
def test_bench_ident_smoke(capsys: pytest.CaptureFixture[str]) -> None:
    report = _load().main(["--smoke", "--json"])
    assert json.loads(capsys.readouterr().out) == json.loads(json.dumps(report))
    assert report["setting"] == {"population": 10, "generations": 5, "N": 1000, "Ts": 0.01}
    for timing in report["T_M"].values():
        assert timing["median_s"] > 0
    assert "evoctl loop (on-line instance)" in report["T_M"]


@pytest.mark.slow  # the benchmark script end to end (seconds of CPU)
def test_bench_ident_replay_is_deterministic_and_covers_every_path() -> None:
    # --replay-against compares these digests between two trees: within one tree they repeat,
    # and the replay takes the paths that matter (exclusions, warnings, errors).
    bench = _load()
    first = bench.replay_digests()
    again = bench.replay_digests()
    assert first == again
    assert first["instances"] > 500 and first["with_exclusions"] > 100
    assert first["with_warnings"] > first["with_exclusions"]
    assert len(set(first["digests"])) == len(first["digests"])  # every outcome its own
