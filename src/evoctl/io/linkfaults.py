"""Faults on the network HIL link, injected by a UDP proxy on loopback, and the expected responses.

:class:`LinkProxy` sits between a :class:`~evoctl.io.network.NetworkIO` and a
:class:`~evoctl.io.server.PlantServer` (both on 127.0.0.1) and, from the moment it is told to,
drops every datagram (link loss), delays them, duplicates them, swaps each pair (reordering),
or injects forged or replayed datagrams next to the real traffic.

:func:`run_link_fault` flies the plant server's simulated helicopter at hover with the fallback
PID (:data:`evoctl.control.tune.FALLBACK_GAINS`, integrators preloaded with the hover voltages)
over the real UDP server and the proxy, for :data:`PRE_FAULT` s before the fault and
:data:`POST_FAULT` s after it, and returns one row of the fault matrix. Pitch is read from the
server's own plant (the ground truth), so a lost link does not hide what the helicopter did.
The server runs in its own process, as it would for real. A flight that trips or loses its
link before the fault, or in which the flight loop or the server falls more than
:data:`STALL` behind its schedule (a host too busy for a 10 ms loop: that is not a link fault),
is flown again, up to :data:`ATTEMPTS` times; if none is healthy the row fails and its action
says why.

Expected responses (:data:`EXPECTED`):

- ``link_loss``, ``link_delay``: the server's watchdog sets 0 V within T_wd (plus a period of
  wake-up) of the last fresh command and latches; the helicopter descends onto its stop, which
  is the documented safe state. A delay longer than T_wd / 2 makes every command stale.
- ``link_duplicate``, ``link_reorder``, ``forged_datagram``, ``replayed_datagram``: every extra,
  late, forged or replayed datagram is refused and counted; the real client keeps control and
  pitch stays within :data:`HOVER_BAND_DEG` of its reference.

References
----------
PX4 failure injection (``failure <component> <type>``); Quanser HIL watchdog; MAVLink 2 message
signing; docs/protocol.md.
"""

from __future__ import annotations

import heapq
import math
import multiprocessing as mp
import select
import socket
import struct
import threading
import zlib
from multiprocessing.connection import Connection

import numpy as np

from evoctl.clock import Clock, MonotonicClock
from evoctl.control.pid import DecoupledPID, integral_state_for
from evoctl.control.tune import FALLBACK_GAINS
from evoctl.errors import ConfigError, PlantIOError
from evoctl.io.auth import KEY_SIZE, make_tag
from evoctl.io.base import IOState
from evoctl.io.network import NetworkIO
from evoctl.io.protocol import (
    CMD_ARM,
    CMD_CLEAR,
    CMD_RESET,
    MAX_DATAGRAM,
    Command,
    Hello,
    MeasurementFrame,
    encode_command,
    encode_hello,
    encode_measurement,
)
from evoctl.io.server import PlantServer
from evoctl.plants.heli2dof import THETA_MAX, THETA_MIN, Heli2DOF, get_params, hover_voltages

__all__ = [
    "ATTEMPTS",
    "EXPECTED",
    "STALL",
    "HOVER_BAND_DEG",
    "LINK_FAULTS",
    "POST_FAULT",
    "PRE_FAULT",
    "LinkProxy",
    "run_link_fault",
]

LINK_FAULTS: tuple[str, ...] = (
    "link_loss",
    "link_delay",
    "link_duplicate",
    "link_reorder",
    "forged_datagram",
    "replayed_datagram",
)
"""The link faults of the fault matrix."""

TS = 0.01
"""Period of the server and of the flight loop (s)."""
WATCHDOG = 0.1
"""Watchdog time of the server (s), the default."""
DELAY = 0.075
"""Added one-way delay of ``link_delay`` (s): above the server's age bound T_wd / 2."""
PRE_FAULT = 0.6
"""Flight at hover before the fault (s)."""
POST_FAULT = 1.2
"""Flight after the fault (s)."""
HOVER_BAND_DEG = 3.0
"""A fault the link absorbs keeps |pitch - reference| within this band (deg)."""
ATTEMPTS = 3
"""Flights per fault at most, while a flight is not healthy."""
STALL = 0.04
"""A flight loop or server late by more than this (s) stalled: the flight says nothing."""
DETECT_SLACK = 3 * TS
"""Wake-up and scheduling allowance of a detection bound (s)."""
_STOP_MARGIN = math.radians(0.5)
_INJECT_EVERY = 0.01  # s between injected datagrams (forged, replayed)

