"""Latest-value mailboxes: the newest value from a producer to the control loop, never blocking.

A mailbox holds one value. The producer (supervisor, learner) posts it; the control loop takes
it at a sample boundary and gets the newest value once, or ``None`` when nothing new
arrived. Older values that were never taken are dropped: only the latest matters for gains
(the ``RealtimeThreadSafeBox`` idea of realtime_tools, but without any lock).

- :class:`LatestValueMailbox`: in one process (threads). ``post`` replaces one tuple reference,
  which is atomic under the GIL, so ``take`` never waits.
- :class:`SharedMailbox`: across processes, a fixed-size float64 payload in
  :mod:`multiprocessing.shared_memory` guarded by a seqlock: the writer makes the sequence number
  odd, writes, makes it even again; the reader copies and retries (a bounded number of times) when
  the number was odd or changed meanwhile. The writer holds nothing the reader waits on, so a
  writer killed mid-write costs only updates (the reader then sees ``None``), never a hang.
- :class:`SharedGainsMailbox`: a :class:`SharedMailbox` carrying a :class:`GainSet`.

Layout of the shared block (little-endian on the hosts we run on)::

    [0:8]   uint64 sequence number (even: stable; odd: write in progress)
    [8:16]  uint64 reserved
    [16:]   float64 payload[n]

References
----------
Lameter, "Effective synchronization on Linux/NUMA systems" (seqlocks), 2005; ros-controls
realtime_tools ``RealtimeThreadSafeBox``; docs/safety.md, G8.
"""

from __future__ import annotations

import math
from multiprocessing import resource_tracker, shared_memory
from typing import Generic, NamedTuple, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from evoctl.control.pid import DecoupledGains, PIDGains
from evoctl.errors import ConfigError

__all__ = [
    "GAINS_PAYLOAD_SIZE",
    "GainSet",
    "LatestValueMailbox",
    "SharedGainsMailbox",
    "SharedMailbox",
]

T = TypeVar("T")

_HEADER_BYTES = 16


class GainSet(NamedTuple):
    """A gain set offered to the control loop."""

    version: int
    """Identifier of the candidate (> 0, increasing); recorded with every sample it drives."""
    gains: DecoupledGains
    """The gains (ideal form of eq. 6)."""


class LatestValueMailbox(Generic[T]):
    """Single-slot, non-blocking latest-value mailbox for threads of one process.

    Notes
    -----
    ``post`` stores the pair ``(seq, value)`` in one attribute assignment; ``take`` reads that
    attribute once. Both are single bytecode-level reference operations, atomic under the GIL,
    so neither side ever blocks or sees a torn pair. One consumer is assumed.
    """

    def __init__(self) -> None:
        self._slot: tuple[int, T] | None = None
        self._seq = 0
        self._taken = 0

    def post(self, value: T) -> int:
        """Offer ``value``; it replaces any value not yet taken. Returns its sequence number."""
        self._seq += 1
        seq = self._seq
        self._slot = (seq, value)
        return seq

    def take(self) -> T | None:
        """Return the newest value if it was not taken before, else ``None``. Never blocks."""
        slot = self._slot
        if slot is None or slot[0] == self._taken:
            return None
        self._taken = slot[0]
        return slot[1]

    @property
    def posted(self) -> int:
        """Sequence number of the last posted value (0: none yet)."""
        return self._seq


def _untrack(shm: shared_memory.SharedMemory) -> None:
    """Stop this process's resource tracker from removing ``shm`` at exit (Python 3.11)."""
    try:
        resource_tracker.unregister(shm._name, "shared_memory")  # type: ignore[attr-defined]
    except Exception:  # noqa: BLE001 - the tracker is best effort
        pass


