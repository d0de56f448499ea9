"""Build the report of a run directory: the PNG figures and ``report.html``.

:func:`build_report` reads the run (also one cut short: it reports what the files hold and says
so), reconstructs what the plant was at every time from ``meta.json`` and the scenario's plant
events, simulates Quanser's LQR+I baseline on the same scenario with the nonlinear plant, and
writes the figures of :mod:`evoctl.report.figures` and the page of :mod:`evoctl.report.html`.

References
----------
Tan, Cheong and Peng, section 4 (Figures 6-9, Table 1: T = N Ts + T_M + T_C with N = 1000,
Ts = 0.01 s, T_M = 20 s, T_C = 30 s); docs/baseline.md; docs/run-directory.md.
"""

from __future__ import annotations

import io
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from matplotlib.figure import Figure

from evoctl._atomic import write_text_atomic
from evoctl.control.gainsfile import gains_from_dict
from evoctl.control.pid import DecoupledGains
from evoctl.errors import EvoctlError
from evoctl.ident.fit import empirical_frequency_response
from evoctl.metrics import Segment, segment_metrics
from evoctl.models import LinearModel, frequency_response, from_params, linear_model_at
from evoctl.models import step_response as model_step_response
from evoctl.plants.drive import ClosedLoopRun
from evoctl.plants.heli2dof import THETA_MAX, THETA_MIN, HeliParams, get_params
from evoctl.plants.sensors import ENCODER_SENSORS, SensorConfig
from evoctl.record.rundir import Run, read_run
from evoctl.report import figures
from evoctl.report.html import FigureEntry, Table, render_report
from evoctl.runtime.baseline import (
    BASELINE_FIELDS,
    baseline_metrics,
    params_at,
    simulate_baseline,
)
from evoctl.runtime.metrics import segments
from evoctl.runtime.scenario import (
    DisturbanceEvent,
    FaultEvent,
    PlantEvent,
    Scenario,
    SetEvent,
    load_scenario,
    parse_scenario,
)

__all__ = [
    "FIGURE_FILES",
    "PAPER_T",
    "ReportResult",
    "Segment",
    "build_report",
    "simulate_baseline",
]

FloatArray = npt.NDArray[np.float64]

FIGURE_FILES = (
    "fig6_bode.png",
    "fig7_step.png",
    "fig8_disturbance.png",
    "fig9_setpoints.png",
    "params_timeline.png",
    "convergence.png",
    "loop_timing.png",
)
"""The figures a report can write, in page order: ``fig8_disturbance.png`` only for a scenario
with disturbances, ``fig9_setpoints.png`` only for one with set-point changes."""

PAPER_T = {"N Ts": 10.0, "T_M": 20.0, "T_C": 30.0, "T": 60.0}
"""The paper's tuning time per instance (s): N = 1000 samples at Ts = 0.01 s, T_M, T_C."""

_BODE_OMEGA = np.logspace(-1, 2, 300)
_STEP_T = np.linspace(0.0, 3.0, 301)
# The operating point for the true linearisation stays off the stops, where a trim exists.
_THETA_LIMIT = math.radians(35.0)


@dataclass(frozen=True)
class ReportResult:
    """What :func:`build_report` wrote."""

    out_dir: Path
    """The output directory."""
    html: Path
    """``report.html``."""
    files: tuple[Path, ...]
    """Every file written (figures and the page)."""
    warnings: tuple[str, ...]
    """Problems met (a run cut short, figures that could not be drawn)."""


# --- what ran ------------------------------------------------------------------------------


def _scenario_doc(spec: dict[str, Any]) -> dict[str, Any]:
    """Return the scenario of meta.json as a scenario TOML document.

    Accepts the TOML form (``[plant]`` table, ``NAME_scale`` factors) and the flat form with
    ``params``, ``overrides``, factors named by parameter and ``excitation.amplitude`` pairs.
    """
    doc: dict[str, Any] = {"duration": spec.get("duration")}
    if spec.get("description"):
        doc["description"] = spec["description"]
    plant = dict(spec.get("plant") or {})
    if "params" in spec and "params" not in plant:
        plant["params"] = spec["params"]
    plant.update(spec.get("overrides") or {})
    if plant:
        doc["plant"] = plant
    events = []
    for ev in spec.get("events") or []:
        ev = dict(ev)
        if isinstance(ev.get("plant"), dict):
            ev["plant"] = {
                (k if k.endswith("_scale") else f"{k}_scale"): v for k, v in ev["plant"].items()
            }
        events.append(ev)
    doc["events"] = events
    exc = spec.get("excitation")
    if isinstance(exc, dict):
        exc = dict(exc)
        amp = exc.pop("amplitude", None)
        if isinstance(amp, list | tuple) and len(amp) == 2:
            exc["amplitude_pitch"], exc["amplitude_yaw"] = float(amp[0]), float(amp[1])
        doc["excitation"] = exc
    return doc


