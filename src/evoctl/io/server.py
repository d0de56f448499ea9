"""The simulated helicopter as a real-time hardware-in-the-loop server over UDP, with a watchdog.

:class:`PlantServer` runs a :class:`~evoctl.plants.heli2dof.Heli2DOF` at its own fixed period
``ts`` on a clock (the wall clock by default), like the rig's data acquisition card: at every
sample instant it takes the newest command received, advances the plant one period with it
held, and sends a measurement datagram to the client (:mod:`evoctl.io.protocol`).

The watchdog is independent of the client and of the plant's period: the server also wakes at
the instant the watchdog expires. Armed, with no fresh command for ``watchdog`` seconds
(default 0.1 s), it sets both motor voltages to 0 V and latches the trip: later commands are
ignored and every measurement carries ``ST_WATCHDOG`` until a command with ``CMD_RESET``.
This is the Quanser HIL watchdog's behaviour (outputs to their expiration state, no access
until ``WatchdogClear``).

The server binds 127.0.0.1 unless told otherwise; the only client is the address that sent the
last ``CMD_RESET``, and commands from elsewhere are counted and dropped.

References
----------
Quanser QUARC ``hil_watchdog_block`` and ``HIL.watchdog_set_analog_expiration_state``;
ArduCopter ``failsafe.cpp`` (a check independent of the main loop); docs/safety.md, G4
and G14.
"""

from __future__ import annotations

import math
import select
import socket
import threading
from types import TracebackType

from evoctl.clock import Clock, MonotonicClock
from evoctl.errors import ConfigError, PlantIOError
from evoctl.io.base import validate_command
from evoctl.io.protocol import (
    CMD_ARM,
    CMD_DISARM,
    CMD_RESET,
    COMMAND_SIZE,
    ST_ARMED,
    ST_WATCHDOG,
    MeasurementFrame,
    decode_command,
    encode_measurement,
)
from evoctl.plants.heli2dof import Heli2DOF

__all__ = ["DEFAULT_PORT", "DEFAULT_WATCHDOG", "PlantServer"]

DEFAULT_PORT = 5860
"""Default UDP port of ``evoctl plant-server``."""
DEFAULT_WATCHDOG = 0.1
"""Default watchdog time T_wd (s)."""

_Address = tuple[str, int]


