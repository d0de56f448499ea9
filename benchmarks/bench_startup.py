"""Start-up as a new user meets it: `evoctl --help`, a cached `evoctl run`, and the first run.

Each case runs the command line in a fresh interpreter (``python -m evoctl``) and times the whole
process (wall clock), which is what the user waits for:

- ``--help``: the CLI's own import cost (the commands import their libraries only when run);
- ``import evoctl.runtime.run``: what a run pays for its libraries before it starts;
- ``run (cached)``: the default ``paper`` scenario in fast mode with the compiled kernels cached,
  split into the run itself (``wall_time_s`` of its JSON summary: the experiment from the
  construction of the loop to the summary) and the rest of the process (interpreter, imports,
  numba's set-up and the first loads of cached kernels that happen before the experiment);
- ``run (first)``: the same with an empty numba cache (``NUMBA_CACHE_DIR`` set to a new folder),
  i.e. what the first run after ``pip install`` costs, and how long after the start the
  "compiling kernels" line appears on stderr. Run once: it is slow by nature.

Usage::

    python benchmarks/bench_startup.py [--repeat N] [--no-first] [--json]

Medians of ``--repeat`` runs (default 5) with the 10th-90th percentile range; the machine's
load average is printed with them, since a loaded host stretches every number here. The
interpreters may write byte code (into a temporary ``PYTHONPYCACHEPREFIX``, whatever
``PYTHONDONTWRITEBYTECODE`` says), as an installed package has it: compiling evoctl's sources at
every start is not what a user waits for.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _harness import format_seconds, print_table, summarize

RUN = ["run", "--scenario", "paper", "--fast", "--seed", "0", "--json"]
LIMITS = {"help": 0.3, "cached": 1.5, "first": 30.0, "notice": 1.0}
"""The goals (s) the start-up is held to: a user's patience, on the project's 2-core host."""


ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _time(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, env=ENV)
    return time.perf_counter() - t0


def _time_run(argv: list[str]) -> tuple[float, float]:
    """Process wall time and the run's own ``wall_time_s`` (s)."""
    t0 = time.perf_counter()
    out = subprocess.run(argv, check=True, capture_output=True, text=True, env=ENV).stdout
    return time.perf_counter() - t0, float(json.loads(out)["wall_time_s"])


def _first_run(argv: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Process wall time of a run with an empty cache, and when its first stderr line came (s)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stderr is not None
    line = proc.stderr.readline()
    t_line = time.perf_counter() - t0
    if "compiling kernels" not in line:
        raise SystemExit(f"the first run's first stderr line is not the compiling notice: {line!r}")
    proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"the first run failed with exit code {proc.returncode}")
    return time.perf_counter() - t0, t_line


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--no-first", action="store_true", help="skip the first-run case")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    py = sys.executable
    rows = []
    results: dict[str, dict[str, float | int]] = {}

    def add(name: str, values: list[float], limit: float | None = None) -> None:
        t = summarize(values)
        results[name] = {**t.as_dict(), "limit_s": limit}
        goal = "-" if limit is None else f"< {format_seconds(limit)}"
        rows.append([name, format_seconds(t.median), t.spread(), str(t.n), goal])

    with tempfile.TemporaryDirectory() as tmp:
        ENV["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pycache")
        # warm the caches (kernels, byte code, the OS's file cache) once, untimed
        subprocess.run(
            [py, "-m", "evoctl", *RUN, "--out", f"{tmp}/warm"],
            check=True,
            capture_output=True,
            env=ENV,
        )
        help_times = [_time([py, "-m", "evoctl", "--help"]) for _ in range(args.repeat)]
        add("evoctl --help", help_times, LIMITS["help"])
        add(
            "import evoctl.runtime.run",
            [_time([py, "-c", "import evoctl.runtime.run"]) for _ in range(args.repeat)],
        )
        runs = [
            _time_run([py, "-m", "evoctl", *RUN, "--out", f"{tmp}/cached-{k}"])
            for k in range(args.repeat)
        ]
        add("evoctl run (cached), process", [p for p, _ in runs], LIMITS["cached"])
        add("  of which the run (wall_time_s)", [w for _, w in runs])
        add("  of which outside the run", [p - w for p, w in runs])
        if not args.no_first:
            env = dict(ENV, NUMBA_CACHE_DIR=str(Path(tmp) / "empty-cache"))
            t_first, t_line = _first_run(
                [py, "-m", "evoctl", *RUN, "--out", f"{tmp}/first"], env=env
            )
            add("evoctl run (first), process", [t_first], LIMITS["first"])
            add("  'compiling kernels' line after", [t_line], LIMITS["notice"])
    load = os.getloadavg()
    if args.json:
        print(json.dumps({"cases": results, "loadavg": load}, indent=2))
        return
    print_table(
        "process wall time of the command line (fresh interpreter each run)",
        ["case", "median", "p10-p90", "runs", "goal"],
        rows,
    )
    print(f"load average while measuring: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


if __name__ == "__main__":
    main()
