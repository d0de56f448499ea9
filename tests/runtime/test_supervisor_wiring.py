"""The supervisor in a run: the model each tuning is reviewed against, the event kinds it writes,
and the loop's controller switch."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from evoctl.clock import SimClock
from evoctl.errors import ConfigError
from evoctl.record import CONTROLLER_FALLBACK, CONTROLLER_PID, read_run
from evoctl.runtime import run as run_module
from evoctl.runtime.events import EventKind
from evoctl.runtime.loop import ControlLoop
from evoctl.runtime.run import RunOptions
from evoctl.runtime.scenario import load_scenario
from tests.runtime.fakes import FakeIO, ScriptedController

DOCS = Path(__file__).resolve().parents[2] / "docs" / "run-directory.md"


def _experiment(tmp_path: Path, name: str) -> run_module._Experiment:
    # takeoff, seed 0: the start's tuning is reviewed at 10.7 s
    options = RunOptions(scenario=load_scenario("takeoff"), out=tmp_path / name, duration=12.0)
    return run_module._Experiment(options, None)


def test_each_tuning_is_reviewed_against_the_model_it_was_tuned_on(tmp_path: Path) -> None:
    experiment = _experiment(tmp_path, "plain")
    sup = experiment.supervisor
    review = sup.on_tuning
    seen = []

    def on_tuning(t, result, *, model):  # noqa: ANN001, ANN202
        seen.append((model, sup.model))
        return review(t, result, model=model)

    sup.on_tuning = on_tuning  # type: ignore[method-assign]
    experiment.run()
    assert seen, "no tuning was reviewed"
    for tuned_on, current in seen:
        assert tuned_on is not None and tuple(tuned_on) == tuple(current)
    run = read_run(tmp_path / "plain")
    assert not [e for e in run.events if "stale" in e["reason"]]
    # every kind the run wrote is a named kind
    assert {e["kind"] for e in run.events} <= {k.value for k in EventKind}


def test_gains_tuned_on_a_stale_model_never_go_live_in_a_run(tmp_path: Path) -> None:
    experiment = _experiment(tmp_path, "stale")
    deliver = experiment._deliver
    tampered = []

    def stale_delivery(t, result):  # noqa: ANN001, ANN202
        if result.tune is not None and not tampered:
            # as if the supervisor's model had been replaced while the instance tuned
            old = result.tuned_model._replace(k11=1.2 * result.tuned_model.k11)
            result = dataclasses.replace(result, tuned_model=old)
            tampered.append(t)
        deliver(t, result)

    experiment._deliver = stale_delivery  # type: ignore[method-assign]
    experiment.run()
    assert tampered
    run = read_run(tmp_path / "stale")
    at = [e for e in run.events if e["t"] == tampered[0]]
    (rejected,) = [e for e in at if e["kind"] == "gains_rejected"]
    assert (
        "tuned on a stale model (not the supervisor's current one)"
        in rejected["details"]["reasons"]
    )
    assert not [e for e in at if e["kind"] == "gains_applied"]
    (instance,) = [e for e in at if e["kind"] == "instance"]
    assert "gains_rejected" in instance["reason"]


def test_the_documented_event_kinds_are_the_enum() -> None:
    table = [line for line in DOCS.read_text().splitlines() if line.startswith("| `")]
    documented = {k for line in table for k in re.findall(r"`([a-z_]+)`", line.split("|")[1])}
    assert documented == {k.value for k in EventKind}


def test_use_controller_switches_what_drives_and_what_is_recorded() -> None:
    clock = SimClock()
    io = FakeIO(clock)
    pid, fallback = ScriptedController([(1.0, 2.0)]), ScriptedController([(-3.0, 0.5)])
    loop = ControlLoop(io, pid, clock)
    assert loop.step()
    np.testing.assert_array_equal(io.writes[-1], [1.0, 2.0])
    loop.use_controller(fallback, CONTROLLER_FALLBACK)
    assert loop.step()
    np.testing.assert_array_equal(io.writes[-1], [-3.0, 0.5])
    assert loop.row[run_module.COLUMN_INDEX["controller"]] == CONTROLLER_FALLBACK
    loop.use_controller(pid, CONTROLLER_PID)
    assert loop.step()
    np.testing.assert_array_equal(io.writes[-1], [1.0, 2.0])
    assert loop.row[run_module.COLUMN_INDEX["controller"]] == CONTROLLER_PID
    for bad in (2, -1, True, 0.5):
        with pytest.raises(ConfigError, match="controller code"):
            loop.use_controller(pid, bad)  # type: ignore[arg-type]
    assert loop.controller is pid and loop.controller_code == CONTROLLER_PID
