"""Clocks for timed objects: the wall clock for real time and a simulated clock for fast mode.

Every timed object in evoctl (the control loop, the simulated plant I/O, the supervisor) takes a
:class:`Clock`, so the same code runs against the wall clock (``--realtime``) and against a
simulated clock (``--fast``, tests), where sleeping costs no wall time and runs are deterministic.

- :class:`MonotonicClock`: ``time.perf_counter_ns`` with a hybrid sleep: the OS sleep
  (``clock_nanosleep`` since CPython 3.11) to ``spin_s`` before the deadline, then a busy wait on
  the counter. The OS sleep alone wakes up 50-100 microseconds late on a stock kernel; the short
  spin removes most of that at the cost of up to ``spin_s`` of one core per period.
- :class:`SimClock`: time moves only when someone sleeps or charges compute time with
  :meth:`SimClock.advance` (the fast mode charges the genetic loops' measured compute time, the
  paper's ``T = N Ts + T_M + T_C``).

Times are float seconds from an arbitrary origin (the clock's creation for
:class:`MonotonicClock`, ``t0`` for :class:`SimClock`).

References
----------
ros2_control ``sleep_for_periodic_cycle`` (absolute schedule); CPython bpo-21302 (absolute
``clock_nanosleep`` in ``time.sleep``); docs/safety.md, G1 and G2.
"""

from __future__ import annotations

import math
import time
from typing import Protocol, runtime_checkable

from evoctl.errors import ConfigError

__all__ = ["Clock", "MonotonicClock", "PeriodicSchedule", "SimClock", "missed_periods"]


def missed_periods(now: float, deadline: float, period: float) -> int:
    """Return how many releases of a periodic schedule ``now`` has missed, the rule of evoctl.

    A periodic task (the control loop, the plant server) that finds the deadline of its next
    release already past at ``now`` has missed ``ceil((now - deadline) / period)`` releases; it
    skips them and releases at the first deadline still ahead, never as a catch-up burst
    (ros2_control ``sleep_for_periodic_cycle``).

    Parameters
    ----------
    now : float
        Current time (s).
    deadline : float
        Scheduled time of the next release (s).
    period : float
        Period of the schedule (s), > 0.

    Returns
    -------
    int
        Missed releases, 0 if the deadline is still ahead (or now).
    """
    if now <= deadline:
        return 0
    # (a lateness of a whole number of periods, up to rounding, misses exactly that many)
    return max(math.ceil((now - deadline) / period - 1e-9), 0)


class PeriodicSchedule:
    """The releases of a periodic task on absolute deadlines, and the ones it missed.

    Release ``k`` is due at ``t0 + k period`` (never accumulated, so that no rounding drifts).
    A task that finds its next deadline already past skips the missed releases
    (:func:`missed_periods`) and counts them, instead of catching up in a burst. The control
    loop (:class:`evoctl.runtime.loop.ControlLoop`), its compiled fast mode
    (:mod:`evoctl.runtime.fastpath`) and the plant server (:class:`evoctl.io.server.PlantServer`)
    all keep their schedule in one of these.

    Parameters
    ----------
    period : float
        Period (s), finite and > 0.
    t0 : float, optional
        Time of release 0 (s).
    k : int, optional
        Index of the next release.

    Notes
    -----
    One period of a task: :meth:`catch_up` before waiting (it skips what was missed), wait until
    :meth:`next_release`, do the work, :meth:`advance`.
    """

    def __init__(self, period: float, t0: float = 0.0, k: int = 0) -> None:
        if not (isinstance(period, int | float) and math.isfinite(period) and period > 0):
            raise ConfigError(f"a period must be a finite time > 0 s, got {period!r}")
        self.period = float(period)
        """Period (s)."""
        self.t0 = float(t0)
        """Time of release 0 (s)."""
        self.k = int(k)
        """Index of the next release."""
        self.overruns = 0
        """Releases missed so far, ``sum ceil(lateness / period)``."""
        self.consecutive = 0
        """Releases in a row that found their deadline past (0 after one on time)."""

    def start(self, t0: float, k: int = 0) -> None:
        """Restart the schedule: release ``k`` is the next, release 0 due at ``t0`` (s)."""
        self.t0 = float(t0)
        self.k = int(k)

    def next_release(self) -> float:
        """Return when the next release is due (s)."""
        return self.t0 + self.k * self.period

    def catch_up(self, now: float) -> int:
        """Skip the releases whose deadline ``now`` has passed; return how many.

        The next release is then the first whose deadline is still ahead (or now). A release
        that missed some counts one more in :attr:`consecutive`; one on time resets it.
        """
        missed = missed_periods(now, self.t0 + self.k * self.period, self.period)
        if missed:
            self.k += missed
            self.overruns += missed
            self.consecutive += 1
        else:
            self.consecutive = 0
        return missed

    def advance(self, n: int = 1) -> None:
        """Count ``n`` releases done (the next one is ``n`` periods later)."""
        self.k += n

    def on_time(self, n: int) -> None:
        """Count ``n`` releases done, each on time (what ``n`` periods without a miss leave)."""
        if n > 0:
            self.consecutive = 0
            self.k += n


