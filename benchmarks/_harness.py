"""Shared helpers of the benchmarks: timing after warm-up, robust summaries, side-by-side tables.

Usage::

    from _harness import time_callable, print_table, format_seconds

    t = time_callable(lambda: work(), repeat=20, warmup=2)
    print_table("Title", ["case", "median", "p10-p90"], [["a", format_seconds(t.median),
                                                         t.spread()]])

Timings are wall-clock (``time.perf_counter``) per call; the median with the 10th and 90th
percentiles is reported because a shared machine has a long right tail.
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

__all__ = [
    "Timing",
    "format_number",
    "format_seconds",
    "median",
    "percentile",
    "print_table",
    "summarize",
    "time_callable",
]


@dataclass(frozen=True)
class Timing:
    """Summary of repeated timings (s per call)."""

    median: float
    p10: float
    p90: float
    n: int

    def spread(self) -> str:
        """The p10-p90 range, formatted."""
        return f"{format_seconds(self.p10)}-{format_seconds(self.p90)}"

    def as_dict(self) -> dict[str, float | int]:
        """Plain dict for JSON output."""
        return {"median_s": self.median, "p10_s": self.p10, "p90_s": self.p90, "n": self.n}


def percentile(values: Sequence[float], q: float) -> float:
    """Linear-interpolation percentile ``q`` in [0, 100] of ``values`` (NaN if empty)."""
    xs = sorted(values)
    if not xs:
        return math.nan
    pos = (len(xs) - 1) * q / 100.0
    lo = math.floor(pos)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def median(values: Iterable[float]) -> float:
    """Median (NaN if empty)."""
    xs = list(values)
    return statistics.median(xs) if xs else math.nan


def summarize(samples: Sequence[float]) -> Timing:
    """Median, p10 and p90 of timing samples (s)."""
    return Timing(median(samples), percentile(samples, 10), percentile(samples, 90), len(samples))


def time_callable(
    fn: Callable[[], Any],
    *,
    repeat: int = 20,
    warmup: int = 1,
    number: int = 1,
    clock: Callable[[], float] = time.perf_counter,
) -> Timing:
    """Time ``fn()``: ``warmup`` untimed calls, then ``repeat`` samples of ``number`` calls each.

    Returns the per-call time of each sample, summarised (median, p10, p90).
    """
    if repeat < 1 or number < 1 or warmup < 0:
        raise ValueError("repeat and number must be >= 1, warmup >= 0")
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeat):
        t0 = clock()
        for _ in range(number):
            fn()
        samples.append((clock() - t0) / number)
    return summarize(samples)


def format_seconds(s: float) -> str:
    """Format a duration with a unit that keeps 3 significant digits (ns, us, ms, s)."""
    if not math.isfinite(s):
        return "-"
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6)):
        if abs(s) >= scale:
            return f"{s / scale:.3g} {unit}"
    return f"{s / 1e-9:.3g} ns"


def format_number(x: float) -> str:
    """Format a fitness value compactly (3 significant digits)."""
    if isinstance(x, float) and math.isnan(x):
        return "-"
    return f"{x:.3g}"


def print_table(
    title: str,
    header: Sequence[str],
    rows: Sequence[Sequence[Any]],
    *,
    plain: bool = False,
    file: TextIO | None = None,
) -> None:
    """Print a table with rich (when installed and ``plain`` is false) or as aligned text."""
    out = file if file is not None else sys.stdout
    cells = [[str(c) for c in row] for row in rows]
    if not plain:
        try:
            from rich.console import Console
            from rich.table import Table
        except ImportError:
            plain = True
        else:
            table = Table(title=title)
            for k, h in enumerate(header):
                table.add_column(h, justify="left" if k == 0 else "right")
            for row in cells:
                table.add_row(*row)
            Console(file=out, width=max(100, sum(len(h) + 6 for h in header))).print(table)
            return
    widths = [max([len(h)] + [len(r[k]) for r in cells]) for k, h in enumerate(header)]
    print(title, file=out)
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)), file=out)
    print("  ".join("-" * w for w in widths), file=out)
    for row in cells:
        just = [
            c.ljust(w) if k == 0 else c.rjust(w)
            for k, (c, w) in enumerate(zip(row, widths, strict=True))
        ]
        print("  ".join(just), file=out)
    print(file=out)
