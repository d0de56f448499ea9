"""Benchmark: where a fast-mode run and a campaign cell spend their CPU outside the genetic loops.

Each item is a function of the run (or of a campaign cell) wrapped by a timer that adds up the
calling thread's CPU time (``time.thread_time``) over its calls; an item's time includes the
items it calls (``events`` inside ``instance records``, the ``summary`` parts inside
``summary``). The genetic loops are the learner's ``answer``. ``other`` is the run's CPU time
minus the genetic loops and the top-level items (chunk kernel and its bookkeeping, scenario
events, the main loop itself). The numbers are medians of ``--repeat`` warm runs (one warm-up
run first: compiled kernels loaded). Each run simulates its LQR+I baseline: the cache that
lets a campaign's cells share one (:func:`evoctl.runtime.baseline.with_baseline`) is emptied
before each.

``--cells`` times a campaign cell instead of a bare run (:func:`evoctl.campaign.task.run_cell`
on the first units of ``benchmarks/units200.toml``): the cell's CPU time, the run inside it, the
row's metrics (from the run's summary; an older tree reads them back from the run directory),
and the rest (scratch directory, removal).

``--against SRC`` runs the same in a worker process per tree (this tree's ``src`` and another
checkout's), alternating, so that both see the same host load.

Usage::

    python benchmarks/bench_runcost.py --repeat 5 --seed 1
    python benchmarks/bench_runcost.py --repeat 5 --seed 1 --against /tmp/base/src
    python benchmarks/bench_runcost.py --cells --repeat 5 --against /tmp/base/src
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

# (label, module, attribute path); items missing in a tree are left out of its column
ITEMS: list[tuple[str, str, str]] = [
    ("genetic loops", "evoctl.runtime.learner", "Learner.answer"),
    ("set-up (incl. start tuning)", "evoctl.runtime.run", "_Experiment.__init__"),
    ("readiness", "evoctl.runtime.run", "_Experiment._window_ready"),
    ("instance records", "evoctl.runtime.run", "_Experiment._instance_record"),
    ("events (JSON + write)", "evoctl.record.rundir", "RunWriter.event"),
    ("samples (Arrow + write)", "evoctl.record.rundir", "RunWriter.append_rows"),
    ("window push", "evoctl.runtime.window", "SharedWindow.push_sample_rows"),
    ("supervisor rows", "evoctl.runtime.supervisor", "Supervisor.on_rows"),
    ("chunk kernel", "evoctl.runtime.fastpath", "ChunkRunner.compute"),
    ("summary", "evoctl.runtime.run", "_Experiment._summary"),
    ("  read samples", "evoctl.runtime.run", "read_samples"),
    ("  kept columns", "evoctl.record.rundir", "RunWriter.kept"),
    ("  LQR+I baseline", "evoctl.runtime.run", "with_baseline"),
    ("  segment metrics", "evoctl.runtime.run", "segment_metrics"),
    ("  adaptation latency", "evoctl.runtime.run", "adaptation_latencies"),
    ("close (summary.json)", "evoctl.record.rundir", "RunWriter.close"),
]
TOP = {
    "set-up (incl. start tuning)",
    "readiness",
    "instance records",
    "samples (Arrow + write)",
    "window push",
    "supervisor rows",
    "chunk kernel",
    "summary",
    "close (summary.json)",
}
CELL_ITEMS: list[tuple[str, str, str]] = [
    ("run", "evoctl.runtime.run", "run_experiment"),
    ("metrics", "evoctl.campaign.task", "_metrics"),
]


def _wrap(items: list[tuple[str, str, str]], spent: dict[str, float]) -> None:
    """Replace each item by a timer adding the thread's CPU time of its calls to ``spent``."""
    for label, module_name, path in items:
        owner: Any = importlib.import_module(module_name)
        *parents, name = path.split(".")
        for p in parents:
            owner = getattr(owner, p, None)
        if owner is None or not hasattr(owner, name):
            continue
        fn = getattr(owner, name)
        spent[label] = 0.0

        def make(fn: Callable[..., Any], label: str) -> Callable[..., Any]:
            def timed(*args: Any, **kwargs: Any) -> Any:
                c = time.thread_time()
                try:
                    return fn(*args, **kwargs)
                finally:
                    spent[label] += time.thread_time() - c

            return timed

        setattr(owner, name, make(fn, label))


def _forget_baselines() -> None:
    """Empty the LQR+I baseline's cache (trees that have one): each run pays for its own."""
    from evoctl.runtime import baseline

    cache = getattr(baseline, "_CACHE", None)
    if cache is not None:
        cache.clear()


