"""The supervisor's per-sample rules, compiled: written once, for one row or many.

Every sample goes through the same rules (the table in docs/architecture.md): the tracking
monitor takes the errors (a set-point change restarts its RMS window and opens a grace time), the
fallback is armed, engaged on an envelope breach or near the stops and released after a while
inside a fraction of the envelope, and, while the PID drives, the degradation and halt tests run.
This module owns those rules and the state they keep: :func:`apply_row` applies them to one row,
:func:`scan_rows` to a block of rows up to the first that decides something. Both return an
:class:`Outcome` (what was decided and why), and the state is updated as the decision says, so
that :class:`~evoctl.runtime.supervision.tracking.Tracking` and
:class:`~evoctl.runtime.supervision.fallback.Fallback` only word it (the reasons, the details, the
:class:`~evoctl.runtime.supervision.decision.Decision` records) and carry its effects on the other
state machines (a retune request, the gain dwell, the model's anchor).

The state of both machines and of the RMS window is one float array (:class:`RowRules`, the slot
names below; a flag is 0.0 / 1.0, a ``*_KNOWN`` flag stands for "a value is set"); the window's
samples are a ring of rows ``(t, e_pitch**2, e_yaw**2)``. The operator's commands change the same
state through the same compiled effects (:func:`halt`, :func:`resume`, :func:`engage`,
:func:`release`). numba without ``fastmath``: a row gives the same decisions and numbers whether
it goes through :func:`apply_row` alone or inside :func:`scan_rows`
(``tests/runtime/test_supervisor_rows.py``); ``tests/oracles.py`` states the rules in plain
Python (``supervisor_rules_oracle``).
"""

from __future__ import annotations

import math
from enum import IntFlag

import numpy as np
from numpy.typing import NDArray

from evoctl._jit import njit
from evoctl.plants.heli2dof import PITCH_STOP_DEG
from evoctl.runtime.supervision.config import SupervisorConfig

__all__ = ["Outcome", "RowRules", "apply_row", "engage", "halt", "release", "resume", "scan_rows"]

FloatArray = NDArray[np.float64]


class Outcome(IntFlag):
    """What the rules decided on a row (0: nothing), and why the fallback engaged."""

    ENGAGED = 1
    """The fallback took over (automatically)."""
    RELEASED = 2
    """The PID is back."""
    RESUMED = 4
    """The genetic loops resume (degraded tracking or an engagement while halted)."""
    RETUNE = 8
    """A retune is asked for (trigger "tracking degraded")."""
    HALTED = 16
    """The genetic loops halt."""
    PITCH_ERROR = 32
    """Engaged: the pitch error is beyond the (widened) envelope."""
    YAW_ERROR = 64
    """Engaged: the yaw error is beyond the (widened) envelope."""
    NEAR_STOP = 128
    """Engaged: the pitch is within the stop margin of the stops."""
    NEED_ROOM = 256
    """Nothing applied: the RMS window's ring is full (:meth:`RowRules.grow`, then again)."""


_ENGAGED = Outcome.ENGAGED.value
_RELEASED = Outcome.RELEASED.value
_RESUMED = Outcome.RESUMED.value
_RETUNE = Outcome.RETUNE.value
_HALTED = Outcome.HALTED.value
_PITCH_ERROR = Outcome.PITCH_ERROR.value
_YAW_ERROR = Outcome.YAW_ERROR.value
_NEAR_STOP = Outcome.NEAR_STOP.value
_NEED_ROOM = Outcome.NEED_ROOM.value

