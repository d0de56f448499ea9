"""ReplayIO: a recorded data table played back on a clock."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from evoctl.clock import SimClock
from evoctl.datafile import DataTable, write_data
from evoctl.errors import DataFileError, PlantIOError
from evoctl.io.base import check_plant_io
from evoctl.io.replay import ReplayIO

TS = 0.01


def _table(n: int = 200) -> DataTable:
    t = 3.0 + np.arange(n) * TS
    return DataTable(
        t=t,
        v_pitch=np.full(n, 10.0),
        v_yaw=np.zeros(n),
        pitch=-0.7 + 0.5 * np.sin(t),
        yaw=0.1 * t,
    )


def test_contract() -> None:
    clock = SimClock()
    check_plant_io(ReplayIO(_table(), clock), advance=lambda: clock.sleep_until(clock.now() + TS))


def test_plays_the_rows_on_the_clock(tmp_path: Path) -> None:
    table = _table()
    path = tmp_path / "rec.csv"
    write_data(path, table)
    clock = SimClock(100.0)
    io = ReplayIO.from_file(path, clock)
    first = io.open()
    assert first.seq == 0 and first.t == 0.0 and first.pitch == pytest.approx(table.pitch[0])
    clock.sleep_until(clock.now() + 2.5 * TS)
    s = io.read()
    assert s.seq == 2 and s.t == pytest.approx(2 * TS)
    assert s.pitch == pytest.approx(table.pitch[2])
    assert s.pitch_rate == pytest.approx((table.pitch[2] - table.pitch[1]) / TS)
    assert s.yaw_rate == pytest.approx(0.1)
    io.write((30.0, 1.0))
    io.close()
    w = io.written
    assert w.shape == (2, 3)
    assert w[0].tolist() == pytest.approx([2.5 * TS, 24.0, 1.0])  # clipped by the seam
    assert w[1, 1:].tolist() == [0.0, 0.0]


def test_end_of_recording_faults() -> None:
    clock = SimClock()
    io = ReplayIO(_table(10), clock)
    io.open()
    clock.sleep_until(9 * TS)
    assert io.read().seq == 9
    clock.sleep_until(10 * TS)
    with pytest.raises(PlantIOError, match="end of the recording"):
        io.read()


def test_needs_angles() -> None:
    t = np.arange(5) * TS
    with pytest.raises(DataFileError, match="pitch"):
        ReplayIO(DataTable(t=t, v_pitch=t, v_yaw=t), SimClock())
