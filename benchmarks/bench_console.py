"""Benchmark of the operator console: what it costs the loop, and how live the page is.

Each case is one real-time run (``mode="realtime"``, simulated plant, scenario ``takeoff``) of
``--duration`` seconds; the cases alternate within each repetition, so that the load of the
machine weighs on all of them alike:

- ``no console``: the run alone;
- ``console, no browser``: the console process reads the channel, nobody watches;
- ``console, 3 browsers``: a headless chromium page (Debian's chromium through Playwright),
  a second page with its CPU throttled 20x (Chrome DevTools ``Emulation.setCPUThrottlingRate``:
  a slow browser), and a hostile client that completes the WebSocket handshake and never reads
  (its frames pile up until the server's send times out and drops it);
- ``console, 3 browsers at nice 19``: the same with the browsers at the lowest CPU priority, which
  tells the share of the browsers' CPU use (on the same cores as the loop) from anything else;
- ``console, 3 browsers away``: the browsers (and their Playwright driver) at nice 19 and pinned
  (``taskset``) to the CPUs the loop does not use (:func:`evoctl.runtime.realtime.loop_cpu_plan`):
  the set-up for a run that needs its timing, with ``--rt-priority`` (SCHED_FIFO, the loop pinned).

Reported per case (medians over the repetitions, with the spread): the loop's own statistics
from ``summary.json`` (release jitter p99 and max, overruns, period p50); for the console
cases the CPU time of the console process per second of run (% of one core); for the browser
case, from the normal page: the latency from a sample's publication in the loop to the draw
that shows it (p50, p95; ``Date.now()`` at the draw minus the sample's wall time, one clock),
and frames drawn per second with all charts live.

Usage::

    python benchmarks/bench_console.py                  # 3 x 20 s per case
    python benchmarks/bench_console.py --repeat 5 --duration 30 --json
    python benchmarks/bench_console.py --rt-priority 80 \
        --cases "no console;console, 3 browsers;console, 3 browsers away"
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import shutil
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from _harness import median, percentile, print_table

from evoctl.console.channel import Channel
from evoctl.console.process import start_console
from evoctl.runtime.operator import ConsoleLink
from evoctl.runtime.realtime import loop_cpu_plan
from evoctl.runtime.run import RunOptions, run_experiment
from evoctl.runtime.scenario import load_scenario

CASES = (
    "no console",
    "console, no browser",
    "console, 3 browsers",
    "console, 3 browsers at nice 19",
    "console, 3 browsers away",
)


class TimedLink(ConsoleLink):
    """The run's console hooks, each call timed (s), to show what they cost the loop."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.calls: dict[str, list[float]] = {"sample": [], "poll": [], "status": [], "event": []}

    def _timed(self, name: str, fn: Any, *args: Any) -> Any:
        t0 = time.perf_counter()
        out = fn(*args)
        self.calls[name].append(time.perf_counter() - t0)
        return out

    def sample(self, row: Any) -> None:
        self._timed("sample", super().sample, row)

    def poll(self, t: float) -> Any:
        return self._timed("poll", super().poll, t)

    def status(self, t: float, now: float) -> None:
        self._timed("status", super().status, t, now)

    def event(self, t: float, kind: str, reason: str, details: dict[str, Any]) -> None:
        self._timed("event", super().event, t, kind, reason, details)


