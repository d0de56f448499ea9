"""The wire format, version 2: round trips, and nothing that is not authentic decodes."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evoctl.errors import PlantIOError
from evoctl.io.auth import make_tag
from evoctl.io.protocol import (
    CMD_ARM,
    CMD_CLEAR,
    CMD_DISARM,
    CMD_RESET,
    COMMAND,
    MAX_DATAGRAM,
    MEASUREMENT,
    SIZES,
    ST_ARMED,
    ST_WATCHDOG,
    Command,
    FrameError,
    Hello,
    MeasurementFrame,
    Welcome,
    decode_command,
    decode_hello,
    decode_measurement,
    decode_welcome,
    encode_command,
    encode_hello,
    encode_measurement,
    encode_welcome,
    parse_header,
)

KEY = bytes(range(32))
OTHER = bytes(32)
finite = st.floats(allow_nan=False, allow_infinity=False)
u64 = st.integers(0, 2**64 - 1)
cmd_flags = st.sampled_from(
    [0, CMD_ARM, CMD_DISARM, CMD_RESET, CMD_CLEAR, CMD_RESET | CMD_ARM, CMD_CLEAR | CMD_ARM]
)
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
    assert SIZES == {1: 64, 2: 80, 3: 64, 4: 96} and MAX_DATAGRAM == 96


@settings(deadline=None)  # a loaded machine is slow, not wrong
@given(commands, u64)
def test_command_round_trip(cmd: Command, session: int) -> None:
    data = encode_command(cmd, session, KEY)
    assert len(data) == SIZES[COMMAND]
    header, back = decode_command(data, KEY)
    assert back == cmd and header.session == session


@settings(deadline=None)  # a loaded machine is slow, not wrong
@given(frames, u64, finite)
def test_measurement_round_trip(frame: MeasurementFrame, session: int, t: float) -> None:
    data = encode_measurement(frame, session, t, KEY)
    assert len(data) == SIZES[MEASUREMENT]
    header, back = decode_measurement(data, KEY)
    assert back == frame and header.session == session and header.t_sent == t


def test_handshake_round_trip() -> None:
    hello = Hello(1, 1.7e9, b"n" * 16)
    assert decode_hello(encode_hello(hello, KEY), KEY) == hello
    welcome = Welcome(99, 1, 1.7e9, b"n" * 16, b"s" * 16)
    assert decode_welcome(encode_welcome(welcome, KEY), KEY) == welcome


@settings(deadline=None)  # a loaded machine is slow, not wrong
@given(commands, frames)
def test_wrong_key_never_decodes(cmd: Command, frame: MeasurementFrame) -> None:
    with pytest.raises(FrameError) as err:
        decode_command(encode_command(cmd, 5, KEY), OTHER)
    assert err.value.reason == "tag"
    with pytest.raises(FrameError, match="bad tag"):
        decode_measurement(encode_measurement(frame, 5, 0.0, KEY), OTHER)


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=200))
def test_garbage_never_decodes(data: bytes) -> None:
    for decode in (decode_command, decode_measurement, decode_hello, decode_welcome):
        with pytest.raises(PlantIOError):
            decode(data, KEY)


@settings(max_examples=300, deadline=None)
@given(commands, st.data())
def test_any_bit_flip_of_a_command_is_refused(cmd: Command, data: st.DataObject) -> None:
    raw = bytearray(encode_command(cmd, 7, KEY))
    i = data.draw(st.integers(0, len(raw) - 1))
    raw[i] ^= data.draw(st.integers(1, 255))
    with pytest.raises(FrameError):
        decode_command(bytes(raw), KEY)


@settings(deadline=None)  # a loaded machine is slow, not wrong
@given(commands, st.binary(min_size=1, max_size=64))
def test_truncated_or_oversized_command_is_refused(cmd: Command, extra: bytes) -> None:
    raw = encode_command(cmd, 7, KEY)
    for bad in (raw + extra, raw[: -len(extra)]):
        with pytest.raises(FrameError) as err:
            decode_command(bad, KEY)
        assert err.value.reason == "size"


def _signed(fields: list[object], payload: bytes) -> bytes:
    body = struct.pack("<4sBBBBQQd", *fields) + payload
    return body + make_tag(KEY, body)


@pytest.mark.parametrize(
    ("field", "reason", "pattern"),
    [
        ("magic", "malformed", "magic"),
        ("version", "version", "version"),
        ("reserved", "malformed", "reserved"),
        ("flags", "malformed", "unknown bits"),
        ("armdisarm", "malformed", "both"),
        ("nan", "malformed", "finite"),
        ("inf", "malformed", "finite"),
        ("type", "malformed", "expected a command"),
    ],
)
def test_signed_but_invalid_commands(field: str, reason: str, pattern: str) -> None:
    """Even with a valid tag, a malformed datagram is refused, and says why."""
    fields: list[object] = [b"EVOC", 2, COMMAND, 0, 0, 5, 7, 1.0]
    payload = struct.pack("<dd", 2.0, 3.0)
    if field == "magic":
        fields[0] = b"EVXX"
    elif field == "version":
        fields[1] = 3
    elif field == "reserved":
        fields[4] = 1
    elif field == "flags":
        fields[3] = 0x80
    elif field == "armdisarm":
        fields[3] = CMD_ARM | CMD_DISARM
    elif field == "nan":
        payload = struct.pack("<dd", math.nan, 0.0)
    elif field == "inf":
        payload = struct.pack("<dd", 0.0, -math.inf)
    else:
        fields[2] = 1  # a HELLO's type on a command-sized datagram
        payload = b"x" * 16
    with pytest.raises(FrameError, match=pattern) as err:
        decode_command(_signed(fields, payload), KEY)
    assert err.value.reason == reason


def test_version_1_datagram_is_refused_as_version() -> None:
    import zlib

    body = struct.pack("<4sBBHQddd", b"EVCM", 1, CMD_RESET | CMD_ARM, 0, 2**64 - 1, 0.0, 24, 15)
    v1 = body + struct.pack("<I", zlib.crc32(body))
    with pytest.raises(FrameError, match="version 1") as err:
        parse_header(v1)
    assert err.value.reason == "version"


@pytest.mark.parametrize(
    "cmd",
    [
        Command(1, 0.0, math.nan, 0.0),
        Command(-1, 0.0, 0.0, 0.0),
        Command(2**64, 0.0, 0.0, 0.0),
        Command(1, 0.0, 0.0, 0.0, 0x40),
        Command(1, math.inf, 0.0, 0.0),
    ],
)
def test_encoder_refuses_invalid_commands(cmd: Command) -> None:
    with pytest.raises(PlantIOError):
        encode_command(cmd, 1, KEY)
