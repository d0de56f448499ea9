"""The supervisor's per-sample rules over many rows at once, up to the first that decides.

Most samples of a run decide nothing: the tracking monitor takes the errors, the fallback finds
them inside the envelope, the halt and degradation tests find nothing to do. :func:`scan_rows`
runs those rules for a block of rows in one compiled call, with the same floating-point
operations in the same order as :meth:`evoctl.runtime.supervisor.Supervisor.on_sample` (numba
without ``fastmath``), and stops *before* the first row where a rule would decide something
(engage or release the fallback, halt, resume, retune). That row then goes through
``on_sample`` itself, which words the decision; :meth:`Supervisor.on_rows` strings the two
together.

The state of :class:`~evoctl.runtime.supervision.tracking.Tracking`,
:class:`~evoctl.runtime.supervision.fallback.Fallback` and their
:class:`~evoctl.runtime.supervision.rms.WindowRMS` is copied into a small array before a call and
back after it (:func:`pack`, :func:`unpack`), and the RMS window's ring is shared as it is: this
module reads and writes private attributes of those classes and changes with them.
``tests/runtime/test_supervisor_rows.py`` checks, on random row streams, that per-row and
batched calls make the same decisions at the same rows and leave the same state.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from evoctl._jit import njit

if TYPE_CHECKING:
    from evoctl.runtime.supervision.fallback import Fallback
    from evoctl.runtime.supervision.tracking import Tracking

__all__ = ["constants", "pack", "scan_rows", "unpack"]

FloatArray = NDArray[np.float64]

# State array layout (flags are 0.0 / 1.0; a "known" flag stands for "not None").
(
    _REFS_KNOWN, _REF0, _REF1, _GRACE_UNTIL, _ALLOW0, _ALLOW1, _SAT_KNOWN, _SAT_SINCE,
    _EVOLVING, _BASE_KNOWN, _BASE0, _BASE1, _RESUMED_AT, _DEG_KNOWN, _DEG_LAST,
    _S0, _S1, _TSTART_KNOWN, _TSTART, _ARMED, _ACTIVE, _HELD, _INSIDE_KNOWN, _INSIDE_SINCE,
    _OUTSTANDING, _CONFIRMED,
) = range(26)  # fmt: skip
_N_STATE = 26
# Constants: the configuration, in the units the rules compare in.
(
    _K_GRACE, _K_SPAN, _K_RE0, _K_RE1, _K_RFACTOR, _K_SAT0, _K_SAT1, _K_HOLD, _K_EVOLVE,
    _K_RINTERVAL, _K_ENV0, _K_ENV1, _K_STOP, _K_RFRAC, _K_RELEASE,
) = range(15)  # fmt: skip
# Ring bookkeeping of the RMS window: head, count.
_R_HEAD, _R_N = 0, 1

_RAD2DEG = 180.0 / math.pi  # math.degrees multiplies by this constant


@njit
def _pymax(a: float, b: float) -> float:
    # Python's max(a, b): the first argument unless the second is larger.
    return b if b > a else a


@njit
def scan_rows(
    i0: int,
    t: FloatArray,
    pitch: FloatArray,
    yaw: FloatArray,
    pitch_ref: FloatArray,
    yaw_ref: FloatArray,
    st: FloatArray,
    k: FloatArray,
    buf: FloatArray,
    ring: NDArray[np.int64],
) -> int:
    """Apply the per-sample rules to rows ``i0, i0 + 1, ...``; return the first that decides.

    Parameters
    ----------
    i0 : int
        First row.
    t, pitch, yaw, pitch_ref, yaw_ref : numpy.ndarray, shape (m,)
        Sample times (s), measurements and set points (rad).
    st : numpy.ndarray, shape (26,)
        Supervisor state (:func:`pack`), updated in place for the rows that decide nothing.
    k : numpy.ndarray, shape (15,)
        Constants (:func:`pack`).
    buf : numpy.ndarray, shape (capacity, 3)
        The RMS window's ring (time, squares); room for ``m - i0`` more samples.
    ring : numpy.ndarray of int64, shape (2,)
        Its head and count.

    Returns
    -------
    int
        The index of the first row where ``on_sample`` would decide something (that row is not
        applied: the state is as before it), or ``m`` if none does.
    """
    m = t.shape[0]
    bk = np.empty(st.shape[0])
    cap = buf.shape[0]
    inf = math.inf
    for j in range(i0, m):
        tj = t[j]
        p = pitch[j]
        pr = pitch_ref[j]
        yr = yaw_ref[j]
        ep = pr - p
        ey = yr - yaw[j]
        if not (math.isfinite(ep) and math.isfinite(ey)):
            ep = inf
            ey = inf
        bk[:] = st
        b_head = ring[_R_HEAD]
        b_n = ring[_R_N]
        # -- Tracking.observe
        if st[_REFS_KNOWN] != 0.0 and (abs(pr - st[_REF0]) > 1e-6 or abs(yr - st[_REF1]) > 1e-6):
            ring[_R_HEAD] = 0
            ring[_R_N] = 0
            st[_S0] = 0.0
            st[_S1] = 0.0
            st[_TSTART_KNOWN] = 0.0
            st[_SAT_KNOWN] = 0.0
            st[_GRACE_UNTIL] = tj + k[_K_GRACE]
            st[_ALLOW0] = abs(pr - st[_REF0])
            st[_ALLOW1] = abs(yr - st[_REF1])
        st[_REFS_KNOWN] = 1.0
        st[_REF0] = pr
        st[_REF1] = yr
        if math.isfinite(ep):  # WindowRMS.push
            if st[_TSTART_KNOWN] == 0.0:
                st[_TSTART_KNOWN] = 1.0
                st[_TSTART] = tj
            a2 = ep * ep
            b2 = ey * ey
            head = ring[_R_HEAD]
            n = ring[_R_N]
            i = (head + n) % cap
            buf[i, 0] = tj
            buf[i, 1] = a2
            buf[i, 2] = b2
            n += 1
            s0 = st[_S0] + a2
            s1 = st[_S1] + b2
            lim = tj - k[_K_SPAN]
            while n > 0 and buf[head, 0] <= lim:
                s0 -= buf[head, 1]
                s1 -= buf[head, 2]
                head = (head + 1) % cap
                n -= 1
            if n == 1:
                s0 = a2
                s1 = b2
            ring[_R_HEAD] = head
            ring[_R_N] = n
            st[_S0] = s0
            st[_S1] = s1
        # -- Fallback.on_sample
        decides = False
        abs_p = abs(ep)
        abs_y = abs(ey)
        if tj < st[_GRACE_UNTIL]:
            al0 = st[_ALLOW0]
            al1 = st[_ALLOW1]
        else:
            al0 = 0.0
            al1 = 0.0
        env0 = k[_K_ENV0]
        env1 = k[_K_ENV1]
        if st[_ARMED] == 0.0 and abs_p <= env0 and abs_y <= env1:
            st[_ARMED] = 1.0
        if st[_ACTIVE] != 0.0:
            f = k[_K_RFRAC]
            inside = abs_p <= f * env0 and abs_y <= f * env1 and abs(p) <= k[_K_STOP]
            if not inside:
                st[_INSIDE_KNOWN] = 0.0
            elif st[_INSIDE_KNOWN] == 0.0:
                st[_INSIDE_KNOWN] = 1.0
                st[_INSIDE_SINCE] = tj
            if not (
                st[_HELD] != 0.0
                or st[_INSIDE_KNOWN] == 0.0
                or tj - st[_INSIDE_SINCE] < k[_K_RELEASE]
            ):
                decides = True
        elif st[_ARMED] != 0.0 and (
            abs_p > env0 + al0 or abs_y > env1 + al1 or abs(p) > k[_K_STOP]
        ):
            decides = True
        # -- Tracking.on_sample (the PID drives the plant)
        elif (
            not (st[_TSTART_KNOWN] != 0.0 and tj - st[_TSTART] >= k[_K_SPAN] * (1.0 - 1e-9))
            or tj < st[_GRACE_UNTIL]
        ):
            st[_SAT_KNOWN] = 0.0
        else:
            n = ring[_R_N]
            if n == 0:
                r0 = 0.0
                r1 = 0.0
            else:
                r0 = _RAD2DEG * math.sqrt(_pymax(st[_S0], 0.0) / n)
                r1 = _RAD2DEG * math.sqrt(_pymax(st[_S1], 0.0) / n)
            if st[_BASE_KNOWN] != 0.0:
                base0 = st[_BASE0]
                base1 = st[_BASE1]
            else:
                base0 = 0.0
                base1 = 0.0
            thr0 = _pymax(k[_K_RE0], k[_K_RFACTOR] * base0)
            thr1 = _pymax(k[_K_RE1], k[_K_RFACTOR] * base1)
            evolving = st[_EVOLVING] != 0.0
            outstanding = st[_OUTSTANDING] != 0.0
            if r0 > thr0 or r1 > thr1:
                st[_SAT_KNOWN] = 0.0
                if not evolving:
                    decides = True
                elif not (
                    outstanding or (st[_DEG_KNOWN] != 0.0 and tj - st[_DEG_LAST] < k[_K_RINTERVAL])
                ):
                    decides = True
            elif not (
                evolving
                and r0 < k[_K_SAT0]
                and r1 < k[_K_SAT1]
                and st[_CONFIRMED] != 0.0
                and not outstanding
                and tj - st[_RESUMED_AT] >= k[_K_EVOLVE]
            ):
                st[_SAT_KNOWN] = 0.0
            else:
                if st[_SAT_KNOWN] == 0.0:
                    st[_SAT_KNOWN] = 1.0
                    st[_SAT_SINCE] = tj
                if not tj - st[_SAT_SINCE] < k[_K_HOLD]:
                    decides = True
        if decides:
            st[:] = bk
            ring[_R_HEAD] = b_head
            ring[_R_N] = b_n
            return j
    return m


def _opt(v: float | None) -> tuple[float, float]:
    return (0.0, 0.0) if v is None else (1.0, float(v))


def constants(tracking: Tracking, fallback: Fallback) -> FloatArray:
    """Return the constants of :func:`scan_rows` (they never change for a supervisor)."""
    c = tracking._c
    fb = fallback
    return np.array(
        [
            c.reference_grace_s,
            tracking.rms.span,
            *c.retune_error_deg,
            c.retune_factor,
            *c.satisfied_error_deg,
            c.hold_s,
            c.min_evolve_s,
            c.retune_interval_s,
            *fb._env,
            fb._stop,
            fb._release_fraction,
            fb._release_s,
        ]
    )


def pack(
    tracking: Tracking, fallback: Fallback, *, outstanding: bool, confirmed: bool
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Return the state and the ring bookkeeping for :func:`scan_rows`."""
    tr = tracking
    fb = fallback
    rms = tr.rms
    refs = tr._refs
    base = tr._baseline
    st = np.array(
        [
            0.0 if refs is None else 1.0,
            *((0.0, 0.0) if refs is None else refs),
            tr._grace_until,
            *tr._step_allowance,
            *_opt(tr._satisfied_since),
            1.0 if tr.evolving else 0.0,
            0.0 if base is None else 1.0,
            *((0.0, 0.0) if base is None else base),
            tr._resumed_at,
            *_opt(tr._last_degraded_retune),
            rms.s0,
            rms.s1,
            *_opt(rms.t_start),
            1.0 if fb._armed else 0.0,
            1.0 if fb.active else 0.0,
            1.0 if fb._held else 0.0,
            *_opt(fb._inside_since),
            1.0 if outstanding else 0.0,
            1.0 if confirmed else 0.0,
        ]
    )
    ring = np.array([rms.head, rms.n], dtype=np.int64)
    return st, ring


def unpack(st: FloatArray, ring: NDArray[np.int64], tracking: Tracking, fallback: Fallback) -> None:
    """Write the state after :func:`scan_rows` back to the objects (the inverse of :func:`pack`)."""
    v = st.tolist()
    tr = tracking
    tr._refs = (v[_REF0], v[_REF1]) if v[_REFS_KNOWN] else None
    tr._grace_until = v[_GRACE_UNTIL]
    tr._step_allowance = (v[_ALLOW0], v[_ALLOW1])
    tr._satisfied_since = v[_SAT_SINCE] if v[_SAT_KNOWN] else None
    # evolving, the baseline, the resume time and the last degraded retune change only with a
    # decision, which scan_rows leaves to on_sample
    rms = tr.rms
    rms.s0 = v[_S0]
    rms.s1 = v[_S1]
    rms.t_start = v[_TSTART] if v[_TSTART_KNOWN] else None
    rms.head, rms.n = ring.tolist()
    fb = fallback
    fb._armed = bool(v[_ARMED])
    fb._inside_since = v[_INSIDE_SINCE] if v[_INSIDE_KNOWN] else None