def _one_run(scenario: str, seed: int, where: Path, spent: dict[str, float]) -> dict[str, float]:
    from evoctl.runtime.run import RunOptions, run_experiment
    from evoctl.runtime.scenario import load_scenario

    for k in spent:
        spent[k] = 0.0
    _forget_baselines()
    out = where / "run"
    c = time.thread_time()
    summary = run_experiment(
        RunOptions(scenario=load_scenario(scenario), mode="fast", seed=seed, out=out)
    )
    total = time.thread_time() - c
    shutil.rmtree(out)
    result = {"run CPU": total, "run compute (wall_time_s)": float(summary["wall_time_s"])}
    result.update(spent)
    result["other"] = (
        total - spent.get("genetic loops", 0.0) - sum(v for k, v in spent.items() if k in TOP)
    )
    result["outside genetic loops"] = total - spent.get("genetic loops", 0.0)
    return result


def _one_cell(index: int, spent: dict[str, float]) -> dict[str, float]:
    from evoctl.campaign.spec import load_spec
    from evoctl.campaign.task import run_cell

    spec = load_spec(Path(__file__).resolve().parent / "units200.toml")
    cell = spec.cells()[index]
    for k in spent:
        spent[k] = 0.0
    _forget_baselines()
    c = time.thread_time()
    row = run_cell(cell)
    total = time.thread_time() - c
    if row["status"] == "error":
        raise RuntimeError(row["error"])
    result = {"cell CPU": total}
    result.update(spent)
    result["rest of the cell"] = total - spent.get("run", 0.0) - spent.get("metrics", 0.0)
    return result


def _worker(args: argparse.Namespace) -> int:
    """Answer one JSON line of item times per line read (``run`` or ``cell N``)."""
    spent: dict[str, float] = {}
    _wrap(CELL_ITEMS if args.cells else ITEMS, spent)
    with tempfile.TemporaryDirectory(dir="/dev/shm" if os.path.isdir("/dev/shm") else None) as d:
        for line in sys.stdin:
            if args.cells:
                answer = _one_cell(int(line.split()[1]), spent)
            else:
                answer = _one_run(args.scenario, args.seed, Path(d), spent)
            print(json.dumps(answer), flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--cells", action="store_true", help="time campaign cells")
    parser.add_argument("--against", metavar="SRC", help="another checkout's src folder")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return _worker(args)
    here = Path(__file__).resolve()
    trees = {"this tree": str(here.parents[1] / "src")}
    if args.against:
        trees["other tree"] = str(Path(args.against).resolve())
    procs = {}
    for label, src in trees.items():
        cmd = [sys.executable, str(here), "--worker", "--scenario", args.scenario]
        cmd += ["--seed", str(args.seed)] + (["--cells"] if args.cells else [])
        procs[label] = subprocess.Popen(
            cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONPATH": src},
        )
    runs: dict[str, list[dict[str, float]]] = {label: [] for label in trees}

    def ask(label: str, i: int) -> dict[str, float]:
        p = procs[label]
        assert p.stdin is not None and p.stdout is not None
        p.stdin.write(f"cell {i}\n" if args.cells else "run\n")
        p.stdin.flush()
        return dict(json.loads(p.stdout.readline()))

    load0 = os.getloadavg()[0]
    try:
        for label in trees:
            ask(label, 0)  # warm-up: kernels loaded
        for i in range(args.repeat):
            for label in trees:
                runs[label].append(ask(label, 1 + i))
    finally:
        for p in procs.values():
            assert p.stdin is not None
            p.stdin.close()
            p.wait(timeout=60)
    load1 = os.getloadavg()[0]
    keys: list[str] = []
    for label in trees:
        for r in runs[label]:
            keys += [k for k in r if k not in keys]
    table = {
        label: {k: statistics.median(r[k] for r in runs[label] if k in r) for k in keys
                if any(k in r for r in runs[label])}
        for label in trees
    }  # fmt: skip
    if args.json:
        print(json.dumps({"trees": trees, "load": [load0, load1], "median_s": table}, indent=2))
        return 0
    what = "campaign cell (units200.toml)" if args.cells else f"fast {args.scenario!r} run"
    print(f"{what}, median CPU of {args.repeat} warm runs per tree, alternating; "
          f"1-min load {load0:.2f} -> {load1:.2f}")  # fmt: skip
    print(f"{'item':34s}" + "".join(f"{label:>14s}" for label in trees))
    for k in keys:
        cells = [table[label].get(k) for label in trees]
        print(f"{k:34s}" + "".join(f"{'-':>14s}" if v is None else f"{v * 1e3:11.1f} ms"
                                   for v in cells))  # fmt: skip
    for label, src in trees.items():
        print(f"{label}: {src}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