# State slots. Tracking: the last set points, the grace time after a set-point change and the
# envelope's widening for it, since when tracking is satisfactory, evolving or halted, the RMS at
# the last halt, the last resume, the last "tracking degraded" retune, the halted model's level.
# The RMS window: ring head and count, the running sums of squares, its first sample's time.
# Fallback: armed, engaged, held by the operator, since when the errors are inside the release
# band. Given by the other machines before each call: a retune outstanding, the model confirmed.
(
    REFS_KNOWN, REF0, REF1, GRACE_UNTIL, ALLOW0, ALLOW1, SAT_KNOWN, SAT_SINCE, EVOLVING,
    BASE0, BASE1, RESUMED_AT, DEG_KNOWN, DEG_LAST, MON_KNOWN, MON_LEVEL,
    HEAD, COUNT, S0, S1, TSTART_KNOWN, TSTART,
    ARMED, ACTIVE, HELD, INSIDE_KNOWN, INSIDE_SINCE,
    OUTSTANDING, CONFIRMED,
) = range(29)  # fmt: skip
N_STATE = 29
# Then the constants, in the units the rules compare in (rad for the envelope and the stops, deg
# for RMS).
(
    _K_GRACE, _K_SPAN, _K_RE0, _K_RE1, _K_RFACTOR, _K_SAT0, _K_SAT1, _K_HOLD, _K_EVOLVE,
    _K_RINTERVAL, _K_ENV0, _K_ENV1, _K_STOP, _K_RFRAC, _K_RELEASE,
) = range(N_STATE, N_STATE + 15)  # fmt: skip
# Then the numbers a decision is worded with: the errors (rad; inf for a non-finite one), the pitch
# (rad), the envelope's limits (rad), the RMS errors and their degradation thresholds (deg).
(
    OUT_EP, OUT_EY, OUT_PITCH, OUT_LIM_P, OUT_LIM_Y, OUT_RMS0, OUT_RMS1, OUT_THR0, OUT_THR1,
) = range(N_STATE + 15, N_STATE + 24)  # fmt: skip
N_SLOTS = N_STATE + 24
# (One array for the three: every array a compiled call takes costs about 12 ns a row in
# scan_rows, which calls apply_row.)

_RAD2DEG = 180.0 / math.pi  # math.degrees multiplies by this constant


@njit
def _pymax(a: float, b: float) -> float:
    # Python's max(a, b): the first argument unless the second is larger.
    return b if b > a else a


@njit
def reset_window(st: FloatArray) -> None:
    """Forget every sample of the RMS window."""
    st[HEAD] = 0.0
    st[COUNT] = 0.0
    st[S0] = 0.0
    st[S1] = 0.0
    st[TSTART_KNOWN] = 0.0


@njit
def _rms(s0: float, s1: float, n: float) -> tuple[float, float]:
    # The RMS from the running sums of squares and the count (scalars: a call that passes
    # arrays costs reference counting, per row).
    if n == 0.0:
        return (0.0, 0.0)
    return (_RAD2DEG * math.sqrt(_pymax(s0, 0.0) / n), _RAD2DEG * math.sqrt(_pymax(s1, 0.0) / n))


@njit
def rms_deg(st: FloatArray) -> tuple[float, float]:
    """RMS of the pitch and yaw errors over the window (deg; 0 when empty)."""
    return _rms(st[S0], st[S1], st[COUNT])


@njit
def halt(st: FloatArray) -> None:
    """Halt the genetic loops; the RMS now is the settled level the thresholds scale with."""
    r0, r1 = rms_deg(st)
    st[EVOLVING] = 0.0
    st[SAT_KNOWN] = 0.0
    st[BASE0] = r0
    st[BASE1] = r1


@njit
def resume(st: FloatArray, t: float) -> None:
    """Resume the genetic loops at ``t`` (s); the next halt takes its own monitor level."""
    st[EVOLVING] = 1.0
    st[RESUMED_AT] = t
    st[MON_KNOWN] = 0.0


@njit
def engage(st: FloatArray, held: bool) -> None:
    """Hand the plant to the fallback (``held``: by the operator, released only by the operator).

    Satisfactory tracking so far is forgotten.
    """
    st[ACTIVE] = 1.0
    st[HELD] = 1.0 if held else 0.0
    st[INSIDE_KNOWN] = 0.0
    st[SAT_KNOWN] = 0.0


@njit
def release(st: FloatArray) -> None:
    """Hand the plant back to the PID; the RMS window starts again."""
    st[ACTIVE] = 0.0
    st[HELD] = 0.0
    st[INSIDE_KNOWN] = 0.0
    reset_window(st)


