"""A recorded data file behind the plant I/O seam, for tests and offline development.

:class:`ReplayIO` plays the angles of a data file (columns ``t``, ``pitch``, ``yaw``)
back on a clock: a read at ``t_open + s`` returns the last recorded row at or before
``t[0] + s``. The rates are backward differences of the recorded angles (the file holds no
rates). Written commands do not act on anything; they are kept, with their times, so a test can
compare what a controller commanded with what was recorded. Reading past the end of the
recording raises :class:`~evoctl.errors.PlantIOError` (the run cannot go on).

References
----------
docs/file-formats.md (data files); :mod:`evoctl.datafile`.
"""

from __future__ import annotations

import os

import numpy as np
import numpy.typing as npt

from evoctl.clock import Clock
from evoctl.datafile import DataTable, read_data
from evoctl.errors import DataFileError, PlantIOError
from evoctl.io.base import PlantIOBase, Sample

__all__ = ["ReplayIO"]

FloatArray = npt.NDArray[np.float64]

_EPS = 1e-9


class ReplayIO(PlantIOBase):
    """A :class:`~evoctl.io.base.PlantIO` that replays a recorded data table on a clock.

    Parameters
    ----------
    table : DataTable
        Recorded data with at least two rows and the columns ``t``, ``pitch``, ``yaw``.
    clock : Clock
        Time source; the recording starts at :meth:`open`.

    Raises
    ------
    DataFileError
        If the table lacks ``pitch`` or ``yaw`` or has fewer than two rows.
    """

    def __init__(self, table: DataTable, clock: Clock) -> None:
        super().__init__()
        if table.n < 2:
            raise DataFileError(f"{table.source}: a replay needs at least 2 rows, got {table.n}")
        t = table.t - table.t[0]
        pitch, yaw = table.column("pitch"), table.column("yaw")
        dt = np.diff(t)
        rates = np.zeros((table.n, 2))
        rates[1:, 0] = np.diff(pitch) / dt
        rates[1:, 1] = np.diff(yaw) / dt
        self._t = t
        self._rows = np.column_stack([t, pitch, yaw, rates])
        # The last row lasts as long as the interval before it.
        self._end = float(t[-1] + dt[-1])
        self._clock = clock
        self._t_open = 0.0
        self._written: list[tuple[float, float, float]] = []
        self._source = table.source

    @classmethod
    def from_file(cls, path: str | os.PathLike[str], clock: Clock) -> ReplayIO:
        """Replay a data file (csv or mat) read with :func:`evoctl.datafile.read_data`."""
        return cls(read_data(path, required=("t", "pitch", "yaw")), clock)

    @property
    def written(self) -> FloatArray:
        """Commands written since :meth:`open`: rows ``[t, v_pitch, v_yaw]`` (s, V), (n, 3)."""
        return np.array(self._written, dtype=np.float64).reshape(-1, 3)

    def _sample(self) -> Sample:
        s = self._clock.now() - self._t_open
        if s >= self._end - _EPS:
            raise PlantIOError(f"{self._source}: end of the recording at {self._end:.6g} s")
        k = max(0, int(np.searchsorted(self._t, s + _EPS, side="right")) - 1)
        t, pitch, yaw, pitch_rate, yaw_rate = (float(v) for v in self._rows[k])
        return Sample(t, pitch, yaw, pitch_rate, yaw_rate, k)

    def _open(self) -> Sample:
        self._t_open = self._clock.now()
        self._written = []
        return self._sample()

    def _read(self) -> Sample:
        return self._sample()

    def _write(self, v_pitch: float, v_yaw: float) -> None:
        self._written.append((self._clock.now() - self._t_open, v_pitch, v_yaw))

    def _close(self) -> None:
        self._write(0.0, 0.0)