def _scenario_of(meta: dict[str, Any], notes: list[str]) -> Scenario | None:
    spec = meta.get("config", {}).get("scenario")
    if isinstance(spec, dict):
        try:
            return parse_scenario(_scenario_doc(spec), str(spec.get("name", "scenario")))
        except EvoctlError as exc:
            name = spec.get("name")
            if isinstance(name, str):
                try:
                    return load_scenario(name)
                except EvoctlError:
                    pass
            notes.append(f"the run's scenario could not be read ({exc}); figures lack its events")
            return None
    if isinstance(spec, str):
        try:
            return load_scenario(spec)
        except EvoctlError as exc:
            notes.append(f"the run's scenario could not be read ({exc})")
    else:
        notes.append("meta.json names no scenario; figures lack its events")
    return None


def _initial_params(meta: dict[str, Any], scenario: Scenario | None) -> HeliParams:
    plant = meta.get("config", {}).get("plant", {}) or {}
    values = plant.get("params")
    if isinstance(values, dict):
        try:
            return HeliParams(**{k: float(v) for k, v in values.items() if k in HeliParams._fields})
        except (TypeError, ValueError):
            pass
    if scenario is not None:
        return scenario.params()
    return get_params(plant.get("preset", "quanser-2006"))


def _model(obj: Any) -> LinearModel | None:
    if not isinstance(obj, dict):
        return None
    try:
        return LinearModel(*(float(obj[k]) for k in LinearModel._fields))
    except (KeyError, TypeError, ValueError):
        return None


def _gains(obj: Any) -> DecoupledGains | None:
    try:
        return gains_from_dict(obj)
    except EvoctlError:
        return None


def _segments(run: Run, scenario: Scenario | None, t_end: float, Ts: float) -> list[Segment]:
    """Return the segments of summary.json, else the scenario's up to the last sample."""
    given = (run.summary or {}).get("segments") or []
    out = []
    for s in given:
        try:
            out.append(Segment(str(s["name"]), float(s["t0"]), float(s["t1"])))
        except (KeyError, TypeError, ValueError):
            continue
    if out:
        return out
    end = t_end + Ts
    if scenario is None:
        return [Segment("whole run", 0.0, end)]
    return segments(scenario, min(end, scenario.duration))


# --- the LQR+I baseline on the run's scenario ------------------------------------------------


def _sensors_of(meta: dict[str, Any], notes: list[str]) -> SensorConfig:
    """Return the run's sensors (meta.json ``config.plant.sensors``), else noise-free encoders."""
    given = (meta.get("config", {}).get("plant", {}) or {}).get("sensors")
    if not isinstance(given, dict):
        return ENCODER_SENSORS
    try:
        fields: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list) else v for k, v in given.items()
        }
        return SensorConfig(**fields)
    except (EvoctlError, TypeError, ValueError) as exc:
        notes.append(f"meta.json's sensors are unreadable ({exc}): the baseline reads noise-free")
        return ENCODER_SENSORS


def _baseline_rows(
    summary_rows: list[Any], parts: list[Segment], baseline: ClosedLoopRun | None
) -> list[dict[str, Any]] | None:
    """Return the baseline's metrics per segment: summary.json's, else the trajectory's."""
    names = tuple(BASELINE_FIELDS.values())
    if len(summary_rows) == len(parts) and all(
        isinstance(r, dict) and all(k in r for k in names) for r in summary_rows
    ):
        return [{k: r[k] for k in names} for r in summary_rows]
    return None if baseline is None else baseline_metrics(baseline, parts)


# --- figures ----------------------------------------------------------------------------------


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    figures.save_figure(fig, buf)
    return buf.getvalue()


