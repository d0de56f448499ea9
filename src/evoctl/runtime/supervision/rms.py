"""RMS of the two tracking errors over a sliding time window."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["WindowRMS"]


class WindowRMS:
    """RMS of two signals over a sliding time window, O(1) per sample.

    The samples in the window live in a ring of arrays (``buf``, shape (capacity, 3): time, and
    the squares of both signals; ``head`` the oldest, ``n`` how many), so that the batched
    supervisor (:mod:`evoctl.runtime.supervision.batch`) works on the same storage as
    :meth:`push`. The running sums ``s0``, ``s1`` are updated with the same operations in the same
    order either way.
    """

    def __init__(self, span: float, capacity: int = 256) -> None:
        self.span = span
        self.buf = np.zeros((max(int(capacity), 1), 3))
        self.head = 0
        self.n = 0
        self.s0 = 0.0
        self.s1 = 0.0
        self.t_start: float | None = None

    def __len__(self) -> int:
        return self.n

    def reset(self) -> None:
        """Forget every sample."""
        self.head = 0
        self.n = 0
        self.s0 = 0.0
        self.s1 = 0.0
        self.t_start = None

    def reserve(self, extra: int) -> None:
        """Make room for ``extra`` more samples (the ring keeps its order, oldest at 0)."""
        cap = self.buf.shape[0]
        if self.n + extra <= cap:
            return
        size = max(self.n + extra, 2 * cap)
        buf = np.zeros((size, 3))
        buf[: self.n] = self.buf[(self.head + np.arange(self.n)) % cap]
        self.buf = buf
        self.head = 0

    def samples(self) -> list[tuple[float, float, float]]:
        """Return the samples in the window, oldest first: ``(t, a**2, b**2)``."""
        cap = self.buf.shape[0]
        return [tuple(r) for r in self.buf[(self.head + np.arange(self.n)) % cap].tolist()]

    def push(self, t: float, a: float, b: float) -> None:
        """Add the sample ``(a, b)`` at time ``t`` (s) and drop those older than the span."""
        if self.t_start is None:
            self.t_start = t
        a2 = a * a
        b2 = b * b
        self.reserve(1)
        buf = self.buf
        cap = buf.shape[0]
        row = buf[(self.head + self.n) % cap]
        row[0] = t
        row[1] = a2
        row[2] = b2
        self.n += 1
        s0 = self.s0 + a2
        s1 = self.s1 + b2
        head = self.head
        lim = t - self.span
        while self.n and float(buf[head, 0]) <= lim:
            s0 -= float(buf[head, 1])
            s1 -= float(buf[head, 2])
            head = (head + 1) % cap
            self.n -= 1
        self.head = head
        if self.n == 1:  # drop the rounding residue of the running sums
            s0, s1 = a2, b2
        self.s0 = s0
        self.s1 = s1

    def full(self, t: float) -> bool:
        """Whether the window covers its whole span at ``t``."""
        # The window covers the span once samples older than it have been seen.
        return self.t_start is not None and t - self.t_start >= self.span * (1.0 - 1e-9)

    def value(self) -> tuple[float, float]:
        """Return the RMS of both signals over the window (0 when empty)."""
        n = self.n
        if n == 0:
            return (0.0, 0.0)
        return (math.sqrt(max(self.s0, 0.0) / n), math.sqrt(max(self.s1, 0.0) / n))