class PlantServer:
    """A simulated helicopter served over UDP at a fixed period, with an independent watchdog.

    Parameters
    ----------
    plant : Heli2DOF
        The simulator; reset when the server starts and at every ``CMD_RESET``.
    host : str
        Address to bind; default 127.0.0.1 (this machine only).
    port : int
        UDP port; 0 picks a free one (see :attr:`address`).
    ts : float
        Sample period of the plant (s), in (0, 1].
    watchdog : float
        Watchdog time T_wd (s), in (0, 10]: armed, no fresh command for this long sets the
        motors to 0 V, latched until ``CMD_RESET``.
    clock : Clock, optional
        Time source; default :class:`~evoctl.clock.MonotonicClock`. Tests inject a
        :class:`~evoctl.clock.SimClock` and drive :meth:`poll` and :meth:`step` themselves.

    Raises
    ------
    ConfigError
        For a bad period, watchdog time or port.
    PlantIOError
        If the address cannot be bound.
    """

    def __init__(
        self,
        plant: Heli2DOF,
        *,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        ts: float = 0.01,
        watchdog: float = DEFAULT_WATCHDOG,
        clock: Clock | None = None,
    ) -> None:
        if not isinstance(plant, Heli2DOF):
            raise ConfigError(f"plant must be a Heli2DOF, got {type(plant).__name__}")
        if not (isinstance(ts, int | float) and math.isfinite(ts) and 0.0 < ts <= 1.0):
            raise ConfigError(f"ts must be a sample period in (0, 1] s, got {ts!r}")
        if not (
            isinstance(watchdog, int | float) and math.isfinite(watchdog) and 0 < watchdog <= 10
        ):
            raise ConfigError(f"watchdog must be a time in (0, 10] s, got {watchdog!r}")
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise ConfigError(f"port must be an integer in [0, 65535], got {port!r}")
        self._plant = plant
        self._ts = float(ts)
        self._wd = float(watchdog)
        self._clock: Clock = clock if clock is not None else MonotonicClock()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((host, port))
        except OSError as exc:
            sock.close()
            raise PlantIOError(f"cannot bind the plant server to {host}:{port}: {exc}") from None
        sock.setblocking(False)
        self._sock = sock
        self._stop = threading.Event()
        self._client: _Address | None = None
        self._armed = False
        self._tripped = False
        self._u = (0.0, 0.0)
        self._last_cmd_seq = 0
        self._last_cmd_time = 0.0
        self._echo = 0
        self._seq = 0
        self._trips = 0
        self._trip_time: float | None = None
        self._commands = 0
        self._rejected = 0
        self._periods = 0
        self._overruns = 0
        # One step compiles the plant's kernels now, not at the first sample instant.
        plant.reset()
        plant.step((0.0, 0.0), self._ts)
        plant.reset()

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
    def armed(self) -> bool:
        """Whether commanded voltages are applied."""
        return self._armed

    @property
    def watchdog_tripped(self) -> bool:
        """Whether the watchdog has tripped (latched until ``CMD_RESET``)."""
        return self._tripped

    @property
    def held_voltage(self) -> tuple[float, float]:
        """Voltages the plant gets over the next period (V)."""
        return self._u

    @property
    def last_command_time(self) -> float:
        """Server time of the last fresh command (s)."""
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
    def commands(self) -> int:
        """Commands accepted."""
        return self._commands

    @property
    def rejected(self) -> int:
        """Datagrams dropped: malformed, stale or replayed, or from a foreign address."""
        return self._rejected

    @property
    def periods(self) -> int:
        """Plant periods served."""
        return self._periods

    @property
    def overruns(self) -> int:
        """Sample instants missed by :meth:`serve` (the server was late by a period or more)."""
        return self._overruns

    # --- one cycle ----------------------------------------------------------------------------

    def poll(self, wait: float = 0.0) -> int:
        """Take in every command waiting on the socket, then run the watchdog check.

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
                data, addr = self._sock.recvfrom(COMMAND_SIZE + 1)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # An ICMP error from an earlier send to a client that went away.
                continue
            accepted += self._handle(data, (str(addr[0]), int(addr[1])))
        self._check_watchdog(self._clock.now())
        return accepted

    def _handle(self, data: bytes, addr: _Address) -> int:
        try:
            cmd = decode_command(data)
        except PlantIOError:
            self._rejected += 1
            return 0
        now = self._clock.now()
        if cmd.flags & CMD_RESET:
            # A new run: the sender becomes the client and its sequence starts over.
            self._client = addr
            self._tripped = False
            self._armed = False
            self._u = (0.0, 0.0)
            self._plant.reset()
        elif addr != self._client or cmd.seq <= self._last_cmd_seq:
            self._rejected += 1
            return 0
        self._last_cmd_seq = cmd.seq
        self._commands += 1
        if self._tripped:
            return 1
        if cmd.flags & CMD_DISARM:
            self._armed = False
            self._u = (0.0, 0.0)
        elif cmd.flags & CMD_ARM:
            self._armed = True
        if self._armed:
            v_p, v_y, _ = validate_command((cmd.v_pitch, cmd.v_yaw))
            self._u = (v_p, v_y)
            self._last_cmd_time = now
            self._echo = cmd.seq
        return 1

    def _check_watchdog(self, now: float) -> None:
        if self._armed and not self._tripped and now - self._last_cmd_time >= self._wd:
            self._tripped = True
            self._u = (0.0, 0.0)
            self._trips += 1
            self._trip_time = now

    def step(self) -> None:
        """Advance the plant one period with the held voltages and send the measurement."""
        self._plant.step(self._u, self._ts)
        self._periods += 1
        self._seq += 1
        if self._client is None:
            return
        m = self._plant.measure()
        status = (ST_ARMED if self._armed else 0) | (ST_WATCHDOG if self._tripped else 0)
        frame = MeasurementFrame(self._seq, self._echo, self._plant.time, *m, status=status)
        try:
            self._sock.sendto(encode_measurement(frame), self._client)
        except OSError:
            pass  # the client's problem; its link check sees the missing data

    # --- the real-time loop -------------------------------------------------------------------

    def serve(self, duration: float | None = None) -> None:
        """Serve at the fixed period until :meth:`shutdown` or for ``duration`` seconds.

        Each sample instant ``t0 + k ts``: take in the commands, check the watchdog, advance
        the plant and send the measurement. Between instants the server also wakes when the
        watchdog would expire, so a trip happens within the clock's wake-up latency of
        ``T_wd``, whatever ``ts``. A late server skips the missed instants (counted in
        :attr:`overruns`) instead of catching up in a burst.
        """
        clock = self._clock
        t0 = clock.now()
        end = math.inf if duration is None else t0 + float(duration)
        k = 1
        while not self._stop.is_set():
            next_step = t0 + k * self._ts
            if next_step > end:
                break
            wake = next_step
            if self._armed and not self._tripped:
                wake = min(wake, self._last_cmd_time + self._wd)
            clock.sleep_until(wake)
            self.poll()
            now = clock.now()
            if now >= next_step:
                self.step()
                late = math.floor((now - next_step) / self._ts)
                if late > 0:
                    self._overruns += late
                k += 1 + late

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
