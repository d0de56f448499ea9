"""The work of one cell: a fast-mode run, its metrics and the LQR+I baseline, as one result row.

:func:`run_cells` is what the Dask workers execute (one or more cells a task). :func:`run_cell`
never raises: an exception in the run becomes a row with ``status = "error"``, the message and
the traceback, so that one bad cell cannot stop a campaign and Dask's retries have nothing to
do. Workers import this module (the function is pickled by reference), so they need the same
evoctl installed.
"""

from __future__ import annotations

import math
import os
import shutil
import socket
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from evoctl import __version__
from evoctl.campaign.spec import Cell, unit_scenario
from evoctl.models import LinearModel, from_params
from evoctl.models.structures import get_structure
from evoctl.runtime.scenario import PlantEvent, Scenario

__all__ = ["MODEL_FIELDS", "ROW_STATUSES", "run_cell", "run_cells", "worker_info"]

MODEL_FIELDS = LinearModel._fields
"""The model parameters, in order (k11, k12, k21, k22, a_p, a_y)."""

ROW_STATUSES = ("ok", "fault", "error", "crashed")
"""``ok``: the run completed; ``fault``: the loop latched a fault and the run ended early;
``error``: the cell raised; ``crashed``: its worker died (a resume runs it again)."""

_MAX_ERROR_CHARS = 2000
_MAX_TRACEBACK_CHARS = 8000


def worker_info() -> dict[str, Any]:
    """Return what a worker runs: evoctl version, host and process (checked before a campaign)."""
    return {"evoctl": __version__, "host": socket.gethostname(), "pid": os.getpid()}


def _baseline(segs: list[dict[str, Any]]) -> np.ndarray:
    """Per-segment LQR+I ITAE, shape (n_segments, 2), from summary.json's segments.

    Every run simulates the baseline on its own scenario and sensors and writes its numbers
    beside its own (:func:`evoctl.runtime.baseline.with_baseline`).
    """
    return np.array(
        [[float(s["itae_lqri_pitch"]), float(s["itae_lqri_yaw"])] for s in segs], dtype=np.float64
    ).reshape(-1, 2)


def _baseline_du(segs: list[dict[str, Any]], Ts: float) -> tuple[float, float]:
    """LQR+I's mean ``|dV|`` per sample over the run, from the segments' means (V)."""
    # samples with a predecessor in each segment: the first sample of the run has none
    counts = np.array([max(0, round((s["t1"] - s["t0"]) / Ts)) for s in segs], dtype=np.float64)
    if counts.size:
        counts[0] = max(0.0, counts[0] - 1.0)
    total = counts.sum()
    if total <= 0:
        return math.nan, math.nan
    means = np.array(
        [[float(s["mean_abs_du_lqri_pitch"]), float(s["mean_abs_du_lqri_yaw"])] for s in segs]
    )
    out = counts @ means / total
    return float(out[0]), float(out[1])


def _model_error(final: LinearModel, true: LinearModel, structure: str) -> float:
    """Largest relative error over the parameters the on-line identification evolves.

    Parameters the structure holds fixed (a_p and a_y in ``paper``) keep the nominal plant's
    values, so on a unit whose inertias and frictions are moved their error is the unit's
    spread, not something the identification got wrong; they stay in the ``final_*`` and
    ``true_*`` columns.
    """
    cols = list(get_structure(structure).columns)
    f = np.asarray(final, dtype=np.float64)[cols]
    t = np.asarray(true, dtype=np.float64)[cols]
    return float(np.max(np.abs(f - t) / np.abs(t)))


