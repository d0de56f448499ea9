"""The simulated helicopter as a real-time hardware-in-the-loop server over UDP, with a watchdog.

:class:`PlantServer` runs a :class:`~evoctl.plants.heli2dof.Heli2DOF` at its own fixed period
``ts`` on a clock (the wall clock by default), like the rig's data acquisition card: at every
sample instant it takes the newest command received, advances the plant one period with it
held, and sends a measurement datagram to the client (:mod:`evoctl.io.protocol`, version 2).

Authentication. Nothing the server does depends on a datagram whose tag does not verify. A
client opens a session with a HELLO signed with the pre-shared key (fresh by its Unix time
stamp: within :data:`HELLO_TOLERANCE` of the server's and newer than the last HELLO taken); the
server answers with a WELCOME and the session key follows from both nonces. The session
becomes the server's client at its first valid command, and only while no other session is
armed. Commands must carry increasing sequence numbers and be at most ``max_age`` older than
the fastest one of their session (:class:`~evoctl.io.auth.ReplayGuard`). Every refused datagram
is counted by reason (:attr:`PlantServer.rejections`); none is answered.

The watchdog is the server's own timer, independent of the client and of the plant's period:
:meth:`PlantServer.serve` also wakes at the instant the watchdog expires, datagrams or not.
Armed, with no fresh authenticated command for ``watchdog`` seconds (default 0.1 s), it sets
both motor voltages to 0 V and latches the trip: arming is refused and every measurement
carries ``ST_WATCHDOG`` until an authenticated ``CMD_CLEAR`` (``evoctl plant-rearm``). A new
client does not clear it by connecting. This is the Quanser HIL watchdog's behaviour (outputs
to their expiration state, no access until ``WatchdogClear``).

The server binds 127.0.0.1 unless told otherwise.

References
----------
Quanser QUARC ``hil_watchdog_block`` and ``HIL.watchdog_clear``; MAVLink 2 message signing;
ArduCopter ``failsafe.cpp`` (a check independent of the main loop); docs/protocol.md.
"""

from __future__ import annotations

import math
import secrets
import select
import socket
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from types import TracebackType

from evoctl.clock import Clock, MonotonicClock, PeriodicSchedule
from evoctl.errors import ConfigError, PlantIOError
from evoctl.io.auth import KEY_SIZE, ReplayGuard, derive_session_key, new_nonce
from evoctl.io.base import validate_command
from evoctl.io.protocol import (
    CMD_ARM,
    CMD_CLEAR,
    CMD_DISARM,
    CMD_RESET,
    COMMAND,
    HELLO,
    MAX_DATAGRAM,
    ST_ARMED,
    ST_WATCHDOG,
    FrameError,
    MeasurementFrame,
    Welcome,
    decode_command,
    decode_hello,
    encode_measurement,
    encode_welcome,
    parse_header,
)
from evoctl.plants.heli2dof import THETA_MIN, Heli2DOF

__all__ = ["DEFAULT_PORT", "DEFAULT_WATCHDOG", "HELLO_TOLERANCE", "PlantServer"]

DEFAULT_PORT = 5860
"""Default UDP port of ``evoctl plant-server``."""
DEFAULT_WATCHDOG = 0.1
"""Default watchdog time T_wd (s)."""
HELLO_TOLERANCE = 60.0
"""Largest difference between a HELLO's Unix time stamp and the server's (s), as MAVLink's."""

_Address = tuple[str, int]


@dataclass
class _Session:
    """One authenticated session: its key, replay guard and where its measurements go."""

    id: int
    key: bytes
    addr: _Address
    guard: ReplayGuard
    out_seq: int = 0
    commands: int = 0
    opened: float = field(default=0.0)