@runtime_checkable
class Clock(Protocol):
    """What a timed object needs from a clock."""

    def now(self) -> float:
        """Return the current time (s)."""
        ...

    def sleep_until(self, t: float) -> None:
        """Return at time ``t`` (s) or as soon as possible after it; at once if ``t`` is past."""
        ...


class MonotonicClock:
    """The wall clock: ``time.perf_counter_ns`` with a low-jitter hybrid sleep.

    Parameters
    ----------
    spin_s : float, optional
        How long before a deadline the OS sleep ends and the busy wait starts (s), in
        [0, 0.01]; default 0.8 ms. 0 gives a pure OS sleep (no spinning, more jitter).

    Notes
    -----
    :meth:`now` counts seconds from the creation of the clock; integer nanoseconds are kept
    internally so that the resolution does not degrade over long runs.
    """

    def __init__(self, spin_s: float = 0.0008) -> None:
        if not (isinstance(spin_s, int | float) and 0.0 <= spin_s <= 0.01):
            raise ConfigError(f"spin_s must be a time in [0, 0.01] s, got {spin_s!r}")
        self._origin_ns = time.perf_counter_ns()
        self._spin_ns = int(round(spin_s * 1e9))

    @property
    def spin_s(self) -> float:
        """Busy-wait lead before a deadline (s)."""
        return self._spin_ns * 1e-9

    def now(self) -> float:
        """Return the seconds elapsed since the clock was created."""
        return (time.perf_counter_ns() - self._origin_ns) * 1e-9

    def sleep_until(self, t: float) -> None:
        """Sleep until time ``t`` (s): OS sleep to ``spin_s`` before it, then spin.

        Parameters
        ----------
        t : float
            Deadline (s, on this clock's scale). A past or non-finite deadline returns at once.
        """
        if not math.isfinite(t):
            return
        target = self._origin_ns + int(t * 1e9)
        counter = time.perf_counter_ns
        remaining = target - counter()
        if remaining <= 0:
            return
        if remaining > self._spin_ns:
            time.sleep((remaining - self._spin_ns) * 1e-9)
        while counter() < target:
            pass


class SimClock:
    """A simulated clock: time advances only by :meth:`sleep_until` and :meth:`advance`.

    Parameters
    ----------
    t0 : float, optional
        Initial time (s), finite; default 0.

    Notes
    -----
    Sleeping to a past time does not move the clock back. Not thread-safe: one owner drives it.
    """

    def __init__(self, t0: float = 0.0) -> None:
        if not (isinstance(t0, int | float) and math.isfinite(t0)):
            raise ConfigError(f"t0 must be a finite time (s), got {t0!r}")
        self._t = float(t0)

    def now(self) -> float:
        """Return the simulated time (s)."""
        return self._t

    def sleep_until(self, t: float) -> None:
        """Jump to time ``t`` (s) if it is ahead; otherwise do nothing."""
        if t > self._t:
            self._t = float(t)

    def advance(self, dt: float) -> None:
        """Charge ``dt`` seconds of compute time (s), finite and >= 0, to the simulated time.

        Raises
        ------
        ConfigError
            If ``dt`` is negative or not finite.
        """
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt >= 0.0):
            raise ConfigError(f"advance needs a finite time >= 0 s, got {dt!r}")
        self._t += float(dt)
