"""The plant I/O over the network HIL interface: a UDP client of a plant server.

:class:`NetworkIO` sends one command datagram per :meth:`~NetworkIO.write` and, at every
:meth:`~NetworkIO.read`, drains the socket without blocking and returns the newest measurement
received. It never waits in ``read`` or ``write``: the control loop keeps its deadlines whatever
the network does. A lost link latches the fault (reliability goal G12): no new measurement for
``stale_periods`` periods, a server whose watchdog tripped or that disarmed, or a socket error.
Frames that do not decode, come out of order or repeat an older sequence number are dropped and
counted, never used.

References
----------
docs/safety.md, G6 (dropout within 3 T) and G12 (latched safe state on loss of
communication); Quanser HIL watchdog; :mod:`evoctl.io.protocol` (the datagrams).
"""

from __future__ import annotations

import math
import select
import socket
import time

from evoctl.clock import Clock, MonotonicClock
from evoctl.errors import ConfigError, PlantIOError
from evoctl.io.base import PlantIOBase, Sample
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

__all__ = ["NetworkIO", "parse_udp_url"]


def parse_udp_url(url: str) -> tuple[str, int]:
    """Split ``udp://HOST:PORT`` (the ``--plant`` option) into host and port.

    Raises
    ------
    ConfigError
        If the text is not ``udp://HOST:PORT`` with a port in [1, 65535].
    """
    prefix = "udp://"
    host, sep, port_text = (
        url[len(prefix) :].rpartition(":")
        if url.startswith(prefix)
        else (
            "",
            "",
            "",
        )
    )
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not (sep and host and 1 <= port <= 65535):
        raise ConfigError(
            f"--plant {url!r}: expected sim or udp://HOST:PORT, e.g. udp://127.0.0.1:5860"
        )
    return host, port


