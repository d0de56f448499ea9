"""The report draws the figures each built-in scenario asks for, each with data in it."""

from __future__ import annotations

import matplotlib.image
import numpy as np
import pytest

from evoctl.record.rundir import read_run
from evoctl.report.build import build_report
from evoctl.runtime.run import RunOptions, run_experiment
from evoctl.runtime.scenario import DisturbanceEvent, SetEvent, load_scenario

ALWAYS = {"fig6_bode.png", "fig7_step.png", "params_timeline.png"}


def _coloured_fraction(path) -> float:
    """Share of pixels that are neither white nor grey (the data lines are coloured)."""
    img = matplotlib.image.imread(path)[..., :3]
    spread = img.max(axis=2) - img.min(axis=2)
    return float(np.mean(spread > 0.15))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["takeoff", "setpoints", "disturbances", "plant-change", "paper"])
def test_each_scenario_gets_the_figures_that_answer_its_questions(tmp_path, name) -> None:
    scenario = load_scenario(name)
    run_experiment(RunOptions(scenario=scenario, out=tmp_path / "run", seed=1))
    result = build_report(tmp_path / "run", tmp_path / "report")
    drawn = {p.name for p in result.files if p.suffix == ".png"}
    expected = set(ALWAYS)
    if any(e["kind"] == "instance" for e in read_run(tmp_path / "run").events):
        expected |= {"convergence.png", "loop_timing.png"}
    if any(isinstance(e, DisturbanceEvent) for e in scenario.events):
        expected.add("fig8_disturbance.png")
    if any(isinstance(e, SetEvent) and e.t > 0 for e in scenario.events):
        expected.add("fig9_setpoints.png")
    assert drawn == expected
    assert not [n for n in result.warnings if "could not be drawn" in n]
    for png in drawn:
        assert _coloured_fraction(tmp_path / "report" / png) > 0.003, png
    html = result.html.read_text(encoding="utf-8")
    assert html.index("<h2>Figures</h2>") < html.index("<h2>Tables</h2>")
