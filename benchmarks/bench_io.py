"""Benchmark of the network HIL link over loopback UDP (127.0.0.1 only), authentication included.

Measures:

* authentication per datagram: HMAC-SHA256 sign of a command plus verify of a measurement
  (median of many; goal < 5 us), and the whole codec (encode + decode) with the MAC and with the
  MAC replaced by a constant, side by side;
* the transport round trip: a command datagram to an echo process that verifies it and answers
  at once with a signed measurement (codec, two loopback hops, two process wake-ups);
* command to echo through a real plant server (another process, ``PlantServer`` at 1 kHz):
  from ``NetworkIO.write`` until a measurement that echoes that command is read; this adds the
  wait for the server's next sample instant (up to one period);
* the control loop's release jitter over the link (``ControlLoop`` + ``NetworkIO`` against a
  plant server process, 100 Hz as in the paper, 3 s runs), with the MAC on and with it
  replaced by a constant, alternated;
* the watchdog: the client stops commanding; the trip time measured by the server (last fresh
  command to 0 V, goal <= T_wd + 10 ms = 110 ms) and as the client sees it (last command sent to
  the first measurement flagged ``ST_WATCHDOG``).

Usage::

    python benchmarks/bench_io.py            # about 40 s
    python benchmarks/bench_io.py --quick
    python benchmarks/bench_io.py --json     # one JSON object on stdout

Latencies are wall-clock (``time.perf_counter_ns``); median and p99 are reported because a
shared machine has a long right tail. "MAC off" exists only inside this benchmark (the protocol
has no unauthenticated mode): it swaps the tag function for a constant to isolate its cost.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing as mp
import select
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import percentile, print_table, time_callable  # noqa: E402

import evoctl.io.protocol as protocol  # noqa: E402
from evoctl.clock import MonotonicClock  # noqa: E402
from evoctl.control.pid import DecoupledPID, integral_state_for  # noqa: E402
from evoctl.control.tune import FALLBACK_GAINS  # noqa: E402
from evoctl.io.auth import make_tag, tag_ok  # noqa: E402
from evoctl.io.network import NetworkIO  # noqa: E402
from evoctl.io.protocol import (  # noqa: E402
    MAX_DATAGRAM,
    ST_ARMED,
    ST_WATCHDOG,
    Command,
    MeasurementFrame,
    decode_command,
    decode_measurement,
    encode_command,
    encode_measurement,
)
from evoctl.io.server import PlantServer  # noqa: E402
from evoctl.plants.heli2dof import Heli2DOF, get_params, hover_voltages  # noqa: E402
from evoctl.runtime.loop import ControlLoop  # noqa: E402

HOST = "127.0.0.1"
KEY = bytes(range(32))
_ZERO_TAG = bytes(16)


@contextlib.contextmanager
def mac_off() -> Iterator[None]:
    """Inside the block (and in processes forked in it) the tag is a constant: no HMAC."""
    saved = protocol.make_tag, protocol.tag_ok
    protocol.make_tag = lambda key, data: _ZERO_TAG
    protocol.tag_ok = lambda key, data, tag: tag == _ZERO_TAG
    try:
        yield
    finally:
        protocol.make_tag, protocol.tag_ok = saved


def _stats_us(samples_s: list[float]) -> dict[str, float]:
    return {
        "median_us": percentile(samples_s, 50) * 1e6,
        "p99_us": percentile(samples_s, 99) * 1e6,
        "max_us": max(samples_s) * 1e6,
        "n": len(samples_s),
    }


def bench_auth(repeat: int) -> dict[str, dict[str, float | int]]:
    """Per-call cost, as wall time and as the thread's CPU time (robust to a loaded machine)."""
    cmd = Command(123, 1.5, 12.5, -3.8, 0)
    frame = MeasurementFrame(7, 123, 1.5, -0.1, 0.2, 0.01, -0.02, ST_ARMED)
    cmd_data = encode_command(cmd, 42, KEY)
    meas_data = encode_measurement(frame, 42, 1.5, KEY)
    cmd_body, meas_body, meas_tag = cmd_data[:-16], meas_data[:-16], meas_data[-16:]

    def sign_verify() -> None:
        make_tag(KEY, cmd_body)
        if not tag_ok(KEY, meas_body, meas_tag):
            raise AssertionError

    def codec() -> None:
        decode_command(encode_command(cmd, 42, KEY), KEY)
        decode_measurement(encode_measurement(frame, 42, 1.5, KEY), KEY)

    def both(fn: Callable[[], None], number: int) -> dict[str, float | int]:
        wall = time_callable(fn, repeat=repeat, number=number)
        cpu = time_callable(fn, repeat=repeat, number=number, clock=time.thread_time)
        return {
            "wall_median_us": wall.median * 1e6,
            "cpu_median_us": cpu.median * 1e6,
            "cpu_p10_us": cpu.p10 * 1e6,
            "cpu_p90_us": cpu.p90 * 1e6,
            "n": repeat,
        }

    out = {"sign_plus_verify": both(sign_verify, 2000)}
    out["codec_both_datagrams_mac_on"] = both(codec, 1000)
    with mac_off():
        out["codec_both_datagrams_mac_off"] = both(codec, 1000)
    return out