def _window(t: FloatArray, t0: float, t1: float) -> npt.NDArray[np.bool_]:
    return (t >= t0) & (t <= t1)


def _fmt(x: Any, digits: int = 4) -> str:
    if x is None:
        return "-"
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(v):
        return "-"
    return f"{v:.{digits}g}"


def build_report(
    run_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str] | None = None,
    *,
    instance: int | None = None,
) -> ReportResult:
    """Write the figures and ``report.html`` of a run directory.

    Parameters
    ----------
    run_dir : str or Path
        The run directory; one cut short is reported as far as it goes, with a warning.
    out_dir : str or Path, optional
        Output directory (created); ``RUN_DIR/report`` by default.
    instance : int, optional
        Index of the instance whose model Figures 6 and 7 show; by default the model last
        taken by the supervisor (the last ``model_replaced`` event).

    Returns
    -------
    ReportResult

    Raises
    ------
    DataFileError
        When ``run_dir`` is not a run directory.
    """
    notes: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = read_run(run_dir)
    notes.extend(str(w.message) for w in caught)
    out = Path(out_dir) if out_dir is not None else run.path / "report"
    out.mkdir(parents=True, exist_ok=True)
    meta = run.meta
    config = meta.get("config", {}) or {}
    Ts = float(meta.get("Ts", 0.01))
    scenario = _scenario_of(meta, notes)
    p0 = _initial_params(meta, scenario)
    simulated = (config.get("plant", {}) or {}).get("kind", "sim") == "sim"
    s = run.samples
    t = np.asarray(s["t"], dtype=float)
    n = t.shape[0]
    angles = np.column_stack([s["pitch"], s["yaw"]]) if n else np.zeros((0, 2))
    refs = np.column_stack([s["pitch_ref"], s["yaw_ref"]]) if n else np.zeros((0, 2))
    volts = np.column_stack([s["v_pitch"], s["v_yaw"]]) if n else np.zeros((0, 2))
    t_end = float(t[-1]) if n else 0.0
    if n < 2:
        notes.append("the run holds fewer than 2 samples: the time plots are empty")

    events = run.events
    inst = [e for e in events if e.get("kind") == "instance"]
    replaced = [e for e in events if e.get("kind") == "model_replaced"]
    applied = [e for e in events if e.get("kind") == "gains_applied"]

    entries: list[FigureEntry] = []

    def add(name: str, caption: str, make: Any) -> None:
        try:
            fig = make()
        except (EvoctlError, ValueError, IndexError, KeyError) as exc:
            notes.append(f"{name}: could not be drawn ({exc}); a placeholder is shown")
            fig = Figure(figsize=(8, 3))
            ax = fig.subplots()
            ax.text(0.5, 0.5, f"{name}: no data\n{exc}", ha="center", va="center")
            ax.set_axis_off()
        entries.append(FigureEntry(name, caption, _png(fig)))

    # Figures 6 and 7: the chosen model, its data window, the plant at that time.
    chosen_t, model, window = _chosen_model(config, inst, replaced, instance, notes, t_end)
    theta_op = 0.0
    if n and window is not None:
        sel = _window(t, *window)
        if np.any(sel):
            theta_op = float(np.clip(np.mean(angles[sel, 0]), -_THETA_LIMIT, _THETA_LIMIT))
    theta_op = float(np.clip(theta_op, THETA_MIN + 1e-3, THETA_MAX - 1e-3))
    true_model = linear_model_at(params_at(p0, scenario, chosen_t), theta_op) if simulated else None
    empirical = _empirical(t, volts, angles, Ts, window, scenario, chosen_t, notes)
    what = (
        f"the model at t = {chosen_t:.1f} s; true linearisation at pitch "
        f"{math.degrees(theta_op):.1f} deg"
    )

    def fig6() -> Figure:
        if model is None:
            raise ValueError("no identified model in the run")
        return figures.bode_figure(
            _BODE_OMEGA,
            frequency_response(model, _BODE_OMEGA),
            None if true_model is None else frequency_response(true_model, _BODE_OMEGA),
            empirical,
            title=f"Frequency response of the identified model vs. the plant ({what})",
        )

    def fig7() -> Figure:
        if model is None:
            raise ValueError("no identified model in the run")
        ms = [model_step_response(model, _STEP_T, j) for j in (0, 1)]
        ts = (
            None
            if true_model is None
            else [model_step_response(true_model, _STEP_T, j) for j in (0, 1)]
        )
        return figures.step_figure(_STEP_T, ms, ts, title=f"Open-loop step responses, 1 V ({what})")

    add("fig6_bode.png", f"Bode diagram of {what}, and an empirical H1 estimate.", fig6)
    add("fig7_step.png", f"Open-loop step responses of {what}.", fig7)

    # The LQR+I baseline on the same scenario, the trajectory for the figures (the run's own
    # sensors and seed: the numbers of summary.json).
    baseline: ClosedLoopRun | None = None
    if scenario is not None and n >= 2:
        seed = meta.get("seed")
        baseline = simulate_baseline(
            scenario,
            p0,
            Ts,
            n,
            sensors=_sensors_of(meta, notes),
            seed=seed if isinstance(seed, int) else None,
        )
    plant_times = (
        [e.t for e in scenario.events if isinstance(e, PlantEvent) and e.t <= t_end]
        if scenario
        else []
    )
    if n >= 2 and scenario is not None:
        for name, caption, make in _tracking_figures(
            t, angles, refs, scenario, baseline, plant_times
        ):
            add(name, caption, make)

    # Parameters and gains over time.
    def timeline() -> Figure:
        m_times, models = [], []
        m0 = _model(config.get("initial_model"))
        if m0 is not None:
            m_times.append(0.0)
            models.append(m0)
        for e in replaced:
            m = _model(e.get("details", {}).get("model"))
            if m is not None:
                m_times.append(float(e["t"]))
                models.append(m)
        g_times, gains = [], []
        g0 = _gains(config.get("initial_gains"))
        if g0 is not None:
            g_times.append(0.0)
            gains.append(g0)
        for e in applied:
            g = _gains(e.get("details", {}).get("gains"))
            if g is not None:
                g_times.append(float(e["t"]))
                gains.append(g)
        cand = [(float(e["t"]), _model(e.get("details", {}).get("model"))) for e in inst]
        cand_ok = [(tc, m) for tc, m in cand if m is not None]
        tt = [0.0] + (
            [e.t for e in scenario.events if isinstance(e, PlantEvent)] if scenario else []
        )
        true_ms = [from_params(params_at(p0, scenario, x)) for x in tt]
        return figures.params_timeline_figure(
            np.array(m_times),
            models,
            np.array(g_times),
            gains,
            end_time=max(t_end, 1e-6),
            replacement_times=[float(e["t"]) for e in replaced],
            retune_times=[float(e["t"]) for e in applied],
            candidate_times=np.array([c[0] for c in cand_ok]),
            candidates=[c[1] for c in cand_ok if c[1] is not None],
            true_times=np.array([*tt, max(t_end, tt[-1])]) if simulated else None,
            true_models=[*true_ms, true_ms[-1]] if simulated else [],
            plant_changes=plant_times,
        )

    add(
        "params_timeline.png",
        "Model parameters k11..a_y and PID gains over time; model replacements (purple) and "
        "gain swaps (olive) marked; the true plant (theta = 0 linearisation) dashed.",
        timeline,
    )
    histories = [
        figures.InstanceHistory(
            int(e.get("details", {}).get("index", k)),
            e.get("details", {}).get("ident_history"),
            e.get("details", {}).get("tune_history"),
        )
        for k, e in enumerate(inst)
    ]
    add(
        "convergence.png",
        "GA convergence of both loops: best (solid) and mean (dashed) per generation of the "
        "first, a middle and the last instance; below, the best per generation of every "
        "instance at its end time as a colour map (plant changes marked).",
        lambda: figures.convergence_figure(
            histories, [float(e["t"]) for e in inst], plant_changes=plant_times
        ),
    )
    fast = config.get("mode") == "fast"
    overruns = int(np.sum(s["overrun"])) if n else 0
    t_m = np.array([float(e.get("details", {}).get("T_M", np.nan)) for e in inst])
    t_c = np.array([float(e.get("details", {}).get("T_C", np.nan)) for e in inst])
    add(
        "loop_timing.png",
        "Loop timing. Left: the loop periods on the wall clock (real time), or in fast mode "
        "T_M + T_C per instance against one sample period, within which an outcome acts at the "
        "next sample. Right: T_M and T_C of every instance over time, against Ts and the "
        "paper's 20 s and 30 s.",
        lambda: figures.loop_timing_figure(
            None if fast or n < 2 else np.diff(t),
            Ts,
            overruns,
            instance_times=np.array([float(e["t"]) for e in inst]),
            T_M=t_m,
            T_C=t_c,
            paper_T_M=PAPER_T["T_M"],
            paper_T_C=PAPER_T["T_C"],
            note=f"Loop timing ({'fast mode, simulated clock' if fast else 'wall clock'})",
        ),
    )

    tables = [
        _tracking_table(run, _segments(run, scenario, t_end, Ts), t, angles, refs, volts, baseline),
        _budget_table(config),
        _params_table(p0, scenario),
        _timing_table(inst, config, Ts),
    ]
    facts = _facts(run, scenario, p0, n, t_end)
    page = render_report(
        title=f"evoctl run report: {run.path.name}",
        facts=facts,
        warnings=notes,
        figures=entries,
        tables=tables,
    )
    written: list[Path] = []
    for e in entries:
        p = out / e.file_name
        p.write_bytes(e.png)
        written.append(p)
    html_path = out / "report.html"
    write_text_atomic(html_path, page)
    written.append(html_path)
    return ReportResult(out, html_path, tuple(written), tuple(notes))


