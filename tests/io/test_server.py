"""PlantServer with an injected clock: sessions, authentication, commands and the watchdog."""

from __future__ import annotations

import socket
import struct
import time
import zlib
from collections.abc import Iterator

import pytest

from evoctl.clock import SimClock
from evoctl.errors import ConfigError, PlantIOError
from evoctl.io.auth import derive_session_key, new_nonce
from evoctl.io.protocol import (
    CMD_ARM,
    CMD_CLEAR,
    CMD_DISARM,
    CMD_RESET,
    MAX_DATAGRAM,
    ST_ARMED,
    ST_WATCHDOG,
    Command,
    Hello,
    MeasurementFrame,
    decode_measurement,
    decode_welcome,
    encode_command,
    encode_hello,
)
from evoctl.io.server import PlantServer
from evoctl.plants.heli2dof import THETA_MIN, Heli2DOF

TS = 0.01
WD = 0.1
KEY = bytes(range(32))


class Client:
    """A raw UDP client of the protocol: handshake, signed commands (bounded waits)."""

    def __init__(self, server: PlantServer, key: bytes = KEY) -> None:
        self.server = server
        self.key = key
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(server.address)
        self.sock.settimeout(2.0)
        self.seq = 0
        self.session = 0
        self.session_key = b""
        self.sent: list[bytes] = []

    def _deliver(self, data: bytes) -> None:
        before = self.server.commands + self.server.rejected + self.server.sessions
        pending = self.server._pending  # a HELLO answered changes only this
        self.sock.send(data)
        for _ in range(100):  # bounded: the datagram is on loopback
            self.server.poll(wait=0.05)
            after = self.server.commands + self.server.rejected + self.server.sessions
            if after > before or self.server._pending is not pending:
                return
        raise AssertionError("datagram not received")

    def hello(self) -> None:
        nonce = new_nonce()
        self._deliver(encode_hello(Hello(1, time.time(), nonce), self.key))
        welcome = decode_welcome(self.sock.recv(MAX_DATAGRAM + 1), self.key)
        assert welcome.client_nonce == nonce
        self.session = welcome.session
        self.session_key = derive_session_key(
            self.key, welcome.session, nonce, welcome.server_nonce
        )
        self.seq = 0

    def send(
        self, v_p: float, v_y: float, flags: int = 0, seq: int | None = None, t: float | None = None
    ) -> None:
        self.seq = self.seq + 1 if seq is None else seq
        t = self.server.clock.now() if t is None else t
        data = encode_command(Command(self.seq, t, v_p, v_y, flags), self.session, self.session_key)
        self.sent.append(data)
        self._deliver(data)

    def send_raw(self, data: bytes) -> None:
        self._deliver(data)

    def recv(self) -> MeasurementFrame:
        return decode_measurement(self.sock.recv(MAX_DATAGRAM + 1), self.session_key)[1]

    def drain(self) -> list[MeasurementFrame]:
        self.sock.settimeout(0.0)
        out = []
        try:
            while True:
                out.append(self.recv())
        except BlockingIOError:
            pass
        self.sock.settimeout(2.0)
        return out

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def rig() -> Iterator[tuple[PlantServer, SimClock, Client]]:
    clock = SimClock()
    server = PlantServer(Heli2DOF(), key=KEY, port=0, ts=TS, watchdog=WD, clock=clock)
    client = Client(server)
    yield server, clock, client
    client.close()
    server.close()


def tick(server: PlantServer, clock: SimClock, n: int = 1) -> None:
    for _ in range(n):
        clock.sleep_until(clock.now() + TS)
        server.poll()
        server.step()


def armed(server: PlantServer, client: Client) -> None:
    client.hello()
    client.send(0.0, 0.0, CMD_RESET | CMD_ARM)
    assert server.armed


def test_binds_loopback_by_default(rig: tuple[PlantServer, SimClock, Client]) -> None:
    server, _, _ = rig
    assert server.address[0] == "127.0.0.1" and server.address[1] > 0


