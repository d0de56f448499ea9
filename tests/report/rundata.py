"""Realistic short run directories for the report and export tests.

The nonlinear simulated helicopter under the decoupled PID with the fallback gains goes through a
short scenario (take-off, a set-point change, a pitch disturbance, a plant change); the
identification and tuning loops are stood in for by instance events every few seconds that carry
a model near the true linearisation, GA histories and timings, so that every event kind the
report reads is present.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from evoctl.control import FALLBACK_GAINS, DecoupledPID, gains_to_dict, gravity_ff_voltage
from evoctl.control.pid import DecoupledGains, PIDGains
from evoctl.models import from_params
from evoctl.plants.heli2dof import THETA_MIN, Heli2DOF, get_params
from evoctl.record import COLUMN_INDEX, SAMPLE_COLUMNS, RunWriter
from evoctl.runtime.scenario import parse_scenario

TS = 0.01
"""Sample period of the fixture runs (s)."""


def scenario_doc(duration: float = 24.0) -> dict[str, Any]:
    """Return the fixture's scenario as a decoded TOML document (the form in meta.json)."""
    f = duration / 24.0
    return {
        "duration": duration,
        "description": "take-off, set points, a pitch push, a plant change",
        "plant": {"params": "quanser-2006"},
        "events": [
            {"t": 0.0, "set": {"pitch_ref_deg": 0.0, "yaw_ref_deg": 0.0}},
            {"t": round(6.0 * f, 2), "set": {"pitch_ref_deg": 10.0, "yaw_ref_deg": 30.0}},
            {
                "t": round(12.0 * f, 2),
                "disturbance": {"axis": "pitch", "torque": 0.4, "duration": 0.5},
            },
            {
                "t": round(15.0 * f, 2),
                "disturbance": {"axis": "yaw", "torque": 0.3, "duration": 0.5},
            },
            {"t": round(18.0 * f, 2), "plant": {"K_pp_scale": 0.7, "B_y_scale": 1.5}},
        ],
    }


def _ga_history(rng: np.random.Generator, n: int, start: float) -> dict[str, list[float]]:
    best = start * np.exp(-np.linspace(0.0, 2.0, n)) + rng.uniform(0, 0.01, n)
    best = np.minimum.accumulate(best)
    mean = best * (1.3 + rng.uniform(0.0, 0.3, n))
    return {"best": best.tolist(), "mean": mean.tolist()}