def _tracking_figures(
    t: FloatArray,
    angles: FloatArray,
    refs: FloatArray,
    scenario: Scenario,
    baseline: ClosedLoopRun | None,
    plant_times: list[float],
) -> list[tuple[str, str, Any]]:
    """(file, caption, maker) of Figure 8 if the run has disturbances, of Figure 9 if set points."""
    t_end = float(t[-1])
    events = [e for e in scenario.events if e.t <= t_end]
    pushes = [
        figures.Push(e.t, e.axis, e.torque, e.duration)
        for e in events
        if isinstance(e, DisturbanceEvent)
    ]
    set_times = [e.t for e in events if isinstance(e, SetEvent) and e.t > 0.0]
    out: list[tuple[str, str, Any]] = []
    if pushes:
        base = None if baseline is None else (baseline.t, baseline.measured)
        out.append(
            (
                "fig8_disturbance.png",
                "Each disturbance on its own axes: the pushed axis from 2 s before to 6 s after "
                "the push (shaded), the evolved PID in blue, Quanser's LQR+I on the same scenario "
                "in green; a plant change inside a panel is marked.",
                lambda: figures.disturbance_figure(
                    t, angles, refs, pushes, baseline=base, plant_changes=plant_times
                ),
            )
        )
    if set_times:
        base_all = None if baseline is None else (baseline.t, baseline.measured)
        out.append(
            (
                "fig9_setpoints.png",
                "Tracking of changing set points, pitch and yaw, each sequence of changes in a "
                "column of its own, with the LQR+I baseline; set-point changes (red) and plant "
                "changes (brown) marked.",
                lambda: figures.setpoint_figure(
                    t, angles, refs, set_times, baseline=base_all, plant_changes=plant_times
                ),
            )
        )
    return out


