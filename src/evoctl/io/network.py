"""The plant I/O over the network HIL link: an authenticated UDP client of a plant server.

:class:`NetworkIO` opens a session with the server (HELLO and WELCOME signed with the
pre-shared key, then a session key from both nonces: :mod:`evoctl.io.protocol`), sends one
signed command datagram per :meth:`~NetworkIO.write` and, at every :meth:`~NetworkIO.read`,
drains the socket without blocking and returns the newest authentic measurement. It never
waits in ``read`` or ``write``: the control loop keeps its deadlines whatever the network does.

A lost link latches the fault (reliability goal G12): no new measurement for ``stale_periods``
periods, a server whose watchdog tripped or that disarmed, or a socket error. Datagrams that do
not authenticate or decode, come out of order, repeat a sequence number or are older than the
link's limit are dropped and counted by reason (:attr:`NetworkIO.rejections`), never used.

Opening resets the simulated plant (``CMD_RESET``); the first command arms the server
(``CMD_ARM``, repeated until a measurement says armed), so the watchdog starts with the first
command, not while the loop is still warming up. Neither ever clears a latched watchdog trip:
that takes an operator's explicit :func:`clear_watchdog` (``evoctl plant-rearm``), or
``rearm=True``.

References
----------
docs/safety.md, G6 (dropout within 3 T) and G12 (latched safe state on loss of
communication); Quanser HIL watchdog; MAVLink 2 message signing; docs/protocol.md.
"""

from __future__ import annotations

import math
import select
import socket
import time
from collections import Counter

from evoctl.clock import Clock, MonotonicClock
from evoctl.errors import ConfigError, PlantIOError
from evoctl.io.auth import KEY_SIZE, ReplayGuard, derive_session_key, new_nonce
from evoctl.io.base import PlantIOBase, Sample
from evoctl.io.protocol import (
    CMD_ARM,
    CMD_CLEAR,
    CMD_DISARM,
    CMD_RESET,
    MAX_DATAGRAM,
    ST_ARMED,
    ST_WATCHDOG,
    WELCOME,
    Command,
    FrameError,
    Hello,
    MeasurementFrame,
    Welcome,
    decode_measurement,
    decode_welcome,
    encode_command,
    encode_hello,
    parse_header,
)

__all__ = ["NetworkIO", "clear_watchdog", "parse_udp_url"]

_HELLO_RETRY = 0.25  # s between HELLOs while no WELCOME comes back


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


