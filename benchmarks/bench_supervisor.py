"""Benchmark of the supervisor's per-sample cost: ``Supervisor.on_sample`` and ``on_rows``.

In real time ``on_sample`` runs once every sample; in fast mode the compiled chunks hand the
supervisor blocks of rows (``on_rows``). Both are timed on the same quiet 100 Hz stream (errors
of 5 mrad RMS around a set point, no decision after the start's retune, default thresholds):
``on_sample`` per call, ``on_rows`` per row over blocks of 1000 rows, in CPU time of the calling
thread (a shared host's load stretches wall time far more than it does CPU time).

``--against SRC`` times another checkout of evoctl (its ``src`` folder) in the same invocation:
each round runs one child process per tree, alternating, so that both see the same host load;
the table gives the median over the rounds of each tree's per-round median.

Usage::

    python benchmarks/bench_supervisor.py
    python benchmarks/bench_supervisor.py --against ../old/src --rounds 5
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import format_seconds, median, print_table  # noqa: E402

N_ROWS = 20_000
BLOCK = 1000


def measure(repeat: int) -> dict[str, float]:
    """Time ``on_sample`` per call and ``on_rows`` per row (median of ``repeat`` passes, s)."""
    import numpy as np

    from evoctl.control.pid import DecoupledGains, PIDGains
    from evoctl.models import LinearModel
    from evoctl.runtime.supervisor import Supervisor, SupervisorConfig

    model = LinearModel(1.0, 0.1, 0.2, 1.5, 1.0, 1.0)
    gains = DecoupledGains(PIDGains(10.0, 2.0, 3.0), PIDGains(8.0, 1.0, 4.0))
    rng = np.random.default_rng(1)
    t = np.arange(N_ROWS) * 0.01
    err = rng.normal(0.0, 0.005, (N_ROWS, 2))
    ref = np.full(N_ROWS, 0.1)
    zero = np.zeros(N_ROWS)
    pitch, yaw = ref - err[:, 0], zero - err[:, 1]
    cols = (t.tolist(), err[:, 0].tolist(), err[:, 1].tolist(), pitch.tolist())
    rows = list(zip(*cols, strict=True))

    def per_sample() -> float:
        sup = Supervisor(SupervisorConfig(), model=model, gains=gains)
        f = sup.on_sample
        t0 = time.thread_time()
        for ti, ep, ey, p in rows:
            if f(ti, ep, ey, p, pitch_ref=0.1, yaw_ref=0.0)[1:]:
                raise RuntimeError("the quiet stream decided something")
        return (time.thread_time() - t0) / N_ROWS

    def per_row() -> float:
        sup = Supervisor(SupervisorConfig(), model=model, gains=gains)
        t0 = time.thread_time()
        i = 0
        while i < N_ROWS:
            j = min(i + BLOCK, N_ROWS)
            n, d = sup.on_rows(t[i:j], pitch[i:j], yaw[i:j], ref[i:j], zero[i:j])
            if d and i > 0:
                raise RuntimeError("the quiet stream decided something")
            i += n
        return (time.thread_time() - t0) / N_ROWS

    per_sample()  # compiled kernels loaded
    per_row()
    return {
        "on_sample": median(per_sample() for _ in range(repeat)),
        "on_rows": median(per_row() for _ in range(repeat)),
    }


def _child(src: str, repeat: int) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=src)
    cmd = [sys.executable, __file__, "--child", "--repeat", str(repeat)]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    """Parse the arguments, run the rounds, print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=9, help="passes per process (median)")
    ap.add_argument("--rounds", type=int, default=3, help="child processes per tree")
    ap.add_argument("--against", metavar="SRC", help="another checkout's src folder")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(measure(args.repeat)))
        return
    here = str(Path(__file__).resolve().parents[1] / "src")
    trees = {"this tree": here}
    if args.against:
        trees["other tree"] = str(Path(args.against).resolve())
    got: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
    for _ in range(args.rounds):
        for name, src in trees.items():
            got[name].append(_child(src, args.repeat))
    rows = [
        [
            name,
            format_seconds(median(r["on_sample"] for r in rs)),
            format_seconds(median(r["on_rows"] for r in rs)),
        ]
        for name, rs in got.items()
    ]
    title = f"Supervisor per sample, {N_ROWS} quiet rows, {args.rounds} rounds x {args.repeat}"
    print_table(title, ["tree", "on_sample per call", "on_rows per row"], rows)


if __name__ == "__main__":
    main()