def _chosen_model(
    config: dict[str, Any],
    inst: list[dict[str, Any]],
    replaced: list[dict[str, Any]],
    instance: int | None,
    notes: list[str],
    t_end: float,
) -> tuple[float, LinearModel | None, tuple[float, float] | None]:
    """(time, model, data window) for Figures 6 and 7."""
    window_s = float(config.get("window", 1000)) * 0.01

    def win_of(e: dict[str, Any]) -> tuple[float, float] | None:
        w = e.get("details", {}).get("window")
        if isinstance(w, list | tuple) and len(w) == 2:
            return (float(w[0]), float(w[1]))
        return None

    if instance is not None:
        for e in inst:
            if int(e.get("details", {}).get("index", -1)) == instance:
                tt = float(e["t"])
                return tt, _model(e["details"].get("model")), win_of(e) or (tt - window_s, tt)
        notes.append(f"instance {instance} is not in the run; showing the last model taken")
    if replaced:
        e = replaced[-1]
        tt = float(e["t"])
        w = None
        for i in reversed(inst):
            if float(i["t"]) <= tt + 1e-9:
                w = win_of(i)
                break
        return tt, _model(e.get("details", {}).get("model")), w or (max(0.0, tt - window_s), tt)
    m0 = _model(config.get("initial_model"))
    notes.append("no model was replaced in the run: Figures 6 and 7 show the initial model")
    return t_end, m0, (max(0.0, t_end - window_s), t_end)


