"""The `evoctl bench` command, run through evoctl.cli.main."""

from __future__ import annotations

import json

import pytest

from evoctl.cli import main

ARGS = ["bench", "--repeat", "2", "--no-peers"]


def test_bench_json_is_one_object(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*ARGS, "--json"]) == 0
    out = capsys.readouterr().out
    report = json.loads(out)  # the whole of stdout, nothing before or after the object
    assert isinstance(report, dict)
    assert {"T_M", "T_C", "paper"} <= set(report)
    for key in ("T_M", "T_C"):
        assert isinstance(report[key], float) and report[key] > 0
    assert set(report["paper"]) == {"T_M", "T_C"}


def test_bench_text_names_both_loops(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(ARGS) == 0
    out = capsys.readouterr().out
    assert "one optimisation instance per loop" in out
    assert "identification" in out and "tuning" in out