def test_starts_disarmed_and_arms_on_an_authenticated_arm(
    rig: tuple[PlantServer, SimClock, Client],
) -> None:
    server, clock, client = rig
    assert not server.armed and server.session_id is None
    tick(server, clock, 3)
    assert not server.armed and server.held_voltage == (0.0, 0.0)
    armed(server, client)
    assert server.session_id == client.session
    client.send(30.0, -2.0)
    assert server.held_voltage == (24.0, -2.0)  # clipped at the amplifier limit
    tick(server, clock)
    frame = client.recv()
    assert frame.status == ST_ARMED and frame.echo_seq == 2 and frame.seq == 1
    tick(server, clock, 20)
    last = client.drain()[-1]
    assert last.pitch > THETA_MIN and last.seq == 21


def test_unauthenticated_and_forged_datagrams_do_nothing(
    rig: tuple[PlantServer, SimClock, Client],
) -> None:
    server, clock, client = rig
    # A version 1 datagram (the old unauthenticated protocol): reset, arm, full voltage.
    body = struct.pack("<4sBBHQddd", b"EVCM", 1, CMD_RESET | CMD_ARM, 0, 1, 0.0, 24.0, 15.0)
    client.send_raw(body + struct.pack("<I", zlib.crc32(body)))
    # A HELLO signed with another key gets no answer.
    client.send_raw(encode_hello(Hello(1, time.time(), new_nonce()), bytes(32)))
    assert server.rejections == {"version": 1, "tag": 1} and server._pending is None
    armed(server, client)
    client.send(5.0, 0.0)
    # Forged: the right session id, sequence 2^64-1, full voltage, from the client's own address.
    forged = encode_command(
        Command(2**64 - 1, clock.now(), 24.0, 15.0, CMD_CLEAR | CMD_ARM), client.session, bytes(32)
    )
    client.send_raw(forged)
    # Another session id, and a random tag.
    client.send_raw(encode_command(Command(7, clock.now(), 24.0, 0.0), 12345, bytes(32)))
    client.send_raw(forged[:-16] + bytes(16))
    assert server.held_voltage == (5.0, 0.0)
    assert server.rejections == {"version": 1, "tag": 3, "session": 1}
    # The real client is not locked out.
    client.send(6.0, 0.0)
    assert server.held_voltage == (6.0, 0.0) and server.commands == 3


