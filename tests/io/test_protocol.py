"""The wire format: round trips, and garbage never decodes."""

from __future__ import annotations

import math
import struct
import zlib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.errors import PlantIOError
from evoctl.io.protocol import (
    CMD_ARM,
    CMD_DISARM,
    CMD_RESET,
    COMMAND_SIZE,
    MEASUREMENT_SIZE,
    ST_ARMED,
    ST_WATCHDOG,
    Command,
    MeasurementFrame,
    decode_command,
    decode_measurement,
    encode_command,
    encode_measurement,
)

finite = st.floats(allow_nan=False, allow_infinity=False)
u64 = st.integers(0, 2**64 - 1)
cmd_flags = st.sampled_from([0, CMD_ARM, CMD_DISARM, CMD_RESET, CMD_RESET | CMD_ARM])
commands = st.builds(Command, u64, finite, finite, finite, cmd_flags)
frames = st.builds(
    MeasurementFrame,
    u64,
    u64,
    finite,
    finite,
    finite,
    finite,
    finite,
    st.sampled_from([0, ST_ARMED, ST_WATCHDOG, ST_ARMED | ST_WATCHDOG]),
)


def test_sizes() -> None:
    assert COMMAND_SIZE == 44 and MEASUREMENT_SIZE == 68


@given(commands)
def test_command_round_trip(cmd: Command) -> None:
    data = encode_command(cmd)
    assert len(data) == COMMAND_SIZE
    assert decode_command(data) == cmd


@given(frames)
def test_measurement_round_trip(frame: MeasurementFrame) -> None:
    data = encode_measurement(frame)
    assert len(data) == MEASUREMENT_SIZE
    assert decode_measurement(data) == frame


@settings(max_examples=500)
@given(st.binary(max_size=100))
def test_garbage_never_decodes(data: bytes) -> None:
    with pytest.raises(PlantIOError):
        decode_command(data)
    with pytest.raises(PlantIOError):
        decode_measurement(data)


@settings(max_examples=300)
@given(commands, st.data())
def test_any_corruption_of_a_command_is_refused(cmd: Command, data: st.DataObject) -> None:
    raw = bytearray(encode_command(cmd))
    i = data.draw(st.integers(0, COMMAND_SIZE - 1))
    raw[i] ^= data.draw(st.integers(1, 255))
    with pytest.raises(PlantIOError):
        decode_command(bytes(raw))


@given(commands, st.binary(min_size=1, max_size=8))
def test_truncated_or_padded_command_is_refused(cmd: Command, extra: bytes) -> None:
    raw = encode_command(cmd)
    with pytest.raises(PlantIOError, match="44 bytes"):
        decode_command(raw + extra)
    with pytest.raises(PlantIOError, match="44 bytes"):
        decode_command(raw[: -len(extra)])


def _recrc(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


@pytest.mark.parametrize(
    ("field", "pattern"),
    [
        ("magic", "magic"),
        ("version", "version"),
        ("reserved", "reserved"),
        ("flags", "unknown bits"),
        ("armdisarm", "both"),
        ("nan", "finite"),
        ("inf", "finite"),
    ],
)
def test_well_framed_but_invalid_commands(field: str, pattern: str) -> None:
    fields = [b"EVCM", 1, 0, 0, 7, 1.0, 2.0, 3.0]
    if field == "magic":
        fields[0] = b"EVMS"
    elif field == "version":
        fields[1] = 2
    elif field == "reserved":
        fields[3] = 1
    elif field == "flags":
        fields[2] = 0x80
    elif field == "armdisarm":
        fields[2] = CMD_ARM | CMD_DISARM
    elif field == "nan":
        fields[6] = math.nan
    else:
        fields[7] = -math.inf
    raw = _recrc(struct.pack("<4sBBHQddd", *fields))
    with pytest.raises(PlantIOError, match=pattern):
        decode_command(raw)


def test_nonfinite_measurement_is_refused() -> None:
    body = struct.pack("<4sBBHQQddddd", b"EVMS", 1, 0, 0, 1, 0, 0.0, math.nan, 0.0, 0.0, 0.0)
    with pytest.raises(PlantIOError, match="pitch must be finite"):
        decode_measurement(_recrc(body))


@pytest.mark.parametrize(
    "cmd",
    [
        Command(1, 0.0, math.nan, 0.0),
        Command(-1, 0.0, 0.0, 0.0),
        Command(2**64, 0.0, 0.0, 0.0),
        Command(1, 0.0, 0.0, 0.0, 0x40),
    ],
)
def test_encoder_refuses_invalid_commands(cmd: Command) -> None:
    with pytest.raises(PlantIOError):
        encode_command(cmd)
