"""NetworkIO against a real plant server on 127.0.0.1 and against a scripted fake server."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator

import pytest

from evoctl.clock import SimClock
from evoctl.errors import ConfigError, PlantIOError
from evoctl.io.auth import derive_session_key
from evoctl.io.base import IOState, check_plant_io
from evoctl.io.network import NetworkIO, clear_watchdog, parse_udp_url
from evoctl.io.protocol import (
    MAX_DATAGRAM,
    ST_ARMED,
    MeasurementFrame,
    Welcome,
    decode_command,
    decode_hello,
    encode_measurement,
    encode_welcome,
)
from evoctl.io.server import PlantServer
from evoctl.plants.heli2dof import THETA_MIN, Heli2DOF

TS = 0.005
STALE = 400  # 2 s at TS
KEY = bytes(range(32))
DEADLINE = 10.0  # wall-time bound of every wait below; reached only when something is broken


class RunningServer:
    def __init__(self, server: PlantServer) -> None:
        self.server = server
        self.thread = threading.Thread(target=server.serve, kwargs={"duration": 30.0})
        self.thread.start()

    def stop(self) -> None:
        self.server.shutdown()
        self.thread.join(timeout=DEADLINE)
        assert not self.thread.is_alive()


def _serve(watchdog: float) -> Iterator[RunningServer]:
    server = PlantServer(Heli2DOF(), key=KEY, port=0, ts=TS, watchdog=watchdog)
    rs = RunningServer(server)
    yield rs
    rs.stop()
    server.close()


@pytest.fixture
def running() -> Iterator[RunningServer]:
    # Generous watchdog and link limits: a loaded machine may starve the server thread for a
    # while, and these tests check behaviour, not timing.
    yield from _serve(watchdog=1.0)


@pytest.fixture
def running_no_trip() -> Iterator[RunningServer]:
    # For tests of anything but the watchdog: a starved server thread (the client's loop runs
    # in the same interpreter) must not trip it.
    yield from _serve(watchdog=10.0)


def _until(cond: Callable[[], bool], step: Callable[[], None], max_count: int = 10_000_000) -> None:
    """Call ``step`` until ``cond()`` holds; bounded in count and wall time."""
    end = time.monotonic() + DEADLINE
    for _ in range(max_count):
        if cond():
            return
        if time.monotonic() > end:
            break
        step()
    raise AssertionError("condition not reached within the bound")


def _client(server: PlantServer, **kw: float) -> NetworkIO:
    host, port = server.address
    return NetworkIO(host, port, key=KEY, ts=TS, **kw)  # type: ignore[arg-type]


def test_contract_against_the_server(running: RunningServer) -> None:
    check_plant_io(_client(running.server, stale_periods=STALE))


def test_fly_over_the_network(running_no_trip: RunningServer) -> None:
    running = running_no_trip
    io = _client(running.server, stale_periods=STALE)
    first = io.open()
    assert first.pitch == THETA_MIN and io.state is IOState.OPEN
    last = [first]

    def step() -> None:
        # One command per measurement, as a control loop sends them: a client that floods the
        # server's socket starves it on a loaded machine.
        io.write((20.0, 0.0))
        _until(lambda: io.read().seq > last[-1].seq, lambda: None)
        s = io.read()
        assert s.seq >= last[-1].seq
        last.append(s)

    _until(lambda: last[-1].pitch > THETA_MIN + 0.05, step)
    assert running.server.held_voltage == (20.0, 0.0)
    _until(lambda: io.echo_seq == io.command_seq, lambda: [io.read(), None][1])
    io.close()
    _until(lambda: not running.server.armed, lambda: None)
    assert running.server.held_voltage == (0.0, 0.0)


@pytest.mark.slow
def test_watchdog_trip_reaches_the_client(running: RunningServer) -> None:
    io = _client(running.server, stale_periods=STALE)
    io.open()
    io.write((15.0, 0.0))
    errors: list[str] = []

    def step() -> None:
        try:
            io.read()  # reads only: the commands have stopped
        except PlantIOError as exc:
            errors.append(str(exc))

    _until(lambda: bool(errors), step)
    assert "watchdog" in errors[0] and io.state is IOState.FAULTED
    assert running.server.watchdog_tripped and running.server.held_voltage == (0.0, 0.0)
    io.close()
    with pytest.raises(PlantIOError, match="plant-rearm"):
        io.open()  # a new client does not clear the trip by itself
    assert running.server.watchdog_tripped and not running.server.armed
    with pytest.raises(PlantIOError):
        NetworkIO(*running.server.address, key=bytes(32), ts=TS, timeout=0.3).open()
    assert running.server.watchdog_tripped
    was_tripped, _ = clear_watchdog(*running.server.address, key=KEY, timeout=DEADLINE)
    assert was_tripped and not running.server.watchdog_tripped and not running.server.armed
    io.open()  # the operator cleared it: a run arms again, with its first command
    assert not running.server.armed
    io.write((0.0, 0.0))
    _until(lambda: running.server.armed, lambda: None)
    io.close()


def test_lost_link_latches(running: RunningServer) -> None:
    io = _client(running.server)
    io.open()
    running.stop()  # the server goes silent
    errors: list[str] = []

    def step() -> None:
        try:
            io.write((0.0, 0.0))
            io.read()
        except PlantIOError as exc:
            errors.append(str(exc))

    _until(lambda: bool(errors), step)
    assert "lost link" in errors[0] and io.state is IOState.FAULTED
    with pytest.raises(PlantIOError, match="faulted"):
        io.read()
    io.close()


def test_open_without_server_fails_and_stays_closed() -> None:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # nothing listens there now
    io = NetworkIO("127.0.0.1", port, key=KEY, timeout=0.2)
    with pytest.raises(PlantIOError):
        io.open()
    assert io.state is IOState.CLOSED


def test_stale_replayed_forged_and_garbage_frames_are_dropped() -> None:
    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake.bind(("127.0.0.1", 0))
    fake.settimeout(DEADLINE)
    session = 77

    def script() -> None:
        data, addr = fake.recvfrom(MAX_DATAGRAM + 1)
        hello = decode_hello(data, KEY)
        server_nonce = b"s" * 16
        fake.sendto(encode_welcome(Welcome(999, 1, 0.0, b"x" * 16, server_nonce), KEY), addr)
        fake.sendto(encode_welcome(Welcome(session, 2, 0.0, hello.nonce, server_nonce), KEY), addr)
        skey = derive_session_key(KEY, session, hello.nonce, server_nonce)
        data, addr = fake.recvfrom(MAX_DATAGRAM + 1)
        assert decode_command(data, skey)[1].seq == 1

        def frame(seq: int, pitch: float, key: bytes = skey, sid: int = session) -> bytes:
            m = MeasurementFrame(seq, 1, 0.01 * seq, pitch, 0, 0, 0, ST_ARMED)
            return encode_measurement(m, sid, 0.01 * seq, key)

        fake.sendto(frame(5, -0.5), addr)
        fake.sendto(frame(3, 9.0), addr)  # older
        fake.sendto(frame(5, 9.0), addr)  # replayed number
        fake.sendto(frame(9, 9.0, key=bytes(32)), addr)  # forged
        fake.sendto(frame(9, 9.0, sid=1), addr)  # the header names another session
        fake.sendto(b"\x00" * 96, addr)  # garbage
        fake.sendto(frame(6, -0.4), addr)

    thread = threading.Thread(target=script)
    thread.start()
    clock = SimClock()
    io = NetworkIO("127.0.0.1", fake.getsockname()[1], key=KEY, clock=clock, timeout=DEADLINE)
    try:
        first = io.open()
        samples = [first]
        _until(lambda: samples[-1].seq == 6, lambda: samples.append(io.read()), 10_000)
        assert all(s.pitch in (-0.5, -0.4) for s in samples)
        # replays: the WELCOME to another nonce, the older and the repeated number
        assert io.stale_frames == 3 and io.dropped_frames == 3
        assert io.rejections == {"replay": 3, "tag": 1, "session": 1, "malformed": 1}
        # Simulated time passes with no new frame: 3 periods later the link is declared lost.
        clock.sleep_until(clock.now() + 0.02)
        assert io.read().seq == 6
        clock.sleep_until(clock.now() + 0.02)
        with pytest.raises(PlantIOError, match="lost link"):
            io.read()
    finally:
        thread.join(timeout=DEADLINE)
        io.close()
        fake.close()


def test_parse_udp_url() -> None:
    assert parse_udp_url("udp://127.0.0.1:5860") == ("127.0.0.1", 5860)
    for bad in ("udp://127.0.0.1", "tcp://h:1", "udp://:80", "udp://h:0", "udp://h:x"):
        with pytest.raises(ConfigError, match="udp://HOST:PORT"):
            parse_udp_url(bad)
