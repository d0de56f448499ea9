"""A cell's result row: from the run's summary, checked against the full read of its run."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from evoctl.campaign import load_spec
from evoctl.campaign.spec import unit_scenario
from evoctl.campaign.task import _metrics, run_cell
from evoctl.record.rundir import read_events, read_run, read_samples


def _oracle(run_dir: Path, Ts: float) -> dict[str, object]:
    """The sample- and event-based fields of a row, from read_run (every column and event)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = read_run(run_dir)
    s = run.samples
    fault = [e for e in run.events if e["kind"] == "fault"]
    return {
        "status": "fault" if fault else "ok",
        "fault": fault[0]["reason"] if fault else None,
        "samples": run.n_samples,
        "fallback_time_s": float(np.sum(s["controller"] == "fallback")) * Ts,
        "fallback_engagements": sum(e["kind"] == "fallback_engaged" for e in run.events),
        "mean_abs_du_pitch": float(np.mean(np.abs(np.diff(s["v_pitch"])))),
        "mean_abs_du_yaw": float(np.mean(np.abs(np.diff(s["v_yaw"])))),
    }


def test_a_cells_row_matches_the_full_read_of_its_run(write_spec, tmp_path):
    # a unit far from nominal, so that the loop has something to adapt to
    spec = load_spec(
        write_spec(
            "seeds = [3]\nduration = 12.0\n"
            "[grid]\nK_pp_scale = [0.7]\nB_y_scale = [1.3]\nJ_eq_p_scale = [1.3]\n"
        )
    )
    (cell,) = spec.cells()
    keep = tmp_path / "runs"
    row = run_cell(cell, runs_dir=str(keep))
    assert row["status"] in ("ok", "fault"), row["traceback"]
    run_dir = keep / cell.cell_id
    expected = _oracle(run_dir, cell.run_settings()["Ts"])
    assert {k: row[k] for k in expected} == expected
    # the whole row again from the kept directory, and the same row from a temporary one
    summary = json.loads((run_dir / "summary.json").read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = read_run(run_dir)
    kinds = [e["kind"] for e in run.events]
    assert summary["event_counts"] == {k: kinds.count(k) for k in set(kinds)}
    assert summary["recorded"]["samples"] == run.n_samples
    again = _metrics(cell, unit_scenario(cell.scenario, cell.plant_scales()), summary)
    assert again == {k: row[k] for k in again}
    fresh = run_cell(cell)
    varying = {"wall_time_s", "cpu_time_s", "run_wall_time_s"}
    assert {k: v for k, v in fresh.items() if k not in varying} == {
        k: v for k, v in row.items() if k not in varying
    }


def test_read_events_and_samples_give_what_read_run_gives(tmp_path, rng):
    from evoctl.record.rundir import COLUMN_INDEX, SAMPLE_COLUMNS, RunWriter

    rows = rng.normal(size=(250, len(SAMPLE_COLUMNS)))
    rows[:, COLUMN_INDEX["controller"]] = np.arange(250) % 2
    with RunWriter(tmp_path / "r", config={}, Ts=0.01, inline=True) as w:
        w.append_rows(rows)
        w.event(0.1, "fault", "x", {"note": '"fallback_engaged" in a text'})
        w.event(0.2, "fallback_engaged", "y")
        w.event(0.3, "instance", "z", {"kind": "fault"})
    with (tmp_path / "r" / "events.jsonl").open("a") as f:
        f.write('{"t": 0.4, "kind": "fau')  # a partial last line
    with pytest.warns(UserWarning):
        run = read_run(tmp_path / "r")
    for kinds in [("fault",), ("fallback_engaged",), ("fault", "instance"), ("none",)]:
        assert read_events(tmp_path / "r", kinds) == [e for e in run.events if e["kind"] in kinds]
    part = read_samples(tmp_path / "r", ("controller", "v_yaw"))
    assert set(part) == {"controller", "v_yaw"}
    np.testing.assert_array_equal(part["controller"], run.samples["controller"])
    np.testing.assert_array_equal(part["v_yaw"], run.samples["v_yaw"])
