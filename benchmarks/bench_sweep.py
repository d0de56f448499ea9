"""Benchmark of campaigns on Dask: throughput, scaling from 1 to N workers, scheduler overhead.

For each worker count, a campaign of ``--cells`` fast-mode runs of a scenario (``paper`` by
default) on a fresh LocalCluster (one single-threaded worker process per worker, as
``evoctl sweep`` makes it). Timed from the first task handed out to the last result written
(cluster start excluded, reported apart). The local workers are forked from one warmed server
(:mod:`evoctl.campaign.forkserver`), started once before the first case and timed apart (its
imports and warm-up run). Reported per case:

- runs per core-minute: cells / (wall x workers / 60 s), and per CPU-minute: 60 s / median
  CPU time of a task (what a cell costs when the cores are shared with other work);
- per cell: median task time (run + metrics + LQR+I baseline) and run time alone (the
  summary's ``wall_time_s``);
- scheduler overhead per cell: (wall x workers - sum of task times) / cells, i.e. every second
  a worker was not inside a task (scheduling, transfer, writing the parts, idle tail);
- where the workers' time went, from Dask's task stream: ``busy`` (share of workers x wall
  inside a cell), ``head`` (before a worker's first cell), ``gaps`` per cell (between cells)
  and ``tail`` (after a worker's last cell while another runs: stragglers);
- efficiency against one worker: throughput(N) / (N x throughput(1)), the one-worker
  throughput the median of its rounds; without and with the start-up (the cluster's start:
  scheduler, nannies, workers forked from the running server);
- the 1-minute load average at the end of each case: the host may be shared, so ``--repeat``
  alternates the worker counts;
- a no-op round trip: ``--noop`` empty tasks through the same cluster, wall time per task.

``--profile`` instead runs one fast-mode run under cProfile (after a warm-up run) and prints
where its time goes.

Usage::

    python benchmarks/bench_sweep.py                        # paper, 6 cells, 1 and 2 workers
    python benchmarks/bench_sweep.py --cells 10 --workers 1 2 --no-baseline
    python benchmarks/bench_sweep.py --profile --scenario paper
    python benchmarks/bench_sweep.py --cells 20 --repeat 3
    python benchmarks/bench_sweep.py --json
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import print_table  # noqa: E402

from evoctl.campaign import parse_spec, run_campaign  # noqa: E402
from evoctl.campaign.driver import connect  # noqa: E402
from evoctl.campaign.forkserver import METHOD, start_worker_server  # noqa: E402


def _noop() -> None:
    return None


def noop_overhead(workers: int, n: int) -> float:
    """Wall time per empty task (s) through a fresh LocalCluster of ``workers`` processes."""
    with connect(workers=workers) as client:
        client.gather([client.submit(_noop, pure=False) for _ in range(10)])  # warm
        t0 = time.perf_counter()
        client.gather([client.submit(_noop, pure=False) for _ in range(n)])
        return (time.perf_counter() - t0) / n


def _timeline(stream: list[dict[str, Any]], t0: float, t1: float, workers: int) -> dict[str, float]:
    """Split the workers' time between ``t0`` and ``t1`` (s, epoch) by the Dask task stream.

    ``busy``: inside a cell; ``head``: before a worker's first cell; ``gaps``: between its cells
    (scheduling, transfer, the driver writing parts); ``tail``: after its last cell while
    another still runs (stragglers). Each is a sum over the workers (s).
    """
    spans: dict[str, list[tuple[float, float]]] = {}
    for task in stream:
        for ss in task.get("startstops", ()):
            if ss.get("action") == "compute":
                spans.setdefault(str(task["worker"]), []).append((ss["start"], ss["stop"]))
    out = {"busy": 0.0, "head": 0.0, "gaps": 0.0, "tail": 0.0}
    for sp in spans.values():
        sp.sort()
        busy = sum(b - a for a, b in sp)
        out["busy"] += busy
        out["head"] += max(sp[0][0] - t0, 0.0)
        out["tail"] += max(t1 - sp[-1][1], 0.0)
        out["gaps"] += max(sp[-1][1] - sp[0][0] - busy, 0.0)
    out["head"] += (workers - len(spans)) * (t1 - t0)  # a worker that got no cell
    return out


def server_start() -> float:
    """Start the local workers' server and wait until it forks (s): its imports and warm-up."""
    import multiprocessing

    t0 = time.perf_counter()
    start_worker_server()
    child = multiprocessing.get_context(METHOD).Process(target=int)
    child.start()  # served once the server has imported and warmed up
    child.join()
    return time.perf_counter() - t0


