"""Benchmark of the simulated helicopter: speed of the plant and per-sample call overhead.

Measures, single core, after compilation:

* the batch replay :func:`evoctl.plants.heli2dof.simulate` of the ideal plant (no motor lag) at a
  1 ms internal step over zero-order-held voltages at Ts = 0.01 s, as plant seconds per wall
  second (goal >= 2000x real time); also with a motor lag and at 0.5 ms;
* the stateful plant :class:`evoctl.plants.heli2dof.Heli2DOF` as the control loop uses it: one
  ``step(u, 0.01)`` (10 internal RK4 steps and a sensor sample in one compiled call) plus one
  ``measure()`` per sample, with ideal, encoder and noisy sensors; ``step(u, dt)`` with a single
  internal step isolates the per-call overhead, and the bare kernel call shows what of it is
  numba's dispatch.

Usage::

    python benchmarks/bench_plant.py            # about 20 s
    python benchmarks/bench_plant.py --quick    # fewer repeats
    python benchmarks/bench_plant.py --json     # one JSON object on stdout

Every figure is the median of repeated runs (p10-p90 in the table).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import format_seconds, print_table, time_callable  # noqa: E402

from evoctl.plants import _kernels  # noqa: E402
from evoctl.plants.heli2dof import Heli2DOF, get_params, simulate  # noqa: E402
from evoctl.plants.sensors import ENCODER_SENSORS, IDEAL_SENSORS, SensorConfig  # noqa: E402

TS = 0.01


def _inputs(seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """A flight-like voltage sequence: hover plus steps and a sweep, so the stops are visited."""
    n = round(seconds / TS) + 1
    t = np.arange(n) * TS
    rng = np.random.default_rng(0)
    v_p = 12.5 + 4.0 * np.sign(np.sin(2 * np.pi * 0.05 * t)) + rng.normal(0, 1.0, n)
    v_y = -3.8 + 3.0 * np.sin(2 * np.pi * 0.3 * t)
    return t, np.column_stack([v_p, v_y])


def bench_batch(seconds: float, repeat: int) -> list[dict[str, object]]:
    p = get_params()
    t, u = _inputs(seconds)
    rows = []
    for label, dt, lag in (
        ("ideal plant, dt = 1 ms", 1e-3, None),
        ("with motor lag 50 ms, dt = 1 ms", 1e-3, 0.05),
        ("ideal plant, dt = 0.5 ms", 5e-4, None),
    ):
        timing = time_callable(
            lambda dt=dt, lag=lag: simulate(p, t, u, dt=dt, motor_lag_tau=lag),
            repeat=repeat,
            warmup=1,
        )
        rows.append(
            {
                "case": f"simulate(): {label}",
                "plant_seconds": seconds,
                "wall_median_s": timing.median,
                "spread": timing.spread(),
                "realtime_factor": seconds / timing.median,
                "internal_steps_per_s": seconds / dt / timing.median,
            }
        )
    return rows


def bench_stepping(n_calls: int, repeat: int) -> list[dict[str, object]]:
    p = get_params()
    rows = []
    cases = [
        ("ideal", IDEAL_SENSORS, None, TS),
        ("encoders (default)", ENCODER_SENSORS, None, TS),
        ("encoders + noise", SensorConfig(noise_std=(1e-3, 1e-3)), np.random.default_rng(0), TS),
        ("ideal, one internal step", IDEAL_SENSORS, None, 1e-3),
    ]
    for label, sensors, rng, duration in cases:
        plant = Heli2DOF(p, sensors=sensors, rng=rng)

        def loop(plant: Heli2DOF = plant, duration: float = duration) -> None:
            u = (12.6, -3.8)
            plant.reset(theta0=0.0)
            step = plant.step
            measure = plant.measure
            for _ in range(n_calls):
                step(u, duration)
                measure()

        timing = time_callable(loop, repeat=repeat, warmup=1)
        per_call = timing.median / n_calls
        rows.append(
            {
                "case": f"Heli2DOF step({duration:g} s) + measure(): {label}",
                "per_sample_s": per_call,
                "spread": f"{format_seconds(timing.p10 / n_calls)}-"
                f"{format_seconds(timing.p90 / n_calls)}",
                "realtime_factor": duration / per_call,
            }
        )
    # what the compiled call alone costs (numba dispatch + one RK4 step + sensor sample)
    plant = Heli2DOF(p, sensors=IDEAL_SENSORS)
    plant.step((0.0, 0.0), 1e-3)
    w, pp, cfg, s, y = plant._w, plant._p, plant._cfg, plant._s, plant._y
    coef = plant._coef[1e-3]

    def bare() -> None:
        for _ in range(n_calls):
            _kernels.step_and_sample(w, pp, cfg, 12.6, -3.8, 0.0, 0.0, 1e-3, s, coef, 0.0, 0.0, y)

    timing = time_callable(bare, repeat=repeat, warmup=1)
    rows.append(
        {
            "case": "bare kernel call, one internal step",
            "per_sample_s": timing.median / n_calls,
            "spread": f"{format_seconds(timing.p10 / n_calls)}-"
            f"{format_seconds(timing.p90 / n_calls)}",
            "realtime_factor": 1e-3 / (timing.median / n_calls),
        }
    )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    repeat = 5 if args.quick else 15
    batch = bench_batch(seconds=300.0, repeat=repeat)
    stepping = bench_stepping(n_calls=20_000, repeat=repeat)
    if args.json:
        print(json.dumps({"batch": batch, "stepping": stepping}, indent=2))
        return 0
    print_table(
        "Plant speed, single core (300 s of plant time, Ts = 0.01 s)",
        ["case", "wall time (median)", "p10-p90", "x real time", "RK4 steps/s"],
        [
            [
                r["case"],
                format_seconds(float(r["wall_median_s"])),  # type: ignore[arg-type]
                r["spread"],
                f"{float(r['realtime_factor']):,.0f}",  # type: ignore[arg-type]
                f"{float(r['internal_steps_per_s']):.3g}",  # type: ignore[arg-type]
            ]
            for r in batch
        ],
    )
    print_table(
        "Per-sample cost of the stateful plant (median per sample)",
        ["case", "per sample", "p10-p90", "x real time"],
        [
            [
                r["case"],
                format_seconds(float(r["per_sample_s"])),  # type: ignore[arg-type]
                r["spread"],
                f"{float(r['realtime_factor']):,.0f}",  # type: ignore[arg-type]
            ]
            for r in stepping
        ],
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
