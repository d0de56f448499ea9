"""The excitation a run adds to its controller's output is the one excitation_rows rebuilds."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest

from evoctl.control.pid import DecoupledGains, PIDGains
from evoctl.record.rundir import read_run
from evoctl.runtime.run import RunOptions, excitation_rows, run_experiment
from evoctl.runtime.scenario import load_scenario
from evoctl.runtime.streams import run_streams

ZERO = DecoupledGains(pitch=PIDGains(kp=0.0, ki=0.0, kd=0.0), yaw=PIDGains(kp=0.0, ki=0.0, kd=0.0))


def test_none_gives_no_rows() -> None:
    paper = load_scenario("paper")
    none = dataclasses.replace(paper.excitation, kind="none")
    assert excitation_rows(none, 10, 1, 0.01, run_streams(0).excitation) is None


def test_rows_hold_each_learner_sample_over_its_block() -> None:
    exc = load_scenario("paper").excitation
    slow = exc.signal(4, 0.01, run_streams(7).excitation)
    rows = excitation_rows(exc, 37, 10, 0.01, run_streams(7).excitation)
    assert rows is not None and rows.shape == (37, 2)
    np.testing.assert_array_equal(rows, slow[np.arange(37) // 10])


@pytest.mark.parametrize(("Ts", "seed"), [(0.01, 3), (0.002, 5)])
def test_a_run_without_controller_output_applies_exactly_the_rows(
    tmp_path: Path, Ts: float, seed: int
) -> None:
    # All gains 0: the PID's output is 0, so every applied voltage is the excitation (0.25 V,
    # far inside the limits and the slew limit; the helicopter stays on its stop).
    paper = load_scenario("paper")
    out = tmp_path / "run"
    run_experiment(
        RunOptions(
            scenario=paper,
            out=out,
            mode="fast",
            seed=seed,
            duration=2.0,
            Ts=Ts,
            initial_gains=ZERO,
            tune_at_start=False,
        )
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = read_run(out)
    s = run.samples
    applied = np.column_stack([s["v_pitch"], s["v_yaw"]]).astype(np.float64)
    decimation = round(0.01 / Ts)
    rows = excitation_rows(
        paper.excitation, applied.shape[0], decimation, 0.01, run_streams(seed).excitation
    )
    assert rows is not None
    assert np.ptp(rows[:, 0]) > 0.4  # the PRBS switched within the run
    np.testing.assert_array_equal(applied, rows)