_REFUSED = ("replay", "stale", "tag", "session", "version", "malformed", "size", "busy")

EXPECTED: dict[str, str] = {
    "link_loss": "watchdog 0 V within T_wd + 3 Ts of the loss, latched to the end",
    "link_delay": (
        "commands older than T_wd / 2 refused as stale; watchdog 0 V within T_wd + 3 Ts, latched"
    ),
    "link_duplicate": f"duplicates refused as replays; no trip; |pitch| <= {HOVER_BAND_DEG} deg",
    "link_reorder": f"late datagrams refused as replays; no trip; |pitch| <= {HOVER_BAND_DEG} deg",
    "forged_datagram": (
        f"every forged datagram refused (tag, session, version); client keeps control; "
        f"|pitch| <= {HOVER_BAND_DEG} deg"
    ),
    "replayed_datagram": (
        f"every replayed datagram refused (replay, session); client keeps control; "
        f"|pitch| <= {HOVER_BAND_DEG} deg"
    ),
}
"""The documented expected response of each link fault."""

_UP, _DOWN = 0, 1  # client -> server, server -> client


class LinkProxy:
    """A UDP proxy on loopback between one client and a plant server, with injectable faults.

    Parameters
    ----------
    server : tuple of (str, int)
        The plant server's address.
    clock : Clock
        Time source (shared with the server, so that times compare).
    rng : numpy.random.Generator
        Source of the forged tags and keys.

    Notes
    -----
    Clients connect to :attr:`address`. Before :meth:`inject` the proxy forwards everything
    and keeps a copy of each datagram (for ``replayed_datagram``). Runs in its own thread
    between :meth:`start` and :meth:`stop`.
    """

    def __init__(self, server: tuple[str, int], clock: Clock, rng: np.random.Generator) -> None:
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind(("127.0.0.1", 0))
        self._front.setblocking(False)
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._back.connect(server)
        self._back.setblocking(False)
        self._clock = clock
        self._rng = rng
        self._client: tuple[str, int] | None = None
        self._fault: str | None = None
        self.fault_time: float | None = None
        """Time the fault started (s), None before :meth:`inject`."""
        self.injected = 0
        """Datagrams injected toward the server (forged or replayed)."""
        self.dropped = 0
        """Datagrams dropped."""
        self._queue: list[tuple[float, int, int, bytes]] = []
        self._n = 0
        self._held: dict[int, bytes | None] = {_UP: None, _DOWN: None}
        self._captured: dict[int, list[bytes]] = {_UP: [], _DOWN: []}
        self._session = b"\x00" * 8
        self._next_inject = math.inf
        self._k_inject = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="link-proxy", daemon=True)

    @property
    def address(self) -> tuple[str, int]:
        """Where clients send: the proxy's front socket."""
        host, port = self._front.getsockname()[:2]
        return str(host), int(port)

    def start(self) -> None:
        """Start forwarding in a thread."""
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and close the sockets."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._front.close()
        self._back.close()

    def inject(self, fault: str) -> None:
        """Start the fault ``fault`` (one of :data:`LINK_FAULTS`) now."""
        if fault not in LINK_FAULTS:
            raise ConfigError(f"unknown link fault {fault!r}; expected one of {LINK_FAULTS}")
        self.fault_time = self._clock.now()
        self._next_inject = self.fault_time
        self._fault = fault

    # --- the thread --------------------------------------------------------------------------

    def _run(self) -> None:
        while not self._stop.is_set():
            now = self._clock.now()
            wake = min(self._next_inject, self._queue[0][0] if self._queue else math.inf)
            timeout = min(0.005, max(0.0, wake - now))
            ready, _, _ = select.select([self._front, self._back], [], [], timeout)
            for sock in ready:
                self._take(sock)
            now = self._clock.now()
            while self._queue and self._queue[0][0] <= now:
                _, _, direction, data = heapq.heappop(self._queue)
                self._send(direction, data)
            if now >= self._next_inject:
                self._inject_some()
                self._next_inject += _INJECT_EVERY

    def _take(self, sock: socket.socket) -> None:
        while True:
            try:
                data, addr = sock.recvfrom(MAX_DATAGRAM + 64)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                continue  # ICMP from a peer that went away
            if sock is self._front:
                self._client = (str(addr[0]), int(addr[1]))
                self._forward(_UP, data)
            else:
                self._forward(_DOWN, data)

    def _send(self, direction: int, data: bytes) -> None:
        try:
            if direction == _UP:
                self._back.send(data)
            elif self._client is not None:
                self._front.sendto(data, self._client)
        except OSError:
            pass

    def _forward(self, direction: int, data: bytes) -> None:
        fault = self._fault
        if direction == _UP and len(data) >= 16:
            self._session = data[8:16]  # what an eavesdropper sees: the session id
        if fault is None:
            if len(self._captured[direction]) < 4096:
                self._captured[direction].append(data)
            self._send(direction, data)
        elif fault == "link_loss":
            self.dropped += 1
        elif fault == "link_delay":
            self._n += 1
            heapq.heappush(self._queue, (self._clock.now() + DELAY, self._n, direction, data))
        elif fault == "link_duplicate":
            self._send(direction, data)
            self._send(direction, data)
        elif fault == "link_reorder":
            held = self._held[direction]
            if held is None:
                self._held[direction] = data
            else:
                self._send(direction, data)
                self._send(direction, held)
                self._held[direction] = None
        else:  # forged or replayed datagrams come next to the real traffic
            self._send(direction, data)

    def _inject_some(self) -> None:
        if self._fault == "forged_datagram":
            for data in self._forgeries():
                self._send(_UP, data)
                self.injected += 1
            # ... and toward the client: a measurement that would show a pitch of 0.5 rad
            (session,) = struct.unpack("<Q", self._session)
            frame = MeasurementFrame(2**64 - 1, 2**64 - 1, 0.0, 0.5, 0.0, 0.0, 0.0, 1)
            wrong_key = self._rng.bytes(KEY_SIZE)
            self._send(_DOWN, encode_measurement(frame, session, self._clock.now(), wrong_key))
        elif self._fault == "replayed_datagram":
            for direction in (_UP, _DOWN):
                captured = self._captured[direction]
                if not captured:
                    continue
                # The first ones (HELLO, reset-and-arm) once, then the rest in a cycle.
                if self._k_inject == 0:
                    burst = captured[:3]
                else:
                    burst = [captured[self._k_inject % len(captured)]]
                for data in burst:
                    self._send(direction, data)
                    if direction == _UP:
                        self.injected += 1
            self._k_inject += 1

    def _forgeries(self) -> list[bytes]:
        """Forged commands as an attacker on the path makes them, without the key."""
        (session,) = struct.unpack("<Q", self._session)
        wrong_key = self._rng.bytes(KEY_SIZE)
        t = self._clock.now()
        flags = CMD_CLEAR | CMD_RESET | CMD_ARM
        signed_wrong = encode_command(Command(2**64 - 1, t, 24.0, 15.0, flags), session, wrong_key)
        random_tag = signed_wrong[:-16] + self._rng.bytes(16)
        body = struct.pack("<4sBBHQddd", b"EVCM", 1, CMD_RESET | CMD_ARM, 0, 2**64 - 1, t, 24, 15)
        version1 = body + struct.pack("<I", zlib.crc32(body))  # the old unauthenticated protocol
        hello = encode_hello(Hello(1, 0.0, self._rng.bytes(16)), wrong_key)
        other_session = encode_command(Command(1, t, 24.0, 15.0, flags), session ^ 1, wrong_key)
        unsigned = signed_wrong[:-16] + make_tag(bytes(KEY_SIZE), signed_wrong[:-16])
        return [signed_wrong, random_tag, version1, hello, other_session, unsigned]


