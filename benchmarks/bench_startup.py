"""Start-up as a new user meets it: `evoctl --help`, a cached `evoctl run`, and the first run.

Each case runs the command line in a fresh interpreter (``python -m evoctl``) and times the whole
process (wall clock), which is what the user waits for:

- ``--help``: the CLI's own import cost (the commands import their libraries only when run);
- ``import evoctl.runtime.run``: what a run pays for its libraries before it starts;
- ``run (cached)``: the default ``paper`` scenario in fast mode with the compiled kernels cached,
  split into the run itself (``wall_time_s`` of its JSON summary: the experiment from the
  construction of the loop to the summary) and the rest of the process (interpreter, imports,
  numba's set-up and the loads of cached kernels that happen before the experiment);
- ``run (first)``: the same with an empty numba cache (``NUMBA_CACHE_DIR`` set to a new folder),
  i.e. what the first run after ``pip install`` costs, and how long after the start the
  "compiling kernels" line appears on stderr. Slow by nature: ``--first-repeat`` runs (default 1).

Side by side: every case runs for this checkout's sources and for the trees given with
``--peer`` (a ``src`` folder, put first on ``PYTHONPATH``), alternating between the trees run by
run, so that a change in the host's load hits all of them alike.

Usage::

    python benchmarks/bench_startup.py [--repeat N] [--peer PATH/src ...] [--no-first]
                                       [--first-repeat N] [--json]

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

HERE = Path(__file__).resolve().parent.parent / "src"


def _env(src: Path, **extra: str) -> dict[str, str]:
    """The environment of a command of the tree ``src``: its sources first, byte code allowed."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONDONTWRITEBYTECODE",)}
    env["PYTHONPATH"] = os.pathsep.join([str(src), *filter(None, [env.get("PYTHONPATH")])])
    env.update(extra)
    return env


def _time(argv: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, env=env)
    return time.perf_counter() - t0


def _time_run(argv: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Process wall time and the run's own ``wall_time_s`` (s)."""
    t0 = time.perf_counter()
    out = subprocess.run(argv, check=True, capture_output=True, text=True, env=env).stdout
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
    parser.add_argument(
        "--peer",
        action="append",
        default=[],
        metavar="SRC",
        help="another tree's src folder to measure beside this one (repeatable)",
    )
    parser.add_argument("--no-first", action="store_true", help="skip the first-run case")
    parser.add_argument("--first-repeat", type=int, default=1)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    py = sys.executable
    trees = {"this": HERE, **{f"peer {k + 1}": Path(p).resolve() for k, p in enumerate(args.peer)}}
    samples: dict[tuple[str, str], list[float]] = {}

    def record(case: str, tree: str, value: float) -> None:
        samples.setdefault((case, tree), []).append(value)

    with tempfile.TemporaryDirectory() as tmp:
        envs = {
            name: _env(src, PYTHONPYCACHEPREFIX=str(Path(tmp) / f"pycache-{k}"))
            for k, (name, src) in enumerate(trees.items())
        }
        for name, env in envs.items():  # warm kernels, byte code, the OS's file cache: untimed
            warm = [py, "-m", "evoctl", *RUN, "--out", f"{tmp}/warm-{name}"]
            subprocess.run(warm, check=True, capture_output=True, env=env)
        for k in range(args.repeat):
            order = list(envs.items())
            if k % 2:
                order.reverse()
            for name, env in order:
                record("evoctl --help", name, _time([py, "-m", "evoctl", "--help"], env))
                record(
                    "import evoctl.runtime.run",
                    name,
                    _time([py, "-c", "import evoctl.runtime.run"], env),
                )
                p, w = _time_run(
                    [py, "-m", "evoctl", *RUN, "--out", f"{tmp}/cached-{name}-{k}"], env
                )
                record("evoctl run (cached), process", name, p)
                record("  of which the run (wall_time_s)", name, w)
                record("  of which outside the run", name, p - w)
        if not args.no_first:
            for k in range(args.first_repeat):
                order = list(envs.items())
                if k % 2:
                    order.reverse()
                for name, env in order:
                    fresh = dict(env, NUMBA_CACHE_DIR=str(Path(tmp) / f"empty-{name}-{k}"))
                    argv = [py, "-m", "evoctl", *RUN, "--out", f"{tmp}/first-{name}-{k}"]
                    t_first, t_line = _first_run(argv, fresh)
                    record("evoctl run (first), process", name, t_first)
                    record("  'compiling kernels' line after", name, t_line)
    limits = {
        "evoctl --help": LIMITS["help"],
        "evoctl run (cached), process": LIMITS["cached"],
        "evoctl run (first), process": LIMITS["first"],
        "  'compiling kernels' line after": LIMITS["notice"],
    }
    cases = list(dict.fromkeys(case for case, _ in samples))
    load = os.getloadavg()
    if args.json:
        results = {
            case: {
                "limit_s": limits.get(case),
                **{tree: summarize(samples[case, tree]).as_dict() for tree in trees},
            }
            for case in cases
        }
        print(
            json.dumps(
                {"trees": {k: str(v) for k, v in trees.items()}, "cases": results, "loadavg": load},
                indent=2,
            )
        )
        return
    rows = []
    for case in cases:
        row = [case]
        for tree in trees:
            t = summarize(samples[case, tree])
            row.append(f"{format_seconds(t.median)} ({t.spread()}, n={t.n})")
        limit = limits.get(case)
        row.append("-" if limit is None else f"< {format_seconds(limit)}")
        rows.append(row)
    for name, src in trees.items():
        print(f"{name}: {src}")
    print_table(
        "process wall time of the command line (fresh interpreter each run): median (p10-p90)",
        ["case", *trees, "goal"],
        rows,
    )
    print(f"load average while measuring: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


if __name__ == "__main__":
    main()