def _empirical(
    t: FloatArray,
    volts: FloatArray,
    angles: FloatArray,
    Ts: float,
    window: tuple[float, float] | None,
    scenario: Scenario | None,
    t_model: float,
    notes: list[str],
) -> tuple[FloatArray, npt.NDArray[np.complex128]] | None:
    """H1 estimate on the data before ``t_model`` within one plant regime (at least the window)."""
    if window is None or t.shape[0] < 128:
        return None
    start = window[0]
    regime = 2.0  # leave the take-off out
    if scenario is not None:
        for e in scenario.events:
            if isinstance(e, PlantEvent) and e.t <= window[0] + 1e-9:
                regime = e.t
    start = min(start, max(regime, window[1] - 30.0))
    sel = _window(t, start, window[1])
    if np.count_nonzero(sel) < 128:
        notes.append("fig6_bode.png: too few samples for an empirical frequency response")
        return None
    try:
        est = empirical_frequency_response(volts[sel], angles[sel], Ts)
    except EvoctlError as exc:
        notes.append(f"fig6_bode.png: no empirical frequency response ({exc})")
        return None
    w = 2.0 * math.pi * est.f
    keep = (w >= 0.1) & (w <= 100.0)
    return w[keep], est.g[keep]


def _timing_table(inst: list[dict[str, Any]], config: dict[str, Any], Ts: float) -> Table:
    rows = []
    for e in inst:
        d = e.get("details", {})
        w = d.get("window")
        n_s = (
            (float(w[1]) - float(w[0]))
            if isinstance(w, list) and len(w) == 2
            else float(config.get("window", 1000)) * Ts
        )
        rows.append(
            (
                str(d.get("index", "")),
                _fmt(e.get("t")),
                _fmt(n_s),
                _fmt(d.get("T_M")),
                _fmt(d.get("T_C")),
                _fmt(d.get("T")),
                _fmt(float(d.get("T", math.nan)) / PAPER_T["T"]),
                str(d.get("decision", "")),
            )
        )
    return Table(
        "Tuning time per instance: T = N Ts + T_M + T_C",
        ("instance", "t (s)", "N Ts (s)", "T_M (s)", "T_C (s)", "T (s)", "T / paper", "decision"),
        tuple(rows),
        "Paper (MATLAB, Pentium III 933 MHz): N Ts = 10 s, T_M = 20 s, T_C = 30 s, T = 60 s.",
    )


_TRACKING_COLUMNS = (
    ("itae_pitch", "ITAE pitch", "rad s^2", 4),
    ("itae_yaw", "ITAE yaw", "rad s^2", 4),
    ("max_abs_error_pitch_deg", "max |e| pitch", "deg", 3),
    ("max_abs_error_yaw_deg", "max |e| yaw", "deg", 3),
    ("mean_abs_du_pitch", "mean |du| pitch", "V/sample", 3),
    ("mean_abs_du_yaw", "mean |du| yaw", "V/sample", 3),
)
"""The columns of the tracking table: metric key, label, unit, significant digits."""


def _tracking_table(
    run: Run,
    parts: list[Segment],
    t: FloatArray,
    angles: FloatArray,
    refs: FloatArray,
    volts: FloatArray,
    baseline: ClosedLoopRun | None,
) -> Table:
    mine = segment_metrics(t, refs - angles, parts, volts)
    base = _baseline_rows((run.summary or {}).get("segments") or [], parts, baseline)
    rows = []
    for k, seg in enumerate(parts):
        if not np.any((t >= seg.t0) & (t < seg.t1)):
            continue
        cells = [seg.name, f"{seg.t0:g} to {seg.t1:g}"]
        for key, _, _, digits in _TRACKING_COLUMNS:
            cells.append(_fmt(mine[k][key], digits))
            cells.append(_fmt(None if base is None else base[k][BASELINE_FIELDS[key]], digits))
        rows.append(tuple(cells))
    header = ["segment", "t (s)"]
    for _, label, unit, _ in _TRACKING_COLUMNS:
        header += [f"{label} run ({unit})", f"{label} LQR+I"]
    return Table(
        "Tracking per segment: evolved PID (run) vs. LQR+I baseline (same scenario)",
        tuple(header),
        tuple(rows),
        "The numbers of summary.json (evoctl.metrics.segment_metrics): ITAE from each segment's "
        "start (each sample held over its period, as eq. 9 is summed), on the measured angles; "
        "mean |du| is the mean change of the voltage written from one sample to the next. The "
        "baseline is Quanser's FF+LQR+I designed for the initial plant (docs/baseline.md), "
        "simulated on the nonlinear plant through the run's set points, disturbances and plant "
        "changes, with the run's sensors (encoder quantisation, noise from the run's seed), "
        "without the identification excitation; its numbers are summary.json's.",
    )