class SharedMailbox:
    """Single-slot latest-value mailbox of ``n`` float64 across processes (seqlock).

    Create it in one process with :meth:`create`, pass :attr:`name` and :attr:`n` to the other,
    which calls :meth:`attach`. One writer and one reader.

    Parameters
    ----------
    shm : multiprocessing.shared_memory.SharedMemory
        The block (use :meth:`create` or :meth:`attach`).
    n : int
        Payload size (number of float64).
    owner : bool
        Whether this object created the block (and :meth:`unlink` may remove it).
    retries : int
        How many times :meth:`take` re-reads a slot that changed under it before giving up.
    """

    def __init__(
        self, shm: shared_memory.SharedMemory, n: int, *, owner: bool, retries: int = 8
    ) -> None:
        if shm.size < _HEADER_BYTES + 8 * n:
            raise ConfigError(f"shared block {shm.name!r} is too small for a payload of {n}")
        self._shm = shm
        self._n = n
        self._owner = owner
        self._retries = retries
        self._seq = np.ndarray((2,), dtype=np.uint64, buffer=shm.buf, offset=0)
        self._data = np.ndarray((n,), dtype=np.float64, buffer=shm.buf, offset=_HEADER_BYTES)
        self._out = np.empty(n, dtype=np.float64)
        self._taken = 0

    @classmethod
    def create(cls, n: int, *, name: str | None = None) -> SharedMailbox:
        """Create a new shared block for a payload of ``n`` float64 (1 <= n <= 65536)."""
        if not (isinstance(n, int) and 1 <= n <= 65536):
            raise ConfigError(f"mailbox payload size n must be an int in [1, 65536], got {n!r}")
        shm = shared_memory.SharedMemory(name=name, create=True, size=_HEADER_BYTES + 8 * n)
        np.ndarray((2,), dtype=np.uint64, buffer=shm.buf)[:] = 0
        return cls(shm, n, owner=True)

    @classmethod
    def attach(cls, name: str, n: int, *, untrack: bool = False) -> SharedMailbox:
        """Attach to a block made by :meth:`create` in another process.

        Parameters
        ----------
        name : str
            :attr:`name` of the block.
        n : int
            Payload size it was created with.
        untrack : bool, optional
            Set it in a process *not* started by :mod:`multiprocessing` (which has a resource
            tracker of its own that would remove the block when that process exits). Processes
            started by multiprocessing share the creator's tracker and keep the default.
        """
        shm = shared_memory.SharedMemory(name=name, create=False)
        if untrack:
            _untrack(shm)
        return cls(shm, n, owner=False)

    @property
    def name(self) -> str:
        """Name of the shared block, for :meth:`attach`."""
        return self._shm.name

    @property
    def n(self) -> int:
        """Payload size (float64 values)."""
        return self._n

    @property
    def sequence(self) -> int:
        """Current sequence number (even when stable); ``sequence // 2`` values were posted."""
        return int(self._seq[0])

    def post(self, values: ArrayLike) -> None:
        """Write a payload of ``n`` float64 (the single writer only).

        Raises
        ------
        ConfigError
            If ``values`` does not have ``n`` elements.
        """
        v = np.asarray(values, dtype=np.float64).reshape(-1)
        if v.shape[0] != self._n:
            raise ConfigError(f"mailbox payload must have {self._n} values, got {v.shape[0]}")
        seq = self._seq
        seq[0] += np.uint64(1)  # odd: readers retry
        self._data[:] = v
        seq[0] += np.uint64(1)  # even: stable

    def take(self) -> NDArray[np.float64] | None:
        """Return a consistent copy of a newly posted payload, or ``None``. Never blocks.

        ``None`` means nothing new since the last take, or the writer was writing during every
        retry (try again at the next sample). The returned array is owned by the mailbox and
        overwritten by the next successful take; copy it to keep it.
        """
        seq = self._seq
        for _ in range(self._retries):
            s1 = int(seq[0])
            if s1 == self._taken:
                return None
            if s1 & 1:
                continue
            self._out[:] = self._data
            if int(seq[0]) == s1:
                self._taken = s1
                return self._out
        return None

    def close(self) -> None:
        """Detach from the block (the arrays of this object become unusable)."""
        del self._seq, self._data
        self._shm.close()

    def unlink(self) -> None:
        """Remove the block from the system (the creator, once every user has closed)."""
        self._shm.unlink()


GAINS_PAYLOAD_SIZE = 7
"""Float64 payload of a :class:`GainSet`: version, then kp, ki, kd of pitch and of yaw."""


def _gains_to_array(gs: GainSet) -> NDArray[np.float64]:
    g = gs.gains
    return np.array(
        [float(gs.version), *g.pitch, *g.yaw],
        dtype=np.float64,
    )


def _gains_from_array(a: NDArray[np.float64]) -> GainSet:
    version = float(a[0])
    return GainSet(
        version=int(version) if math.isfinite(version) else -1,
        gains=DecoupledGains(
            PIDGains(float(a[1]), float(a[2]), float(a[3])),
            PIDGains(float(a[4]), float(a[5]), float(a[6])),
        ),
    )


class SharedGainsMailbox:
    """A :class:`SharedMailbox` that carries :class:`GainSet` values between processes.

    Parameters
    ----------
    box : SharedMailbox
        A mailbox with a payload of :data:`GAINS_PAYLOAD_SIZE`.

    Notes
    -----
    The values are not validated here; the control loop checks them (finite) before use and
    the supervisor validates them (stability, margins) before posting.
    """

    def __init__(self, box: SharedMailbox) -> None:
        if box.n != GAINS_PAYLOAD_SIZE:
            raise ConfigError(
                f"a gains mailbox needs a payload of {GAINS_PAYLOAD_SIZE}, got {box.n}"
            )
        self.box = box
        """The underlying shared mailbox (name, close, unlink)."""

    @classmethod
    def create(cls) -> SharedGainsMailbox:
        """Create a new shared gains mailbox."""
        return cls(SharedMailbox.create(GAINS_PAYLOAD_SIZE))

    @classmethod
    def attach(cls, name: str, *, untrack: bool = False) -> SharedGainsMailbox:
        """Attach to a gains mailbox by name (``untrack``: see :meth:`SharedMailbox.attach`)."""
        return cls(SharedMailbox.attach(name, GAINS_PAYLOAD_SIZE, untrack=untrack))

    def post(self, value: GainSet) -> None:
        """Offer a gain set to the loop."""
        self.box.post(_gains_to_array(value))

    def take(self) -> GainSet | None:
        """Return the newest gain set once, or ``None``. Never blocks."""
        a = self.box.take()
        return None if a is None else _gains_from_array(a)
