"""Latest-value mailboxes: the newest value from a producer to the control loop, never blocking.

A mailbox holds one value. The producer (supervisor, learner) posts it; the control loop takes
it at a sample boundary and gets the newest value once, or ``None`` when nothing new
arrived. Older values that were never taken are dropped: only the latest matters for gains
(the ``RealtimeThreadSafeBox`` idea of realtime_tools, but without any lock).

- :class:`LatestValueMailbox`: in one process (threads). ``post`` replaces one tuple reference,
  which is atomic under the GIL, so ``take`` never waits.

Gains reach the loop from the supervisor, which runs in the loop's process; the learner
process sends its results over a pipe (:mod:`evoctl.runtime.learner`).

References
----------
ros-controls realtime_tools ``RealtimeThreadSafeBox``; docs/safety.md, G8.
"""

from __future__ import annotations

from typing import Generic, NamedTuple, TypeVar

from evoctl.control.pid import DecoupledGains

__all__ = ["GainSet", "LatestValueMailbox"]

T = TypeVar("T")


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
