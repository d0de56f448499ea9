"""`evoctl doctor` end to end: the host's real-time facts and a measured bare-loop jitter."""

from __future__ import annotations

import json
import os

from evoctl.cli import main


def test_doctor_json_reports_checks_and_two_jitter_measurements(capsys):
    assert main(["doctor", "--json", "--seconds", "0.3", "--ts", "0.01"]) == 0
    report = json.loads(capsys.readouterr().out)
    names = {c["name"] for c in report["checks"]}
    assert {"SCHED_FIFO", "mlockall", "CPUs", "clock resolution", "CPU governor"} <= names
    for c in report["checks"]:
        assert c["ok"] or c["fix"], c  # every gap comes with its fix
    normal, fifo = report["jitter"]
    assert normal["policy"] == "other" and fifo["policy"] in ("fifo", "other")
    for j in (normal, fifo):
        assert j["periods"] == 30 and 0.0 <= j["p50"] <= j["p99"] <= j["max"]
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # nothing left raised


def test_doctor_text_and_bad_options(capsys):
    assert main(["doctor", "--seconds", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "SCHED_FIFO" in out and "bare loop" in out
    assert main(["doctor", "--priority", "0"]) == 2
