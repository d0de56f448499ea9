"""The wire format of the network HIL interface: two fixed-size little-endian UDP datagrams.

Command (client -> plant server), 44 bytes::

    offset size type  field
         0    4 bytes magic  b"EVCM"
         4    1 u8    version (1)
         5    1 u8    flags  (CMD_ARM | CMD_DISARM | CMD_RESET; other bits must be 0)
         6    2 u16   reserved, 0
         8    8 u64   seq     command sequence number, increasing
        16    8 f64   t_sent  client time of sending (s)
        24    8 f64   v_pitch pitch motor voltage (V)
        32    8 f64   v_yaw   yaw motor voltage (V)
        40    4 u32   crc32 of bytes 0..39 (zlib.crc32)

Measurement (plant server -> client), 68 bytes::

         0    4 bytes magic  b"EVMS"
         4    1 u8    version (1)
         5    1 u8    status (ST_ARMED | ST_WATCHDOG; other bits must be 0)
         6    2 u16   reserved, 0
         8    8 u64   seq       measurement sequence number, increasing
        16    8 u64   echo_seq  seq of the last command the server applied (0: none)
        24    8 f64   t_plant   plant time of the measurement (s)
        32    8 f64   pitch     (rad)
        40    8 f64   yaw       (rad)
        48    8 f64   pitch_rate (rad/s)
        56    8 f64   yaw_rate  (rad/s)
        64    4 u32   crc32 of bytes 0..63

The CRC makes a corrupted datagram fail to decode instead of becoming a plausible command
(UDP's own 16-bit checksum is optional and weak). The decoders refuse a wrong size, magic,
version, reserved field, unknown flag bits, a bad CRC and non-finite values, with a
:class:`~evoctl.errors.PlantIOError` that says which. This module is the only place that
knows the layout.

References
----------
Quanser QUARC HIL watchdog (the ``ST_WATCHDOG`` status); MAVLink 2 framing (magic, CRC,
sequence numbers); docs/safety.md, G6 and G12.
"""

from __future__ import annotations

import math
import struct
import zlib
from typing import NamedTuple

from evoctl.errors import PlantIOError

__all__ = [
    "CMD_ARM",
    "CMD_DISARM",
    "CMD_RESET",
    "COMMAND_SIZE",
    "MEASUREMENT_SIZE",
    "ST_ARMED",
    "ST_WATCHDOG",
    "VERSION",
    "Command",
    "MeasurementFrame",
    "decode_command",
    "decode_measurement",
    "encode_command",
    "encode_measurement",
]

VERSION = 1
"""Protocol version carried in every datagram."""

CMD_ARM = 0x01
"""Command flag: arm (apply the voltages, start the watchdog)."""
CMD_DISARM = 0x02
"""Command flag: disarm (motors to 0 V, watchdog off)."""
CMD_RESET = 0x04
"""Command flag: clear a latched watchdog trip and restart the plant at rest (new run)."""
_CMD_FLAGS = CMD_ARM | CMD_DISARM | CMD_RESET

ST_ARMED = 0x01
"""Measurement status: the server is armed and applies the commanded voltages."""
ST_WATCHDOG = 0x02
"""Measurement status: the watchdog tripped; motors at 0 V until a ``CMD_RESET``."""
_ST_FLAGS = ST_ARMED | ST_WATCHDOG

_CMD_MAGIC = b"EVCM"
_MEAS_MAGIC = b"EVMS"
_CMD_BODY = struct.Struct("<4sBBHQddd")
_MEAS_BODY = struct.Struct("<4sBBHQQddddd")
_CRC = struct.Struct("<I")
COMMAND_SIZE = _CMD_BODY.size + _CRC.size
"""Size of a command datagram (bytes): 44."""
MEASUREMENT_SIZE = _MEAS_BODY.size + _CRC.size
"""Size of a measurement datagram (bytes): 68."""
_U64_MAX = 2**64 - 1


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
    """Bit set of ``CMD_ARM``, ``CMD_DISARM``, ``CMD_RESET``."""


class MeasurementFrame(NamedTuple):
    """A decoded measurement datagram."""

    seq: int
    """Measurement sequence number (u64)."""
    echo_seq: int
    """Sequence number of the last command the server applied (0: none yet)."""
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


def _check_uint(name: str, value: int, top: int) -> None:
    if not (isinstance(value, int) and 0 <= value <= top):
        raise PlantIOError(f"{name} must be an integer in [0, {top}], got {value!r}")


def _check_finite(kind: str, names: tuple[str, ...], values: tuple[float, ...]) -> None:
    for name, value in zip(names, values, strict=True):
        if not math.isfinite(value):
            raise PlantIOError(f"{kind}: {name} must be finite, got {value!r}")


