"""Benchmark of the real-time loop: the bare SCHED_FIFO loop (the limit) beside a real-time run.

For each rate, in one invocation and under the same host load, four cases side by side:

- ``bare, FIFO``: a bare periodic loop (no plant, no controller, no recording;
  :func:`evoctl.runtime.realtime.measure_jitter`) under SCHED_FIFO, pinned, memory locked,
  beside one busy genetic-loop process at nice 19 (the learner's load): what this host allows.
- ``run, FIFO``: ``evoctl run --realtime --rt-priority P``
  (:func:`evoctl.runtime.run.run_experiment` in this process) on the simulated helicopter,
  with the learner at a large budget so that it is busy nearly all the time, the recorder
  writing the run directory.
- ``bare, normal`` and ``run, normal``: the same with real-time scheduling off.
- recorder variants of the runs (``--recorder``): ``process`` (what a real-time run does: the
  Arrow writes in a recorder process, a thread of the loop's process hands it the bytes),
  ``thread`` (the Arrow conversion and writes in a thread of the loop's process, sharing its
  interpreter lock and its CPU) and ``deferred`` (no recording work while the loop runs: the
  rows are kept in memory and written after its last step, :class:`DeferredRunWriter`), side
  by side they show what recording costs the loop.

Reported per case: steps, overruns (missed cycles), release jitter p50/p99/max (lateness of the
wake-up after the deadline), the load average at the end, and for runs the learner instances
completed. Also the learner's restart time (kill to "ready" of the new worker, no backoff).

Goals (the issue): 100 Hz: 0 overruns, p99 <= 100 us, max <= 1 ms; 1 kHz: <= 1 overrun per
100,000 steps, p99 <= 50 us.

Usage::

    python benchmarks/bench_loop.py                               # 10 s per case
    python benchmarks/bench_loop.py --duration 120 --rates 100    # 2 minutes at 100 Hz
    python benchmarks/bench_loop.py --duration 60 --rates 1000 --json
    python benchmarks/bench_loop.py --duration 60 --cases run-fifo \
        --recorder process thread deferred
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import print_table  # noqa: E402

import evoctl.runtime.run as run_module  # noqa: E402
from evoctl.record.rundir import RunWriter  # noqa: E402
from evoctl.runtime.learner import LearnerConfig, LearnerProcess, RestartPolicy  # noqa: E402
from evoctl.runtime.realtime import make_background, measure_jitter  # noqa: E402
from evoctl.runtime.run import RunOptions, run_experiment  # noqa: E402
from evoctl.runtime.scenario import load_scenario  # noqa: E402
from evoctl.runtime.window import SharedWindow  # noqa: E402


def _busy_ga(stop: Any) -> None:
    """A CPU-bound genetic loop that never sleeps (the learner's load), until ``stop`` is set."""
    make_background()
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
            _ = sorted(fit.tolist())


def _load() -> float:
    return float(open("/proc/loadavg", encoding="utf-8").read().split()[0])


def bare_case(rate: int, duration: float, priority: int) -> dict[str, Any]:
    """The bare loop beside one busy GA process (spawned first: it cannot inherit FIFO)."""
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    hog = ctx.Process(target=_busy_ga, args=(stop,), daemon=True)
    hog.start()
    try:
        time.sleep(1.0)  # let it get busy
        j = measure_jitter(1.0 / rate, int(duration * rate), priority=priority)
    finally:
        stop.set()
        hog.join(timeout=10)
        if hog.is_alive():
            hog.kill()
    return {
        "case": f"bare, {'FIFO ' + str(j.priority) if j.policy == 'fifo' else 'normal'}",
        "rate_hz": rate,
        "steps": j.periods,
        "overruns": j.late,
        "jitter_p50": j.p50,
        "jitter_p99": j.p99,
        "jitter_max": j.max,
        "instances": None,
        "load": _load(),
    }


class ThreadRunWriter(RunWriter):
    """A :class:`RunWriter` that writes in a thread of this process, also in real time."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **{**kwargs, "process": False})


class DeferredRunWriter(ThreadRunWriter):
    """A :class:`RunWriter` that does no recording work while the loop runs.

    :meth:`append` copies the row into blocks held in memory; the first :meth:`sync` or
    :meth:`close` (after the loop's last step) hands them to the ordinary writer, so the run
    directory and the summary come out as usual. Only the public ``append`` is used.
    """

    _BLOCK = 4096

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._blocks: list[np.ndarray] = []
        self._k = self._BLOCK

    def append(self, row: Any) -> None:
        if self._k == self._BLOCK:
            self._blocks.append(np.empty((self._BLOCK, len(row))))
            self._k = 0
        self._blocks[-1][self._k] = row
        self._k += 1

    def _release(self) -> None:
        blocks, self._blocks = self._blocks, []
        for i, block in enumerate(blocks):
            for row in block[: self._k if i == len(blocks) - 1 else self._BLOCK]:
                super().append(row)
        self._k = self._BLOCK

    def sync(self) -> None:
        self._release()
        super().sync()

    def close(self, summary: dict[str, Any] | None = None) -> None:
        self._release()
        super().close(summary)


RECORDERS: dict[str, type[RunWriter]] = {
    "process": RunWriter,
    "thread": ThreadRunWriter,
    "deferred": DeferredRunWriter,
}


def run_case(
    rate: int, duration: float, priority: int, budget: float, *, recorder: str = "process"
) -> dict[str, Any]:
    """``evoctl run --realtime`` on the simulator with a busy learner.

    ``recorder``: ``process`` (the run's own choice in real time), ``thread`` or ``deferred``.
    """
    writer_class = run_module.RunWriter
    run_module.RunWriter = RECORDERS[recorder]  # type: ignore[misc]
    try:
        with tempfile.TemporaryDirectory() as tmp:
            summary = run_experiment(
                RunOptions(
                    scenario=load_scenario("paper"),
                    out=Path(tmp) / "run",
                    mode="realtime",
                    duration=duration,
                    Ts=1.0 / rate,
                    learner=LearnerConfig(budget_scale=budget),
                    rt_priority=priority,
                )
            )
    finally:
        run_module.RunWriter = writer_class  # type: ignore[misc]
    loop, rt = summary["loop"], summary["rt"]
    sched = "FIFO " + str(rt["priority"]) if rt["policy"] == "fifo" else "normal"
    return {
        "case": f"run, {sched}, rec {recorder}",
        "rate_hz": rate,
        "steps": loop["steps"],
        "overruns": loop["overruns"],
        "jitter_p50": loop["details"]["jitter_p50"],
        "jitter_p99": loop["jitter_p99"],
        "jitter_max": loop["jitter_max"],
        "instances": len(summary["instances"]),
        "load": _load(),
        "rt": rt,
    }


def restart_times(n: int) -> list[float]:
    """Seconds from a killed worker to its replacement's "ready" (no backoff), ``n`` times."""
    win = SharedWindow.create(1000)
    proc = LearnerProcess(
        LearnerConfig(),
        window_name=win.name,
        seed=0,
        policy=RestartPolicy(backoff=0.0, max_restarts=n),
    )
    try:
        proc.start()
        for _ in range(n):
            proc.kill()
            assert proc.watch(time.monotonic()) is not None
            deadline = time.monotonic() + 120.0
            while len(proc.restart_times) < proc.restarts and time.monotonic() < deadline:
                proc.poll()
                proc._take_ready()
                time.sleep(0.005)
        return list(proc.restart_times)
    finally:
        proc.stop()
        win.close()
        win.unlink()


CASES = ("bare-fifo", "run-fifo", "bare-normal", "run-normal")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per case")
    ap.add_argument("--rates", type=int, nargs="+", default=[100, 1000])
    ap.add_argument("--priority", type=int, default=80, help="SCHED_FIFO priority")
    ap.add_argument("--budget", type=float, default=20.0, help="learner budget scale (busy)")
    ap.add_argument("--restarts", type=int, default=5, help="learner restarts to time")
    ap.add_argument(
        "--cases",
        nargs="+",
        choices=CASES,
        default=list(CASES),
        help="which cases to run (in this order per rate)",
    )
    ap.add_argument(
        "--recorder",
        nargs="+",
        choices=tuple(RECORDERS),
        default=["process"],
        help="how runs record: a recorder process, a thread, or deferred to the end (side by side)",
    )
    ap.add_argument("--repeat", type=int, default=1, help="repetitions of the whole set")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = ap.parse_args()
    load0 = open("/proc/loadavg", encoding="utf-8").read().split()[:3]
    results = []
    for repetition in range(args.repeat):  # the cases alternate: the host's load weighs on all
        for rate in args.rates:
            for case in args.cases:
                kind, sched = case.split("-")
                priority = args.priority if sched == "fifo" else 0
                if kind == "bare":
                    batch = [bare_case(rate, args.duration, priority)]
                else:
                    batch = [
                        run_case(rate, args.duration, priority, args.budget, recorder=rec)
                        for rec in args.recorder
                    ]
                for r in batch:
                    r["repetition"] = repetition + 1
                results += batch
    restarts = restart_times(args.restarts) if args.restarts else []
    if args.json:
        print(json.dumps({"load_start": load0, "cases": results, "restart_times_s": restarts}))
        return

    def us(x: float) -> str:
        return f"{x * 1e6:.0f}"

    print(f"load average at the start: {load0}")
    rows = [
        [
            f"{r['rate_hz']} Hz",
            r["case"],
            str(r["repetition"]),
            str(r["steps"]),
            str(r["overruns"]),
            us(r["jitter_p50"]),
            us(r["jitter_p99"]),
            us(r["jitter_max"]),
            "-" if r["instances"] is None else str(r["instances"]),
            f"{r['load']:.1f}",
        ]
        for r in results
    ]
    print_table(
        f"Real-time loop, {args.duration:g} s per case, learner budget x{args.budget:g}",
        ["rate", "case", "#", "steps", "overruns", "p50 us", "p99 us", "max us", "instances"]
        + ["load"],
        rows,
    )
    if restarts:
        print(
            f"learner restart (kill to ready, no backoff): median {np.median(restarts):.2f} s, "
            f"max {max(restarts):.2f} s over {len(restarts)}"
        )


if __name__ == "__main__":
    main()