@njit
def apply_row(
    t: float,
    ep: float,
    ey: float,
    p: float,
    has_refs: bool,
    pr: float,
    yr: float,
    st: FloatArray,
    buf: FloatArray,
) -> int:
    """Apply the per-sample rules to one row; return the :class:`Outcome` (0: nothing decided).

    Parameters
    ----------
    t : float
        Sample time (s), not before the last row's.
    ep, ey : float
        Pitch and yaw error, reference minus measurement (rad); a non-finite one makes both
        inf (a breach, never "satisfactory", not in the RMS window).
    p : float
        Measured pitch (rad), for the stops.
    has_refs : bool
        Whether ``pr``, ``yr`` are given.
    pr, yr : float
        Set points (rad); a change restarts the RMS window and opens the grace time.
    st : numpy.ndarray, shape (N_SLOTS,)
        The state, updated in place (with the decision's effects on it), the constants, and
        the numbers a decision is worded with, set here (:class:`RowRules`).
    buf : numpy.ndarray, shape (capacity, 3)
        The RMS window's ring.

    Returns
    -------
    int
        An :class:`Outcome` value. ``NEED_ROOM`` applies nothing.
    """
    if st[COUNT] >= buf.shape[0]:
        return _NEED_ROOM
    if not (math.isfinite(ep) and math.isfinite(ey)):
        ep = math.inf
        ey = math.inf
    st[OUT_EP] = ep
    st[OUT_EY] = ey
    st[OUT_PITCH] = p
    # -- the tracking monitor takes the sample
    if has_refs:
        if st[REFS_KNOWN] != 0.0 and (abs(pr - st[REF0]) > 1e-6 or abs(yr - st[REF1]) > 1e-6):
            reset_window(st)
            st[SAT_KNOWN] = 0.0
            st[GRACE_UNTIL] = t + st[_K_GRACE]
            # The step itself is not a breach: the envelope widens by its size for the grace time.
            st[ALLOW0] = abs(pr - st[REF0])
            st[ALLOW1] = abs(yr - st[REF1])
        st[REFS_KNOWN] = 1.0
        st[REF0] = pr
        st[REF1] = yr
    if math.isfinite(ep):
        # Add (ep, ey) to the RMS window (there is room) and drop the samples older than the
        # span; the running sums are updated in this order, and restart from the one sample left
        # (no rounding residue).
        cap = buf.shape[0]
        if st[TSTART_KNOWN] == 0.0:
            st[TSTART_KNOWN] = 1.0
            st[TSTART] = t
        a2 = ep * ep
        b2 = ey * ey
        head = int(st[HEAD])
        n = int(st[COUNT])
        i = (head + n) % cap
        buf[i, 0] = t
        buf[i, 1] = a2
        buf[i, 2] = b2
        n += 1
        s0 = st[S0] + a2
        s1 = st[S1] + b2
        lim = t - st[_K_SPAN]
        while n > 0 and buf[head, 0] <= lim:
            s0 -= buf[head, 1]
            s1 -= buf[head, 2]
            head = (head + 1) % cap
            n -= 1
        if n == 1:
            s0 = a2
            s1 = b2
        st[HEAD] = head
        st[COUNT] = n
        st[S0] = s0
        st[S1] = s1
    # -- the fallback: armed once inside the envelope (the take-off from the stop does not trip it)
    abs_p = abs(ep)
    abs_y = abs(ey)
    env0 = st[_K_ENV0]
    env1 = st[_K_ENV1]
    if st[ARMED] == 0.0 and abs_p <= env0 and abs_y <= env1:
        st[ARMED] = 1.0
    if st[ACTIVE] != 0.0:
        f = st[_K_RFRAC]
        inside = abs_p <= f * env0 and abs_y <= f * env1 and abs(p) <= st[_K_STOP]
        if not inside:
            st[INSIDE_KNOWN] = 0.0
        elif st[INSIDE_KNOWN] == 0.0:
            st[INSIDE_KNOWN] = 1.0
            st[INSIDE_SINCE] = t
        if st[HELD] != 0.0 or st[INSIDE_KNOWN] == 0.0 or t - st[INSIDE_SINCE] < st[_K_RELEASE]:
            return 0
        release(st)
        return _RELEASED
    if st[ARMED] == 0.0:
        return 0
    if t < st[GRACE_UNTIL]:
        lim_p = env0 + st[ALLOW0]
        lim_y = env1 + st[ALLOW1]
    else:
        lim_p = env0 + 0.0
        lim_y = env1 + 0.0
    st[OUT_LIM_P] = lim_p
    st[OUT_LIM_Y] = lim_y
    why = 0
    if abs_p > lim_p:
        why |= _PITCH_ERROR
    if abs_y > lim_y:
        why |= _YAW_ERROR
    if abs(p) > st[_K_STOP]:
        why |= _NEAR_STOP
    if why != 0:
        # np.bool_, not a literal False: one signature with the bool of the fallback machine
        engage(st, np.bool_(False))  # type: ignore[arg-type]
        why |= _ENGAGED | _RETUNE
        if st[EVOLVING] == 0.0:
            resume(st, t)
            why |= _RESUMED
        return why
    # -- the PID drives: the degradation and halt tests, once the window covers its span and
    # outside the grace time
    full = st[TSTART_KNOWN] != 0.0 and t - st[TSTART] >= st[_K_SPAN] * (1.0 - 1e-9)
    if not full or t < st[GRACE_UNTIL]:
        st[SAT_KNOWN] = 0.0
        return 0
    r0, r1 = _rms(st[S0], st[S1], st[COUNT])
    thr0 = _pymax(st[_K_RE0], st[_K_RFACTOR] * st[BASE0])
    thr1 = _pymax(st[_K_RE1], st[_K_RFACTOR] * st[BASE1])
    st[OUT_RMS0] = r0
    st[OUT_RMS1] = r1
    st[OUT_THR0] = thr0
    st[OUT_THR1] = thr1
    evolving = st[EVOLVING] != 0.0
    outstanding = st[OUTSTANDING] != 0.0
    if r0 > thr0 or r1 > thr1:
        st[SAT_KNOWN] = 0.0
        if evolving and (
            outstanding or (st[DEG_KNOWN] != 0.0 and t - st[DEG_LAST] < st[_K_RINTERVAL])
        ):
            return 0  # at most one retune per interval, none while one is outstanding
        st[DEG_KNOWN] = 1.0
        st[DEG_LAST] = t
        if evolving:
            return _RETUNE
        resume(st, t)
        return _RESUMED | _RETUNE
    may_halt = (
        evolving
        and r0 < st[_K_SAT0]
        and r1 < st[_K_SAT1]
        and st[CONFIRMED] != 0.0
        and not outstanding
        and t - st[RESUMED_AT] >= st[_K_EVOLVE]
    )
    if not may_halt:
        st[SAT_KNOWN] = 0.0
        return 0
    if st[SAT_KNOWN] == 0.0:
        st[SAT_KNOWN] = 1.0
        st[SAT_SINCE] = t
    if t - st[SAT_SINCE] < st[_K_HOLD]:
        return 0
    halt(st)
    return _HALTED


