"""Pushes do not replace the model on line; the changed plant is still followed (slow)."""

from __future__ import annotations

import pytest

from evoctl.models import from_params
from evoctl.record import read_run
from evoctl.runtime.run import RunOptions, run_experiment
from evoctl.runtime.scenario import DisturbanceEvent, load_scenario


def _replacements(out):
    return [e for e in read_run(out).events if e["kind"] == "model_replaced"]


def _windows_of(run_dir):
    return {
        round(e["t"], 6): e["details"]["window"]
        for e in read_run(run_dir).events
        if e["kind"] == "instance"
    }


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(10))
def test_no_push_replaces_the_model_on_a_constant_plant(tmp_path, seed):
    scenario = load_scenario("disturbances")
    pushes = [e for e in scenario.events if isinstance(e, DisturbanceEvent)]
    out = tmp_path / "run"
    run_experiment(RunOptions(scenario=scenario, out=out, seed=seed))
    windows = _windows_of(out)
    instances = [e for e in read_run(out).events if e["kind"] == "instance"]
    # The pushes are seen: the instances whose window holds one say so in their events.
    assert any(
        w.startswith("transient not explained") for e in instances for w in e["details"]["warnings"]
    )
    for e in _replacements(out):
        t0, t1 = windows[round(e["t"], 6)]
        assert not any(t0 <= p.t + p.duration and p.t <= t1 for p in pushes), (seed, e)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(10))
def test_paper_final_k11_follows_the_changed_plant(tmp_path, seed):
    scenario = load_scenario("paper")
    out = tmp_path / "run"
    run_experiment(RunOptions(scenario=scenario, out=out, seed=seed))
    true = from_params(scenario.params_at(scenario.duration)).k11
    final = _replacements(out)[-1]["details"]["model"]["k11"]
    assert abs(final / true - 1) < 0.05