def _check_frame(kind: str, data: bytes, size: int, magic: bytes, body: struct.Struct) -> tuple:
    if len(data) != size:
        raise PlantIOError(f"{kind} datagram must be {size} bytes, got {len(data)}")
    (crc,) = _CRC.unpack_from(data, body.size)
    if zlib.crc32(data[: body.size]) != crc:
        raise PlantIOError(f"{kind} datagram has a bad CRC (corrupted)")
    fields = body.unpack_from(data)
    if fields[0] != magic:
        raise PlantIOError(f"{kind} datagram has magic {fields[0]!r}, expected {magic!r}")
    if fields[1] != VERSION:
        raise PlantIOError(f"{kind} datagram has version {fields[1]}, expected {VERSION}")
    if fields[3] != 0:
        raise PlantIOError(f"{kind} datagram has a non-zero reserved field {fields[3]}")
    return fields


def encode_command(cmd: Command) -> bytes:
    """Encode a command into its 44-byte datagram.

    Raises
    ------
    PlantIOError
        For a sequence number outside u64, unknown or contradictory flags (arm and disarm), or a
        non-finite time or voltage.
    """
    _check_uint("seq", cmd.seq, _U64_MAX)
    _check_uint("flags", cmd.flags, 0xFF)
    if cmd.flags & ~_CMD_FLAGS:
        raise PlantIOError(f"command flags {cmd.flags:#x} hold unknown bits")
    if cmd.flags & CMD_ARM and cmd.flags & CMD_DISARM:
        raise PlantIOError("command flags must not hold both CMD_ARM and CMD_DISARM")
    values = (float(cmd.t_sent), float(cmd.v_pitch), float(cmd.v_yaw))
    _check_finite("command", ("t_sent", "v_pitch", "v_yaw"), values)
    body = _CMD_BODY.pack(_CMD_MAGIC, VERSION, cmd.flags, 0, cmd.seq, *values)
    return body + _CRC.pack(zlib.crc32(body))


def decode_command(data: bytes) -> Command:
    """Decode a command datagram, refusing anything malformed.

    Raises
    ------
    PlantIOError
        For a wrong size, bad CRC, wrong magic or version, a non-zero reserved field, unknown or
        contradictory flags, or a non-finite time or voltage.
    """
    _, _, flags, _, seq, t_sent, v_p, v_y = _check_frame(
        "command", data, COMMAND_SIZE, _CMD_MAGIC, _CMD_BODY
    )
    if flags & ~_CMD_FLAGS:
        raise PlantIOError(f"command flags {flags:#x} hold unknown bits")
    if flags & CMD_ARM and flags & CMD_DISARM:
        raise PlantIOError("command flags must not hold both CMD_ARM and CMD_DISARM")
    _check_finite("command", ("t_sent", "v_pitch", "v_yaw"), (t_sent, v_p, v_y))
    return Command(seq, t_sent, v_p, v_y, flags)


def encode_measurement(frame: MeasurementFrame) -> bytes:
    """Encode a measurement into its 68-byte datagram.

    Raises
    ------
    PlantIOError
        For sequence numbers outside u64, unknown status bits or non-finite values.
    """
    _check_uint("seq", frame.seq, _U64_MAX)
    _check_uint("echo_seq", frame.echo_seq, _U64_MAX)
    _check_uint("status", frame.status, 0xFF)
    if frame.status & ~_ST_FLAGS:
        raise PlantIOError(f"measurement status {frame.status:#x} holds unknown bits")
    values = tuple(float(v) for v in frame[2:7])
    _check_finite("measurement", MeasurementFrame._fields[2:7], values)
    body = _MEAS_BODY.pack(
        _MEAS_MAGIC, VERSION, frame.status, 0, frame.seq, frame.echo_seq, *values
    )
    return body + _CRC.pack(zlib.crc32(body))


def decode_measurement(data: bytes) -> MeasurementFrame:
    """Decode a measurement datagram, refusing anything malformed.

    Raises
    ------
    PlantIOError
        For a wrong size, bad CRC, wrong magic or version, a non-zero reserved field, unknown
        status bits, or non-finite values.
    """
    fields = _check_frame("measurement", data, MEASUREMENT_SIZE, _MEAS_MAGIC, _MEAS_BODY)
    status, seq, echo = fields[2], fields[4], fields[5]
    if status & ~_ST_FLAGS:
        raise PlantIOError(f"measurement status {status:#x} holds unknown bits")
    t_plant, pitch, yaw, pitch_rate, yaw_rate = fields[6:11]
    _check_finite(
        "measurement", MeasurementFrame._fields[2:7], (t_plant, pitch, yaw, pitch_rate, yaw_rate)
    )
    return MeasurementFrame(seq, echo, t_plant, pitch, yaw, pitch_rate, yaw_rate, status)