@njit
def scan_rows(
    i0: int,
    i1: int,
    t: FloatArray,
    rows: FloatArray,
    st: FloatArray,
    buf: FloatArray,
) -> tuple[int, int]:
    """Apply :func:`apply_row` to rows ``i0, i0 + 1, ..., i1 - 1`` up to the first that decides.

    The errors are ``ref - measurement``.

    Parameters
    ----------
    i0, i1 : int
        First row and the row after the last.
    t : numpy.ndarray, shape (m,)
        Sample times (s).
    rows : numpy.ndarray, shape (4, m)
        Pitch, yaw, pitch set point and yaw set point of each sample (rad), one row each.
    st, buf : numpy.ndarray
        As for :func:`apply_row`.

    Returns
    -------
    j : int
        The first row whose outcome is not 0 (applied, unless ``NEED_ROOM``), or ``i1``.
    outcome : int
        Its :class:`Outcome` value (0 for ``i1``).
    """
    # np.bool_, not a literal True: numba would compile apply_row for Literal[bool](True)
    # beside the bool of RowRules.apply (one more signature to compile).
    has_refs = np.bool_(True)
    for j in range(i0, i1):
        p = rows[0, j]
        pr = rows[2, j]
        yr = rows[3, j]
        code = apply_row(t[j], pr - p, yr - rows[1, j], p, has_refs, pr, yr, st, buf)  # type: ignore[arg-type]
        if code != 0:
            return j, code
    return i1, 0


