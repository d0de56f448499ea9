"""The sample window: a shared-memory ring buffer of the last N samples, for a learner process.

The control loop pushes one row per sample (:meth:`SharedWindow.push`, a few microseconds
of copying, no lock, no allocation); a learner process attached by name takes a consistent,
time-ordered :meth:`SharedWindow.snapshot` of the last rows whenever it starts an optimisation.

Row columns (:data:`WINDOW_COLUMNS`): ``t`` (s), ``v_pitch``, ``v_yaw`` (V), ``pitch``, ``yaw``,
``pitch_ref``, ``yaw_ref`` (rad), the columns of a data file
(docs/file-formats.md) plus the references; :mod:`evoctl.schema` defines them.

Consistency without locks (a seqlock per slot, the sequence being the row index): to push row
i the writer first announces ``started = i + 1``, copies the row into slot ``i mod N``, then
publishes ``count = i + 1``. The reader reads ``count`` (``c1``), copies the ring, then reads
``started`` (``s2``). Rows ``c1 - N .. c1 - 1`` were complete at ``c1``; during the copy the
writer may have overwritten, or be writing, the slots of rows ``< s2 - N``. So rows
``max(c1 - N, s2 - N, 0) .. c1 - 1`` are exactly consistent. The reader
never waits for the writer, and a slow reader gets a slightly shorter window instead of
retrying forever; a writer killed mid-row leaves the window readable.

Layout of the shared block::

    [0:8]    uint64 count of rows pushed so far (complete)
    [8:16]   uint64 capacity N
    [16:24]  uint64 started: rows whose write has begun
    [24:32]  uint64 reserved
    [32:]    float64 ring[N, 7]

References
----------
Lameter, "Effective synchronization on Linux/NUMA systems" (seqlocks), 2005; docs/architecture.md,
"One run" (the learner's sliding window, N = 1000 by default).
"""

from __future__ import annotations

from multiprocessing import resource_tracker, shared_memory
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from evoctl.errors import ConfigError
from evoctl.runtime._window_kernels import flag_out_of_range
from evoctl.schema import TIME, WINDOW_COLUMNS, WINDOW_FROM_SAMPLE, WINDOW_WIDTH

__all__ = [
    "DEFAULT_CAPACITY",
    "WINDOW_COLUMNS",
    "OutOfRangeCount",
    "SharedWindow",
    "WindowSnapshot",
    "decimate_rows",
]


def _untrack(shm: shared_memory.SharedMemory) -> None:
    """Stop this process's resource tracker from removing ``shm`` at exit (Python 3.11)."""
    try:
        resource_tracker.unregister(shm._name, "shared_memory")  # type: ignore[attr-defined]
    except Exception:  # noqa: BLE001 - the tracker is best effort
        pass


DEFAULT_CAPACITY = 1000
"""Default window length N (samples): the paper's 10 s at Ts = 0.01 s."""

_HEADER_BYTES = 32

# The window's columns in a sample row: a slice when they lead it (no index array to apply).
_FROM_SAMPLE: slice | NDArray[np.intp] = (
    slice(0, len(WINDOW_FROM_SAMPLE))
    if list(WINDOW_FROM_SAMPLE) == list(range(len(WINDOW_FROM_SAMPLE)))
    else np.asarray(WINDOW_FROM_SAMPLE)
)


class WindowSnapshot(NamedTuple):
    """A consistent copy of the newest rows of a :class:`SharedWindow`."""

    first: int
    """Index (number since the start of the run) of the first row."""
    data: NDArray[np.float64]
    """Rows, shape (n, 7), oldest first, columns :data:`WINDOW_COLUMNS`."""


