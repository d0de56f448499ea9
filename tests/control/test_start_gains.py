"""Gains tuned on the prior model fly the take-off (control.tune.start_gains and its run hook)."""

from __future__ import annotations

import json

import numpy as np

from evoctl.control.tune import DEFAULT_BOUNDS, FALLBACK_GAINS, start_gains
from evoctl.models.linear import from_params
from evoctl.plants.heli2dof import HeliParams
from evoctl.runtime.run import RunOptions, run_experiment
from evoctl.runtime.scenario import load_scenario

NOMINAL = from_params(HeliParams())


def test_validated_gains_are_returned_deterministically():
    a, res = start_gains(NOMINAL, rng=np.random.default_rng(5))
    b, _ = start_gains(NOMINAL, rng=np.random.default_rng(5))
    assert res.validation.passed and a == res.gains and a == b
    assert res.itae < res.fallback_itae


def test_the_fallback_flies_when_validation_fails():
    bounds = np.array(DEFAULT_BOUNDS)
    bounds[0] = bounds[3] = (0.0, 0.01)  # no gain set within these holds the loop with a margin
    gains, res = start_gains(NOMINAL, rng=np.random.default_rng(0), bounds=bounds)
    assert not res.validation.passed and gains == FALLBACK_GAINS


def _takeoff(tmp_path, name, tune_at_start):
    out = tmp_path / name
    options = RunOptions(
        scenario=load_scenario("takeoff"), out=out, seed=3, duration=12.0,
        tune_at_start=tune_at_start,
    )  # fmt: skip
    run_experiment(options)
    summary = json.loads((out / "summary.json").read_text())
    meta = json.loads((out / "meta.json").read_text())
    return summary["segments"][0], meta["config"]["initial_gains"]


def test_the_takeoff_flies_evolved_gains_and_does_better(tmp_path):
    tuned, g_tuned = _takeoff(tmp_path, "tuned", True)
    again, g_again = _takeoff(tmp_path, "again", True)
    fixed, g_fixed = _takeoff(tmp_path, "fixed", False)
    assert g_tuned == g_again and tuned == again  # deterministic for the seed
    assert g_fixed["pitch"]["kp"] == FALLBACK_GAINS.pitch.kp
    assert g_tuned["pitch"]["kp"] > g_fixed["pitch"]["kp"]
    assert tuned["itae_pitch"] < 0.5 * fixed["itae_pitch"]
    assert tuned["itae_yaw"] < 0.5 * fixed["itae_yaw"]