class RowRules:
    """The state the per-sample rules keep, and their constants, for one supervisor.

    Parameters
    ----------
    config : SupervisorConfig
    capacity : int
        First size of the RMS window's ring (it grows as needed).

    Attributes
    ----------
    state : numpy.ndarray, shape (N_SLOTS,)
        The slots named in this module: the state (tracking, the RMS window, the fallback),
        the constants, and the numbers of the last decision (``OUT_*``).
    buf : numpy.ndarray, shape (capacity, 3)
        The RMS window's ring.
    """

    def __init__(self, config: SupervisorConfig, capacity: int = 256) -> None:
        d2r = math.pi / 180.0
        c = config
        st = np.zeros(N_SLOTS)
        st[_K_GRACE : _K_RELEASE + 1] = np.array(
            [
                c.reference_grace_s,
                c.metric_window_s,
                *c.retune_error_deg,
                c.retune_factor,
                *c.satisfied_error_deg,
                c.hold_s,
                c.min_evolve_s,
                c.retune_interval_s,
                c.envelope_deg[0] * d2r,
                c.envelope_deg[1] * d2r,
                (PITCH_STOP_DEG - c.stop_margin_deg) * d2r,
                c.release_fraction,
                c.release_s,
            ]
        )
        st[GRACE_UNTIL] = -math.inf
        st[EVOLVING] = 1.0
        self.state = st
        self.buf = np.zeros((max(int(capacity), 1), 3))

    def flag(self, slot: int) -> bool:
        """Whether the flag ``slot`` is set."""
        return bool(self.state[slot] != 0.0)

    def grow(self) -> None:
        """Double the RMS window's ring (its samples keep their order, oldest first)."""
        cap = self.buf.shape[0]
        buf = np.zeros((2 * cap, 3))
        n = int(self.state[COUNT])
        buf[:n] = self.buf[(int(self.state[HEAD]) + np.arange(n)) % cap]
        self.buf = buf
        self.state[HEAD] = 0.0

    def window(self) -> list[tuple[float, float, float]]:
        """Return the RMS window's samples, oldest first: ``(t, e_pitch**2, e_yaw**2)``."""
        cap = self.buf.shape[0]
        n = int(self.state[COUNT])
        rows = self.buf[(int(self.state[HEAD]) + np.arange(n)) % cap].tolist()
        return [(r[0], r[1], r[2]) for r in rows]

    def apply(
        self, t: float, ep: float, ey: float, pitch: float, refs: tuple[float, float] | None
    ) -> int:
        """:func:`apply_row` on one sample (growing the ring when it is full)."""
        has = refs is not None
        pr, yr = refs if refs is not None else (0.0, 0.0)
        while True:
            code = apply_row(t, ep, ey, pitch, has, pr, yr, self.state, self.buf)
            if code != _NEED_ROOM:
                return int(code)
            self.grow()

    def scan(self, i0: int, i1: int, t: FloatArray, rows: FloatArray) -> tuple[int, int]:
        """:func:`scan_rows` over rows ``[i0, i1)`` (growing the ring when it is full).

        ``t`` (m,) and ``rows`` (4, m) are C-contiguous float64 arrays, as the caller makes
        them once per block: each other layout would be a signature of its own that numba
        compiles, and a conversion per call costs more than the rows of a short block.
        """
        while True:
            j, code = scan_rows(i0, i1, t, rows, self.state, self.buf)
            if code != _NEED_ROOM:
                return int(j), int(code)
            self.grow()
            i0 = j