def make_run(
    path: str | os.PathLike[str],
    *,
    duration: float = 24.0,
    seed: int = 3,
    cut_short: bool = False,
) -> Path:
    """Write a run directory of ``duration`` s; ``cut_short`` leaves it as a crash would.

    A cut-short run has no ``summary.json``, a sample log whose last record batch is truncated
    and a partial last event line.

    Returns
    -------
    Path
        The run directory.
    """
    rng = np.random.default_rng(seed)
    out = Path(path)
    params = get_params("quanser-2006")
    doc = scenario_doc(duration)
    scenario = parse_scenario(doc, "fixture")
    model0 = from_params(params)
    config = {
        "mode": "fast",
        "plant": {
            "kind": "sim",
            "address": None,
            "preset": "quanser-2006",
            "params": params._asdict(),
        },
        "scenario": {"name": "fixture", **doc},
        "window": 500,
        "budget": {
            "scale": 1.0,
            "ident_population": 10,
            "ident_generations": 5,
            "tune_population": 30,
            "tune_generations": 20,
        },
        "initial_model": model0._asdict(),
        "initial_gains": gains_to_dict(FALLBACK_GAINS),
        "fallback": "lqr+i",
    }
    writer = RunWriter(out, config=config, Ts=TS, seed=seed, flush_s=0.5)
    plant = Heli2DOF(params)
    meas = plant.reset(theta0=THETA_MIN)
    pid = DecoupledPID(FALLBACK_GAINS, TS, gravity_ff=gravity_ff_voltage(params))
    writer.event(0.0, "start", "loop started")
    n = int(round(duration / TS))
    pending = list(scenario.events)
    raw = list(doc["events"])
    instance_every = 4.0
    next_instance = 6.0
    index = 0
    gains = FALLBACK_GAINS
    version = 0
    halted = False
    row = np.zeros(len(SAMPLE_COLUMNS))
    for k in range(n):
        t = k * TS
        while pending and pending[0].t <= t + 1e-9:
            ev = pending.pop(0)
            spec = raw.pop(0)
            body = {key: v for key, v in spec.items() if key != "t"}
            writer.event(ev.t, "scenario", f"scenario event {next(iter(body))}", body)
            if "plant" in body:
                plant.set_params(scenario.params_at(t))
        ref = scenario.reference_at(t)
        tau = scenario.disturbance_at(t)
        plant.apply_disturbance(*tau)
        u = pid.step(ref, meas)
        plant.step(u, TS)
        row[:] = 0.0
        row[COLUMN_INDEX["t"]] = t
        row[COLUMN_INDEX["v_pitch"]], row[COLUMN_INDEX["v_yaw"]] = plant.applied_voltages
        row[COLUMN_INDEX["pitch"]] = meas.pitch
        row[COLUMN_INDEX["yaw"]] = meas.yaw
        row[COLUMN_INDEX["pitch_ref"]], row[COLUMN_INDEX["yaw_ref"]] = ref
        row[COLUMN_INDEX["tau_p"]], row[COLUMN_INDEX["tau_y"]] = tau
        row[COLUMN_INDEX["gains_version"]] = version
        row[COLUMN_INDEX["overrun"]] = 1 if k % 997 == 996 else 0
        writer.append(row)
        meas = plant.measure()
        if t + 1e-9 >= next_instance:
            next_instance += instance_every
            true = from_params(scenario.params_at(t))
            model = type(true)(*(v * (1.0 + rng.normal(0.0, 0.03)) for v in true))
            t_m, t_c = float(rng.uniform(1e-4, 3e-4)), float(rng.uniform(1e-3, 3e-3))
            new_gains = DecoupledGains(
                PIDGains(gains.pitch.kp * (1 + rng.normal(0, 0.05)), 0.4, 0.4),
                PIDGains(gains.yaw.kp * (1 + rng.normal(0, 0.05)), 0.4, 0.6),
            )
            win = [max(0.0, t - 5.0), t]
            writer.event(
                t,
                "instance",
                "identification and tuning instance ended",
                {
                    "index": index,
                    "window": win,
                    "T_M": t_m,
                    "T_C": t_c,
                    "T": 500 * TS + t_m + t_c,
                    "model": model._asdict(),
                    "criterion": -20.0 - index,
                    "current_criterion": -19.5 - index,
                    "gains": gains_to_dict(new_gains),
                    "itae": 0.5,
                    "live_itae": 0.6,
                    "validation": {"passed": True, "reasons": []},
                    "decision": "model replaced, gains applied",
                    "ident_history": _ga_history(rng, 5, 10.0),
                    "tune_history": _ga_history(rng, 20, 2.0),
                },
            )
            writer.event(
                t,
                "model_replaced",
                "criterion improved",
                {"model": model._asdict(), "criterion": -20.0 - index, "previous_criterion": 0.0},
            )
            writer.event(t, "retune", "model replaced", {"trigger": "model replaced"})
            version += 1
            gains = new_gains
            pid.set_gains(gains)
            writer.event(
                t,
                "gains_applied",
                "validated",
                {"version": version, "gains": gains_to_dict(gains), "itae": 0.5},
            )
            if index == 1 and not halted:
                halted = True
                writer.event(t, "halt", "tracking satisfactory", {"metric": 0.1, "threshold": 0.2})
            elif index == 2 and halted:
                halted = False
                writer.event(t, "resume", "tracking degraded", {"metric": 0.3, "threshold": 0.2})
            index += 1
    writer.event(duration, "end", "duration reached")
    samples_t = np.arange(n) * TS
    summary = {
        "instances": [],
        "loop": {
            "period_p50": TS,
            "jitter_p99": 0.0,
            "jitter_max": 0.0,
            "overruns": int(n // 997),
            "steps": n,
        },
        "model_replacements": index,
        "retunes": index,
        "adaptation_latency_s": [],
        "segments": [],
        "wall_time_s": float(samples_t[-1] * 0.01),
    }
    writer.close(summary)
    if cut_short:
        # What a crash leaves: no summary, the last record batch and event line end mid-way.
        (out / "summary.json").unlink()
        with open(out / "samples.arrows", "r+b") as fh:
            size = fh.seek(0, os.SEEK_END)
            fh.truncate(size - 300)
        with open(out / "events.jsonl", "a", encoding="utf-8") as fh:
            fh.write('{"t": 23.9, "kind": "instance", "reas')
    return out
