"""Start-up as a new user meets it: `evoctl --help`, a cached `evoctl run`, and the first run.

Each case runs the command line in a fresh interpreter (``python -m evoctl``) and times the whole
process (wall clock), which is what the user waits for:

- ``--help``: the CLI's own import cost (the commands import their libraries only when run);
- ``import evoctl.runtime.run``: what a run pays for its libraries before it starts;
- ``run (cached)``: the default ``paper`` scenario in fast mode with the compiled kernels cached;
- ``run (first)``: the same with an empty numba cache (``NUMBA_CACHE_DIR`` set to a new folder),
  i.e. what the first run after ``pip install`` costs. Run once: it is slow by nature.

Usage::

    python benchmarks/bench_startup.py [--repeat N] [--no-first] [--json]

Medians of ``--repeat`` runs (default 5) with the 10th-90th percentile range; the machine's
load average is printed with them, since a loaded host stretches every number here.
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


def _time(argv: list[str], env: dict[str, str] | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, env=env)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--no-first", action="store_true", help="skip the first-run case")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    py = sys.executable
    rows = []
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        # warm the cache (and the OS file cache) once, untimed
        subprocess.run(
            [py, "-m", "evoctl", "run", "--json", "--out", f"{tmp}/warm"],
            check=True,
            capture_output=True,
        )
        cases = {
            "evoctl --help": lambda k: _time([py, "-m", "evoctl", "--help"]),
            "import evoctl.runtime.run": lambda k: _time([py, "-c", "import evoctl.runtime.run"]),
            "evoctl run (cached)": lambda k: _time(
                [py, "-m", "evoctl", "run", "--json", "--out", f"{tmp}/cached-{k}"]
            ),
        }
        for name, case in cases.items():
            t = summarize([case(k) for k in range(args.repeat)])
            results[name] = t.as_dict()
            rows.append([name, format_seconds(t.median), t.spread(), str(t.n)])
        if not args.no_first:
            env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "empty-cache"))
            t_first = _time([py, "-m", "evoctl", "run", "--json", "--out", f"{tmp}/first"], env=env)
            results["evoctl run (first)"] = {"median_s": t_first, "n": 1}
            rows.append(["evoctl run (first)", format_seconds(t_first), "-", "1"])
    load = os.getloadavg()
    if args.json:
        print(json.dumps({"cases": results, "loadavg": load}, indent=2))
        return
    print_table(
        "process wall time of the command line (fresh interpreter each run)",
        ["case", "median", "p10-p90", "runs"],
        rows,
    )
    print(f"load average while measuring: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


if __name__ == "__main__":
    main()
