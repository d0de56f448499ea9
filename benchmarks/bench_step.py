"""Benchmark of one sample of the per-sample control loop: what a real-time step costs in compute.

Times :meth:`evoctl.runtime.loop.ControlLoop.step` on the simulated helicopter with the sensor
guard, the slew limiter and the PID (the loop of ``evoctl run --realtime``, on a simulated clock
so that nothing sleeps: the time measured is the step's own work, plant simulation included),
the guard's :meth:`~evoctl.runtime.sensor_guard.SensorGuard.check` and the limiter's
:meth:`~evoctl.runtime.sensor_guard.CommandSlewLimiter.apply` alone, and, per sample, the same
loop's samples in the fast mode's compiled chunks (:class:`evoctl.runtime.fastpath.ChunkRunner`,
2000 samples computed again from one state). Each figure is the median over ``--repeat``
blocks of the mean time per call in a block of ``--steps`` calls.

With ``--against SRC`` the same is measured for another checkout's sources (its ``src``
folder), alternating the trees block by block in separate processes, so that both see the
same host load.

Usage::

    python benchmarks/bench_step.py
    python benchmarks/bench_step.py --against /other/checkout/src --repeat 7
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np


def _measure(steps: int) -> dict[str, float]:
    """Mean time per call (s) of a loop step, a guard check and a slew limit, in this process."""
    from evoctl.clock import SimClock
    from evoctl.control.pid import DecoupledGains, DecoupledPID, PIDGains
    from evoctl.io.simulated import SimulatedIO
    from evoctl.plants.heli2dof import Heli2DOF
    from evoctl.runtime.loop import ControlLoop
    from evoctl.runtime.sensor_guard import CommandSlewLimiter, SensorGuard

    gains = DecoupledGains(PIDGains(20.0, 0.8, 0.3), PIDGains(6.0, 0.2, 0.5))
    clock = SimClock()
    io = SimulatedIO(Heli2DOF(rng=np.random.default_rng(0)), clock, ts=0.01)
    pid = DecoupledPID(gains, 0.01)
    loop = ControlLoop(
        io,
        pid,
        clock,
        guard=SensorGuard(0.01),
        slew=CommandSlewLimiter(),
    )
    loop.reference_value[:] = (0.1, 0.2)
    loop.run(200)  # warm: kernels loaded, the helicopter off its stop
    t = time.perf_counter()
    loop.run(steps, disable_gc=False)
    per_step = (time.perf_counter() - t) / steps
    guard = SensorGuard(0.01)
    u = np.array([12.0, -3.0])
    ref = np.array([0.1, 0.2])
    meas = [0.1, 0.2, 0.0, 0.0]
    for _ in range(100):
        guard.check(meas, u, ref)
    t = time.perf_counter()
    for k in range(steps):
        meas[0] = 0.1 + 1e-4 * (k & 7)
        guard.check(meas, u, ref)
    per_check = (time.perf_counter() - t) / steps
    slew = CommandSlewLimiter()
    v = np.zeros(2)
    t = time.perf_counter()
    for k in range(steps):
        v[0] = 3.0 * (k & 3)
        slew.apply(v, False)
    per_apply = (time.perf_counter() - t) / steps
    # the same samples in the fast mode's chunk kernel: 2000 samples from one state, computed
    # again and again (nothing accepted), per sample
    from evoctl.runtime.fastpath import ChunkRunner

    refs = np.tile([0.1, 0.2], (loop.steps + 4000, 1))
    runner = ChunkRunner(loop, io, pid, refs)
    n = 2000
    got = runner.compute(n).shape[0]  # warm
    t = time.perf_counter()
    blocks = max(1, steps // n)
    for _ in range(blocks):
        got = runner.compute(n).shape[0]
    per_chunk_sample = (time.perf_counter() - t) / (blocks * max(got, 1))
    return {"step": per_step, "check": per_check, "apply": per_apply, "chunk": per_chunk_sample}


def _worker(src: str, steps: int) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=src)
    code = (
        "import json, sys; sys.path.insert(0, sys.argv[1]); import bench_step; "
        "print(json.dumps(bench_step._measure(int(sys.argv[2]))))"
    )
    here = str(Path(__file__).resolve().parent)
    out = subprocess.run(
        [sys.executable, "-c", code, here, str(steps)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--steps", type=int, default=5000, help="calls per block")
    ap.add_argument("--repeat", type=int, default=5, help="blocks per tree")
    ap.add_argument("--against", metavar="SRC", help="another checkout's src folder")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    import evoctl

    trees = {"this": str(Path(evoctl.__file__).resolve().parents[1])}
    if args.against:
        trees["against"] = str(Path(args.against).resolve())
    runs: dict[str, list[dict[str, float]]] = {label: [] for label in trees}
    for src in trees.values():  # warm-up: compiled kernels cached for each tree
        _worker(src, 100)
    for _ in range(args.repeat):
        for label, src in trees.items():
            runs[label].append(_worker(src, args.steps))
    result: dict[str, Any] = {"steps": args.steps, "repeat": args.repeat, "trees": trees}
    for label in trees:
        result[label] = {
            key: float(np.median([r[key] for r in runs[label]])) for key in runs[label][0]
        }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"median over {args.repeat} blocks of {args.steps} calls, mean time per call (us)")
    head = f"{'tree':8} {'loop step':>10} {'guard check':>12} {'slew apply':>11}"
    print(f"{head} {'chunk sample':>13}  src")
    for label, src in trees.items():
        r = result[label]
        print(
            f"{label:8} {r['step'] * 1e6:10.2f} {r['check'] * 1e6:12.2f} "
            f"{r['apply'] * 1e6:11.2f} {r['chunk'] * 1e6:13.3f}  {src}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
