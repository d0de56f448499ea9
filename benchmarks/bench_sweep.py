"""Benchmark of campaigns on Dask: throughput, scaling from 1 to N workers, scheduler overhead.

For each worker count, a campaign of ``--cells`` fast-mode runs of a scenario (``paper`` by
default) on a fresh LocalCluster (one single-threaded worker process per worker, as
``evoctl sweep`` makes it). Timed from the first task handed out to the last result written
(cluster start and worker warm-up excluded, reported apart). Reported per case:

- runs per core-minute: cells / (wall x workers / 60 s), and per CPU-minute: 60 s / median
  CPU time of a task (what a cell costs when the cores are shared with other work);
- per cell: median task time (run + metrics + LQR+I baseline) and run time alone (the
  summary's ``wall_time_s``);
- scheduler overhead per cell: (wall x workers - sum of task times) / cells, i.e. every second
  a worker was not inside a task (scheduling, transfer, writing the parts, idle tail);
- efficiency against one worker: throughput(N) / (N x throughput(1));
- a no-op round trip: ``--noop`` empty tasks through the same cluster, wall time per task.

``--profile`` instead runs one fast-mode run under cProfile (after a warm-up run) and prints
where its time goes.

Usage::

    python benchmarks/bench_sweep.py                        # paper, 6 cells, 1 and 2 workers
    python benchmarks/bench_sweep.py --cells 10 --workers 1 2 --no-baseline
    python benchmarks/bench_sweep.py --profile --scenario paper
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


def _noop() -> None:
    return None


def noop_overhead(workers: int, n: int) -> float:
    """Wall time per empty task (s) through a fresh LocalCluster of ``workers`` processes."""
    with connect(workers=workers) as client:
        client.gather([client.submit(_noop, pure=False) for _ in range(10)])  # warm
        t0 = time.perf_counter()
        client.gather([client.submit(_noop, pure=False) for _ in range(n)])
        return (time.perf_counter() - t0) / n


def campaign_case(scenario: str, cells: int, workers: int, baseline: bool) -> dict[str, Any]:
    spec = parse_spec(
        {
            "scenario": scenario,
            "seeds": list(range(cells)),
            "baseline": baseline,
        }
    )
    last: list[Any] = []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = run_campaign(spec, Path(tmp) / "c", workers=workers, on_progress=last.append)
        total = time.perf_counter() - t0
        import pyarrow.parquet as pq

        rows = pq.read_table(Path(tmp) / "c" / "results.parquet").to_pylist()
    wall = last[-1].elapsed_s
    task = [r["wall_time_s"] for r in rows]
    cpu = [r["cpu_time_s"] for r in rows]
    run = [r["run_wall_time_s"] for r in rows if r["run_wall_time_s"] is not None]
    return {
        "workers": workers,
        "cells": cells,
        "failed": result.failed,
        "wall_s": wall,
        "startup_s": total - wall,
        "runs_per_core_minute": cells / (wall * workers / 60.0),
        "task_median_s": statistics.median(task),
        "cpu_median_s": statistics.median(cpu),
        "runs_per_cpu_minute": 60.0 / statistics.median(cpu),
        "run_median_s": statistics.median(run) if run else float("nan"),
        "overhead_per_cell_s": (wall * workers - sum(task)) / cells,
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
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.profile:
        print(profile_run(args.scenario, args.top))
        return
    cases = [
        campaign_case(args.scenario, args.cells, w, not args.no_baseline) for w in args.workers
    ]
    base = next((c for c in cases if c["workers"] == 1), None)
    for c in cases:
        c["efficiency"] = (
            c["runs_per_core_minute"] / base["runs_per_core_minute"] if base else float("nan")
        )
        c["noop_per_task_s"] = noop_overhead(c["workers"], args.noop)
    if args.json:
        print(json.dumps({"load_average": os.getloadavg(), "cases": cases}, indent=2))
        return
    load = os.getloadavg()
    print_table(
        f"evoctl sweep: {args.scenario}, {args.cells} cells per case, "
        f"baseline {'off' if args.no_baseline else 'on'}, {os.cpu_count()} cores, "
        f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}",
        [
            "workers",
            "wall",
            "start-up",
            "runs/core-min",
            "efficiency",
            "task p50",
            "task CPU p50",
            "runs/CPU-min",
            "run p50",
            "overhead/cell",
            "no-op task",
        ],
        [
            [
                str(c["workers"]),
                f"{c['wall_s']:.1f} s",
                f"{c['startup_s']:.1f} s",
                f"{c['runs_per_core_minute']:.1f}",
                f"{100 * c['efficiency']:.0f} %",
                f"{c['task_median_s']:.2f} s",
                f"{c['cpu_median_s']:.2f} s",
                f"{c['runs_per_cpu_minute']:.1f}",
                f"{c['run_median_s']:.2f} s",
                f"{1e3 * c['overhead_per_cell_s']:.0f} ms",
                f"{1e3 * c['noop_per_task_s']:.2f} ms",
            ]
            for c in cases
        ],
    )


if __name__ == "__main__":
    main()