class _RecordingServer(PlantServer):
    """The plant server, keeping the true pitch after every period."""

    trace: list[tuple[float, float]]

    def step(self) -> None:
        super().step()
        self.trace.append((self.clock.now(), float(self.plant.state[0])))


def _serve(conn: Connection, key: bytes, rng: np.random.Generator, clock: Clock) -> None:
    """Run the plant server's process: serve until told to stop, then report what happened."""
    plant = Heli2DOF(rng=rng)
    server = _RecordingServer(
        plant, key=key, port=0, ts=TS, watchdog=WATCHDOG, initial_pitch=0.0, clock=clock
    )
    server.trace = []
    conn.send(server.address)

    def stop_on_request() -> None:
        conn.poll(60.0)
        server.shutdown()

    threading.Thread(target=stop_on_request, daemon=True).start()
    try:
        server.serve(duration=60.0)
    finally:
        server.close()
    conn.send(
        {
            "trace": server.trace,
            "rejection_log": server.rejection_log,
            "trips": server.trips,
            "trip_time": server.trip_time,
            "tripped": server.watchdog_tripped,
            "held_voltage": server.held_voltage,
            "clears": server.clears,
        }
    )


def _hover_integrators() -> tuple[float, float]:
    """Integral states of the fallback PID that hold the hover voltages (rad s)."""
    hover = hover_voltages(get_params())
    return (
        integral_state_for(FALLBACK_GAINS.pitch, hover.v_pitch),
        integral_state_for(FALLBACK_GAINS.yaw, hover.v_yaw),
    )