def _metrics(cell: Cell, scenario: Scenario, summary: dict[str, Any]) -> dict[str, Any]:
    """Return the row's metrics, from the run's summary alone (the run directory is not read).

    The summary's ``recorded`` block and ``event_counts`` hold what the cell took from the
    sample log and the events before (docs/run-directory.md); a run's only ``fault`` event is
    the one that ends it, with the summary's ``end`` reason.
    """
    row: dict[str, Any] = {}
    Ts = cell.run_settings()["Ts"]
    recorded = summary["recorded"]
    counts = summary.get("event_counts", {})
    n = int(recorded["samples"])
    fault = int(counts.get("fault", 0)) > 0
    row["status"] = "fault" if fault else "ok"
    row["fault"] = str(summary["end"]["reason"]) if fault else None
    row["samples"] = n
    row["instances"] = len(summary.get("instances", []))
    row["model_replacements"] = int(summary.get("model_replacements", 0))
    row["retunes"] = int(summary.get("retunes", 0))
    row["overruns"] = int(summary.get("loop", {}).get("overruns", 0))
    row["run_wall_time_s"] = float(summary.get("wall_time_s", math.nan))
    row["fallback_time_s"] = float(recorded["fallback_samples"]) * Ts
    row["fallback_engagements"] = int(counts.get("fallback_engaged", 0))
    # Voltage activity: mean |u[k] - u[k-1]| per sample (V).
    for axis in ("pitch", "yaw"):
        row[f"mean_abs_du_{axis}"] = float(recorded[f"mean_abs_du_{axis}"])
    # Adaptation latency: plant changes after the start only (factors at t = 0 describe the
    # unit, not a change to adapt to); the longest of them.
    lat = list(summary.get("adaptation_latency_s", []))
    plant_times = [e.t for e in scenario.events if isinstance(e, PlantEvent) and e.t < (n - 1) * Ts]
    own = [x for x, t in zip(lat, plant_times, strict=False) if t > 0.0]
    row["adaptation_latency_s"] = float(max(own)) if own else math.nan
    # Tracking per segment, the run and (optionally) the baseline.
    segs = summary.get("segments", [])
    totals = np.zeros(2)
    peak = np.zeros(2)
    for i, seg in enumerate(segs):
        for j, axis in enumerate(("pitch", "yaw")):
            value = float(seg[f"itae_{axis}"])
            row[f"seg{i}_itae_{axis}"] = value
            totals[j] += value
            if i > 0:  # the take-off starts 40 deg away from the set point
                peak[j] = max(peak[j], float(seg[f"max_abs_error_{axis}_deg"]))
    row["itae_pitch"], row["itae_yaw"] = float(totals[0]), float(totals[1])
    if len(segs) < 2:  # no segment after the take-off
        peak[:] = math.nan
    row["max_abs_error_pitch_deg"], row["max_abs_error_yaw_deg"] = float(peak[0]), float(peak[1])
    if cell.baseline:
        base = _baseline(segs)
        beats = 0
        for i in range(min(len(segs), base.shape[0])):
            row[f"seg{i}_lqri_itae_pitch"] = float(base[i, 0])
            row[f"seg{i}_lqri_itae_yaw"] = float(base[i, 1])
            ours = row[f"seg{i}_itae_pitch"] + row[f"seg{i}_itae_yaw"]
            beats += int(ours < base[i, 0] + base[i, 1])
        lp, ly = float(base[:, 0].sum()), float(base[:, 1].sum())
        row["lqri_itae_pitch"], row["lqri_itae_yaw"] = lp, ly
        row["lqri_mean_abs_du_pitch"], row["lqri_mean_abs_du_yaw"] = _baseline_du(segs, Ts)
        row["itae_ratio"] = (row["itae_pitch"] + row["itae_yaw"]) / (lp + ly)
        row["segments_beating_lqri"] = beats
    # The final model against the true linearisation at the end of the run.
    final = LinearModel(**{k: float(v) for k, v in summary["final_model"].items()})
    true = from_params(scenario.params_at((n - 1) * Ts))
    for k in MODEL_FIELDS:
        row[f"final_{k}"] = float(getattr(final, k))
        row[f"true_{k}"] = float(getattr(true, k))
    row["model_error"] = _model_error(final, true, cell.learner().structure)
    return row


def run_cell(cell: Cell, runs_dir: str | None = None) -> dict[str, Any]:
    """Run one cell in fast mode and return its result row; never raises.

    Parameters
    ----------
    cell : Cell
    runs_dir : str, optional
        Keep the run directory as ``runs_dir/<cell_id>``; without it the run writes no
        directory (``RunOptions(out=None)``): the row comes from its summary either way.

    Returns
    -------
    dict
        The row (:mod:`evoctl.campaign.store` has the columns); metrics are absent when
        ``status`` is ``"error"``.
    """
    from evoctl.runtime.run import RunOptions, run_experiment

    t0 = time.perf_counter()
    cpu0 = time.process_time()
    row: dict[str, Any] = {
        "cell_id": cell.cell_id,
        "cell_index": cell.index,
        "seed": cell.seed,
        **{k: (list(v) if isinstance(v, tuple) else v) for k, v in cell.values.items()},
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "evoctl": __version__,
        "error": None,
        "traceback": None,
    }
    try:
        if cell.config.get("evoctl") != __version__:
            raise RuntimeError(
                f"this worker runs evoctl {__version__}, the campaign {cell.config.get('evoctl')}"
            )
        out = None  # a run directory nobody would read is not written
        if runs_dir is not None:
            out = Path(runs_dir) / cell.cell_id
            shutil.rmtree(out, ignore_errors=True)  # left by an attempt that was killed
        scenario = unit_scenario(cell.scenario, cell.plant_scales())
        settings = cell.run_settings()
        options = RunOptions(
            scenario=scenario,
            out=out,
            mode="fast",
            seed=cell.seed,
            duration=cell.duration,
            Ts=settings["Ts"],
            learner=cell.learner(),
            supervisor=cell.supervisor(),
            monitor_interval=settings["monitor_interval"],
            identification_range_deg=settings["identification_range_deg"],
        )
        summary = run_experiment(options)
        row.update(_metrics(cell, scenario, summary))
    except Exception as exc:  # a failing cell is a result, not the end of the campaign
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}"[:_MAX_ERROR_CHARS]
        row["traceback"] = traceback.format_exc()[-_MAX_TRACEBACK_CHARS:]
    row["wall_time_s"] = time.perf_counter() - t0
    # CPU time of the worker process: the cost of a cell even on a machine shared with others
    row["cpu_time_s"] = time.process_time() - cpu0
    return row


def run_cells(cells: list[Cell], runs_dir: str | None = None) -> list[dict[str, Any]]:
    """Run cells one after the other (:func:`run_cell` each); return their rows, in order."""
    return [run_cell(cell, runs_dir) for cell in cells]
