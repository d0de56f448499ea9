"""The wire format of the network HIL link, version 2: authenticated little-endian UDP datagrams.

Every datagram is one header, a fixed payload for its type and a tag::

    offset size type  field
         0    4 bytes magic    b"EVOC"
         4    1 u8    version  2
         5    1 u8    type     HELLO 1, WELCOME 2, COMMAND 3, MEASUREMENT 4
         6    1 u8    flags    COMMAND: CMD_* bits; MEASUREMENT: ST_* bits; else 0
         7    1 u8    reserved 0
         8    8 u64   session  session id (0 in HELLO)
        16    8 u64   seq      per sender and session: 1, 2, 3, ...
        24    8 f64   t_sent   sender's clock (s): HELLO and WELCOME Unix time, else monotonic
        32    n       payload  (below)
    32 + n   16 bytes tag      HMAC-SHA256(key, bytes 0 .. 31 + n), first 16 bytes

Payloads and sizes::

    HELLO        client -> server  16 B client nonce                              64 B in all
    WELCOME      server -> client  16 B client nonce (echoed), 16 B server nonce  80 B
    COMMAND      client -> server  f64 v_pitch, f64 v_yaw (V)                     64 B
    MEASUREMENT  server -> client  u64 echo_seq, f64 t_plant (s), pitch, yaw      96 B
                                   (rad), pitch_rate, yaw_rate (rad/s)

HELLO and WELCOME are signed with the pre-shared key; COMMAND and MEASUREMENT with the session
key (:func:`evoctl.io.auth.derive_session_key`). The decoders refuse, with a
:class:`FrameError` whose ``reason`` names the rule, a wrong size (``"size"``: truncated or
oversized), magic, type, reserved byte or unknown flag bits (``"malformed"``), another version
(``"version"``), a tag that does not verify (``"tag"``: unauthenticated or forged) and
non-finite values (``"malformed"``). The tag is checked before any field is trusted. Replay and
age checks need the session's state and are in :class:`evoctl.io.auth.ReplayGuard`. This
module is the only place that knows the layout.

Version 1 (44-byte commands with a CRC and no authentication) is gone: a version 1 datagram is
refused as ``"version"``.

References
----------
MAVLink 2 framing and message signing (magic, sequence numbers, signed time stamps); Quanser
QUARC HIL watchdog (the ``ST_WATCHDOG`` status); docs/protocol.md.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

from evoctl.errors import PlantIOError
from evoctl.io.auth import NONCE_SIZE, TAG_SIZE, make_tag, tag_ok

__all__ = [
    "CMD_ARM",
    "CMD_CLEAR",
    "CMD_DISARM",
    "CMD_RESET",
    "COMMAND",
    "HELLO",
    "MAX_DATAGRAM",
    "MEASUREMENT",
    "SIZES",
    "ST_ARMED",
    "ST_WATCHDOG",
    "VERSION",
    "WELCOME",
    "Command",
    "FrameError",
    "Header",
    "Hello",
    "MeasurementFrame",
    "Welcome",
    "decode_command",
    "decode_hello",
    "decode_measurement",
    "decode_welcome",
    "encode_command",
    "encode_hello",
    "encode_measurement",
    "encode_welcome",
    "parse_header",
]

VERSION = 2
"""Protocol version carried in every datagram."""

HELLO = 1
"""Datagram type: a client asks for a session."""
WELCOME = 2
"""Datagram type: the server opens the session."""
COMMAND = 3
"""Datagram type: motor voltages and flags, client to server."""
MEASUREMENT = 4
"""Datagram type: a plant measurement and status, server to client."""

CMD_ARM = 0x01
"""Command flag: arm (apply the voltages, start the watchdog); refused while tripped."""
CMD_DISARM = 0x02
"""Command flag: disarm (motors to 0 V, watchdog off)."""
CMD_RESET = 0x04
"""Command flag: put the simulated plant back to its initial state; only while disarmed."""
CMD_CLEAR = 0x08
"""Command flag: clear a latched watchdog trip (the operator's explicit re-arm); stays disarmed."""
_CMD_FLAGS = CMD_ARM | CMD_DISARM | CMD_RESET | CMD_CLEAR

ST_ARMED = 0x01
"""Measurement status: the server is armed and applies the commanded voltages."""
ST_WATCHDOG = 0x02
"""Measurement status: the watchdog tripped; motors at 0 V until a ``CMD_CLEAR``."""
_ST_FLAGS = ST_ARMED | ST_WATCHDOG

_MAGIC = b"EVOC"
_HEADER = struct.Struct("<4sBBBBQQd")
_PAYLOAD = {
    HELLO: struct.Struct(f"<{NONCE_SIZE}s"),
    WELCOME: struct.Struct(f"<{NONCE_SIZE}s{NONCE_SIZE}s"),
    COMMAND: struct.Struct("<dd"),
    MEASUREMENT: struct.Struct("<Qddddd"),
}
SIZES = {kind: _HEADER.size + p.size + TAG_SIZE for kind, p in _PAYLOAD.items()}
"""Size of each datagram type (bytes): HELLO 64, WELCOME 80, COMMAND 64, MEASUREMENT 96."""
MAX_DATAGRAM = max(SIZES.values())
"""Largest datagram (bytes); a receiver reads one byte more to see an oversized one."""
_U64_MAX = 2**64 - 1


class FrameError(PlantIOError):
    """A datagram refused by the decoder; ``reason`` is the rule (a counter's name)."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class Header(NamedTuple):
    """The header fields of a datagram."""

    kind: int
    """Datagram type (``HELLO``, ``WELCOME``, ``COMMAND``, ``MEASUREMENT``)."""
    flags: int
    """Flag or status bits."""
    session: int
    """Session id (u64)."""
    seq: int
    """Sequence number (u64)."""
    t_sent: float
    """Sender's time stamp (s)."""


class Hello(NamedTuple):
    """A decoded HELLO."""

    seq: int
    t_sent: float
    """Client's Unix time (s)."""
    nonce: bytes
    """Client nonce."""


class Welcome(NamedTuple):
    """A decoded WELCOME."""

    session: int
    """The session id the server chose (non-zero)."""
    seq: int
    t_sent: float
    client_nonce: bytes
    """The client's nonce, echoed."""
    server_nonce: bytes
    """The server's nonce."""


class Command(NamedTuple):
    """A decoded command datagram."""

    seq: int
    """Command sequence number (u64)."""
    t_sent: float
    """Client time of sending (s)."""
    v_pitch: float
    """Pitch motor voltage (V)."""
    v_yaw: float
    """Yaw motor voltage (V)."""
    flags: int = 0
    """Bit set of ``CMD_ARM``, ``CMD_DISARM``, ``CMD_RESET``, ``CMD_CLEAR``."""


class MeasurementFrame(NamedTuple):
    """A decoded measurement datagram."""

    seq: int
    """Measurement sequence number (u64)."""
    echo_seq: int
    """Sequence number of the last command the server accepted (0: none yet)."""
    t_plant: float
    """Plant time of the measurement (s)."""
    pitch: float
    """Pitch angle (rad)."""
    yaw: float
    """Yaw angle (rad)."""
    pitch_rate: float
    """Pitch rate estimate (rad/s)."""
    yaw_rate: float
    """Yaw rate estimate (rad/s)."""
    status: int = 0
    """Bit set of ``ST_ARMED``, ``ST_WATCHDOG``."""


# --- shared checks ------------------------------------------------------------------------------


def _check_uint(name: str, value: int, top: int) -> None:
    if not (isinstance(value, int) and 0 <= value <= top):
        raise PlantIOError(f"{name} must be an integer in [0, {top}], got {value!r}")


def _check_finite(kind: str, names: tuple[str, ...], values: tuple[float, ...]) -> None:
    for name, value in zip(names, values, strict=True):
        if not math.isfinite(value):
            raise FrameError("malformed", f"{kind}: {name} must be finite, got {value!r}")


def _check_command_flags(flags: int) -> None:
    if flags & ~_CMD_FLAGS:
        raise FrameError("malformed", f"command flags {flags:#x} hold unknown bits")
    if flags & CMD_ARM and flags & CMD_DISARM:
        raise FrameError("malformed", "command flags must not hold both CMD_ARM and CMD_DISARM")


def parse_header(data: bytes) -> Header:
    """Read and check the header of a datagram; the tag is not checked yet.

    Raises
    ------
    FrameError
        For a wrong size for its type (``"size"``), another version (``"version"``), or a wrong
        magic, unknown type or non-zero reserved byte (``"malformed"``).
    """
    n = len(data)
    if n < _HEADER.size or n > MAX_DATAGRAM:
        raise FrameError("size", f"datagram of {n} bytes (a datagram has 64 to 96)")
    magic, version, kind, flags, reserved, session, seq, t_sent = _HEADER.unpack_from(data)
    if magic != _MAGIC:
        if magic in (b"EVCM", b"EVMS"):  # the unauthenticated version 1
            raise FrameError("version", "a version 1 datagram (unauthenticated); expected 2")
        raise FrameError("malformed", f"datagram has magic {magic!r}, expected {_MAGIC!r}")
    if version != VERSION:
        raise FrameError("version", f"datagram has version {version}, expected {VERSION}")
    size = SIZES.get(kind)
    if size is None:
        raise FrameError("malformed", f"datagram has unknown type {kind}")
    if n != size:
        raise FrameError("size", f"datagram of type {kind} must be {size} bytes, got {n}")
    if reserved != 0:
        raise FrameError("malformed", f"datagram has a non-zero reserved byte {reserved}")
    return Header(kind, flags, session, seq, t_sent)


def _open(data: bytes, key: bytes, kind: int, name: str) -> tuple[Header, tuple]:
    header = parse_header(data)
    if header.kind != kind:
        raise FrameError("malformed", f"expected a {name} datagram, got type {header.kind}")
    body = len(data) - TAG_SIZE
    if not tag_ok(key, data[:body], data[body:]):
        raise FrameError("tag", f"{name} datagram does not authenticate (bad tag)")
    return header, _PAYLOAD[kind].unpack_from(data, _HEADER.size)


def _seal(
    kind: int, flags: int, session: int, seq: int, t_sent: float, payload: bytes, key: bytes
) -> bytes:
    _check_uint("session", session, _U64_MAX)
    _check_uint("seq", seq, _U64_MAX)
    if not math.isfinite(t_sent):
        raise PlantIOError(f"t_sent must be finite, got {t_sent!r}")
    body = _HEADER.pack(_MAGIC, VERSION, kind, flags, 0, session, seq, t_sent) + payload
    return body + make_tag(key, body)


def _check_nonce(name: str, nonce: bytes) -> None:
    if not (isinstance(nonce, bytes) and len(nonce) == NONCE_SIZE):
        raise PlantIOError(f"{name} must be {NONCE_SIZE} bytes")


# --- the four datagrams -------------------------------------------------------------------------


def encode_hello(hello: Hello, key: bytes) -> bytes:
    """Encode and sign (pre-shared key) a HELLO."""
    _check_nonce("nonce", hello.nonce)
    payload = _PAYLOAD[HELLO].pack(hello.nonce)
    return _seal(HELLO, 0, 0, hello.seq, float(hello.t_sent), payload, key)


def decode_hello(data: bytes, key: bytes) -> Hello:
    """Verify (pre-shared key) and decode a HELLO; raises :class:`FrameError`."""
    header, (nonce,) = _open(data, key, HELLO, "hello")
    if header.flags or header.session:
        raise FrameError("malformed", "hello must have flags 0 and session 0")
    _check_finite("hello", ("t_sent",), (header.t_sent,))
    return Hello(header.seq, header.t_sent, nonce)


def encode_welcome(welcome: Welcome, key: bytes) -> bytes:
    """Encode and sign (pre-shared key) a WELCOME."""
    _check_nonce("client_nonce", welcome.client_nonce)
    _check_nonce("server_nonce", welcome.server_nonce)
    if welcome.session == 0:
        raise PlantIOError("a session id must not be 0")
    payload = _PAYLOAD[WELCOME].pack(welcome.client_nonce, welcome.server_nonce)
    return _seal(WELCOME, 0, welcome.session, welcome.seq, float(welcome.t_sent), payload, key)


def decode_welcome(data: bytes, key: bytes) -> Welcome:
    """Verify (pre-shared key) and decode a WELCOME; raises :class:`FrameError`."""
    header, (client_nonce, server_nonce) = _open(data, key, WELCOME, "welcome")
    if header.flags or header.session == 0:
        raise FrameError("malformed", "welcome must have flags 0 and a session id")
    _check_finite("welcome", ("t_sent",), (header.t_sent,))
    return Welcome(header.session, header.seq, header.t_sent, client_nonce, server_nonce)


def encode_command(cmd: Command, session: int, key: bytes) -> bytes:
    """Encode and sign (session key) a command.

    Raises
    ------
    PlantIOError
        For a sequence number outside u64, unknown or contradictory flags (arm and disarm), or a
        non-finite time or voltage.
    """
    _check_uint("flags", cmd.flags, 0xFF)
    _check_command_flags(cmd.flags)
    values = (float(cmd.t_sent), float(cmd.v_pitch), float(cmd.v_yaw))
    _check_finite("command", ("t_sent", "v_pitch", "v_yaw"), values)
    payload = _PAYLOAD[COMMAND].pack(values[1], values[2])
    return _seal(COMMAND, cmd.flags, session, cmd.seq, values[0], payload, key)


def decode_command(data: bytes, key: bytes) -> tuple[Header, Command]:
    """Verify (session key) and decode a command; return its header and the command.

    Raises
    ------
    FrameError
        As :func:`parse_header`, for a bad tag, unknown or contradictory flags, or a non-finite
        time or voltage.
    """
    header, (v_p, v_y) = _open(data, key, COMMAND, "command")
    _check_command_flags(header.flags)
    _check_finite("command", ("t_sent", "v_pitch", "v_yaw"), (header.t_sent, v_p, v_y))
    return header, Command(header.seq, header.t_sent, v_p, v_y, header.flags)


def encode_measurement(frame: MeasurementFrame, session: int, t_sent: float, key: bytes) -> bytes:
    """Encode and sign (session key) a measurement sent at ``t_sent`` (server clock, s).

    Raises
    ------
    PlantIOError
        For sequence numbers outside u64, unknown status bits or non-finite values.
    """
    _check_uint("echo_seq", frame.echo_seq, _U64_MAX)
    _check_uint("status", frame.status, 0xFF)
    if frame.status & ~_ST_FLAGS:
        raise PlantIOError(f"measurement status {frame.status:#x} holds unknown bits")
    values = tuple(float(v) for v in frame[2:7])
    _check_finite("measurement", MeasurementFrame._fields[2:7], values)
    payload = _PAYLOAD[MEASUREMENT].pack(frame.echo_seq, *values)
    return _seal(MEASUREMENT, frame.status, session, frame.seq, float(t_sent), payload, key)


def decode_measurement(data: bytes, key: bytes) -> tuple[Header, MeasurementFrame]:
    """Verify (session key) and decode a measurement; return its header and the frame.

    Raises
    ------
    FrameError
        As :func:`parse_header`, for a bad tag, unknown status bits or non-finite values.
    """
    header, (echo, t_plant, pitch, yaw, pitch_rate, yaw_rate) = _open(
        data, key, MEASUREMENT, "measurement"
    )
    if header.flags & ~_ST_FLAGS:
        raise FrameError("malformed", f"measurement status {header.flags:#x} holds unknown bits")
    values = (t_plant, pitch, yaw, pitch_rate, yaw_rate)
    _check_finite(
        "measurement", ("t_sent", *MeasurementFrame._fields[2:7]), (header.t_sent, *values)
    )
    frame = MeasurementFrame(header.seq, echo, *values, status=header.flags)
    return header, frame