def run_link_fault(name: str, *, seed: int = 0) -> dict[str, object]:
    """Fly at hover over the real UDP server on loopback, inject a link fault, rate the response.

    Parameters
    ----------
    name : str
        One of :data:`LINK_FAULTS`.
    seed : int
        Seed of the sensor noise and of the forged datagrams.

    Returns
    -------
    dict
        ``fault`` (str), ``detected`` (bool), ``detected_ms`` (float or None: from the fault to
        its first sign at either end), ``action`` (str), ``max_pitch_deg`` (largest |pitch -
        reference| after the fault, deg, from the server's plant), ``hit_stop`` (bool),
        ``samples_lost`` (int: control periods after the fault without a fresh authentic
        measurement), ``expected`` (str, :data:`EXPECTED`), ``passed`` (bool).

    Raises
    ------
    ConfigError
        For an unknown fault name or a negative seed.
    PlantIOError
        If the flight cannot start (the server does not answer).
    """
    if name not in LINK_FAULTS:
        raise ConfigError(f"unknown link fault {name!r}; expected one of {', '.join(LINK_FAULTS)}")
    if not (isinstance(seed, int) and seed >= 0):
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    # A flight that trips or loses its link before the fault, or whose processes stall (a host
    # too busy to keep a 10 ms loop), says nothing about the fault: fly it again, at most
    # ATTEMPTS times in all; the row of the last attempt says so if none was healthy.
    row: dict[str, object] = {}
    for _ in range(ATTEMPTS):
        row, healthy = _fly(name, seed)
        if healthy:
            break
    return row


