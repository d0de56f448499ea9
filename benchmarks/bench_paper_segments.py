"""The evolved PID against Quanser's LQR+I on every segment of the ``paper`` scenario.

For each case (a seed of the nominal unit, or a unit with every plant constant but g moved by a
random factor in [0.7, 1.3], drawn here from ``--unit-seed``), a fast-mode run of ``paper`` and
the LQR+I baseline on the same scenario (:func:`evoctl.report.build.simulate_baseline`) are scored
with :func:`evoctl.runtime.metrics.segment_metrics`. Printed per segment: the median and worst
ratio ITAE(run) / ITAE(LQR+I) of pitch + yaw, and the share of cases where the run is better;
then the mean ``|dV|`` per sample at hover (12-15 s and 42-45 s, at rest at 0 deg) as a ratio to
LQR+I's, and the overshoot of the 10 deg pitch and 30 deg yaw steps at 15 s and 22 s.

The hover ``|dV|`` is also split so that like is compared with like: 12-15 s second by second
(LQR+I is still settling at 12-13 s; on noise-free encoders it then sits still on one count,
``|dV| = 0``), the PID's own output (the voltage applied minus the excitation, regenerated from
the seed with :func:`evoctl.runtime.run.excitation_rows`; at hover neither the voltage limits nor
the slew limit act, so this is the PID's output), the excitation alone, and LQR+I flown with the
run's excitation rows added to its output. ``--noise DEG`` adds Gaussian sensor noise of that
standard deviation to both axes of the run and of both baselines (the same noise rows: the
baselines draw from the run's noise stream).

Also per case: the k11 of the last model replacement against the true k11 of the plant at the
end (after the plant change), and the number of replacements. ``--excitation A`` (V) sets the
identification excitation's amplitude on both axes (the scenario's own by default); the LQR+I
baseline always flies without one.

Run: ``python benchmarks/bench_paper_segments.py [--seeds 10] [--units 5] [--excitation 0.5]
[--noise 0.02] [--json]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from evoctl.campaign.spec import unit_scenario
from evoctl.models import from_params
from evoctl.plants.heli2dof import HeliParams
from evoctl.plants.sensors import ENCODER_SENSORS, SensorConfig
from evoctl.record.rundir import read_run
from evoctl.report.build import simulate_baseline
from evoctl.runtime.metrics import segment_metrics, segments
from evoctl.runtime.run import RunOptions, excitation_rows, run_experiment
from evoctl.runtime.scenario import load_scenario
from evoctl.runtime.streams import run_streams

# at rest at 0 deg: after the take-off (and that span second by second), after a step
HOVER_WINDOWS = ((12.0, 15.0), (42.0, 45.0), (12.0, 13.0), (13.0, 14.0), (14.0, 15.0))


def _mean_abs_du(t: np.ndarray, v: np.ndarray, t0: float, t1: float) -> list[float]:
    """Mean |v[k] - v[k-1]| per axis over the samples in [t0, t1)."""
    m = (t >= t0) & (t < t1)
    return [float(x) for x in np.abs(np.diff(v[m], axis=0)).mean(axis=0)]


def _overshoot(t: np.ndarray, y: np.ndarray, t0: float, t1: float, y0: float, y1: float) -> float:
    """Overshoot (%) of a step from y0 to y1 at t0, over [t0, t1)."""
    m = (t >= t0) & (t < t1)
    step = y1 - y0
    peak = np.max((y[m] - y0) / step)
    return float(max(0.0, peak - 1.0) * 100.0)


def _case(scenario: Any, seed: int, sensors: SensorConfig) -> dict[str, Any]:
    Ts = 0.01
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        summary = run_experiment(
            RunOptions(scenario=scenario, out=out, mode="fast", seed=seed, sensors=sensors)
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            run = read_run(out)
    s = run.samples
    t = np.asarray(s["t"], dtype=np.float64)
    n = t.shape[0]
    fault = any(e.get("kind") == "fault" for e in run.events)
    parts = segments(scenario, n * Ts)
    mine = summary["segments"]
    base_run = simulate_baseline(scenario, scenario.params(), Ts, n, sensors=sensors, seed=seed)
    base = segment_metrics(
        base_run.t, base_run.reference - base_run.measured, parts, base_run.voltages
    )
    angles = np.column_stack([s["pitch"], s["yaw"]]).astype(np.float64)
    rows = []
    for a, b in zip(mine, base, strict=False):
        rows.append(
            {
                "name": a["name"],
                "t0": float(a["t0"]),
                "ratio": (a["itae_pitch"] + a["itae_yaw"]) / (b["itae_pitch"] + b["itae_yaw"]),
                "ratio_pitch": a["itae_pitch"] / b["itae_pitch"],
                "ratio_yaw": a["itae_yaw"] / b["itae_yaw"],
                "du_pitch": a.get("mean_abs_du_pitch", math.nan),
                "du_yaw": a.get("mean_abs_du_yaw", math.nan),
                "du_pitch_lqri": b["mean_abs_du_pitch"],
                "du_yaw_lqri": b["mean_abs_du_yaw"],
            }
        )
    ov = {
        "pitch": _overshoot(t, angles[:, 0], 15.0, 22.0, 0.0, math.radians(10.0)),
        "yaw": _overshoot(t, angles[:, 1], 22.0, 30.0, 0.0, math.radians(30.0)),
        "pitch_lqri": _overshoot(
            base_run.t, base_run.measured[:, 0], 15.0, 22.0, 0.0, math.radians(10.0)
        ),
        "yaw_lqri": _overshoot(
            base_run.t, base_run.measured[:, 1], 22.0, 30.0, 0.0, math.radians(30.0)
        ),
    }
    repl = [e for e in run.events if e.get("kind") == "model_replaced"]
    true_k11 = from_params(scenario.params_at(scenario.duration)).k11
    k11 = float(repl[-1]["details"]["model"]["k11"]) if repl else math.nan
    volts = np.column_stack([s["v_pitch"], s["v_yaw"]]).astype(np.float64)
    # the run's learner samples at the loop's rate here (decimation 1)
    exc = excitation_rows(scenario.excitation, n, 1, Ts, run_streams(seed).excitation)
    exc = np.zeros((n, 2)) if exc is None else exc
    base_exc = simulate_baseline(
        scenario, scenario.params(), Ts, n, sensors=sensors, seed=seed, excitation=exc
    )
    hover = {}
    for t0, t1 in HOVER_WINDOWS:
        # [PID applied p, y, LQR+I p, y, PID own output p, y, LQR+I with the excitation p, y,
        #  the excitation alone p, y]
        hover[f"{t0:g}-{t1:g}"] = [
            *_mean_abs_du(t, volts, t0, t1),
            *_mean_abs_du(base_run.t, base_run.voltages, t0, t1),
            *_mean_abs_du(t, volts - exc, t0, t1),
            *_mean_abs_du(base_exc.t, base_exc.voltages, t0, t1),
            *_mean_abs_du(t, exc, t0, t1),
        ]
    return {
        "fault": fault,
        "segments": rows,
        "overshoot": ov,
        "hover": hover,
        "wall": summary.get("wall_time_s"),
        "replacements": len(repl),
        "k11_error": k11 / true_k11 - 1.0,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--units", type=int, default=5)
    ap.add_argument("--unit-seed", type=int, default=2026)
    ap.add_argument(
        "--excitation", type=float, help="excitation amplitude on both axes (V)", default=None
    )
    ap.add_argument(
        "--noise",
        type=float,
        default=0.0,
        help="sensor noise (deg, standard deviation) on both axes, run and baselines",
    )
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--load", help="print the tables of a --json output instead of running")
    a = ap.parse_args(argv)
    if a.load:
        _print(json.loads(Path(a.load).read_text()))
        return 0
    paper = load_scenario("paper")
    if a.excitation is not None:
        exc = dataclasses.replace(paper.excitation, amplitude=(a.excitation, a.excitation))
        paper = dataclasses.replace(paper, excitation=exc)
    if not (math.isfinite(a.noise) and a.noise >= 0.0):
        ap.error("--noise must be a finite standard deviation >= 0 deg")
    sensors = dataclasses.replace(ENCODER_SENSORS, noise_std=(math.radians(a.noise),) * 2)
    cases: list[tuple[str, Any, int]] = [(f"seed {k}", paper, k) for k in range(a.seeds)]
    rng = np.random.default_rng(a.unit_seed)
    names = [f for f in HeliParams._fields if f != "g"]
    while len([c for c in cases if c[0].startswith("unit")]) < a.units:
        scales = {f: float(rng.uniform(0.7, 1.3)) for f in names}
        cases.append((f"unit {len(cases) - a.seeds}", unit_scenario(paper, scales), 0))
    results = []
    for label, scen, seed in cases:
        r = _case(scen, seed, sensors)
        r["case"] = label
        results.append(r)
        print(f"{label}: fault={r['fault']} wall={r['wall']:.2f}s", file=sys.stderr)
    if a.json:
        print(json.dumps(results))
    else:
        _print(results)
    return 0


def _print(results: list[dict[str, Any]]) -> None:
    for group in ("seed", "unit"):
        rs = [r for r in results if r["case"].startswith(group) and not r["fault"]]
        if not rs:
            continue
        faults = sum(r["fault"] for r in results if r["case"].startswith(group))
        print(f"\n## {group}s: {len(rs)} runs without fault ({faults} faulted)")
        print("| segment | median ratio | worst ratio | beats LQR+I | median pitch, yaw |")
        print("|---|---|---|---|---|")
        for i, seg in enumerate(rs[0]["segments"]):
            ratios = np.array([r["segments"][i]["ratio"] for r in rs if len(r["segments"]) > i])
            rp = np.median([r["segments"][i]["ratio_pitch"] for r in rs])
            ry = np.median([r["segments"][i]["ratio_yaw"] for r in rs])
            print(
                f"| {seg['name']} | {np.median(ratios):.2f} | {ratios.max():.2f} | "
                f"{np.mean(ratios < 1) * 100:.0f} % | {rp:.2f}, {ry:.2f} |"
            )
        for win in rs[0]["hover"]:
            h = np.array([r["hover"][win] for r in rs])
            with np.errstate(divide="ignore", invalid="ignore"):
                dp, dy = h[:, 0] / h[:, 2], h[:, 1] / h[:, 3]
            print(
                f"hover {win} s, mean |dV| / LQR+I: pitch median {np.median(dp):.2f} max "
                f"{dp.max():.2f}; yaw median {np.median(dy):.2f} max {dy.max():.2f} (LQR+I "
                f"{np.median(h[:, 2]):.3f}, {np.median(h[:, 3]):.3f} V)"
            )
        if rs[0]["hover"] and len(next(iter(rs[0]["hover"].values()))) >= 10:
            _print_hover(rs)
        err = np.abs([r.get("k11_error", math.nan) for r in rs]) * 100.0
        print(
            f"final k11 vs the changed plant: median |error| {np.median(err):.1f} %, "
            f"max {np.max(err):.1f} %"
        )
        op = [r["overshoot"]["pitch"] for r in rs]
        oy = [r["overshoot"]["yaw"] for r in rs]
        print(
            f"overshoot pitch {min(op):.0f}-{max(op):.0f} % (LQR+I "
            f"{rs[0]['overshoot']['pitch_lqri']:.0f} %), yaw {min(oy):.0f}-{max(oy):.0f} % "
            f"(LQR+I {rs[0]['overshoot']['yaw_lqri']:.0f} %)"
        )


def _print_hover(rs: list[dict[str, Any]]) -> None:
    """The hover |dV| split: medians (V per sample, pitch, yaw) and the like-for-like ratios."""
    print(
        "\n| span | PID applied | PID own output | excitation alone | LQR+I | LQR+I + excitation "
        "| applied / LQR+I, median (max) | applied / (LQR+I + excitation), median (max) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for win in rs[0]["hover"]:
        h = np.array([r["hover"][win] for r in rs])
        med = np.median(h, axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            r0 = h[:, 0:2] / h[:, 2:4]
            r1 = h[:, 0:2] / h[:, 6:8]

        def pair(x: np.ndarray) -> str:
            return f"{x[0]:.3f}, {x[1]:.3f}"

        def ratio(r: np.ndarray) -> str:
            m, x = np.median(r, axis=0), r.max(axis=0)
            return f"{m[0]:.2f} ({x[0]:.2f}), {m[1]:.2f} ({x[1]:.2f})"

        print(
            f"| {win} s | {pair(med[0:2])} | {pair(med[4:6])} | {pair(med[8:10])} | "
            f"{pair(med[2:4])} | {pair(med[6:8])} | {ratio(r0)} | {ratio(r1)} |"
        )


if __name__ == "__main__":
    raise SystemExit(main())