def _echo(port_queue: mp.Queue, stop_after: float) -> None:  # type: ignore[type-arg]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    port_queue.put(sock.getsockname()[1])
    sock.settimeout(stop_after)
    seq = 0
    try:
        while True:
            data, addr = sock.recvfrom(MAX_DATAGRAM + 1)
            _, cmd = decode_command(data, KEY)
            seq += 1
            frame = MeasurementFrame(seq, cmd.seq, 0.0, 0.0, 0.0, 0.0, 0.0, ST_ARMED)
            sock.sendto(encode_measurement(frame, 42, 0.0, KEY), addr)
    except TimeoutError:
        pass
    finally:
        sock.close()


def bench_echo(n: int) -> dict[str, float]:
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    proc = ctx.Process(target=_echo, args=(q, 2.0), daemon=True)
    proc.start()
    port = q.get(timeout=10)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.connect((HOST, port))
    sock.settimeout(2.0)
    rtts = []
    for k in range(1, n + 101):
        t0 = time.perf_counter_ns()
        sock.send(encode_command(Command(k, 0.0, 1.0, 0.0, 0), 42, KEY))
        _, frame = decode_measurement(sock.recv(MAX_DATAGRAM + 1), KEY)
        t1 = time.perf_counter_ns()
        assert frame.echo_seq == k
        if k > 100:  # warm-up
            rtts.append((t1 - t0) * 1e-9)
    sock.close()
    proc.join(timeout=10)
    return _stats_us(rtts)


def _serve(port_queue: mp.Queue, ts: float, duration: float) -> None:  # type: ignore[type-arg]
    # A long watchdog: these servers measure latency and jitter, and a shared machine may
    # stall a process for longer than the default 100 ms (bench_watchdog measures the watchdog).
    server = PlantServer(
        Heli2DOF(), key=KEY, host=HOST, port=0, ts=ts, watchdog=5.0, initial_pitch=0.0
    )
    with server:
        port_queue.put(server.address[1])
        server.serve(duration=duration)


def bench_server_echo(n: int, ts: float) -> dict[str, float]:
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    proc = ctx.Process(target=_serve, args=(q, ts, 60.0), daemon=True)
    proc.start()
    port = q.get(timeout=30)
    io = NetworkIO(HOST, port, key=KEY, ts=ts, stale_periods=5000, timeout=10.0)
    lat = []
    try:
        io.open()
        for k in range(n + 50):
            io.write((12.0, -3.0))
            t0 = time.perf_counter_ns()
            seq = io.command_seq
            end = time.monotonic() + 1.0
            while io.echo_seq < seq and time.monotonic() < end:
                io.read()
            t1 = time.perf_counter_ns()
            if k >= 50 and io.echo_seq >= seq:
                lat.append((t1 - t0) * 1e-9)
    finally:
        io.close()
        proc.terminate()
        proc.join(timeout=10)
    return {**_stats_us(lat), "ts_us": ts * 1e6}


def _jitter_run(ts: float, duration: float) -> dict[str, float]:
    """One short ControlLoop run over NetworkIO against a plant server process at hover."""
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    proc = ctx.Process(target=_serve, args=(q, ts, duration + 10.0), daemon=True)
    proc.start()
    port = q.get(timeout=30)
    hover = hover_voltages(get_params())
    z0 = (
        integral_state_for(FALLBACK_GAINS.pitch, hover.v_pitch),
        integral_state_for(FALLBACK_GAINS.yaw, hover.v_yaw),
    )
    pid = DecoupledPID(FALLBACK_GAINS, ts, z0=z0)
    clock = MonotonicClock()
    io = NetworkIO(HOST, port, key=KEY, ts=ts, stale_periods=100, timeout=10.0, clock=clock)
    loop = ControlLoop(io, pid, clock, Ts=ts, stale_periods=100)
    try:
        stats = loop.run(until=duration)
    finally:
        loop.stop()
        proc.terminate()
        proc.join(timeout=10)
    return {
        "steps": stats.steps,
        "overruns": stats.overruns,
        "jitter_p50_us": stats.jitter_p50 * 1e6,
        "jitter_p99_us": stats.jitter_p99 * 1e6,
        "jitter_max_us": stats.jitter_max * 1e6,
        "read_p50_us": stats.read_p50 * 1e6,
        "write_p50_us": stats.write_p50 * 1e6,
    }


def bench_loop_jitter(rounds: int, ts: float = 0.01, duration: float = 3.0) -> dict[str, object]:
    """Alternate MAC-on and MAC-off runs (ABAB...) so that drifts in load hit both alike."""
    runs: dict[str, list[dict[str, float]]] = {"mac_on": [], "mac_off": []}
    for _ in range(rounds):
        runs["mac_on"].append(_jitter_run(ts, duration))
        with mac_off():
            runs["mac_off"].append(_jitter_run(ts, duration))
    out: dict[str, object] = {"ts_ms": ts * 1e3, "duration_s": duration, "rounds": rounds}
    for name, rs in runs.items():
        out[name] = {
            key: percentile([r[key] for r in rs], 50) for key in rs[0]
        }  # median over the rounds
    return out


