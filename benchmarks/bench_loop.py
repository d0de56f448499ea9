"""Benchmark of the real-time control loop: deadline statistics at 100 Hz and 1 kHz.

Runs :class:`evoctl.runtime.loop.ControlLoop` on the wall clock
(:class:`evoctl.clock.MonotonicClock`) against the simulated helicopter
(:class:`evoctl.io.simulated.SimulatedIO`) with the PID
(:class:`evoctl.control.pid.DecoupledPID`, fallback gains, hover set point) and the per-step
recording a run does: the sample goes into the shared-memory window and the run directory
(Arrow IPC stream flushed once per second). Optionally a busy background process runs a
CPU-bound genetic loop (a numpy GA on a quadratic: selection, crossover, mutation, evaluation)
flat out, as the learner does during a run.

Reported per case: steps, overruns (missed cycles), period p50, release jitter p50/p99/max,
and the per-phase execution times (read, compute, write). The last column is a host baseline
taken right after each case under the same load: the jitter of a bare ``sleep_until`` loop
(no plant, no PID, no recording), a poor man's cyclictest, which tells the host's share of the
jitter from the software's. Goals (docs/safety.md, G1, and the
issue): 100 Hz: 0 overruns, p99 jitter <= 200 us; 1 kHz: p99 <= 100 us, <= 1 overrun per
100,000 steps.

Usage::

    python benchmarks/bench_loop.py                       # 10 s per case, 4 cases
    python benchmarks/bench_loop.py --duration 120        # the issue's measurement
    python benchmarks/bench_loop.py --rates 1000 --busy only --fifo --pin
    python benchmarks/bench_loop.py --json

``--fifo`` asks for SCHED_FIFO priority 50 (needs the privilege; a warning otherwise) and
``--pin`` puts the loop on the last CPU and the busy process on the others. Caution: a
SCHED_FIFO process that spins (the hybrid sleep) can starve everything else on its CPU; on a
small virtual machine this made the whole machine unresponsive for minutes.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import print_table  # noqa: E402

from evoctl.clock import MonotonicClock  # noqa: E402
from evoctl.control.pid import DecoupledPID  # noqa: E402
from evoctl.control.tune import FALLBACK_GAINS  # noqa: E402
from evoctl.io.simulated import SimulatedIO  # noqa: E402
from evoctl.plants.heli2dof import Heli2DOF  # noqa: E402
from evoctl.record.rundir import RunWriter  # noqa: E402
from evoctl.runtime.loop import ControlLoop  # noqa: E402
from evoctl.runtime.window import SharedWindow  # noqa: E402


def _busy_ga(stop: Any, cpus: list[int] | None) -> None:
    """A CPU-bound genetic loop that never sleeps (the learner's load), until ``stop`` is set."""
    if cpus:
        os.sched_setaffinity(0, cpus)
    rng = np.random.default_rng(0)
    pop = rng.normal(size=(200, 12))
    parent = os.getppid()
    while not stop.is_set() and os.getppid() == parent:  # also stop if the benchmark died
        for _ in range(20):
            fit = np.sum((pop - 0.5) ** 2, axis=1) + 0.1 * np.sum(np.cos(5 * pop), axis=1)
            i, j = rng.integers(0, len(pop), size=(2, len(pop)))
            parents = np.where((fit[i] < fit[j])[:, None], pop[i], pop[j])
            mates = parents[rng.permutation(len(pop))]
            alpha = rng.random(size=pop.shape)
            pop = alpha * parents + (1 - alpha) * mates
            pop += rng.normal(scale=0.05, size=pop.shape) * (rng.random(pop.shape) < 0.1)
            # some pure-Python work too, as an engine's bookkeeping would do
            _ = sorted(fit.tolist())


def host_baseline(rate: int, duration: float) -> dict[str, float]:
    """Release jitter of a bare ``sleep_until`` loop (no plant, no PID): the host's share."""
    clock = MonotonicClock()
    ts = 1.0 / rate
    n = int(duration * rate)
    jit = np.empty(n)
    t0 = clock.now() + ts
    k = 0
    for i in range(n):
        t = t0 + k * ts
        clock.sleep_until(t)
        jit[i] = clock.now() - t
        k += 1
        late = clock.now() - (t0 + k * ts)
        if late > 0:
            k += int(np.ceil(late / ts))
    return {
        "p50": float(np.percentile(jit, 50)),
        "p99": float(np.percentile(jit, 99)),
        "max": float(jit.max()),
    }


def run_case(rate: int, duration: float, busy: bool, fifo: bool, pin: bool) -> dict[str, Any]:
    ts = 1.0 / rate
    ncpu = os.cpu_count() or 1
    loop_cpu = [ncpu - 1] if pin and ncpu > 1 else None
    busy_cpus = list(range(ncpu - 1)) if pin and ncpu > 1 else None
    stop = mp.get_context("fork").Event()
    proc = None
    if busy:
        proc = mp.get_context("fork").Process(target=_busy_ga, args=(stop, busy_cpus), daemon=True)
        proc.start()
    old_aff = os.sched_getaffinity(0)
    fifo_ok = False
    try:
        if loop_cpu:
            os.sched_setaffinity(0, loop_cpu)
        if fifo:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
                fifo_ok = True
            except (PermissionError, OSError) as exc:
                print(
                    f"warning: SCHED_FIFO refused ({exc}); running at normal priority",
                    file=sys.stderr,
                )
        clock = MonotonicClock()
        plant = Heli2DOF(dt=min(1e-3, ts))
        io = SimulatedIO(plant, clock, ts=ts)
        pid = DecoupledPID(FALLBACK_GAINS, ts)
        window = SharedWindow.create(1000)
        with tempfile.TemporaryDirectory() as tmp:
            writer = RunWriter(Path(tmp) / "run", config={"bench": True}, Ts=ts)

            def hook(row: np.ndarray) -> None:
                window.push_sample_row(row)
                writer.append(row)

            loop = ControlLoop(
                io, pid, clock, Ts=ts, hook=hook, stats_capacity=int(duration * rate) + 16
            )
            # warm-up: compile and touch everything once, then measure from a fresh loop
            loop.run(n_steps=min(200, rate))
            loop.stop()
            io = SimulatedIO(plant, clock, ts=ts)
            loop = ControlLoop(
                io, pid, clock, Ts=ts, hook=hook, stats_capacity=int(duration * rate) + 16
            )
            stats = loop.run(until=duration)
            loop.stop()
            writer.close({"loop": stats.as_dict()})
        window.close()
        window.unlink()
    finally:
        if fifo_ok:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.sched_setaffinity(0, old_aff)
        stop.set()
        if proc is not None:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.kill()
    d = stats.as_dict()
    base = host_baseline(rate, min(duration, 5.0))
    d.update(host_jitter_p99=base["p99"], host_jitter_max=base["max"])
    d.update(rate_hz=rate, duration_s=duration, busy=busy, fifo=fifo_ok, pinned=bool(loop_cpu))
    return d


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per case")
    ap.add_argument("--rates", type=int, nargs="+", default=[100, 1000])
    ap.add_argument("--busy", choices=["both", "only", "off"], default="both")
    ap.add_argument("--fifo", action="store_true", help="SCHED_FIFO priority 50 if permitted")
    ap.add_argument("--pin", action="store_true", help="pin the loop and the busy process")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = ap.parse_args()
    busy_opts = {"both": [False, True], "only": [True], "off": [False]}[args.busy]
    results = [
        run_case(rate, args.duration, busy, args.fifo, args.pin)
        for rate in args.rates
        for busy in busy_opts
    ]
    if args.json:
        print(json.dumps({"cases": results}))
        return

    def us(x: float) -> str:
        return f"{x * 1e6:.0f}"

    rows = [
        [
            f"{r['rate_hz']} Hz",
            "busy GA" if r["busy"] else "idle",
            str(r["steps"]),
            str(r["overruns"]),
            f"{r['period_p50'] * 1e3:.3f}",
            us(r["jitter_p50"]),
            us(r["jitter_p99"]),
            us(r["jitter_max"]),
            us(r["read_p50"]) + "/" + us(r["read_max"]),
            us(r["compute_p50"]) + "/" + us(r["compute_max"]),
            us(r["write_p50"]) + "/" + us(r["write_max"]),
            us(r["host_jitter_p99"]) + "/" + us(r["host_jitter_max"]),
        ]
        for r in results
    ]
    print_table(
        f"Control loop on the wall clock, {args.duration:g} s per case"
        + (" (SCHED_FIFO)" if args.fifo else "")
        + (" (pinned)" if args.pin else ""),
        [
            "rate",
            "load",
            "steps",
            "overruns",
            "period p50 ms",
            "jitter p50 us",
            "p99 us",
            "max us",
            "read p50/max us",
            "compute p50/max us",
            "write p50/max us",
            "bare sleep p99/max us",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