class NetworkIO(PlantIOBase):
    """A :class:`~evoctl.io.base.PlantIO` that talks to a plant server over UDP.

    Parameters
    ----------
    host : str
        Address of the plant server, e.g. ``"127.0.0.1"``.
    port : int
        Its UDP port, in [1, 65535].
    ts : float
        Sample period of the server (s), in (0, 1]; the link check counts in these periods.
    timeout : float
        Longest wall time :meth:`open` waits for the server's first measurement (s), in (0, 60].
    stale_periods : float
        No new measurement for this many periods (on ``clock``) latches a lost-link fault; >= 1.
    clock : Clock, optional
        Time source of the link check and of ``t_sent``; default
        :class:`~evoctl.clock.MonotonicClock`.

    Notes
    -----
    :meth:`open` sends ``CMD_RESET | CMD_ARM`` at 0 V (a new run at rest on the lower stop, a
    latched watchdog cleared) and waits for the first measurement that echoes it;
    :meth:`close` sends ``CMD_DISARM`` at 0 V. A fault sends ``CMD_DISARM`` too, best effort;
    the server's watchdog zeroes the motors anyway if that datagram is lost.
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        ts: float = 0.01,
        timeout: float = 1.0,
        stale_periods: float = 3.0,
        clock: Clock | None = None,
    ) -> None:
        super().__init__()
        if not (isinstance(port, int) and 1 <= port <= 65535):
            raise ConfigError(f"port must be an integer in [1, 65535], got {port!r}")
        if not (isinstance(ts, int | float) and math.isfinite(ts) and 0.0 < ts <= 1.0):
            raise ConfigError(f"ts must be a sample period in (0, 1] s, got {ts!r}")
        if not (isinstance(timeout, int | float) and 0.0 < timeout <= 60.0):
            raise ConfigError(f"timeout must be a time in (0, 60] s, got {timeout!r}")
        if not (isinstance(stale_periods, int | float) and 1.0 <= stale_periods < math.inf):
            raise ConfigError(f"stale_periods must be a number >= 1, got {stale_periods!r}")
        self._addr = (host, port)
        self._ts = float(ts)
        self._timeout = float(timeout)
        self._stale = float(stale_periods) * float(ts)
        self._clock: Clock = clock if clock is not None else MonotonicClock()
        self._sock: socket.socket | None = None
        self._cmd_seq = 0
        self._frame: MeasurementFrame | None = None
        self._sample = Sample(0.0, 0.0, 0.0, 0.0, 0.0, 0)
        self._t_new = 0.0
        self._dropped = 0
        self._stale_frames = 0

    @property
    def address(self) -> tuple[str, int]:
        """The plant server's ``(host, port)``."""
        return self._addr

    @property
    def command_seq(self) -> int:
        """Sequence number of the last command sent."""
        return self._cmd_seq

    @property
    def echo_seq(self) -> int:
        """Sequence number of the last command the server reported as applied."""
        return 0 if self._frame is None else self._frame.echo_seq

    @property
    def status(self) -> int:
        """Status bits of the newest measurement (``ST_ARMED``, ``ST_WATCHDOG``)."""
        return 0 if self._frame is None else self._frame.status

    @property
    def dropped_frames(self) -> int:
        """Datagrams that did not decode (wrong size, CRC, magic, version, values)."""
        return self._dropped

    @property
    def stale_frames(self) -> int:
        """Datagrams dropped because their seq was not newer than one already received."""
        return self._stale_frames

    def _send(self, v_pitch: float, v_yaw: float, flags: int) -> None:
        assert self._sock is not None
        self._cmd_seq += 1
        data = encode_command(Command(self._cmd_seq, self._clock.now(), v_pitch, v_yaw, flags))
        try:
            self._sock.send(data)
        except OSError as exc:
            raise PlantIOError(f"cannot send to the plant server at {self._where}: {exc}") from None

    @property
    def _where(self) -> str:
        return f"udp://{self._addr[0]}:{self._addr[1]}"

    def _drain(self) -> bool:
        """Take in every waiting datagram; return whether a newer measurement arrived."""
        assert self._sock is not None
        new = False
        while True:
            try:
                data = self._sock.recv(MEASUREMENT_SIZE + 1)
            except (BlockingIOError, InterruptedError):
                return new
            except OSError as exc:
                raise PlantIOError(
                    f"lost link to the plant server at {self._where}: {exc}"
                ) from None
            try:
                frame = decode_measurement(data)
            except PlantIOError:
                self._dropped += 1
                continue
            if self._frame is not None and frame.seq <= self._frame.seq:
                self._stale_frames += 1
                continue
            self._frame = frame
            new = True

    def _accept(self) -> None:
        """Turn the newest frame into the current sample; raise on a server-side fault."""
        frame = self._frame
        assert frame is not None
        self._t_new = self._clock.now()
        self._sample = Sample(
            frame.t_plant, frame.pitch, frame.yaw, frame.pitch_rate, frame.yaw_rate, frame.seq
        )
        if frame.status & ST_WATCHDOG:
            raise PlantIOError(f"the plant server at {self._where} reports a watchdog trip")
        if not frame.status & ST_ARMED:
            raise PlantIOError(f"the plant server at {self._where} is not armed")

    def _open(self) -> Sample:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.connect(self._addr)
        except OSError as exc:
            sock.close()
            raise PlantIOError(f"cannot reach the plant server at {self._where}: {exc}") from None
        sock.setblocking(False)
        self._sock = sock
        self._cmd_seq = 0
        self._frame = None
        self._dropped = self._stale_frames = 0
        try:
            self._send(0.0, 0.0, CMD_RESET | CMD_ARM)
            armed_seq = self._cmd_seq
            # Wall-time wait: the clock may be simulated, the server is not.
            deadline = time.monotonic() + self._timeout
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    raise PlantIOError(
                        f"no answer from the plant server at {self._where} within {self._timeout} s"
                    )
                select.select([sock], [], [], remaining)
                if self._drain():
                    assert self._frame is not None
                    if self._frame.echo_seq >= armed_seq:
                        self._accept()
                        return self._sample
        except BaseException:
            self._sock = None
            sock.close()
            raise

    def _read(self) -> Sample:
        if self._drain():
            self._accept()
        elif self._clock.now() - self._t_new > self._stale:
            raise PlantIOError(
                f"lost link to the plant server at {self._where}: no new measurement for "
                f"{self._clock.now() - self._t_new:.3f} s (limit {self._stale:.3f} s)"
            )
        return self._sample

    def _write(self, v_pitch: float, v_yaw: float) -> None:
        self._send(v_pitch, v_yaw, 0)

    def _safe_stop(self) -> None:
        self._send(0.0, 0.0, CMD_DISARM)

    def _close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is None:
            return
        try:
            self._sock = sock
            self._send(0.0, 0.0, CMD_DISARM)
        except PlantIOError:
            pass
        finally:
            self._sock = None
            sock.close()
