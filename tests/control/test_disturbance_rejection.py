"""Fast-mode experiment: the evolved PID rejects torque pushes better than Quanser's LQR+I.

On plant units with every constant (but g) moved by up to +-30 %, drawn here, a run of take-off
and three pushes (0.4 N m on pitch, 0.3 N m on yaw, -0.4 N m on pitch, 0.5 s each, as in the
``paper`` scenario) is scored per segment against the LQR+I baseline on the same unit and
scenario (:func:`evoctl.report.build.simulate_baseline`). Units that need more than 16 V to hover
are drawn again: near the 24 V limit the sensor guard's saturation rule, not the tuning, decides
how they fly.
"""

from __future__ import annotations

import numpy as np
import pytest

from evoctl.campaign.spec import unit_scenario
from evoctl.plants.heli2dof import HeliParams, hover_voltages
from evoctl.record import read_run
from evoctl.report.build import simulate_baseline
from evoctl.runtime.metrics import segment_metrics, segments
from evoctl.runtime.run import RunOptions, run_experiment
from evoctl.runtime.scenario import parse_scenario

PUSHES = parse_scenario(
    {
        "duration": 30.0,
        "events": [
            {"t": 0.0, "set": {"pitch_ref_deg": 0.0, "yaw_ref_deg": 0.0}},
            {"t": 15.0, "disturbance": {"axis": "pitch", "torque": 0.4, "duration": 0.5}},
            {"t": 20.0, "disturbance": {"axis": "yaw", "torque": 0.3, "duration": 0.5}},
            {"t": 25.0, "disturbance": {"axis": "pitch", "torque": -0.4, "duration": 0.5}},
        ],
    },
    "pushes",
)


def _units(seed: int, count: int) -> list[dict[str, float]]:
    rng = np.random.default_rng(seed)
    names = [f for f in HeliParams._fields if f != "g"]
    out = []
    while len(out) < count:
        scales = {f: float(rng.uniform(0.7, 1.3)) for f in names}
        p = HeliParams(
            **{f: getattr(HeliParams(), f) * scales.get(f, 1.0) for f in HeliParams._fields}
        )
        if hover_voltages(p).v_pitch < 16.0:
            out.append(scales)
    return out


@pytest.mark.parametrize("scales", _units(10, 2))
def test_evolved_pid_beats_lqri_on_every_push_of_a_moved_unit(tmp_path, scales):
    scenario = unit_scenario(PUSHES, scales)
    summary = run_experiment(RunOptions(scenario=scenario, out=tmp_path / "run", seed=0))
    run = read_run(tmp_path / "run")
    n = run.samples["t"].shape[0]
    assert n == 3000 and not [e for e in run.events if e["kind"] == "fault"]
    base = simulate_baseline(scenario, scenario.params(), 0.01, n)
    parts = segments(scenario, n * 0.01)
    lqri = segment_metrics(base.t, base.reference - base.measured, parts, base.voltages)
    mine = summary["segments"]
    assert [s["name"] for s in mine] == [s["name"] for s in lqri]
    for ours, theirs in zip(mine[1:], lqri[1:], strict=True):  # the three pushes
        assert "disturbance" in ours["name"]
        ratio = (ours["itae_pitch"] + ours["itae_yaw"]) / (
            theirs["itae_pitch"] + theirs["itae_yaw"]
        )
        assert ratio < 1.0, (ours["name"], ratio)
