"""The link between a run and its console process: one shared-memory block, three rings.

The run (the control loop's process) is the only writer of two rings and the only reader of the
third; the console process is the other side. No side ever waits for the other:

- **samples**: a ring of ``n_slots`` rows of float64 (the sample row of
  :data:`~evoctl.record.rundir.SAMPLE_COLUMNS` plus the wall time of publication). The writer
  overwrites the oldest row; a reader that falls behind by more than ``n_slots`` rows loses the
  oldest ones (it sees how many) and never blocks the writer.
- **messages** (run -> console) and **commands** (console -> run): single-producer
  single-consumer byte rings of length-prefixed JSON records. A record that does not fit in the
  free space is dropped and counted; the writer never waits.

The indices are 64-bit counters in the block's header, each written by one side only. A writer
stores the data before it advances its counter, and a reader reads the counter before the data
(x86 and ARM64 keep the order of these stores as seen through one shared mapping for aligned
8-byte words written by a single thread; the sample reader also re-checks the counter after
copying to discard rows overwritten meanwhile).
"""

from __future__ import annotations

import json
import time
from multiprocessing import shared_memory
from typing import Any

import numpy as np
from numpy.typing import NDArray

from evoctl.errors import ConfigError
from evoctl.record.rundir import SAMPLE_COLUMNS

__all__ = ["ROW_WIDTH", "Channel"]

FloatArray = NDArray[np.float64]

ROW_WIDTH = len(SAMPLE_COLUMNS) + 1
"""Floats per published sample: the sample row, then the wall time of publication (s, epoch)."""

_HEADER_WORDS = 16
# Header words (uint64): layout, then the counters.
_N_SLOTS, _OUT_CAP, _IN_CAP = 0, 1, 2
_S_WRITE = 3  # samples written (run)
_O_WRITE, _O_READ, _O_DROP = 4, 5, 6  # messages: bytes written (run), read (console), dropped
_I_WRITE, _I_READ, _I_DROP = 7, 8, 9  # commands: bytes written (console), read (run), dropped
_LEN = 4  # bytes of a record's length prefix


class _ByteRing:
    """One SPSC ring of length-prefixed records over a shared buffer."""

    def __init__(self, data: NDArray[np.uint8], hdr: NDArray[np.uint64], w: int, r: int, d: int):
        self.data = data
        self.cap = data.shape[0]
        self.hdr = hdr
        self.w, self.r, self.d = w, r, d

    def put(self, payload: bytes) -> bool:
        hdr = self.hdr
        w = int(hdr[self.w])
        free = self.cap - (w - int(hdr[self.r]))
        need = _LEN + len(payload)
        if need > free:
            hdr[self.d] += 1
            return False
        self._write(w, len(payload).to_bytes(_LEN, "little") + payload)
        hdr[self.w] = w + need  # after the data: the reader only sees complete records
        return True

    def _write(self, pos: int, b: bytes) -> None:
        start = pos % self.cap
        n = len(b)
        first = min(n, self.cap - start)
        src = np.frombuffer(b, dtype=np.uint8)
        self.data[start : start + first] = src[:first]
        if first < n:
            self.data[: n - first] = src[first:]

    def _read(self, pos: int, n: int) -> bytes:
        start = pos % self.cap
        first = min(n, self.cap - start)
        out = self.data[start : start + first].tobytes()
        if first < n:
            out += self.data[: n - first].tobytes()
        return out

    def get_all(self, limit: int = 10_000) -> list[bytes]:
        hdr = self.hdr
        w = int(hdr[self.w])
        r = int(hdr[self.r])
        out: list[bytes] = []
        while r < w and len(out) < limit:
            n = int.from_bytes(self._read(r, _LEN), "little")
            out.append(self._read(r + _LEN, n))
            r += _LEN + n
        hdr[self.r] = r
        return out

    @property
    def dropped(self) -> int:
        return int(self.hdr[self.d])


