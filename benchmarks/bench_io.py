"""Benchmark of the network HIL interface over loopback UDP (127.0.0.1 only).

Measures:

* the wire format: encode + decode of a command and of a measurement datagram;
* the transport round trip: a command datagram to an echo process that decodes it and answers
  at once with a measurement datagram (codec, two loopback hops, two process wake-ups);
* command to echo through a real plant server (another process, ``PlantServer`` at 1 kHz):
  from ``NetworkIO.write`` until a measurement that echoes that command is read; this adds the
  wait for the server's next sample instant (up to one period);
* the watchdog: the client stops commanding; the trip time measured by the server (last fresh
  command to 0 V, goal <= T_wd + 10 ms = 110 ms) and as the client sees it (last command sent to
  the first measurement flagged ``ST_WATCHDOG``).

Usage::

    python benchmarks/bench_io.py            # about 15 s
    python benchmarks/bench_io.py --quick
    python benchmarks/bench_io.py --json     # one JSON object on stdout

Latencies are wall-clock (``time.perf_counter_ns``); median and p99 are reported because a
shared machine has a long right tail.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import select
import socket
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _harness import percentile, print_table, time_callable  # noqa: E402

from evoctl.io.network import NetworkIO  # noqa: E402
from evoctl.io.protocol import (  # noqa: E402
    COMMAND_SIZE,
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
from evoctl.plants.heli2dof import Heli2DOF  # noqa: E402

HOST = "127.0.0.1"


def _stats_us(samples_s: list[float]) -> dict[str, float]:
    return {
        "median_us": percentile(samples_s, 50) * 1e6,
        "p99_us": percentile(samples_s, 99) * 1e6,
        "max_us": max(samples_s) * 1e6,
        "n": len(samples_s),
    }


def bench_codec(repeat: int) -> dict[str, dict[str, float]]:
    cmd = Command(123, 1.5, 12.5, -3.8, 0)
    frame = MeasurementFrame(7, 123, 1.5, -0.1, 0.2, 0.01, -0.02, ST_ARMED)
    c = time_callable(lambda: decode_command(encode_command(cmd)), repeat=repeat, number=1000)
    m = time_callable(
        lambda: decode_measurement(encode_measurement(frame)), repeat=repeat, number=1000
    )
    return {"command": c.as_dict(), "measurement": m.as_dict()}


def _echo(port_queue: mp.Queue, stop_after: float) -> None:  # type: ignore[type-arg]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    port_queue.put(sock.getsockname()[1])
    sock.settimeout(stop_after)
    seq = 0
    try:
        while True:
            data, addr = sock.recvfrom(COMMAND_SIZE)
            cmd = decode_command(data)
            seq += 1
            frame = MeasurementFrame(seq, cmd.seq, 0.0, 0.0, 0.0, 0.0, 0.0, ST_ARMED)
            sock.sendto(encode_measurement(frame), addr)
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
        sock.send(encode_command(Command(k, 0.0, 1.0, 0.0, 0)))
        frame = decode_measurement(sock.recv(128))
        t1 = time.perf_counter_ns()
        assert frame.echo_seq == k
        if k > 100:  # warm-up
            rtts.append((t1 - t0) * 1e-9)
    sock.close()
    proc.join(timeout=10)
    return _stats_us(rtts)


def _serve(port_queue: mp.Queue, ts: float, duration: float) -> None:  # type: ignore[type-arg]
    with PlantServer(Heli2DOF(), host=HOST, port=0, ts=ts, watchdog=0.5) as server:
        port_queue.put(server.address[1])
        server.serve(duration=duration)


def bench_server_echo(n: int, ts: float) -> dict[str, float]:
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    proc = ctx.Process(target=_serve, args=(q, ts, 60.0), daemon=True)
    proc.start()
    port = q.get(timeout=30)
    io = NetworkIO(HOST, port, ts=ts, stale_periods=1000, timeout=10.0)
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


def bench_watchdog(trials: int, ts: float = 0.01, wd: float = 0.1) -> dict[str, object]:
    server_side, client_side = [], []
    with PlantServer(Heli2DOF(), host=HOST, port=0, ts=ts, watchdog=wd) as server:
        thread = threading.Thread(target=server.serve, kwargs={"duration": 600.0}, daemon=True)
        thread.start()
        try:
            io = NetworkIO(*server.address, ts=ts, stale_periods=1000, timeout=10.0)
            for _ in range(trials):
                io.open()
                sock = io._sock  # the benchmark watches the raw frames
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
                        frame = decode_measurement(sock.recv(128))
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
        "codec": bench_codec(5 if args.quick else 20),
        "udp_echo_rtt": bench_echo(n),
        "server_command_to_echo_1khz": bench_server_echo(n // 2, 0.001),
        "watchdog": bench_watchdog(5 if args.quick else 20),
    }
    if args.json:
        sys.stdout.write(json.dumps(results, indent=2) + "\n")
        return
    codec = results["codec"]
    print_table(
        "wire format (encode + decode, per datagram)",
        ["datagram", "median", "p10", "p90"],
        [
            [
                k,
                f"{v['median_s'] * 1e6:.2f} us",
                f"{v['p10_s'] * 1e6:.2f}",
                f"{v['p90_s'] * 1e6:.2f}",
            ]
            for k, v in codec.items()
        ],
    )
    rows = []
    for key in ("udp_echo_rtt", "server_command_to_echo_1khz"):
        r = results[key]
        rows.append(
            [key, f"{r['median_us']:.0f}", f"{r['p99_us']:.0f}", f"{r['max_us']:.0f}", r["n"]]
        )
    print_table("loopback round trip (us)", ["path", "median", "p99", "max", "n"], rows)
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
