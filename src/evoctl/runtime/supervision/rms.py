"""RMS of the two tracking errors over a sliding time window."""

from __future__ import annotations

import math
from collections import deque

__all__ = ["WindowRMS"]


class WindowRMS:
    """RMS of two signals over a sliding time window, O(1) per sample."""

    def __init__(self, span: float) -> None:
        self.span = span
        self.buf: deque[tuple[float, float, float]] = deque()
        self.s0 = 0.0
        self.s1 = 0.0
        self.t_start: float | None = None

    def reset(self) -> None:
        """Forget every sample."""
        self.buf.clear()
        self.s0 = 0.0
        self.s1 = 0.0
        self.t_start = None

    def push(self, t: float, a: float, b: float) -> None:
        """Add the sample ``(a, b)`` at time ``t`` (s) and drop those older than the span."""
        if self.t_start is None:
            self.t_start = t
        a2 = a * a
        b2 = b * b
        self.buf.append((t, a2, b2))
        self.s0 += a2
        self.s1 += b2
        buf = self.buf
        while buf and buf[0][0] <= t - self.span:
            _, x, y = buf.popleft()
            self.s0 -= x
            self.s1 -= y
        if len(buf) == 1:  # drop the rounding residue of the running sums
            self.s0, self.s1 = a2, b2

    def full(self, t: float) -> bool:
        """Whether the window covers its whole span at ``t``."""
        # The window covers the span once samples older than it have been seen.
        return self.t_start is not None and t - self.t_start >= self.span * (1.0 - 1e-9)

    def value(self) -> tuple[float, float]:
        """Return the RMS of both signals over the window (0 when empty)."""
        n = len(self.buf)
        if n == 0:
            return (0.0, 0.0)
        return (math.sqrt(max(self.s0, 0.0) / n), math.sqrt(max(self.s1, 0.0) / n))