class Channel:
    """The shared block between a run and its console (module docstring).

    Use :meth:`create` in the run's process and :meth:`attach` (by :attr:`name`) in the console.

    Parameters
    ----------
    shm : multiprocessing.shared_memory.SharedMemory
        The block (created or attached).
    owner : bool
        Whether this side created the block (and unlinks it in :meth:`close`).
    """

    def __init__(self, shm: shared_memory.SharedMemory, owner: bool) -> None:
        self._shm = shm
        self._owner = owner
        buf = shm.buf
        assert buf is not None
        self._hdr = np.ndarray((_HEADER_WORDS,), dtype=np.uint64, buffer=buf)
        n = int(self._hdr[_N_SLOTS])
        oc = int(self._hdr[_OUT_CAP])
        ic = int(self._hdr[_IN_CAP])
        off = _HEADER_WORDS * 8
        self._rows: FloatArray = np.ndarray(
            (n, ROW_WIDTH), dtype=np.float64, buffer=buf, offset=off
        )
        off += n * ROW_WIDTH * 8
        out = np.ndarray((oc,), dtype=np.uint8, buffer=buf, offset=off)
        off += oc
        inn = np.ndarray((ic,), dtype=np.uint8, buffer=buf, offset=off)
        self._out = _ByteRing(out, self._hdr, _O_WRITE, _O_READ, _O_DROP)
        self._in = _ByteRing(inn, self._hdr, _I_WRITE, _I_READ, _I_DROP)
        self._n = n
        self._next_row = 0  # the reader's position (console side)
        self.lost_rows = 0
        """Rows the reader missed because the writer overwrote them first."""

    @classmethod
    def create(
        cls, n_slots: int = 8192, message_bytes: int = 1 << 20, command_bytes: int = 1 << 16
    ) -> Channel:
        """Make a new block; the run's process calls this.

        Parameters
        ----------
        n_slots : int
            Sample rows kept (8192: 82 s at 100 Hz, 8 s at 1 kHz).
        message_bytes, command_bytes : int
            Capacities of the two byte rings.
        """
        if n_slots < 16 or message_bytes < 4096 or command_bytes < 4096:
            raise ConfigError("channel too small: n_slots >= 16 and rings >= 4096 bytes")
        size = _HEADER_WORDS * 8 + n_slots * ROW_WIDTH * 8 + message_bytes + command_bytes
        shm = shared_memory.SharedMemory(create=True, size=size)
        assert shm.buf is not None
        hdr = np.ndarray((_HEADER_WORDS,), dtype=np.uint64, buffer=shm.buf)
        hdr[:] = 0
        hdr[_N_SLOTS] = n_slots
        hdr[_OUT_CAP] = message_bytes
        hdr[_IN_CAP] = command_bytes
        return cls(shm, owner=True)

    @classmethod
    def attach(cls, name: str) -> Channel:
        """Open the block made by :meth:`create` in another process."""
        try:
            shm = shared_memory.SharedMemory(name=name, create=False)
        except FileNotFoundError:
            raise ConfigError(f"no run channel named {name!r}") from None
        # (Left registered: a spawned child shares the creator's resource tracker, and the
        # creator unlinks the block.)
        return cls(shm, owner=False)

    @property
    def name(self) -> str:
        """Name of the shared block, for :meth:`attach`."""
        return self._shm.name

    # -- run side ------------------------------------------------------------------------------

    def publish_sample(self, row: FloatArray) -> None:
        """Store one sample row (shape (len(SAMPLE_COLUMNS),)); overwrite the oldest. O(1)."""
        hdr = self._hdr
        k = int(hdr[_S_WRITE])
        slot = self._rows[k % self._n]
        slot[:-1] = row
        slot[-1] = time.time()
        hdr[_S_WRITE] = k + 1

    def publish(self, message: dict[str, Any]) -> bool:
        """Send one JSON message to the console; False (and counted) if the ring is full."""
        return self._out.put(json.dumps(message, default=_json_default).encode())

    def commands(self) -> list[dict[str, Any]]:
        """Take the operator commands that arrived (never blocks; usually empty)."""
        out = []
        for b in self._in.get_all(limit=64):
            try:
                obj = json.loads(b)
            except ValueError:
                continue
            if isinstance(obj, dict):
                out.append(obj)
        return out

    # -- console side --------------------------------------------------------------------------

    def read_samples(self) -> FloatArray:
        """Return the rows published since the last call, shape (n, ROW_WIDTH), oldest first."""
        end = int(self._hdr[_S_WRITE])
        start = max(self._next_row, end - self._n)
        self.lost_rows += start - self._next_row
        if end <= start:
            return np.zeros((0, ROW_WIDTH))
        idx = np.arange(start, end) % self._n
        rows = self._rows[idx]  # a copy
        # Rows the writer may have overwritten while we copied are not trusted.
        after = int(self._hdr[_S_WRITE])
        ok_from = max(start, after - self._n + 1)
        self.lost_rows += ok_from - start
        self._next_row = end
        return rows[ok_from - start :]

    def messages(self) -> list[dict[str, Any]]:
        """Take the run's messages that arrived."""
        return [json.loads(b) for b in self._out.get_all()]

    def send_command(self, command: dict[str, Any]) -> bool:
        """Queue an operator command for the run; False if the ring is full."""
        return self._in.put(json.dumps(command).encode())

    @property
    def samples_written(self) -> int:
        """Rows the run published so far."""
        return int(self._hdr[_S_WRITE])

    @property
    def dropped_messages(self) -> int:
        """Messages the run dropped because the console did not keep up."""
        return self._out.dropped

    def close(self) -> None:
        """Release the mapping (and, on the creating side, remove the block)."""
        # numpy views keep the buffer exported: drop them first.
        del self._rows, self._hdr
        self._out.data = self._in.data = np.zeros(0, dtype=np.uint8)
        self._out.hdr = self._in.hdr = np.zeros(16, dtype=np.uint64)
        try:
            self._shm.close()
        except BufferError:
            pass
        if self._owner:
            try:
                self._shm.unlink()
            except FileNotFoundError:
                pass


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")