class _Link:
    """The client's end of one session: handshake, signed commands, verified measurements."""

    def __init__(self, addr: tuple[str, int], key: bytes, clock: Clock, max_age: float) -> None:
        self.addr = addr
        self.key = key
        self.clock = clock
        self.max_age = max_age
        self.sock: socket.socket | None = None
        self.session = 0
        self.session_key = b""
        self.seq = 0
        self.guard = ReplayGuard(max_age)
        self.frame: MeasurementFrame | None = None
        self.rejections: Counter[str] = Counter()

    @property
    def where(self) -> str:
        return f"udp://{self.addr[0]}:{self.addr[1]}"

    def connect(self, timeout: float) -> None:
        """Open the socket and the session; raise PlantIOError if no WELCOME in ``timeout``."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.connect(self.addr)
        except OSError as exc:
            sock.close()
            raise PlantIOError(f"cannot reach the plant server at {self.where}: {exc}") from None
        sock.setblocking(False)
        self.sock = sock
        self.seq = 0
        self.frame = None
        self.guard = ReplayGuard(self.max_age)
        self.rejections.clear()
        # Wall-time waits: the loop's clock may be simulated, the server is not.
        deadline = time.monotonic() + timeout
        hello_seq = 0
        try:
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    raise PlantIOError(
                        f"no answer from the plant server at {self.where} within {timeout} s "
                        "(it answers only a client that holds its key, and none while another "
                        "client is armed)"
                    )
                hello_seq += 1
                nonce = new_nonce()
                self.send_raw(encode_hello(Hello(hello_seq, time.time(), nonce), self.key))
                retry = time.monotonic() + min(_HELLO_RETRY, remaining)
                while time.monotonic() < retry:
                    select.select([sock], [], [], max(0.0, retry - time.monotonic()))
                    welcome = self._take_welcome(nonce)
                    if welcome is not None:
                        self.session = welcome.session
                        self.session_key = derive_session_key(
                            self.key, welcome.session, nonce, welcome.server_nonce
                        )
                        return
        except BaseException:
            self.close()
            raise

    def _take_welcome(self, nonce: bytes) -> Welcome | None:
        assert self.sock is not None
        while True:
            try:
                data = self.sock.recv(MAX_DATAGRAM + 1)
            except (BlockingIOError, InterruptedError):
                return None
            except OSError as exc:
                raise PlantIOError(
                    f"cannot reach the plant server at {self.where}: {exc}"
                ) from None
            try:
                if parse_header(data).kind != WELCOME:
                    raise FrameError("malformed", "not a welcome")
                welcome = decode_welcome(data, self.key)
            except FrameError as exc:
                self.rejections[exc.reason] += 1
                continue
            if welcome.client_nonce == nonce:
                return welcome
            self.rejections["replay"] += 1  # an answer to an older HELLO, or a replay

    def send_raw(self, data: bytes) -> None:
        assert self.sock is not None
        try:
            self.sock.send(data)
        except OSError as exc:
            raise PlantIOError(f"cannot send to the plant server at {self.where}: {exc}") from None

    def send(self, v_pitch: float, v_yaw: float, flags: int) -> int:
        """Sign and send a command; return its sequence number."""
        self.seq += 1
        cmd = Command(self.seq, self.clock.now(), v_pitch, v_yaw, flags)
        self.send_raw(encode_command(cmd, self.session, self.session_key))
        return self.seq

    def drain(self) -> bool:
        """Take in every waiting datagram; return whether a newer authentic measurement came."""
        assert self.sock is not None
        new = False
        while True:
            try:
                data = self.sock.recv(MAX_DATAGRAM + 1)
            except (BlockingIOError, InterruptedError):
                return new
            except OSError as exc:
                raise PlantIOError(
                    f"lost link to the plant server at {self.where}: {exc}"
                ) from None
            now = self.clock.now()
            try:
                header, frame = decode_measurement(data, self.session_key)
            except FrameError as exc:
                self.rejections[exc.reason] += 1
                continue
            why = "session" if header.session != self.session else None
            why = why or self.guard.check(frame.seq, header.t_sent, now)
            if why is not None:
                self.rejections[why] += 1
                continue
            self.guard.accept(frame.seq, header.t_sent, now)
            self.frame = frame
            new = True

    def wait_echo(self, seq: int, timeout: float) -> MeasurementFrame:
        """Wait (wall time) for a measurement that echoes command ``seq``."""
        assert self.sock is not None
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                raise PlantIOError(
                    f"the plant server at {self.where} did not answer command {seq} "
                    f"within {timeout} s"
                )
            select.select([self.sock], [], [], remaining)
            if self.drain():
                assert self.frame is not None
                if self.frame.echo_seq >= seq:
                    return self.frame

    def close(self) -> None:
        sock, self.sock = self.sock, None
        if sock is not None:
            sock.close()


def clear_watchdog(
    host: str, port: int, *, key: bytes, timeout: float = 2.0
) -> tuple[bool, MeasurementFrame]:
    """Clear a plant server's latched watchdog trip: the operator's explicit re-arm.

    Opens a session, sends ``CMD_CLEAR`` at 0 V and waits for the server's answer; the server is
    left disarmed at 0 V, and the next run arms it.

    Parameters
    ----------
    host, port : str, int
        The plant server.
    key : bytes
        The pre-shared key.
    timeout : float
        Longest wall time to wait for each answer (s).

    Returns
    -------
    was_tripped : bool
        Whether the server had tripped (a measurement before the clear said so).
    frame : MeasurementFrame
        The server's answer to the clear.

    Raises
    ------
    PlantIOError
        If the server does not answer, or still reports a trip.
    """
    link = _Link((host, port), _check_key(key), MonotonicClock(spin_s=0.0), max_age=timeout)
    link.connect(timeout)
    try:
        seq = link.send(0.0, 0.0, 0)
        before = link.wait_echo(seq, timeout)
        seq = link.send(0.0, 0.0, CMD_CLEAR | CMD_DISARM)
        after = link.wait_echo(seq, timeout)
    finally:
        link.close()
    if after.status & ST_WATCHDOG:
        raise PlantIOError(f"the plant server at {link.where} still reports a watchdog trip")
    return bool(before.status & ST_WATCHDOG), after


def _check_key(key: bytes) -> bytes:
    if not (isinstance(key, bytes) and len(key) == KEY_SIZE):
        raise ConfigError(f"key must be {KEY_SIZE} bytes")
    return key


class NetworkIO(PlantIOBase):
    """A :class:`~evoctl.io.base.PlantIO` that talks to a plant server over the authenticated link.

    Parameters
    ----------
    host : str
        Address of the plant server, e.g. ``"127.0.0.1"``.
    port : int
        Its UDP port, in [1, 65535].
    key : bytes
        The 32-byte pre-shared key (:func:`evoctl.io.auth.load_key`).
    ts : float
        Sample period of the server (s), in (0, 1]; the link check counts in these periods.
    timeout : float
        Longest wall time :meth:`open` waits for each answer of the server (s), in (0, 60].
    stale_periods : float
        No new measurement for this many periods (on ``clock``) latches a lost-link fault; >= 1.
        A measurement that took this much longer to arrive than the fastest one is stale.
    rearm : bool
        Whether :meth:`open` also clears a latched watchdog trip (``CMD_CLEAR``); default False:
        a trip waits for the operator.
    clock : Clock, optional
        Time source of the link check and of the command time stamps; default
        :class:`~evoctl.clock.MonotonicClock`.

    Notes
    -----
    :meth:`open` opens a session and sends ``CMD_RESET`` at 0 V (a new run at rest), then waits
    for the first measurement that echoes it; a server that reports a watchdog trip fails the
    open. Every :meth:`write` carries ``CMD_ARM`` until a measurement reports the server armed;
    from then on a measurement without ``ST_ARMED`` is a fault. :meth:`close` sends
    ``CMD_DISARM`` at 0 V. A fault sends
    ``CMD_DISARM`` too, best effort; the server's watchdog zeroes the motors anyway if that
    datagram is lost.
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        key: bytes,
        ts: float = 0.01,
        timeout: float = 1.0,
        stale_periods: float = 3.0,
        rearm: bool = False,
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
        self._ts = float(ts)
        self._timeout = float(timeout)
        self._stale = float(stale_periods) * float(ts)
        self._rearm = bool(rearm)
        self._clock: Clock = clock if clock is not None else MonotonicClock()
        self._link = _Link((host, port), _check_key(key), self._clock, self._stale)
        self._sample = Sample(0.0, 0.0, 0.0, 0.0, 0.0, 0)
        self._t_new = 0.0
        self._armed = False  # a measurement has reported the server armed for this session

    @property
    def address(self) -> tuple[str, int]:
        """The plant server's ``(host, port)``."""
        return self._link.addr

    @property
    def session(self) -> int:
        """Id of the current session (0 before the first open)."""
        return self._link.session

    @property
    def command_seq(self) -> int:
        """Sequence number of the last command sent."""
        return self._link.seq

    @property
    def echo_seq(self) -> int:
        """Sequence number of the last command the server reported as accepted."""
        frame = self._link.frame
        return 0 if frame is None else frame.echo_seq

    @property
    def status(self) -> int:
        """Status bits of the newest measurement (``ST_ARMED``, ``ST_WATCHDOG``)."""
        frame = self._link.frame
        return 0 if frame is None else frame.status

    @property
    def rejections(self) -> dict[str, int]:
        """Datagrams refused by reason (size, malformed, version, tag, session, replay, stale)."""
        return dict(self._link.rejections)

    @property
    def dropped_frames(self) -> int:
        """Datagrams that did not authenticate or decode."""
        r = self._link.rejections
        return sum(r.values()) - r["replay"] - r["stale"]

    @property
    def stale_frames(self) -> int:
        """Authentic datagrams dropped as out of order, repeated or too old."""
        return self._link.rejections["replay"] + self._link.rejections["stale"]

    @property
    def _where(self) -> str:
        return self._link.where

    def _accept(self) -> None:
        """Turn the newest frame into the current sample; raise on a server-side fault."""
        frame = self._link.frame
        assert frame is not None
        self._t_new = self._clock.now()
        self._sample = Sample(
            frame.t_plant, frame.pitch, frame.yaw, frame.pitch_rate, frame.yaw_rate, frame.seq
        )
        if frame.status & ST_WATCHDOG:
            raise PlantIOError(
                f"the plant server at {self._where} reports a watchdog trip; it stays at 0 V "
                f"until an operator clears it: evoctl plant-rearm {self._where} (with the same "
                "--key-file)"
            )
        if frame.status & ST_ARMED:
            self._armed = True
        elif self._armed:
            raise PlantIOError(f"the plant server at {self._where} is not armed")

    def _open(self) -> Sample:
        link = self._link
        link.connect(self._timeout)
        try:
            self._armed = False
            flags = CMD_RESET | (CMD_CLEAR if self._rearm else 0)
            link.wait_echo(link.send(0.0, 0.0, flags), self._timeout)
            self._accept()
            return self._sample
        except BaseException:
            link.close()
            raise

    def _read(self) -> Sample:
        if self._link.drain():
            self._accept()
        elif self._clock.now() - self._t_new > self._stale:
            raise PlantIOError(
                f"lost link to the plant server at {self._where}: no new measurement for "
                f"{self._clock.now() - self._t_new:.3f} s (limit {self._stale:.3f} s)"
            )
        return self._sample

    def _write(self, v_pitch: float, v_yaw: float) -> None:
        self._link.send(v_pitch, v_yaw, 0 if self._armed else CMD_ARM)

    def _safe_stop(self) -> None:
        self._link.send(0.0, 0.0, CMD_DISARM)

    def _close(self) -> None:
        link = self._link
        if link.sock is None:
            return
        try:
            link.send(0.0, 0.0, CMD_DISARM)
        except PlantIOError:
            pass
        finally:
            link.close()