def _params_table(p0: HeliParams, scenario: Scenario | None) -> Table:
    rows = [(k, _fmt(v, 6)) for k, v in p0._asdict().items()]
    changes = ""
    if scenario is not None:
        ch = [
            f"t = {e.t:g} s: " + ", ".join(f"{k} x {f:g}" for k, f in e.scales)
            for e in scenario.events
            if isinstance(e, PlantEvent)
        ]
        changes = "Plant changes: " + ("; ".join(ch) if ch else "none") + "."
    return Table(
        "Plant parameters at the start (SI units)", ("parameter", "value"), tuple(rows), changes
    )


def _budget_table(config: dict[str, Any]) -> Table:
    b = config.get("budget", {}) or {}
    rows = (
        (
            "identification loop",
            str(b.get("ident_generations", "-")),
            str(b.get("ident_population", "-")),
            "5",
            "10",
        ),
        (
            "control-tuning loop",
            str(b.get("tune_generations", "-")),
            str(b.get("tune_population", "-")),
            "20",
            "30",
        ),
    )
    return Table(
        "GA budget per instance against the paper's Table 1",
        (
            "loop",
            "generations (run)",
            "population (run)",
            "generations (paper)",
            "population (paper)",
        ),
        rows,
        f"Budget scale {b.get('scale', '-')}; the paper's crossover rate 0.8, mutation rate 0.02.",
    )


def _facts(
    run: Run, scenario: Scenario | None, p0: HeliParams, n: int, t_end: float
) -> list[tuple[str, str]]:
    meta = run.meta
    config = meta.get("config", {}) or {}
    versions = meta.get("versions", {}) or {}
    plant = config.get("plant", {}) or {}
    events = []
    if scenario is not None:
        for e in scenario.events:
            if isinstance(e, SetEvent):
                parts = []
                if e.pitch_ref is not None:
                    parts.append(f"pitch {math.degrees(e.pitch_ref):g} deg")
                if e.yaw_ref is not None:
                    parts.append(f"yaw {math.degrees(e.yaw_ref):g} deg")
                events.append(f"{e.t:g} s set " + ", ".join(parts))
            elif isinstance(e, DisturbanceEvent):
                events.append(f"{e.t:g} s {e.axis} push {e.torque:g} N m for {e.duration:g} s")
            elif isinstance(e, FaultEvent):
                events.append(f"{e.t:g} s fault {e.target} {e.kind} for {e.duration:g} s")
            else:
                events.append(f"{e.t:g} s plant " + ", ".join(f"{k} x {f:g}" for k, f in e.scales))
    return [
        ("scenario", scenario.name if scenario else str(config.get("scenario", "-"))),
        ("description", scenario.description if scenario else ""),
        ("scenario events", "; ".join(events) if events else "-"),
        ("seed", str(meta.get("seed"))),
        ("evoctl version", str(versions.get("evoctl", "-"))),
        ("other versions", ", ".join(f"{k} {v}" for k, v in versions.items() if k != "evoctl")),
        ("mode", str(config.get("mode", "-"))),
        (
            "plant",
            f"{plant.get('kind', '-')} {plant.get('address') or ''} "
            f"preset {plant.get('preset', '-')}",
        ),
        ("plant parameters", ", ".join(f"{k} = {v:.6g}" for k, v in p0._asdict().items())),
        ("Ts", f"{meta.get('Ts')} s"),
        ("samples", f"{n} ({t_end:.2f} s)"),
        ("complete", "yes" if run.complete else "no (cut short)"),
        ("created", str(meta.get("created", "-"))),
    ]
