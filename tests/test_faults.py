"""The fault-injection matrix end to end, the fault injector, and `evoctl faults`."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from evoctl.cli import main
from evoctl.clock import SimClock
from evoctl.errors import ConfigError
from evoctl.faults import FAULT_MATRIX, ROW_KEYS, fault_matrix, run_fault
from evoctl.io.base import check_plant_io
from evoctl.io.faulty import FaultyIO
from evoctl.io.simulated import SimulatedIO
from evoctl.plants.heli2dof import Heli2DOF, get_params
from evoctl.runtime.scenario import FaultEvent

TS = 0.01


@pytest.fixture(scope="module")
def matrix():
    return fault_matrix(seed=0)


@pytest.mark.slow  # the whole fault matrix, about 30 s
def test_every_row_meets_its_documented_response(matrix):
    rows, note = matrix
    assert [r["fault"] for r in rows[: len(FAULT_MATRIX)]] == [c.name for c in FAULT_MATRIX]
    for r in rows:
        assert set(ROW_KEYS) <= set(r)
    failed = [(r["fault"], r["expected"], r) for r in rows if not r["passed"]]
    assert not failed
    if note is not None:  # the link faults live in another module
        assert "linkfaults" in note


@pytest.mark.slow  # the whole fault matrix (the module's fixture)
def test_the_rows_say_what_happened(matrix):
    rows = {r["fault"]: r for r in matrix[0]}
    # glitches: bridged at the very sample, the flight undisturbed
    for name in ("pitch_nan_glitch", "pitch_jump_glitch", "yaw_jump_glitch"):
        r = rows[name]
        assert r["action"] == "bridged" and r["detected_ms"] == 0.0 and r["samples_lost"] == 1
        assert r["max_pitch_deg"] < 3.0 and not r["hit_stop"]
    # persistent sensor faults latch, naming the sensor and the rule
    for axis in ("pitch", "yaw"):
        for kind, rule in (("nan", "finite"), ("intermittent", "finite"), ("stuck", "stuck")):
            r = rows[f"{axis}_{kind}"]
            assert r["action"] == "latched" and f"{axis}_sensor failed rule {rule}" in r["reason"]
        assert rows[f"{axis}_nan"]["latched_ms"] == pytest.approx(40.0)  # 5 samples
    assert "stale plant data" in rows["pitch_off"]["reason"]
    assert "pitch_motor failed rule upper_stop" in rows["pitch_motor_stuck_24v"]["reason"]
    assert "pitch_motor failed rule lower_stop" in rows["pitch_motor_stuck_0v"]["reason"]
    assert rows["pitch_delayed"]["action"] == "none" and not rows["pitch_delayed"]["hit_stop"]


def test_a_missed_expectation_fails_the_row():
    case = next(c for c in FAULT_MATRIX if c.name == "pitch_delayed")
    wrong = type(case)(case.name, case.fault, type(case.expected)("latched", within_ms=1.0))
    row = run_fault(wrong)
    assert row["action"] == "none" and not row["passed"]


def test_runs_are_deterministic_for_a_seed():
    case = next(c for c in FAULT_MATRIX if c.name == "pitch_garbage")
    assert run_fault(case, seed=3) == run_fault(case, seed=3)


def _io(faults):
    clock = SimClock()
    inner = SimulatedIO(Heli2DOF(get_params()), clock, ts=TS)
    return FaultyIO(inner, faults, clock), clock


def test_the_injector_keeps_the_plant_io_contract_without_active_faults():
    io, clock = _io([FaultEvent(100.0, "pitch_sensor", "nan", 1.0)])
    check_plant_io(io, advance=lambda: clock.sleep_until(clock.now() + TS))


@pytest.mark.parametrize(
    ("kind", "value", "check"),
    [
        ("nan", None, lambda s, ref: math.isnan(s.pitch) and math.isnan(s.pitch_rate)),
        ("stuck", None, lambda s, ref: s.pitch == ref.pitch and s.pitch_rate == 0.0),
        ("jump", 1.0, lambda s, ref: True),
        ("garbage", None, lambda s, ref: abs(s.pitch) <= 2 * math.pi),
    ],
)
def test_sensor_faults_alter_only_their_window_and_sensor(kind, value, check):
    io, clock = _io([FaultEvent(0.05, "pitch_sensor", kind, 0.05, value)])
    clean, clock2 = _io([])
    io.open()
    clean.open()
    onset = None
    for k in range(15):
        clock.sleep_until((k + 1) * TS)
        clock2.sleep_until((k + 1) * TS)
        s, c = io.read(), clean.read()
        io.write((14.0, 0.0))
        clean.write((14.0, 0.0))
        t = (k + 1) * TS
        assert s.yaw == c.yaw and s.seq == c.seq
        if 0.05 <= t < 0.1 - 1e-9:
            onset = onset or c
            assert check(s, onset)
            if kind == "jump":
                assert s.pitch == pytest.approx(c.pitch + 1.0)
        else:
            assert s == c
    assert io.corrupted == 5


def test_off_freezes_the_sample_and_actuator_faults_change_the_voltage():
    io, clock = _io(
        [
            FaultEvent(0.0, "yaw_sensor", "off", 0.05),
            FaultEvent(0.0, "pitch_motor", "loss", 1.0, 0.5),
            FaultEvent(0.0, "yaw_motor", "stuck", 1.0, -7.0),
        ]
    )
    io.open()
    seqs = []
    for k in range(8):
        clock.sleep_until((k + 1) * TS)
        seqs.append(io.read().seq)
        io.write((10.0, 3.0))
        assert io.inner.held_voltage == (5.0, -7.0)
    assert seqs == [1, 1, 1, 1, 5, 6, 7, 8]  # frozen at the first read in the window


def test_an_invalid_fault_is_refused():
    with pytest.raises(ConfigError):
        _io([FaultEvent(0.0, "pitch_motor", "nan", 1.0)])


@pytest.mark.slow  # the whole fault matrix, about 30 s
def test_cli_prints_the_matrix_as_json_and_exits_by_its_verdict(capsys, monkeypatch):
    import evoctl.faults as faults

    short = tuple(c for c in FAULT_MATRIX if c.name in ("pitch_nan", "yaw_jump_glitch"))
    monkeypatch.setattr(faults, "FAULT_MATRIX", short)
    assert main(["faults", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["fault"] for r in doc["rows"]][:2] == ["pitch_nan", "yaw_jump_glitch"]
    assert doc["passed"] is True and doc["failed"] == []
    assert main(["faults"]) == 0
    assert "faults met their expected response" in capsys.readouterr().out
    bad = type(short[0])(short[0].name, short[0].fault, type(short[0].expected)("none"))
    monkeypatch.setattr(faults, "FAULT_MATRIX", (bad,))
    assert main(["faults", "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["failed"] == ["pitch_nan"]


def test_a_run_with_a_persistent_nan_sensor_latches_and_still_writes_its_summary(tmp_path):
    """Fast mode, through `evoctl run`: the NaN no longer reaches the learner; 0 V, an event."""
    scenario = tmp_path / "nan.toml"
    scenario.write_text(
        "duration = 4.0\n[[events]]\nt = 0.0\nset = { pitch_ref_deg = 0.0 }\n"
        '[[events]]\nt = 3.0\nfault = { target = "pitch_sensor", kind = "nan", duration = 10.0 }\n'
    )
    out = tmp_path / "run"
    code = main(["run", "--fast", "--scenario", str(scenario), "--out", str(out), "--json"])
    assert code == 3  # a plant fault ended the run (docs/run-directory.md, exit codes)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["end"]["exit_code"] == 3
    assert summary["sensor_guard"]["latched"]["sensor"] == "pitch_sensor"
    assert summary["sensor_guard"]["latched"]["rule"] == "finite"
    assert summary["slew_limit"]["limited"] <= 1  # only the first command, from the armed 0 V
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    (fault,) = [e for e in events if e["kind"] == "fault"]
    assert "pitch_sensor failed rule finite" in fault["reason"]
    assert 3.0 <= fault["t"] <= 3.06
    from evoctl.record.rundir import read_run

    run = read_run(out)
    assert np.all(np.isfinite(run.samples["pitch"]))  # bridged values are recorded, never NaN


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_plants_with_every_constant_moved_30_percent_fly_without_false_alarms(seed):
    """Rules not tuned on these units: no bridging, no latch; a glitch is still bridged."""
    from evoctl.faults import Expected, FaultCase
    from evoctl.plants.heli2dof import HeliParams

    rng = np.random.default_rng(seed)
    base = get_params()
    params = HeliParams(*(v * rng.uniform(0.7, 1.3) for v in base))
    quiet = FaultCase("none", FaultEvent(99.0, "pitch_sensor", "nan", 1.0), Expected("none"))
    row = run_fault(quiet, seed=seed, params=params)
    assert row["action"] == "none" and not row["hit_stop"], row
    glitch = next(c for c in FAULT_MATRIX if c.name == "pitch_jump_glitch")
    assert run_fault(glitch, seed=seed, params=params)["passed"]
    nan = next(c for c in FAULT_MATRIX if c.name == "yaw_nan")
    assert run_fault(nan, seed=seed, params=params)["passed"]