class SharedWindow:
    """Ring buffer of the last ``capacity`` samples in shared memory; one writer, any readers.

    Use :meth:`create` in the loop's process and :meth:`attach` (by :attr:`name`) in a learner.

    Parameters
    ----------
    shm : multiprocessing.shared_memory.SharedMemory
        The block.
    owner : bool
        Whether this object created it.
    """

    def __init__(self, shm: shared_memory.SharedMemory, *, owner: bool) -> None:
        self._shm = shm
        self._owner = owner
        self._hdr = np.ndarray((4,), dtype=np.uint64, buffer=shm.buf, offset=0)
        cap = int(self._hdr[1])
        if cap < 1 or shm.size < _HEADER_BYTES + 8 * WINDOW_WIDTH * cap:
            raise ConfigError(f"shared block {shm.name!r} is not a sample window")
        self._cap = cap
        self._ring = np.ndarray(
            (cap, WINDOW_WIDTH), dtype=np.float64, buffer=shm.buf, offset=_HEADER_BYTES
        )

    @classmethod
    def create(cls, capacity: int = DEFAULT_CAPACITY, *, name: str | None = None) -> SharedWindow:
        """Create a window of ``capacity`` rows (1 <= capacity <= 10**7)."""
        if not (isinstance(capacity, int) and 1 <= capacity <= 10**7):
            raise ConfigError(f"window capacity must be an int in [1, 1e7], got {capacity!r}")
        size = _HEADER_BYTES + 8 * WINDOW_WIDTH * capacity
        shm = shared_memory.SharedMemory(name=name, create=True, size=size)
        hdr = np.ndarray((4,), dtype=np.uint64, buffer=shm.buf)
        hdr[:] = 0
        hdr[1] = capacity
        del hdr
        return cls(shm, owner=True)

    @classmethod
    def attach(cls, name: str, *, untrack: bool = False) -> SharedWindow:
        """Attach to a window made by :meth:`create` in another process.

        ``untrack``: stop this process's resource tracker from removing the block at exit.
        """
        shm = shared_memory.SharedMemory(name=name, create=False)
        if untrack:
            _untrack(shm)
        return cls(shm, owner=False)

    @property
    def name(self) -> str:
        """Name of the shared block, for :meth:`attach`."""
        return self._shm.name

    @property
    def capacity(self) -> int:
        """Rows kept (N)."""
        return self._cap

    @property
    def count(self) -> int:
        """Rows pushed since creation."""
        return int(self._hdr[0])

    def push(self, values: ArrayLike) -> None:
        """Append one row of 7 values (:data:`WINDOW_COLUMNS`); the single writer only."""
        hdr = self._hdr
        c = int(hdr[0])
        hdr[2] = c + 1  # announce: readers drop the row this slot held
        self._ring[c % self._cap] = values
        hdr[0] = c + 1  # publish only after the row is complete

    def push_sample_row(self, row: NDArray[np.float64]) -> None:
        """Append the window columns of a full sample row (the control loop's ``row``)."""
        hdr = self._hdr
        c = int(hdr[0])
        hdr[2] = c + 1
        np.take(row, WINDOW_FROM_SAMPLE, out=self._ring[c % self._cap])  # no temporary array
        hdr[0] = c + 1

    def push_sample_rows(self, rows: NDArray[np.float64]) -> None:
        """Append the window columns of sample rows, shape (n, len(SAMPLE_COLUMNS)), in order.

        The ring ends as after ``n`` calls of :meth:`push_sample_row`; readers drop the slots
        being overwritten before any of them changes.
        """
        cap = self._cap
        for i in range(0, rows.shape[0], cap):
            self._push_block(rows[i : i + cap])

    def _push_block(self, rows: NDArray[np.float64]) -> None:
        # At most `cap` rows: each slot is written once.
        n = rows.shape[0]
        cap = self._cap
        hdr = self._hdr
        c = int(hdr[0])
        hdr[2] = c + n
        cols = rows[:, _FROM_SAMPLE]
        lo = c % cap
        first = min(n, cap - lo)
        self._ring[lo : lo + first] = cols[:first]
        if first < n:
            self._ring[: n - first] = cols[first:]
        hdr[0] = c + n

    def snapshot(self, max_rows: int | None = None, *, attempts: int = 16) -> WindowSnapshot:
        """Return a consistent copy of the newest rows, oldest first. Never blocks.

        Parameters
        ----------
        max_rows : int, optional
            At most this many rows (the newest); all available by default.
        attempts : int, optional
            Copies tried when the writer overran the whole ring during a copy (only possible
            for a reader far slower than the writer).

        Returns
        -------
        WindowSnapshot
            Possibly fewer rows than the capacity (start of the run, or rows the writer
            overwrote during the copy); empty if every attempt was overrun.
        """
        cap = self._cap
        hdr = self._hdr
        ring = self._ring
        for _ in range(attempts):
            c1 = int(hdr[0])
            first = max(c1 - cap, 0)
            if max_rows is not None:
                first = max(first, c1 - max_rows)
            lo = first % cap  # only the rows asked for, in at most two slices
            if lo + (c1 - first) <= cap:
                data = ring[lo : lo + (c1 - first)].copy()
            else:
                data = np.concatenate((ring[lo:], ring[: lo + (c1 - first) - cap]))
            # Rows the writer announced meanwhile overwrote the slots of rows < s2 - cap.
            s2 = int(hdr[2])
            lo = max(first, s2 - cap)
            if lo < c1 or c1 == 0:
                return WindowSnapshot(lo, data[lo - first :])
        return WindowSnapshot(int(hdr[0]), np.empty((0, WINDOW_WIDTH)))

    def close(self) -> None:
        """Detach from the block. Idempotent."""
        if not hasattr(self, "_hdr"):
            return
        del self._hdr, self._ring
        self._shm.close()

    def unlink(self) -> None:
        """Remove the block (the creator, once every user has closed). Idempotent."""
        try:
            self._shm.unlink()
        except FileNotFoundError:
            pass