class PlantServer:
    """A simulated helicopter served over an authenticated UDP link, with an independent watchdog.

    Parameters
    ----------
    plant : Heli2DOF
        The simulator; reset when the server starts and at every accepted ``CMD_RESET``.
    key : bytes
        The 32-byte pre-shared key (:func:`evoctl.io.auth.load_or_create_key`).
    host : str
        Address to bind; default 127.0.0.1 (this machine only).
    port : int
        UDP port; 0 picks a free one (see :attr:`address`).
    ts : float
        Sample period of the plant (s), in (0, 1].
    watchdog : float
        Watchdog time T_wd (s), in (0, 10]: armed, no fresh command for this long sets the
        motors to 0 V, latched until ``CMD_CLEAR``.
    max_age : float, optional
        A command that took this much longer to arrive than the fastest one of its session is
        stale and refused (s), in (0, ``watchdog``]; default ``max(watchdog / 2, 2 ts)``, at most
        ``watchdog`` (the server takes commands in at its sample instants).
    initial_pitch : float
        Pitch (rad) of the plant at rest after a reset; default on the lower stop.
    clock : Clock, optional
        Time source; default :class:`~evoctl.clock.MonotonicClock`. Tests inject a
        :class:`~evoctl.clock.SimClock` and drive :meth:`poll` and :meth:`step` themselves.
    wall : callable, optional
        Unix time (s) for the freshness of HELLOs; default :func:`time.time`.

    Raises
    ------
    ConfigError
        For a bad key, period, watchdog time, age bound or port.
    PlantIOError
        If the address cannot be bound.
    """

    def __init__(
        self,
        plant: Heli2DOF,
        *,
        key: bytes,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        ts: float = 0.01,
        watchdog: float = DEFAULT_WATCHDOG,
        max_age: float | None = None,
        initial_pitch: float = THETA_MIN,
        clock: Clock | None = None,
        wall: Callable[[], float] = time.time,
    ) -> None:
        if not isinstance(plant, Heli2DOF):
            raise ConfigError(f"plant must be a Heli2DOF, got {type(plant).__name__}")
        if not (isinstance(key, bytes) and len(key) == KEY_SIZE):
            raise ConfigError(f"key must be {KEY_SIZE} bytes")
        if not (isinstance(ts, int | float) and math.isfinite(ts) and 0.0 < ts <= 1.0):
            raise ConfigError(f"ts must be a sample period in (0, 1] s, got {ts!r}")
        if not (
            isinstance(watchdog, int | float) and math.isfinite(watchdog) and 0 < watchdog <= 10
        ):
            raise ConfigError(f"watchdog must be a time in (0, 10] s, got {watchdog!r}")
        if max_age is None:
            # Commands are taken in at sample instants: allow two periods of that wait.
            max_age = min(float(watchdog), max(watchdog / 2, 2 * ts))
        if not (isinstance(max_age, int | float) and 0 < max_age <= watchdog):
            raise ConfigError(f"max_age must be a time in (0, watchdog] s, got {max_age!r}")
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise ConfigError(f"port must be an integer in [0, 65535], got {port!r}")
        self._plant = plant
        self._key = key
        self._ts = float(ts)
        self._wd = float(watchdog)
        self._max_age = float(max_age)
        self._initial_pitch = float(initial_pitch)
        self._clock: Clock = clock if clock is not None else MonotonicClock()
        self._wall = wall
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((host, port))
        except OSError as exc:
            sock.close()
            raise PlantIOError(f"cannot bind the plant server to {host}:{port}: {exc}") from None
        sock.setblocking(False)
        self._sock = sock
        self._stop = threading.Event()
        self._session: _Session | None = None
        self._pending: _Session | None = None
        self._last_hello = -math.inf
        self._armed = False
        self._tripped = False
        self._u = (0.0, 0.0)
        self._last_cmd_time = 0.0
        self._echo = 0
        self._trips = 0
        self._trip_time: float | None = None
        self._clears = 0
        self._commands = 0
        self._refused = 0
        self._sessions = 0
        self._rejections: Counter[str] = Counter()
        self._log: deque[tuple[float, str]] = deque(maxlen=1024)
        self._periods = 0
        self._schedule = PeriodicSchedule(self._ts)  # the sample instants of serve()
        # One step compiles the plant's kernels now, not at the first sample instant.
        plant.reset()
        plant.step((0.0, 0.0), self._ts)
        plant.reset(theta0=self._initial_pitch)

    # --- state, for the status line and tests -------------------------------------------------

    @property
    def address(self) -> _Address:
        """The bound ``(host, port)``."""
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    @property
    def plant(self) -> Heli2DOF:
        """The simulated helicopter."""
        return self._plant

    @property
    def clock(self) -> Clock:
        """The server's time source."""
        return self._clock

    @property
    def ts(self) -> float:
        """Sample period (s)."""
        return self._ts

    @property
    def watchdog(self) -> float:
        """Watchdog time T_wd (s)."""
        return self._wd

    @property
    def max_age(self) -> float:
        """Age bound of commands (s)."""
        return self._max_age

    @property
    def armed(self) -> bool:
        """Whether commanded voltages are applied."""
        return self._armed

    @property
    def watchdog_tripped(self) -> bool:
        """Whether the watchdog has tripped (latched until ``CMD_CLEAR``)."""
        return self._tripped

    @property
    def held_voltage(self) -> tuple[float, float]:
        """Voltages the plant gets over the next period (V)."""
        return self._u

    @property
    def last_command_time(self) -> float:
        """Server time of the last fresh command while armed (s)."""
        return self._last_cmd_time

    @property
    def trip_time(self) -> float | None:
        """Server time of the last watchdog trip (s), None if it never tripped."""
        return self._trip_time

    @property
    def trips(self) -> int:
        """Watchdog trips since the server started."""
        return self._trips

    @property
    def clears(self) -> int:
        """Latched trips cleared by ``CMD_CLEAR``."""
        return self._clears

    @property
    def commands(self) -> int:
        """Authenticated commands accepted."""
        return self._commands

    @property
    def refused(self) -> int:
        """Authenticated requests refused in the current state (arm while tripped, reset armed)."""
        return self._refused

    @property
    def sessions(self) -> int:
        """Sessions that became the client."""
        return self._sessions

    @property
    def session_id(self) -> int | None:
        """Id of the client's session, None before the first."""
        return None if self._session is None else self._session.id

    @property
    def rejected(self) -> int:
        """Datagrams refused, all reasons."""
        return sum(self._rejections.values())

    @property
    def rejections(self) -> dict[str, int]:
        """Datagrams refused, by reason (size, malformed, version, tag, session, replay, ...)."""
        return dict(self._rejections)

    @property
    def rejection_log(self) -> list[tuple[float, str]]:
        """The last 1024 refusals as ``(server time (s), reason)``."""
        return list(self._log)

    @property
    def periods(self) -> int:
        """Plant periods served."""
        return self._periods

    @property
    def overruns(self) -> int:
        """Sample instants missed by :meth:`serve` (:func:`evoctl.clock.missed_periods`)."""
        return self._schedule.overruns

    # --- one cycle ----------------------------------------------------------------------------

    def poll(self, wait: float = 0.0) -> int:
        """Take in every datagram waiting on the socket, then run the watchdog check.

        Parameters
        ----------
        wait : float
            Longest wall time to wait for a first datagram when none is waiting (s); 0 does
            not wait. Tests use it to wait for a datagram in flight without sleeping.

        Returns
        -------
        int
            The number of commands accepted.
        """
        if wait > 0.0:
            select.select([self._sock], [], [], wait)
        accepted = 0
        while True:
            try:
                data, addr = self._sock.recvfrom(MAX_DATAGRAM + 1)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # An ICMP error from an earlier send to a client that went away.
                continue
            now = self._clock.now()
            try:
                accepted += self._handle(data, (str(addr[0]), int(addr[1])), now)
            except FrameError as exc:
                self._reject(exc.reason, now)
        self._check_watchdog(self._clock.now())
        return accepted

    def _reject(self, reason: str, now: float) -> int:
        self._rejections[reason] += 1
        self._log.append((now, reason))
        return 0

    def _handle(self, data: bytes, addr: _Address, now: float) -> int:
        header = parse_header(data)
        if header.kind == HELLO:
            return self._hello(data, addr, now)
        if header.kind != COMMAND:
            return self._reject("malformed", now)
        session = None
        for s in (self._session, self._pending):
            if s is not None and s.id == header.session:
                session = s
        if session is None:
            return self._reject("session", now)
        _, cmd = decode_command(data, session.key)  # FrameError("tag") unless authentic
        why = session.guard.check(cmd.seq, cmd.t_sent, now)
        if why is not None:
            return self._reject(why, now)
        if session is self._pending:
            if self._armed:
                return self._reject("busy", now)
            self._session, self._pending = session, None
            self._sessions += 1
        session.guard.accept(cmd.seq, cmd.t_sent, now)
        session.addr = addr
        session.commands += 1
        self._commands += 1
        self._echo = cmd.seq
        self._apply(cmd.flags, cmd.v_pitch, cmd.v_yaw, now)
        return 1

    def _hello(self, data: bytes, addr: _Address, now: float) -> int:
        hello = decode_hello(data, self._key)  # FrameError("tag") unless authentic
        wall = self._wall()
        if hello.t_sent <= self._last_hello:
            return self._reject("replay", now)
        if abs(hello.t_sent - wall) > HELLO_TOLERANCE:
            return self._reject("stale", now)
        if self._armed:
            # Another session flies the plant: no second one until it disarms or trips.
            return self._reject("busy", now)
        self._last_hello = hello.t_sent
        session_id = secrets.randbits(64) or 1
        server_nonce = new_nonce()
        key = derive_session_key(self._key, session_id, hello.nonce, server_nonce)
        self._pending = _Session(session_id, key, addr, ReplayGuard(self._max_age), opened=now)
        welcome = Welcome(session_id, 1, wall, hello.nonce, server_nonce)
        try:
            self._sock.sendto(encode_welcome(welcome, self._key), addr)
        except OSError:
            pass
        return 0

    def _apply(self, flags: int, v_pitch: float, v_yaw: float, now: float) -> None:
        """Act on an authenticated command: clear, disarm, reset, arm, in this order."""
        if flags & CMD_CLEAR:
            if self._tripped:
                self._tripped = False
                self._clears += 1
            self._armed = False
            self._u = (0.0, 0.0)
        if flags & CMD_DISARM:
            self._armed = False
            self._u = (0.0, 0.0)
        if flags & CMD_RESET:
            if self._armed or self._tripped:
                self._refused += 1
            else:
                self._plant.reset(theta0=self._initial_pitch)
        if flags & CMD_ARM and not self._armed:
            if self._tripped:
                self._refused += 1  # only CMD_CLEAR ends a trip
            else:
                self._armed = True
        if self._armed:
            v_p, v_y, _ = validate_command((v_pitch, v_yaw))
            self._u = (v_p, v_y)
            self._last_cmd_time = now

    def _check_watchdog(self, now: float) -> None:
        if self._armed and now - self._last_cmd_time >= self._wd:
            self._armed = False
            self._tripped = True
            self._u = (0.0, 0.0)
            self._trips += 1
            self._trip_time = now

    def step(self) -> None:
        """Advance the plant one period with the held voltages and send the measurement."""
        self._plant.step(self._u, self._ts)
        self._periods += 1
        session = self._session
        if session is None:
            return
        session.out_seq += 1
        m = self._plant.measure()
        status = (ST_ARMED if self._armed else 0) | (ST_WATCHDOG if self._tripped else 0)
        frame = MeasurementFrame(session.out_seq, self._echo, self._plant.time, *m, status=status)
        data = encode_measurement(frame, session.id, self._clock.now(), session.key)
        try:
            self._sock.sendto(data, session.addr)
        except OSError:
            pass  # the client's problem; its link check sees the missing data

    # --- the real-time loop -------------------------------------------------------------------

    def serve(self, duration: float | None = None) -> None:
        """Serve at the fixed period until :meth:`shutdown` or for ``duration`` seconds.

        Each sample instant ``t0 + k ts``: take in the datagrams, check the watchdog, advance
        the plant and send the measurement. Between instants the server also wakes when the
        watchdog would expire, so a trip happens within the clock's wake-up latency of
        ``T_wd``, whatever ``ts`` and whether datagrams arrive or not. A late server skips the
        missed instants (counted in :attr:`overruns`) instead of catching up in a burst.
        """
        clock = self._clock
        t0 = clock.now()
        end = math.inf if duration is None else t0 + float(duration)
        schedule = self._schedule
        schedule.start(t0, k=1)
        while not self._stop.is_set():
            next_step = schedule.next_release()
            if next_step > end:
                break
            wake = next_step
            if self._armed:
                wake = min(wake, self._last_cmd_time + self._wd)
            clock.sleep_until(wake)
            self.poll()
            now = clock.now()
            if now >= next_step:
                self.step()
                schedule.advance()
                # the control loop's rule: the deadlines this step already passed are missed,
                # and skipped
                schedule.catch_up(clock.now())

    def shutdown(self) -> None:
        """Ask :meth:`serve` (running in another thread) to return after the current cycle."""
        self._stop.set()

    def close(self) -> None:
        """Release the socket."""
        self._sock.close()

    def __enter__(self) -> PlantServer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