@pytest.mark.parametrize("size", [0, 1, 31, 63, 65, 95, 97, 200, 4000])
def test_truncated_and_oversized_are_counted(
    rig: tuple[PlantServer, SimClock, Client], size: int
) -> None:
    server, _, client = rig
    armed(server, client)
    client.send(5.0, 0.0)
    real = client.sent[-1]
    data = (real * (size // len(real) + 1))[:size]
    if size == 0:
        client.sock.send(b"")
        server.poll(wait=0.5)
    else:
        client.send_raw(data)
    assert server.held_voltage == (5.0, 0.0)
    assert server.rejections == {"size": 1} or (size == 64 and server.rejections)


def test_replayed_and_stale_commands_are_refused(
    rig: tuple[PlantServer, SimClock, Client],
) -> None:
    server, clock, client = rig
    armed(server, client)
    client.send(5.0, 0.0, seq=10)
    replay = client.sent[-1]
    client.send(9.0, 0.0, seq=10)  # same number
    client.send(9.0, 0.0, seq=3)  # older number
    client.send_raw(replay)  # the very datagram again
    client.send_raw(client.sent[0])  # the reset-and-arm datagram again
    assert server.held_voltage == (5.0, 0.0) and server.rejections == {"replay": 4}
    # Stale: sent 60 ms before it arrives (limit: T_wd / 2 = 50 ms more than the fastest).
    clock.sleep_until(clock.now() + 0.06)
    client.send(9.0, 0.0, seq=11, t=clock.now() - 0.06)
    assert server.held_voltage == (5.0, 0.0) and server.rejections["stale"] == 1
    client.send(9.0, 0.0, seq=12, t=clock.now() - 0.04)
    assert server.held_voltage == (9.0, 0.0)


def test_replayed_hello_opens_nothing(rig: tuple[PlantServer, SimClock, Client]) -> None:
    server, _, client = rig
    hello = encode_hello(Hello(1, time.time(), new_nonce()), KEY)
    client.send_raw(hello)
    client.sock.recv(MAX_DATAGRAM + 1)  # the WELCOME
    pending = server._pending
    client.send_raw(hello)
    assert server._pending is pending and server.rejections == {"replay": 1}
    old = encode_hello(Hello(1, time.time() - 120.0, new_nonce()), KEY)
    client.send_raw(old)
    assert server._pending is pending and server.rejections == {"replay": 2}
    late = encode_hello(Hello(1, time.time() + 120.0, new_nonce()), KEY)
    client.send_raw(late)
    assert server.rejections == {"replay": 2, "stale": 1}


def test_watchdog_trips_on_its_own_timer_and_latches(
    rig: tuple[PlantServer, SimClock, Client],
) -> None:
    server, clock, client = rig
    armed(server, client)
    for _ in range(30):
        client.send(15.0, 1.0)
        tick(server, clock)
    t_last = server.last_command_time
    # No datagram at all from now on: the server's own loop (serve() on the SimClock) trips it.
    server.serve(duration=0.5)
    assert server.watchdog_tripped and server.trips == 1 and not server.armed
    assert server.trip_time is not None
    assert server.trip_time - t_last == pytest.approx(WD, abs=1e-9)  # woken at the deadline
    assert server.held_voltage == (0.0, 0.0) and server.plant.applied_voltages == (0.0, 0.0)
    # Latched: fresh commands, a re-arm and a reset without CMD_CLEAR do not energise anything.
    client.send(15.0, 1.0)
    client.send(15.0, 1.0, CMD_ARM)
    client.send(0.0, 0.0, CMD_RESET | CMD_ARM)
    tick(server, clock)
    assert server.held_voltage == (0.0, 0.0) and server.refused == 3
    assert client.drain()[-1].status == ST_WATCHDOG
    # Only an explicit, authenticated clear ends it; the server stays disarmed.
    client.send(0.0, 0.0, CMD_CLEAR)
    assert not server.watchdog_tripped and not server.armed and server.clears == 1
    client.send(12.0, 0.0, CMD_ARM)
    assert server.armed and server.held_voltage == (12.0, 0.0)


def test_a_new_client_does_not_rearm_a_tripped_server(
    rig: tuple[PlantServer, SimClock, Client],
) -> None:
    server, clock, client = rig
    armed(server, client)
    client.send(15.0, 0.0)
    server.serve(duration=0.3)
    assert server.watchdog_tripped
    newcomer = Client(server)
    try:
        newcomer.hello()
        newcomer.send(0.0, 0.0, CMD_RESET | CMD_ARM)
        newcomer.send(20.0, 0.0)
        tick(server, clock)
        assert server.session_id == newcomer.session  # it may watch ...
        assert newcomer.drain()[-1].status == ST_WATCHDOG  # ... but the trip stands
        assert server.held_voltage == (0.0, 0.0) and not server.armed
    finally:
        newcomer.close()
    # Forged clears (without the key) do not end it either.
    stranger = Client(server, key=bytes(32))
    try:
        assert server.session_id is not None
        stranger.session, stranger.session_key = server.session_id, bytes(32)
        stranger.send(0.0, 0.0, CMD_CLEAR | CMD_ARM, seq=2**64 - 1)
    finally:
        stranger.close()
    assert server.watchdog_tripped and server.rejections == {"tag": 1}


def test_second_session_cannot_take_over_an_armed_plant(
    rig: tuple[PlantServer, SimClock, Client],
) -> None:
    server, _, client = rig
    armed(server, client)
    client.send(8.0, 0.0)
    other = Client(server)
    try:
        other.send_raw(encode_hello(Hello(1, time.time(), new_nonce()), KEY))
        assert server.rejections == {"busy": 1} and server._pending is None
        client.send(0.0, 0.0, CMD_DISARM)
        other.hello()  # disarmed: another client may take over now
        other.send(0.0, 0.0, CMD_ARM)
        assert server.session_id == other.session and server.armed
        client.send(20.0, 0.0)  # the old session is gone
        assert server.held_voltage == (0.0, 0.0) and server.rejections["session"] == 1
    finally:
        other.close()


def test_commands_keep_the_watchdog_quiet(rig: tuple[PlantServer, SimClock, Client]) -> None:
    server, clock, client = rig
    armed(server, client)
    for _ in range(50):  # 0.5 s, a command every 2 periods (20 ms < 100 ms)
        client.send(12.0, 0.0)
        tick(server, clock, 2)
    assert not server.watchdog_tripped


def test_disarm_stops_motors_and_watchdog(rig: tuple[PlantServer, SimClock, Client]) -> None:
    server, _, client = rig
    armed(server, client)
    client.send(12.0, 0.0)
    client.send(0.0, 0.0, CMD_DISARM)
    assert not server.armed and server.held_voltage == (0.0, 0.0)
    server.serve(duration=0.5)
    assert not server.watchdog_tripped


def test_serve_counts_periods_without_catch_up(rig: tuple[PlantServer, SimClock, Client]) -> None:
    server, clock, _ = rig
    t0 = clock.now()
    server.serve(duration=0.2)
    assert server.periods == 20 and server.overruns == 0
    assert clock.now() == pytest.approx(t0 + 0.2)


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError, match="watchdog"):
        PlantServer(Heli2DOF(), key=KEY, port=0, watchdog=0.0)
    with pytest.raises(ConfigError, match="ts"):
        PlantServer(Heli2DOF(), key=KEY, port=0, ts=-1.0)
    with pytest.raises(ConfigError, match="port"):
        PlantServer(Heli2DOF(), key=KEY, port=70000)
    with pytest.raises(ConfigError, match="max_age"):
        PlantServer(Heli2DOF(), key=KEY, port=0, max_age=1.0)
    with pytest.raises(ConfigError, match="key"):
        PlantServer(Heli2DOF(), key=b"short", port=0)


def test_port_in_use_is_plant_io_error() -> None:
    with PlantServer(Heli2DOF(), key=KEY, port=0) as first:
        with pytest.raises(PlantIOError, match="cannot bind"):
            PlantServer(Heli2DOF(), key=KEY, port=first.address[1])


def test_no_mutation_of_an_authentic_datagram_changes_anything(
    rig: tuple[PlantServer, SimClock, Client],
) -> None:
    """Every bit flip, truncation or extension of real datagrams is refused and inert."""
    import numpy as np

    server, clock, client = rig
    armed(server, client)
    client.send(7.0, 1.0)
    genuine = list(client.sent)
    genuine.append(encode_command(Command(99, clock.now(), 24.0, 15.0, CMD_CLEAR), 0, KEY))
    rng = np.random.default_rng(12)
    for k in range(300):
        data = bytearray(genuine[k % len(genuine)])
        kind = k % 3
        if kind == 0:
            data[int(rng.integers(len(data)))] ^= int(rng.integers(1, 256))
        elif kind == 1:
            del data[int(rng.integers(len(data))) :]
        else:
            data += rng.bytes(int(rng.integers(1, 40)))
        client.send_raw(bytes(data))
    assert server.rejected == 300 and server.commands == 2
    assert server.held_voltage == (7.0, 1.0) and server.armed and server.clears == 0
    assert set(server.rejections) <= {"size", "tag", "session", "malformed", "version"}