def bench_watchdog(trials: int, ts: float = 0.01, wd: float = 0.1) -> dict[str, object]:
    server_side, client_side = [], []
    with PlantServer(Heli2DOF(), key=KEY, host=HOST, port=0, ts=ts, watchdog=wd) as server:
        thread = threading.Thread(target=server.serve, kwargs={"duration": 600.0}, daemon=True)
        thread.start()
        try:
            for trial in range(trials):
                io = NetworkIO(
                    *server.address,
                    key=KEY,
                    ts=ts,
                    stale_periods=1000,
                    timeout=10.0,
                    rearm=trial > 0,  # the benchmark is the operator: it clears each trip
                )
                io.open()
                link = io._link  # the benchmark watches the raw frames
                sock = link.sock
                assert sock is not None
                for _ in range(20):
                    io.write((12.0, -3.0))
                    io.read()
                    time.sleep(ts)
                t_last = time.perf_counter()
                tripped = False
                end = t_last + 2.0
                while not tripped and time.perf_counter() < end:
                    select.select([sock], [], [], 0.05)
                    try:
                        _, frame = decode_measurement(sock.recv(128), link.session_key)
                    except BlockingIOError:
                        continue
                    if frame.status & ST_WATCHDOG:
                        client_side.append(time.perf_counter() - t_last)
                        tripped = True
                if server.trip_time is not None:
                    server_side.append(server.trip_time - server.last_command_time)
                io.close()
        finally:
            server.shutdown()
            thread.join(timeout=10)
    return {
        "T_wd_ms": wd * 1e3,
        "ts_ms": ts * 1e3,
        "server_trip_ms": {
            "median": percentile(server_side, 50) * 1e3,
            "max": max(server_side) * 1e3,
            "n": len(server_side),
            "within_T_wd_plus_10ms": sum(t <= wd + 0.010 for t in server_side),
        },
        "client_sees_trip_ms": {
            "median": percentile(client_side, 50) * 1e3,
            "max": max(client_side) * 1e3,
            "n": len(client_side),
        },
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = ap.parse_args()
    n = 500 if args.quick else 3000
    results = {
        "auth": bench_auth(5 if args.quick else 20),
        "udp_echo_rtt": bench_echo(n),
        "server_command_to_echo_1khz": bench_server_echo(n // 2, 0.001),
        "loop_jitter_100hz": bench_loop_jitter(1 if args.quick else 3),
        "watchdog": bench_watchdog(5 if args.quick else 20),
    }
    if args.json:
        sys.stdout.write(json.dumps(results, indent=2) + "\n")
        return
    auth = results["auth"]
    print_table(
        "authentication per call (us; goal: sign + verify < 5 us)",
        ["operation", "wall median", "CPU median", "CPU p10", "CPU p90"],
        [
            [
                k,
                f"{v['wall_median_us']:.2f}",
                f"{v['cpu_median_us']:.2f}",
                f"{v['cpu_p10_us']:.2f}",
                f"{v['cpu_p90_us']:.2f}",
            ]
            for k, v in auth.items()
        ],
    )
    rows = []
    for key in ("udp_echo_rtt", "server_command_to_echo_1khz"):
        r = results[key]
        rows.append(
            [key, f"{r['median_us']:.0f}", f"{r['p99_us']:.0f}", f"{r['max_us']:.0f}", r["n"]]
        )
    print_table("loopback round trip (us)", ["path", "median", "p99", "max", "n"], rows)
    jit = results["loop_jitter_100hz"]
    cols = ["jitter_p50_us", "jitter_p99_us", "jitter_max_us", "read_p50_us", "write_p50_us"]
    print_table(
        f"ControlLoop over the link, Ts {jit['ts_ms']:g} ms, {jit['duration_s']:g} s runs, "
        f"median of {jit['rounds']} (us)",
        ["MAC", "steps", "overruns", *[c.removesuffix("_us") for c in cols]],
        [
            [name, f"{jit[name]['steps']:.0f}", f"{jit[name]['overruns']:.0f}"]
            + [f"{jit[name][c]:.0f}" for c in cols]
            for name in ("mac_on", "mac_off")
        ],
    )
    wdr = results["watchdog"]
    s, c = wdr["server_trip_ms"], wdr["client_sees_trip_ms"]
    print_table(
        f"watchdog, T_wd = {wdr['T_wd_ms']:g} ms, Ts = {wdr['ts_ms']:g} ms (goal <= T_wd + 10 ms)",
        ["measured at", "median (ms)", "max (ms)", "n", "within goal"],
        [
            [
                "server: last command -> 0 V",
                f"{s['median']:.2f}",
                f"{s['max']:.2f}",
                s["n"],
                s["within_T_wd_plus_10ms"],
            ],
            [
                "client: last send -> ST_WATCHDOG frame",
                f"{c['median']:.2f}",
                f"{c['max']:.2f}",
                c["n"],
                "-",
            ],
        ],
    )


if __name__ == "__main__":
    main()