def campaign_case(scenario: str, cells: int, workers: int, baseline: bool) -> dict[str, Any]:
    """One campaign of ``cells`` seeds on a fresh LocalCluster; its times (module doc)."""
    from distributed import get_task_stream

    spec = parse_spec(
        {
            "scenario": scenario,
            "seeds": list(range(cells)),
            "baseline": baseline,
        }
    )
    with tempfile.TemporaryDirectory() as tmp:
        t_start = time.perf_counter()
        with connect(workers=workers) as client:
            startup = time.perf_counter() - t_start
            with get_task_stream(client) as ts:
                e0 = time.time()
                w0 = time.perf_counter()
                result = run_campaign(spec, Path(tmp) / "c", client=client)
                wall = time.perf_counter() - w0
                e1 = time.time()
            stream = ts.data
        import pyarrow.parquet as pq

        rows = pq.read_table(Path(tmp) / "c" / "results.parquet").to_pylist()
    parts = _timeline(stream, e0, e1, workers)
    task = [r["wall_time_s"] for r in rows]
    cpu = [r["cpu_time_s"] for r in rows]
    run = [r["run_wall_time_s"] for r in rows if r["run_wall_time_s"] is not None]
    return {
        "workers": workers,
        "cells": cells,
        "failed": result.failed,
        "wall_s": wall,
        "startup_s": startup,
        "load_1min": os.getloadavg()[0],
        "runs_per_core_minute": cells / (wall * workers / 60.0),
        "runs_per_core_minute_with_startup": cells / ((wall + startup) * workers / 60.0),
        "task_median_s": statistics.median(task),
        "task_first_s": max(task),
        "cpu_median_s": statistics.median(cpu),
        "runs_per_cpu_minute": 60.0 / statistics.median(cpu),
        "run_median_s": statistics.median(run) if run else float("nan"),
        "overhead_per_cell_s": (wall * workers - sum(task)) / cells,
        "busy_share": parts["busy"] / (wall * workers),
        "head_per_worker_s": parts["head"] / workers,
        "gaps_per_cell_s": parts["gaps"] / cells,
        "tail_per_worker_s": parts["tail"] / workers,
    }


def profile_run(scenario: str, top: int) -> str:
    from evoctl.runtime.run import RunOptions, run_experiment
    from evoctl.runtime.scenario import load_scenario

    sc = load_scenario(scenario)
    with tempfile.TemporaryDirectory() as tmp:
        run_experiment(RunOptions(scenario=sc, out=Path(tmp) / "warm", seed=1))
        prof = cProfile.Profile()
        t0 = time.perf_counter()
        prof.enable()
        run_experiment(RunOptions(scenario=sc, out=Path(tmp) / "run", seed=0))
        prof.disable()
        wall = time.perf_counter() - t0
    out = io.StringIO()
    out.write(f"fast {scenario} run under cProfile: {wall:.3f} s\n")
    st = pstats.Stats(prof, stream=out)
    st.sort_stats("tottime").print_stats(top)
    st.sort_stats("cumulative").print_stats(top)
    return out.getvalue()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--cells", type=int, default=6, help="cells per worker count")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--no-baseline", action="store_true", help="skip the LQR+I baseline")
    ap.add_argument("--noop", type=int, default=200, help="empty tasks for the round trip")
    ap.add_argument("--repeat", type=int, default=1, help="rounds of the worker counts")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.profile:
        print(profile_run(args.scenario, args.top))
        return
    server_s = server_start()
    cases = []
    for _ in range(args.repeat):  # alternate the worker counts: the host's load drifts
        for w in args.workers:
            cases.append(campaign_case(args.scenario, args.cells, w, not args.no_baseline))
    base = (
        statistics.median(c["runs_per_core_minute"] for c in cases if c["workers"] == 1)
        if any(c["workers"] == 1 for c in cases)
        else float("nan")
    )
    base_s = (
        statistics.median(
            c["runs_per_core_minute_with_startup"] for c in cases if c["workers"] == 1
        )
        if any(c["workers"] == 1 for c in cases)
        else float("nan")
    )
    for c in cases:
        c["efficiency"] = c["runs_per_core_minute"] / base
        c["efficiency_with_startup"] = c["runs_per_core_minute_with_startup"] / base_s
    if args.noop:
        for w in args.workers:
            per_task = noop_overhead(w, args.noop)
            for c in cases:
                if c["workers"] == w:
                    c["noop_per_task_s"] = per_task
    if args.json:
        doc = {"load_average": os.getloadavg(), "server_start_s": server_s, "cases": cases}
        print(json.dumps(doc, indent=2))
        return
    print_table(
        f"evoctl sweep: {args.scenario}, {args.cells} cells per case, "
        f"baseline {'off' if args.no_baseline else 'on'}, {os.cpu_count()} cores, "
        f"workers' server start {server_s:.1f} s",
        [
            "workers",
            "load",
            "start-up",
            "wall",
            "runs/core-min",
            "eff.",
            "eff. w/ start",
            "task p50",
            "task max",
            "busy",
            "head/worker",
            "gaps/cell",
            "tail/worker",
            "overhead/cell",
            "no-op task",
        ],
        [
            [
                str(c["workers"]),
                f"{c['load_1min']:.1f}",
                f"{c['startup_s']:.1f} s",
                f"{c['wall_s']:.1f} s",
                f"{c['runs_per_core_minute']:.1f}",
                f"{100 * c['efficiency']:.0f} %",
                f"{100 * c['efficiency_with_startup']:.0f} %",
                f"{c['task_median_s']:.2f} s",
                f"{c['task_first_s']:.2f} s",
                f"{100 * c['busy_share']:.1f} %",
                f"{c['head_per_worker_s']:.2f} s",
                f"{1e3 * c['gaps_per_cell_s']:.0f} ms",
                f"{c['tail_per_worker_s']:.2f} s",
                f"{1e3 * c['overhead_per_cell_s']:.0f} ms",
                f"{1e3 * c.get('noop_per_task_s', float('nan')):.2f} ms",
            ]
            for c in cases
        ],
    )


if __name__ == "__main__":
    main()
