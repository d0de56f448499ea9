"""The PlantIO seam: state machine, command validation, the contract checker."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoctl.errors import ConfigError, PlantIOError
from evoctl.io.base import (
    VOLTAGE_LIMITS,
    IOState,
    PlantIO,
    PlantIOBase,
    PlantIOContractError,
    Sample,
    check_plant_io,
    validate_command,
)


class RecordingIO(PlantIOBase):
    """A fake plant: every reading is a new sample; writes are recorded."""

    def __init__(self, fail_read_at: int | None = None) -> None:
        super().__init__()
        self.writes: list[tuple[float, float]] = []
        self.k = 0
        self.fail_read_at = fail_read_at
        self.closed_with_zero = False

    def _open(self) -> Sample:
        self.k = 0
        return Sample(0.0, -0.7, 0.0, 0.0, 0.0, 0)

    def _read(self) -> Sample:
        self.k += 1
        if self.fail_read_at is not None and self.k >= self.fail_read_at:
            raise PlantIOError("link lost")
        return Sample(0.01 * self.k, -0.7, 0.0, 0.0, 0.0, self.k)

    def _write(self, v_pitch: float, v_yaw: float) -> None:
        self.writes.append((v_pitch, v_yaw))

    def _close(self) -> None:
        self.writes.append((0.0, 0.0))


def test_recording_io_keeps_the_contract() -> None:
    io = RecordingIO()
    check_plant_io(io)
    assert isinstance(io, PlantIO)
    assert all(math.isfinite(v) for w in io.writes for v in w)


def test_nan_command_writes_zero_and_latches() -> None:
    io = RecordingIO()
    io.open()
    io.write((3.0, 1.0))
    with pytest.raises(PlantIOError, match="non-finite"):
        io.write(np.array([math.nan, 1.0]))
    assert io.writes[-1] == (0.0, 0.0)
    assert io.state is IOState.FAULTED and "non-finite" in (io.fault or "")
    with pytest.raises(PlantIOError, match="faulted"):
        io.write((1.0, 1.0))
    with pytest.raises(PlantIOError, match="faulted"):
        io.read()
    io.close()
    assert io.state is IOState.CLOSED
    io.open()  # the explicit reset re-arms
    assert io.state is IOState.OPEN and io.fault is None


def test_clipping_to_amplifier_limits() -> None:
    io = RecordingIO()
    with io:
        io.write((100.0, -100.0))
        io.write((-1e300, 1e300))
        io.write((1.0, 2.0))
        assert io.clipped_writes == 2
    lim_p, lim_y = VOLTAGE_LIMITS
    assert io.writes[:3] == [(lim_p, -lim_y), (-lim_p, lim_y), (1.0, 2.0)]


def test_read_failure_latches_and_zeroes() -> None:
    io = RecordingIO(fail_read_at=2)
    io.open()
    io.read()
    io.write((5.0, 5.0))
    with pytest.raises(PlantIOError, match="link lost"):
        io.read()
    assert io.state is IOState.FAULTED
    assert io.writes[-1] == (0.0, 0.0)


@pytest.mark.parametrize("bad", [(1.0,), (1.0, 2.0, 3.0), "ab", None, ("x", 1.0)])
def test_bad_shape_is_config_error_and_changes_nothing(bad: object) -> None:
    io = RecordingIO()
    with io:
        with pytest.raises(ConfigError, match="two voltages"):
            io.write(bad)  # type: ignore[arg-type]
        assert io.state is IOState.OPEN and io.writes == []


def test_closed_refuses_and_open_twice_refused() -> None:
    io = RecordingIO()
    with pytest.raises(PlantIOError, match="closed"):
        io.read()
    io.open()
    with pytest.raises(PlantIOError, match="open"):
        io.open()
    io.close()
    io.close()


def test_validate_command_never_passes_out_of_range_finite() -> None:
    rng = np.random.default_rng(1)
    for u in rng.normal(0, 100, (200, 2)):
        v_p, v_y, clipped = validate_command(u)
        assert abs(v_p) <= VOLTAGE_LIMITS[0] and abs(v_y) <= VOLTAGE_LIMITS[1]
        assert clipped == bool(abs(u[0]) > VOLTAGE_LIMITS[0] or abs(u[1]) > VOLTAGE_LIMITS[1])


class BrokenIO(RecordingIO):
    """Lets a NaN through: the checker must catch it."""

    def write(self, u):  # type: ignore[no-untyped-def,override]
        self._require_open("write")
        v_p, v_y, _ = validate_command(u)
        self._write(v_p, v_y)


def test_checker_catches_a_broken_implementation() -> None:
    with pytest.raises(PlantIOContractError, match="NaN"):
        check_plant_io(BrokenIO())


def test_checker_catches_a_missing_member() -> None:
    with pytest.raises(PlantIOContractError, match="protocol"):
        check_plant_io(object())  # type: ignore[arg-type]