def _fly(name: str, seed: int) -> tuple[dict[str, object], bool]:
    """One flight of :func:`run_link_fault`; also return whether the flight was healthy."""
    noise_rng, attack_rng, key_rng = np.random.default_rng(seed).spawn(3)
    key = key_rng.bytes(KEY_SIZE)
    # One clock for all: the forked server keeps its origin, and perf_counter is system-wide.
    clock = MonotonicClock(spin_s=0.0)  # the machine may be shared: sleep, do not spin
    # The server runs in its own process, as it does for real: its timing does not depend on
    # this process's interpreter lock.
    conn, child = mp.get_context("fork").Pipe()
    serving = mp.get_context("fork").Process(
        target=_serve, args=(child, key, noise_rng, clock), daemon=True
    )
    serving.start()
    if not conn.poll(30.0):
        serving.kill()
        raise PlantIOError("the plant server process did not start")
    proxy = LinkProxy(conn.recv(), clock, attack_rng)
    z0 = _hover_integrators()
    pid = DecoupledPID(FALLBACK_GAINS, TS, z0=z0)
    pid.step((0.0, 0.0), (0.0, 0.0))  # compiles its kernels now, not in the first period
    io = NetworkIO(*proxy.address, key=key, ts=TS, timeout=2.0, stale_periods=10, clock=clock)
    client_fault: float | None = None
    healthy = False
    loop_late = 0.0
    lost = 0
    try:
        proxy.start()
        sample = io.open()
        pid.reset(z0)
        t0 = clock.now()
        t_fault = t0 + PRE_FAULT
        end = t_fault + POST_FAULT
        last_seq = sample.seq
        k = 0
        while True:
            k += 1
            deadline = t0 + k * TS
            if deadline > end:
                break
            clock.sleep_until(deadline)
            loop_late = max(loop_late, clock.now() - deadline)
            if proxy.fault_time is None and clock.now() >= t_fault:
                healthy = io.state is IOState.OPEN
                proxy.inject(name)
            if io.state is IOState.OPEN:
                try:
                    sample = io.read()
                    io.write(pid.step((0.0, 0.0), (sample.pitch, sample.yaw)))
                except PlantIOError:
                    client_fault = clock.now()
            if proxy.fault_time is not None and (
                io.state is not IOState.OPEN or sample.seq == last_seq
            ):
                lost += 1
            last_seq = sample.seq
        client_open = io.state is IOState.OPEN
        client_echo_gap = io.command_seq - io.echo_seq
    finally:
        io.close()
        proxy.stop()
        conn.send("stop")
        report = conn.recv() if conn.poll(10.0) else None
        serving.join(timeout=10.0)
        if serving.is_alive():
            serving.kill()
    if report is None:
        raise PlantIOError("the plant server process did not report")
    t_inj = proxy.fault_time
    assert t_inj is not None
    after = [p for t, p in report["trace"] if t >= t_inj]
    max_pitch = max((abs(p) for p in after), default=0.0)
    hit_stop = any(p <= THETA_MIN + _STOP_MARGIN or p >= THETA_MAX - _STOP_MARGIN for p in after)
    refusals = [(t, r) for t, r in report["rejection_log"] if t >= t_inj]
    trip_time = report["trip_time"]
    if trip_time is not None and trip_time < t_inj:
        healthy = False  # tripped before the fault: the row says nothing about the fault
    trip = trip_time if trip_time is not None and trip_time >= t_inj else None
    if client_fault is not None and client_fault < t_inj:
        healthy = False
    times = [t for t, _ in report["trace"]]
    server_late = max((b - a - TS for a, b in zip(times, times[1:], strict=False)), default=0.0)
    stalled = max(loop_late, server_late) > STALL
    signs = [t for t, _ in refusals] + [t for t in (trip, client_fault) if t is not None]
    signs = [t for t in signs if t >= t_inj]
    detected_ms = (min(signs) - t_inj) * 1e3 if signs else None
    reasons = sorted({r for _, r in refusals})
    if trip is not None:
        action = "watchdog 0 V (latched)"
        if "stale" in reasons:
            action = "stale commands rejected, " + action
    elif refusals:
        action = f"rejected ({', '.join(reasons)})"
    else:
        action = "none"
    if client_fault is not None:
        action += ", client latched link fault"
    if stalled:  # the likely cause of a trip before the fault too, so named first
        action = (
            f"host stalled (flight loop {loop_late * 1e3:.0f} ms, server "
            f"{server_late * 1e3:.0f} ms late): " + action
        )
        healthy = False
    elif not healthy:
        action = "flight not healthy before the fault (a trip or a lost link): " + action
    absorbed = (
        trip is None
        and client_open
        and client_echo_gap <= 5  # the real client still drives the plant
        and math.degrees(max_pitch) <= HOVER_BAND_DEG
        and not hit_stop
        and report["clears"] == 0
    )
    bound_ms = (WATCHDOG + DETECT_SLACK) * 1e3
    latched = trip is not None and report["tripped"] and report["held_voltage"] == (0.0, 0.0)
    in_time = detected_ms is not None and detected_ms <= bound_ms
    if name == "link_loss":
        passed = latched and in_time
    elif name == "link_delay":
        passed = latched and in_time and "stale" in reasons
    elif name in ("link_duplicate", "link_reorder"):
        passed = absorbed and "replay" in reasons
    else:
        # Every datagram injected toward the server was refused, for the reason it should be.
        why = ("tag", "session", "version") if name == "forged_datagram" else ("replay", "session")
        refused = sum(r in why for _, r in refusals)
        passed = absorbed and refused >= proxy.injected > 0
    passed = passed and healthy
    return {
        "fault": name,
        "detected": detected_ms is not None,
        "detected_ms": None if detected_ms is None else round(detected_ms, 1),
        "action": action,
        "max_pitch_deg": round(math.degrees(max_pitch), 2),
        "hit_stop": hit_stop,
        "samples_lost": lost,
        "expected": EXPECTED[name],
        "passed": bool(passed),
    }, healthy
