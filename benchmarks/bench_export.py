"""Benchmark of the csv export: Arrow's writer against the row-by-row Python writer it replaced.

The run directory is a synthetic 120 s run at 100 Hz (12 000 sample rows, the length of the
`paper` run); both writers get the same columns in memory and write to the same directory.

Usage::

    python benchmarks/bench_export.py            # about 10 s
    python benchmarks/bench_export.py --json     # one JSON object on stdout
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _harness import format_seconds, print_table, time_callable  # noqa: E402

from evoctl.record import SAMPLE_COLUMNS, read_run  # noqa: E402
from evoctl.record.export import write_export  # noqa: E402
from tests.report.rundata import make_run  # noqa: E402


def python_csv(run, path: Path) -> None:
    """The export's csv writer before Arrow's: repr() of every float, row by row."""
    cols = [run.samples[c] for c in SAMPLE_COLUMNS]
    ints = ("gains_version", "overrun", "controller")
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(SAMPLE_COLUMNS)
        for i in range(run.n_samples):
            w.writerow(
                [
                    repr(float(col[i])) if name not in ints else str(col[i])
                    for name, col in zip(SAMPLE_COLUMNS, cols, strict=True)
                ]
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run = read_run(make_run(Path(tmp) / "run", duration=120.0))
        out = Path(tmp) / "out"
        arrow = time_callable(lambda: write_export(run, "csv", out), repeat=args.repeat, warmup=1)
        py = time_callable(lambda: python_csv(run, out / "py.csv"), repeat=args.repeat, warmup=1)
    result = {
        "rows": run.n_samples,
        "arrow_median_s": arrow.median,
        "python_median_s": py.median,
        "speedup": py.median / arrow.median,
    }
    if args.json:
        print(json.dumps(result))
        return
    print_table(
        f"csv export of {run.n_samples} sample rows (median of {args.repeat})",
        ["writer", "median", "p10-p90"],
        [
            ["pyarrow.csv (evoctl export)", format_seconds(arrow.median), arrow.spread()],
            ["Python csv, row by row (before)", format_seconds(py.median), py.spread()],
        ],
    )


if __name__ == "__main__":
    main()