def _stall(host: str, port: int, token: str) -> socket.socket:
    """Open a WebSocket and never read from it."""
    s = socket.create_connection((host, port))
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.sendall(
        (
            f"GET /ws?token={token} HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
            "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
            "Sec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    return s


def _watch(
    url: str,
    host: str,
    port: int,
    token: str,
    duration: float,
    nice: bool,
    cpus: list[int] | None,
    results: Any,
) -> None:
    """Three clients of one console (a process of its own: Playwright's driver must not share
    the run's interpreter, as a real browser does not). ``cpus``: pin the clients there."""
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    prefix = ""
    if cpus is not None:  # this process, the driver it spawns and the browsers: off the loop's CPU
        os.sched_setaffinity(0, cpus)
        os.nice(19)
        prefix += f"taskset -c {','.join(map(str, cpus))} "
    if nice:  # the browsers at the lowest CPU priority: what is contention, what not
        prefix += "nice -n 19 "
    if prefix:
        wrapper = Path(tempfile.mkdtemp()) / "chromium-wrapped"
        wrapper.write_text(f'#!/bin/sh\nexec {prefix}{chromium} "$@"\n')
        wrapper.chmod(0o755)
        chromium = str(wrapper)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, headless=True)
        try:
            page = browser.new_page(viewport={"width": 1600, "height": 1150})
            slow = browser.new_page(viewport={"width": 1600, "height": 1150})
            cdp = slow.context.new_cdp_session(slow)
            cdp.send("Emulation.setCPUThrottlingRate", {"rate": 20})
            page.goto(url)
            slow.goto(url)
            stalled = _stall(host, port, token)
            page.wait_for_function("() => window.__console.frames > 5", timeout=120_000)
            f0 = page.evaluate("() => window.__console.frames")
            t0 = time.monotonic()
            end = t0 + duration
            while time.monotonic() < end:
                time.sleep(0.5)
                if page.evaluate("() => window.__console.status?.ended"):
                    break
            f1 = page.evaluate("() => window.__console.frames")
            t1 = time.monotonic()
            results.put(
                {
                    "fps": (f1 - f0) / (t1 - t0),
                    "latency_ms": page.evaluate("() => window.__console.latencies"),
                    "slow_frames": slow.evaluate("() => window.__console.frames"),
                    "slow_dropped": slow.evaluate("() => window.__console.dropped"),
                }
            )
            stalled.close()
        finally:
            browser.close()


def _cpu(pid: int) -> float:
    import psutil

    t = psutil.Process(pid).cpu_times()
    return float(t.user + t.system)


def _load() -> float:
    return float(open("/proc/loadavg", encoding="utf-8").read().split()[0])


def one(case: str, duration: float, root: Path, seed: int, rt_priority: int) -> dict[str, Any]:
    """Run one case; return its measurements."""
    out = root / f"{case.replace(' ', '_').replace(',', '')}-{seed}"
    opts = RunOptions(
        scenario=load_scenario("takeoff"),
        out=out,
        mode="realtime",
        duration=duration,
        seed=seed,
        rt_priority=rt_priority,
    )
    if case == "no console":
        summary = run_experiment(opts)
        return {"loop": summary["loop"], "rt": summary["rt"], "load": _load()}
    channel = Channel.create()
    proc = start_console(channel_name=channel.name, port=0)
    browsers = None
    try:
        if case.startswith("console, 3 browsers"):
            # the page charts what it sees from its first frame on; the watch spans the run
            ctx = multiprocessing.get_context("spawn")
            queue = ctx.Queue()
            nice = case.endswith("nice 19")
            cpus = loop_cpu_plan()[1] if case.endswith("away") else None
            args = (proc.url, proc.host, proc.port, proc.token, duration, nice, cpus, queue)
            browsers = ctx.Process(target=_watch, args=args, daemon=True)
            browsers.start()
        cpu0 = _cpu(proc.process.pid)
        w0 = time.monotonic()
        link = TimedLink(channel)
        summary = run_experiment(opts, console=link)
        channel.publish({"op": "end"})
        cpu = (_cpu(proc.process.pid) - cpu0) / (time.monotonic() - w0)
        res: dict[str, Any] = {
            "loop": summary["loop"],
            "rt": summary["rt"],
            "load": _load(),
            "console_cpu": cpu,
            "hooks": link.calls,
        }
        if browsers is not None:
            try:
                res.update(queue.get(timeout=90))
            except Exception:  # noqa: BLE001 - a browser that failed leaves its columns empty
                pass
            browsers.join(30)
        return res
    finally:
        proc.stop()
        channel.close()


def main() -> int:
    """Run the benchmark and print the table (or JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--rt-priority", type=int, default=0, help="SCHED_FIFO priority of the loop (0 = off)"
    )
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--cases", default=";".join(CASES), help="a subset of the cases, ;-separated")
    args = ap.parse_args()
    cases = [c.strip() for c in args.cases.split(";") if c.strip()]
    root = Path(tempfile.mkdtemp(prefix="bench-console-"))
    results: dict[str, list[dict[str, Any]]] = {c: [] for c in cases}
    for r in range(args.repeat):
        for case in cases:
            res = one(case, args.duration, root, seed=r, rt_priority=args.rt_priority)
            results[case].append(res)
            print(f"  {case} #{r + 1} done", file=sys.stderr)
    rows = []
    out: dict[str, Any] = {}
    for case, rs in results.items():
        jp99 = [x["loop"]["jitter_p99"] for x in rs]
        jmax = [x["loop"]["jitter_max"] for x in rs]
        over = [x["loop"]["overruns"] / max(x["loop"]["steps"], 1) * 100 for x in rs]
        loads = [x["load"] for x in rs]
        cpu = [x["console_cpu"] * 100 for x in rs if "console_cpu" in x]
        lat = [v for x in rs for v in x.get("latency_ms", [])]
        fps = [x["fps"] for x in rs if "fps" in x]
        entry = {
            "jitter_p99_ms": [v * 1e3 for v in jp99],
            "jitter_max_ms": [v * 1e3 for v in jmax],
            "overruns_pct": over,
            "overruns": [x["loop"]["overruns"] for x in rs],
            "steps": [x["loop"]["steps"] for x in rs],
            "load": loads,
            "rt": rs[0]["rt"],
            "console_cpu_pct": cpu,
            "latency_p50_ms": percentile(lat, 50) if lat else None,
            "latency_p95_ms": percentile(lat, 95) if lat else None,
            "fps": fps,
            "slow_page_frames": [x.get("slow_frames") for x in rs if "slow_frames" in x],
        }
        out[case] = entry

        def fmt(v: list[float], unit: str = "") -> str:
            if not v:
                return "-"
            return f"{median(v):.3g}{unit} [{min(v):.3g}-{max(v):.3g}]"

        rows.append(
            [
                case,
                fmt(entry["jitter_p99_ms"], " ms"),
                fmt(entry["jitter_max_ms"], " ms"),
                fmt(over, " %"),
                fmt(cpu, " %"),
                "-" if not lat else f"{percentile(lat, 50):.0f} / {percentile(lat, 95):.0f}",
                fmt(fps),
                fmt(loads),
            ]
        )
    hook_rows = []
    for case in cases:
        if case == "no console":
            continue
        for name in ("sample", "poll", "status", "event"):
            v = [x * 1e6 for r in results[case] for x in r["hooks"][name]]
            if v:
                p50, p99 = percentile(v, 50), percentile(v, 99)
                stats = [f"{p50:.1f}", f"{p99:.1f}", f"{max(v):.0f}"]
                hook_rows.append([case, name, str(len(v)), *stats])
                out[case][f"hook_{name}_us"] = {
                    "calls": len(v),
                    "p50": percentile(v, 50),
                    "p99": percentile(v, 99),
                    "max": max(v),
                }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print_table(
        "Time the run spends in the console's hooks, per call (us)",
        ["case", "hook", "calls", "p50", "p99", "max"],
        hook_rows,
    )
    print_table(
        f"Console cost and liveness: {args.repeat} x {args.duration:g} s real-time runs per case "
        "(median [min-max])",
        [
            "case",
            "jitter p99",
            "jitter max",
            "overruns",
            "console CPU (1 core)",
            "latency p50/p95 (ms)",
            "fps",
            "load",
        ],
        rows,
    )
    rt = next(iter(out.values()))["rt"] if out else {}
    print(f"loop scheduling: {rt.get('policy')} {rt.get('priority')}, cpus {rt.get('cpus')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
