"""PlantServer with an injected clock: commands, measurements, and the watchdog."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from evoctl.clock import SimClock
from evoctl.errors import ConfigError, PlantIOError
from evoctl.io.protocol import (
    CMD_ARM,
    CMD_DISARM,
    CMD_RESET,
    MEASUREMENT_SIZE,
    ST_ARMED,
    ST_WATCHDOG,
    Command,
    MeasurementFrame,
    decode_measurement,
    encode_command,
)
from evoctl.io.server import PlantServer
from evoctl.plants.heli2dof import THETA_MIN, Heli2DOF

TS = 0.01
WD = 0.1


class Client:
    """A raw UDP client: sends commands, receives measurements (bounded waits)."""

    def __init__(self, server: PlantServer) -> None:
        self.server = server
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(server.address)
        self.sock.settimeout(2.0)
        self.seq = 0

    def send(self, v_p: float, v_y: float, flags: int = 0, seq: int | None = None) -> None:
        self.seq = self.seq + 1 if seq is None else seq
        t = self.server.clock.now()
        self.sock.send(encode_command(Command(self.seq, t, v_p, v_y, flags)))
        accepted_before = self.server.commands + self.server.rejected
        for _ in range(100):  # bounded: the datagram is on loopback
            self.server.poll(wait=0.05)
            if self.server.commands + self.server.rejected > accepted_before:
                return
        raise AssertionError("command not received")

    def recv(self) -> MeasurementFrame:
        return decode_measurement(self.sock.recv(MEASUREMENT_SIZE + 1))

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def rig() -> Iterator[tuple[PlantServer, SimClock, Client]]:
    clock = SimClock()
    server = PlantServer(Heli2DOF(), port=0, ts=TS, watchdog=WD, clock=clock)
    client = Client(server)
    yield server, clock, client
    client.close()
    server.close()


def tick(server: PlantServer, clock: SimClock, n: int = 1) -> None:
    for _ in range(n):
        clock.sleep_until(clock.now() + TS)
        server.poll()
        server.step()


def test_binds_loopback_by_default(rig: tuple[PlantServer, SimClock, Client]) -> None:
    server, _, _ = rig
    assert server.address[0] == "127.0.0.1" and server.address[1] > 0


def test_arm_apply_and_measure(rig: tuple[PlantServer, SimClock, Client]) -> None:
    server, clock, client = rig
    client.send(0.0, 0.0, CMD_RESET | CMD_ARM)
    assert server.armed and server.held_voltage == (0.0, 0.0)
    client.send(30.0, -2.0)
    assert server.held_voltage == (24.0, -2.0)  # clipped at the amplifier limit
    tick(server, clock)
    frame = client.recv()
    assert frame.status == ST_ARMED and frame.echo_seq == 2 and frame.seq == 1
    assert frame.t_plant == pytest.approx(TS)
    tick(server, clock, 20)
    last = [client.recv() for _ in range(20)][-1]
    assert last.pitch > THETA_MIN and last.seq == 21


def test_stale_replayed_and_foreign_commands_dropped(
    rig: tuple[PlantServer, SimClock, Client],
) -> None:
    server, _, client = rig
    client.send(0.0, 0.0, CMD_RESET | CMD_ARM)
    client.send(5.0, 0.0, seq=10)
    client.send(9.0, 0.0, seq=10)  # replay
    client.send(9.0, 0.0, seq=3)  # stale
    assert server.held_voltage == (5.0, 0.0) and server.rejected == 2
    other = Client(server)
    try:
        other.send(20.0, 0.0, seq=99)  # not the client that reset
    finally:
        other.close()
    assert server.held_voltage == (5.0, 0.0) and server.rejected == 3
    client.sock.send(b"garbage")
    server.poll(wait=0.5)
    assert server.rejected == 4


def test_watchdog_trips_within_budget_and_latches(
    rig: tuple[PlantServer, SimClock, Client],
) -> None:
    server, clock, client = rig
    client.send(0.0, 0.0, CMD_RESET | CMD_ARM)
    for _ in range(30):
        client.send(15.0, 1.0)
        tick(server, clock)
    t_last = server.last_command_time
    # The client stops; the server's own loop runs on (serve() on the SimClock, bounded).
    server.serve(duration=0.5)
    assert server.watchdog_tripped and server.trips == 1
    assert server.trip_time is not None
    assert WD <= server.trip_time - t_last <= WD + 0.010
    assert server.held_voltage == (0.0, 0.0)
    assert server.plant.applied_voltages == (0.0, 0.0)
    # Latched: fresh commands do not re-energise the motors.
    client.send(15.0, 1.0)
    tick(server, clock)
    assert server.held_voltage == (0.0, 0.0)
    frames = []
    while True:
        try:
            client.sock.settimeout(0.0)
            frames.append(client.recv())
        except BlockingIOError:
            break
    assert frames[-1].status & ST_WATCHDOG
    # Only an explicit reset clears it.
    client.send(0.0, 0.0, CMD_RESET | CMD_ARM, seq=1)
    client.send(12.0, 0.0)
    assert not server.watchdog_tripped and server.held_voltage == (12.0, 0.0)


def test_commands_keep_the_watchdog_quiet(rig: tuple[PlantServer, SimClock, Client]) -> None:
    server, clock, client = rig
    client.send(0.0, 0.0, CMD_RESET | CMD_ARM)
    for _ in range(50):  # 0.5 s, a command every 2 periods (20 ms < 100 ms)
        client.send(12.0, 0.0)
        tick(server, clock, 2)
    assert not server.watchdog_tripped


def test_disarm_stops_motors_and_watchdog(rig: tuple[PlantServer, SimClock, Client]) -> None:
    server, _, client = rig
    client.send(0.0, 0.0, CMD_RESET | CMD_ARM)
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
        PlantServer(Heli2DOF(), port=0, watchdog=0.0)
    with pytest.raises(ConfigError, match="ts"):
        PlantServer(Heli2DOF(), port=0, ts=-1.0)
    with pytest.raises(ConfigError, match="port"):
        PlantServer(Heli2DOF(), port=70000)


def test_port_in_use_is_plant_io_error() -> None:
    with PlantServer(Heli2DOF(), port=0) as first:
        with pytest.raises(PlantIOError, match="cannot bind"):
            PlantServer(Heli2DOF(), port=first.address[1])