class OutOfRangeCount:
    """How many of a window's newest rows have ``|value| > bound`` in one column, kept up to date.

    The same answer as ``np.count_nonzero(np.abs(rows[:, column]) > bound)`` on a snapshot of
    the newest ``min(count, capacity)`` rows (NaN counts as within range, as in that test),
    but :meth:`count` only looks at the rows pushed since its last call: a run's readiness
    test looks at the window once per instance interval (0.2 s by default), when 20 of its
    1000 rows are new, and a copy or a scan of the whole ring costs more than the learner's
    decision needs. The window writer's
    own process only (it reads the ring without the seqlock).

    Parameters
    ----------
    window : SharedWindow
        The window watched.
    column : int
        Column of :data:`WINDOW_COLUMNS` (e.g. the pitch).
    bound : float
        Largest magnitude within range.
    """

    def __init__(self, window: SharedWindow, column: int, bound: float) -> None:
        self._window = window
        self._column = int(column)
        self._bound = float(bound)
        self._flags = np.zeros(window.capacity, dtype=bool)  # per ring slot: out of range
        self._out = 0  # number of true flags
        self._seen = 0  # rows of the window flagged so far

    def count(self) -> int:
        """Return the number of the newest ``min(count, capacity)`` rows out of range."""
        window = self._window
        c = window.count
        new = c - self._seen
        if new == 0:
            return self._out
        cap = window.capacity
        ring = window._ring
        spans: tuple[tuple[int, int], ...]
        if new >= cap:  # every slot was written since the last look
            spans = ((0, cap),)
        else:
            lo = self._seen % cap
            hi = lo + new
            spans = ((lo, hi),) if hi <= cap else ((lo, cap), (0, hi - cap))
        for a, b in spans:
            self._out += flag_out_of_range(ring, self._column, self._bound, self._flags, a, b)
        self._seen = c
        return self._out


def decimate_rows(rows: NDArray[np.float64], factor: int) -> NDArray[np.float64]:
    """Average window rows in blocks of ``factor`` (a loop faster than the learner's rate).

    Parameters
    ----------
    rows : ndarray, shape (n, 7)
        Window rows, oldest first (:data:`WINDOW_COLUMNS`).
    factor : int
        Block length (>= 1); a partial oldest block is dropped.

    Returns
    -------
    ndarray, shape (n // factor, 7)
        Per block: the time of its first row, and the means of the other columns (the voltages
        that acted on average over the block, and a mild anti-alias filter on the angles).
    """
    if factor == 1:
        return rows
    n = (rows.shape[0] // factor) * factor
    blocks = rows[rows.shape[0] - n :].reshape(-1, factor, rows.shape[1])
    out = blocks.mean(axis=1)
    out[:, TIME] = blocks[:, 0, TIME]
    return out
