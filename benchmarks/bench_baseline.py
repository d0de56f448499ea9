"""Benchmark of the LQR+I baseline a run simulates: the compiled driver against the per-sample one.

Side by side in one invocation, single core, after compilation, for the ``paper`` scenario
(120 s at Ts = 0.01 s, encoders and 0.02 deg of sensor noise):

* ``simulate_baseline`` as every run calls it after its last sample: the compiled closed loop of
  :func:`evoctl.plants.drive.run_closed_loop` (the LQR+I's kernel and the plant's in one call per
  stretch between plant changes), set points and torques as tables;
* the same driver stepping the same controller one sample at a time in Python (the controller
  wrapped so that it offers no compiled loop), with the scenario's callables, as the report
  simulated the baseline before: the same numbers, the cost the compiled path removes;
* :func:`evoctl.runtime.baseline.with_baseline`, the whole per-run cost (simulation and the
  per-segment metrics of summary.json);
* :func:`evoctl.control.lqr.lqr_gain`, the LQR design by the numpy Riccati solver.

Usage::

    python benchmarks/bench_baseline.py           # about 30 s
    python benchmarks/bench_baseline.py --quick
    python benchmarks/bench_baseline.py --json

Every figure is the median of repeated runs (p10-p90 in the table).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _harness import format_seconds, print_table, time_callable  # noqa: E402

from evoctl.control.lqr import lqr_gain, quanser_lqri  # noqa: E402
from evoctl.metrics import segment_metrics  # noqa: E402
from evoctl.models import from_params  # noqa: E402
from evoctl.plants.drive import run_closed_loop  # noqa: E402
from evoctl.plants.heli2dof import THETA_MIN, Heli2DOF  # noqa: E402
from evoctl.plants.sensors import SensorConfig  # noqa: E402
from evoctl.runtime.baseline import (  # noqa: E402
    params_at,
    simulate_baseline,
    with_baseline,
)
from evoctl.runtime.metrics import segments  # noqa: E402
from evoctl.runtime.scenario import PlantEvent, load_scenario  # noqa: E402
from evoctl.runtime.streams import run_streams  # noqa: E402

TS = 0.01
NOISY = SensorConfig(noise_std=(math.radians(0.02), math.radians(0.02)))


class _PerSample:
    """The controller without its compiled loop: the driver steps it in Python."""

    def __init__(self, ctrl):
        self.ctrl = ctrl

    def step(self, reference, measurement):
        return self.ctrl.step(reference, measurement)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    repeat = 3 if args.quick else 9
    sc = load_scenario("paper")
    p0 = sc.params()
    n = round(sc.duration / TS)
    changes = [(e.t, params_at(p0, sc, e.t)) for e in sc.events if isinstance(e, PlantEvent)]

    def compiled():
        return simulate_baseline(sc, p0, TS, n, sensors=NOISY, seed=0)

    def per_sample():
        plant = Heli2DOF(p0, sensors=NOISY, rng=run_streams(0).noise)
        return run_closed_loop(
            plant, _PerSample(quanser_lqri(p0, TS)), n, TS, theta0=THETA_MIN,
            reference=sc.reference_at, disturbance=sc.disturbance_at, plant_changes=changes,
        )  # fmt: skip

    a, b = compiled(), per_sample()
    same = all(getattr(a, f).tobytes() == getattr(b, f).tobytes() for f in a._fields)
    parts = segments(sc, sc.duration)
    rows = segment_metrics(a.t, np.zeros((n, 2)), parts, np.zeros((n, 2)))
    cases = {
        "simulate_baseline (compiled driver)": time_callable(compiled, repeat=repeat, warmup=1),
        "per-sample driver, same controller": time_callable(per_sample, repeat=repeat, warmup=1),
        "with_baseline (simulation + metrics)": time_callable(
            lambda: with_baseline(rows, sc, TS, n, sensors=NOISY, seed=0), repeat=repeat, warmup=1
        ),
        "lqr_gain (numpy Riccati)": time_callable(
            lambda: lqr_gain(from_params(p0)), repeat=10 * repeat, warmup=1
        ),
    }
    if args.json:
        out = {k: v.as_dict() for k, v in cases.items()}
        out["identical"] = same
        print(json.dumps(out))
        return
    print_table(
        f"LQR+I baseline, paper scenario, {n} samples (identical results: {same})",
        ["case", "median", "p10-p90"],
        [[k, format_seconds(v.median), v.spread()] for k, v in cases.items()],
    )


if __name__ == "__main__":
    main()
