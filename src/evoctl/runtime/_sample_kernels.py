"""Compiled rules of one control sample: sensor guard, command guard, slew limit, sample row.

These kernels are the only statement of the rules of :mod:`evoctl.runtime.sensor_guard` (its
module doc explains each rule), of the loop's command guard (steps 5-6 of
:mod:`evoctl.runtime.loop`) and of the filling of a sample row (step 7).
:class:`~evoctl.runtime.sensor_guard.SensorGuard`,
:class:`~evoctl.runtime.sensor_guard.CommandSlewLimiter` and
:meth:`~evoctl.runtime.loop.ControlLoop.step` call them once per sample, the objects owning the
state arrays they update; the fast mode's chunk kernel
(:func:`evoctl.runtime.fastpath.advance_chunk`) calls the same functions for many samples in a
row. The state is float64 throughout (counters are whole numbers, exact far beyond any run).

Layouts
-------
Guard state (:data:`G_LEN`): ``G_SAMPLES`` samples checked, ``G_SAT0 + i`` saturated run of
axis ``i``, ``G_TOP`` / ``G_LOW`` runs on the upper / lower stop, ``G_SERR0 + i`` |set point -
angle| at the start of axis ``i``'s saturated window (rad, NaN when unknown), then one block of
:data:`C_LEN` per channel (pitch at ``G_CH``, yaw at ``G_CH + C_LEN``): ``C_KNOWN`` (1 once a
good angle was seen), ``C_GOOD`` / ``C_RATE`` the last good angle and rate, ``C_HELD`` samples
bridged since, ``C_BAD`` bad run, ``C_DENS`` error density, ``C_RAW`` the last reading,
``C_SAME`` its identical run, ``C_UMIN`` / ``C_UMAX`` the axis drive's range over that run,
``C_MOVED`` samples of the run since that range reached the stuck span, ``C_DRIVE`` the axis
drive (its voltage plus ``K_CROSS0 + i`` times the other's, low-passed with the gain
``K_DRIVE_GAIN``; NaN before the first sample), ``C_COUNT + r`` samples
that broke rule ``r`` of :data:`~evoctl.runtime.sensor_guard.RULES` (finite, range, rate,
stuck).

Guard constants (:data:`K_LEN`): ``K_*``, built by
:meth:`~evoctl.runtime.sensor_guard.SensorGuard` from its configuration.

Slew state (:data:`S_LEN`): ``S_LAST + i`` the last output of axis ``i`` (V), ``S_LARGEST + i``
the largest non-exempt step asked for (V), ``S_LIMITED`` samples the limit changed.
"""

from __future__ import annotations

import math

import numpy as np

from evoctl._jit import njit, njit_inline
from evoctl.schema import (
    COL_CONTROLLER,
    COL_GAINS_VERSION,
    COL_OVERRUN,
    COL_PITCH,
    COL_PITCH_REF,
    COL_T,
    COL_TAU_P,
    COL_TAU_Y,
    COL_V_PITCH,
    COL_V_YAW,
    COL_YAW,
    COL_YAW_REF,
    N_COLUMNS,
)

__all__ = [
    "BRIDGED",
    "C_LEN",
    "G_LEN",
    "K_LEN",
    "LATCH_BAD",
    "LATCH_LOWER_STOP",
    "LATCH_SATURATED",
    "LATCH_STUCK",
    "LATCH_UPPER_STOP",
    "PLAUSIBLE",
    "S_LEN",
    "command",
    "fill_row",
    "guard_check",
    "slew_apply",
]

# Guard state: shared part, then one block per channel (pitch, yaw).
G_SAMPLES, G_SAT0, G_SAT1, G_TOP, G_LOW, G_SERR0, G_SERR1 = range(7)
G_CH = 7
(C_KNOWN, C_GOOD, C_RATE, C_HELD, C_BAD, C_DENS, C_RAW, C_SAME, C_UMIN, C_UMAX, C_MOVED,
 C_DRIVE, C_COUNT) = range(13)  # fmt: skip
C_LEN = C_COUNT + 4
G_LEN = G_CH + 2 * C_LEN
# Guard constants.
(K_BAND, K_SAT_N, K_LIM0, K_LIM1, K_STEP, K_TOL, K_MAXRATE, K_SPAN, K_STUCK_N, K_STOP_N,
 K_STOP_LO, K_STOP_HI, K_LO0, K_HI0, K_LO1, K_HI1, K_PROGRESS, K_PERSIST, K_DENS_GAIN,
 K_DENS_LIMIT, K_CROSS0, K_CROSS1, K_DRIVE_GAIN) = range(23)  # fmt: skip
K_LEN = 23
# Slew state.
S_LAST, S_LARGEST, S_LIMITED = 0, 2, 4
S_LEN = 5

# Outcomes of guard_check. A latch fills `info` (I_*) for the wording of its reason.
PLAUSIBLE = 0
"""Both readings passed; nothing bridged."""
BRIDGED = 1
"""At least one reading broke finite/range/rate and was replaced by its last good values."""
LATCH_SATURATED = 2
"""Axis ``info[I_AXIS]`` at ``info[I_VALUE]`` V for ``info[I_N]`` samples, error
``info[I_A]`` -> ``info[I_B]`` rad."""
LATCH_STUCK = 3
"""Channel ``info[I_AXIS]`` read ``info[I_VALUE]`` unchanged for ``info[I_N]`` samples under a
voltage span of ``info[I_A]`` V."""
LATCH_BAD = 4
"""Channel ``info[I_AXIS]`` broke rule ``info[I_A]`` (0 finite, 1 range, 2 rate) with the
reading ``info[I_VALUE]``: before any good sample (``info[I_B]`` 0), for ``info[I_N]``
consecutive samples (``info[I_B]`` 1) or at an error density of ``info[I_N]`` (``info[I_B]``
2)."""
LATCH_UPPER_STOP = 5
"""Pitch ``info[I_VALUE]`` on the upper stop for ``info[I_N]`` samples."""
LATCH_LOWER_STOP = 6
"""Pitch ``info[I_VALUE]`` on the lower stop at full thrust for ``info[I_N]`` samples."""
I_AXIS, I_VALUE, I_N, I_A, I_B = range(5)
I_LEN = 5
# Why a bad reading latched (info[I_B] of LATCH_BAD).
BAD_FIRST, BAD_PERSIST, BAD_DENSITY = 0, 1, 2


@njit_inline
def py_max(a: float, b: float) -> float:
    # Python's max(a, b): the first argument unless the second is larger.
    return b if b > a else a


@njit_inline
def py_min(a: float, b: float) -> float:
    return b if b < a else a


@njit
def _on_stop(g: np.ndarray, at: int, on: bool, n: float, pitch: float, info: np.ndarray) -> bool:
    # Count the run g[at] of samples `on` a stop; True (info filled) when it reaches n.
    if not on:
        g[at] = 0.0
        return False
    g[at] += 1.0
    if g[at] < n:
        return False
    info[I_AXIS] = 0
    info[I_VALUE] = pitch
    info[I_N] = g[at]
    return True


@njit
def guard_check(
    g: np.ndarray,
    gk: np.ndarray,
    meas: np.ndarray,
    u: np.ndarray,
    ref: np.ndarray,
    has_ref: bool,
    info: np.ndarray,
) -> int:
    """Check one measurement against the sensor guard's rules; bridge it in place.

    Parameters
    ----------
    g : numpy.ndarray, shape (G_LEN,)
        Guard state (module doc), updated.
    gk : numpy.ndarray, shape (K_LEN,)
        Guard constants.
    meas : numpy.ndarray, shape (4,)
        ``[pitch, yaw, pitch_rate, yaw_rate]`` (rad, rad/s) as read; a bridged channel is
        replaced by its last good angle and rate.
    u : numpy.ndarray, shape (2,)
        The voltages written at the previous sample (V).
    ref : numpy.ndarray, shape (2,)
        This sample's set points (rad); ignored unless ``has_ref`` (then every saturated
        sample counts against the motor).
    has_ref : bool
        Whether ``ref`` holds set points.
    info : numpy.ndarray, shape (I_LEN,)
        Output: the numbers of a latch (the ``LATCH_*`` docs); untouched otherwise.

    Returns
    -------
    int
        ``PLAUSIBLE``, ``BRIDGED`` or a ``LATCH_*`` code. After a latch the state is as the
        rules left it at that point (later rules of the sample are not applied).
    """
    g[G_SAMPLES] += 1.0
    band = gk[K_BAND]
    # saturated: the last commands sat at an amplifier limit (the plant does not follow) and
    # the axis neither approached its set point by progress_min over that window nor ended it
    # within progress_min of the set point
    for i in range(2):
        ui = u[i]
        if abs(ui) >= gk[K_LIM0 + i] - band:
            g[G_SAT0 + i] += 1.0
            c = G_CH + i * C_LEN
            err = math.nan  # the last good angle, before this reading's checks
            if has_ref and g[c + C_KNOWN] != 0.0:
                err = abs(ref[i] - g[c + C_GOOD])
            if g[G_SAT0 + i] == 1.0:
                g[G_SERR0 + i] = err
            elif g[G_SAT0 + i] >= gk[K_SAT_N]:
                m = gk[K_PROGRESS]
                if g[G_SERR0 + i] - err >= m or err <= m:
                    g[G_SAT0 + i] = 1.0  # recovering, or holding the set point: a new window
                    g[G_SERR0 + i] = err
                else:
                    info[I_AXIS] = i
                    info[I_VALUE] = ui
                    info[I_N] = g[G_SAT0 + i]
                    info[I_A] = g[G_SERR0 + i]
                    info[I_B] = err
                    return LATCH_SATURATED
        else:
            g[G_SAT0 + i] = 0.0
    bridged = False
    for i in range(2):
        c = G_CH + i * C_LEN
        x = meas[i]
        r = meas[i + 2]
        # stuck: bit-identical readings while the drive of the axis moves. The drive is the
        # axis's own voltage plus the other motor's, weighted by the model's coupling (what
        # accelerates this axis, in volts of its own motor), low-passed (a flicker too short
        # to move the axis by one count is no drive)
        d = u[i] + gk[K_CROSS0 + i] * u[1 - i]
        if math.isnan(g[c + C_DRIVE]):
            g[c + C_DRIVE] = d
        else:
            g[c + C_DRIVE] += gk[K_DRIVE_GAIN] * (d - g[c + C_DRIVE])
        if x == g[c + C_RAW]:
            g[c + C_SAME] += 1.0
            d = g[c + C_DRIVE]
            g[c + C_UMIN] = py_min(g[c + C_UMIN], d)
            g[c + C_UMAX] = py_max(g[c + C_UMAX], d)
            if g[c + C_UMAX] - g[c + C_UMIN] >= gk[K_SPAN]:
                g[c + C_MOVED] += 1.0
        else:
            g[c + C_SAME] = 0.0
            g[c + C_MOVED] = 0.0
            g[c + C_UMIN] = math.inf
            g[c + C_UMAX] = -math.inf
        g[c + C_RAW] = x
        known = g[c + C_KNOWN] != 0.0
        rule = -1
        if not (math.isfinite(x) and math.isfinite(r)):
            rule = 0  # finite
        elif not gk[K_LO0 + 2 * i] <= x <= gk[K_HI0 + 2 * i]:
            rule = 1  # range
        elif known and (
            abs(x - g[c + C_GOOD]) > gk[K_STEP] * (g[c + C_HELD] + 1.0) + gk[K_TOL]
            or abs(r) > gk[K_MAXRATE]
        ):
            rule = 2  # rate
        elif g[c + C_MOVED] >= gk[K_STUCK_N] and not (
            i == 0 and not gk[K_STOP_LO] < x < gk[K_STOP_HI]
        ):  # a pitch resting on a stop may read the same for ever
            g[c + C_COUNT + 3] += 1.0
            info[I_AXIS] = i
            info[I_VALUE] = x
            info[I_N] = g[c + C_SAME] + 1.0
            info[I_A] = g[c + C_UMAX] - g[c + C_UMIN]
            return LATCH_STUCK
        if rule < 0:
            g[c + C_KNOWN] = 1.0
            g[c + C_GOOD] = x
            g[c + C_RATE] = r
            g[c + C_HELD] = 0.0
            g[c + C_BAD] = 0.0
            if g[c + C_DENS] > 0.0:
                g[c + C_DENS] -= 1.0
            continue
        # a bad reading: bridged, unless it persists (or there is nothing to bridge with)
        g[c + C_COUNT + rule] += 1.0
        g[c + C_BAD] += 1.0
        g[c + C_DENS] += gk[K_DENS_GAIN]
        g[c + C_HELD] += 1.0
        why = -1
        if not known:
            why = BAD_FIRST
        elif g[c + C_BAD] >= gk[K_PERSIST]:
            why = BAD_PERSIST
            info[I_N] = g[c + C_BAD]
        elif g[c + C_DENS] >= gk[K_DENS_LIMIT]:
            why = BAD_DENSITY
            info[I_N] = g[c + C_DENS]
        if why >= 0:
            info[I_AXIS] = i
            info[I_VALUE] = x
            info[I_A] = rule
            info[I_B] = why
            return LATCH_BAD
        meas[i] = g[c + C_GOOD]
        meas[i + 2] = g[c + C_RATE]
        bridged = True
    # upper_stop: pitch on the upper stop; lower_stop: on the lower one at full thrust. The
    # slots go in as int64, not as the constants' literal types: one compiled _on_stop for both.
    if _on_stop(g, np.int64(G_TOP), meas[0] >= gk[K_STOP_HI], gk[K_STOP_N], meas[0], info):  # type: ignore[arg-type]
        return LATCH_UPPER_STOP
    low = meas[0] <= gk[K_STOP_LO] and u[0] >= gk[K_LIM0] - band
    if _on_stop(g, np.int64(G_LOW), low, gk[K_STOP_N], meas[0], info):  # type: ignore[arg-type]
        return LATCH_LOWER_STOP
    return BRIDGED if bridged else PLAUSIBLE


@njit_inline
def slew_apply(st: np.ndarray, max_step: np.ndarray, u: np.ndarray, exempt: bool) -> bool:
    """Limit ``u = [V_p, V_y]`` (V) in place against the last output; return whether it did.

    Each voltage moves by at most ``max_step[i]`` per sample, except towards 0 V, which is
    always allowed (an emergency stop, a fault, a hand-over to a quieter controller must cut the
    power at once): a reversal from +24 V to -24 V goes through 0 V at once, then on at the
    limit. ``exempt`` (a set-point change on this sample): the command passes unchanged and its
    step is not counted in ``S_LARGEST``. ``st``: slew state (module doc), updated.
    """
    hit = False
    for i in range(2):
        last = st[S_LAST + i]
        if not exempt:
            a = abs(u[i] - last)
            if a > st[S_LARGEST + i]:
                st[S_LARGEST + i] = a
            m = max_step[i]
            hi = py_max(last + m, 0.0)
            lo = py_min(last - m, 0.0)
            if u[i] > hi:
                u[i] = hi
                hit = True
            elif u[i] < lo:
                u[i] = lo
                hit = True
        st[S_LAST + i] = u[i]
    if hit:
        st[S_LIMITED] += 1.0
    return hit


@njit_inline
def command(
    u: np.ndarray,
    out0: float,
    out1: float,
    lim: np.ndarray,
    last_good: np.ndarray,
    exc: np.ndarray,
    k: int,
    exc_scale: float,
) -> bool:
    """Set ``u`` to the voltages to write (V): the loop's command guard and excitation.

    A controller output ``out0, out1`` that is finite and within the amplifier limits ``lim``
    (shape (2,)) gets the excitation row ``k mod len(exc)`` times ``exc_scale`` added (none when
    ``exc`` has no rows), the sum clipped to the limits; it becomes ``u`` and ``last_good``
    (shape (2,)). Any other output is refused: ``u`` becomes ``last_good`` and False is
    returned (a command fault, counted by the caller).
    """
    if not (
        math.isfinite(out0) and math.isfinite(out1) and abs(out0) <= lim[0] and abs(out1) <= lim[1]
    ):
        u[0] = last_good[0]
        u[1] = last_good[1]
        return False
    n_exc = exc.shape[0]
    if n_exc > 0:
        e = k % n_exc
        out0 = py_min(py_max(out0 + exc_scale * exc[e, 0], -lim[0]), lim[0])
        out1 = py_min(py_max(out1 + exc_scale * exc[e, 1], -lim[1]), lim[1])
    u[0] = out0
    u[1] = out1
    last_good[0] = out0
    last_good[1] = out1
    return True


@njit_inline
def fill_row(
    row: np.ndarray,
    t: float,
    u: np.ndarray,
    pitch: float,
    yaw: float,
    ref: np.ndarray,
    tau: np.ndarray,
    gains_version: float,
    controller: float,
    overrun: float,
) -> None:
    """Fill the sample row ``row`` (shape (N_COLUMNS,), :mod:`evoctl.schema`) of one sample.

    ``t`` (s from the first release), the voltages written ``u`` (V), the controlled ``pitch``
    and ``yaw`` (rad), the set points ``ref`` (rad), the disturbance torques ``tau`` (N m),
    the gain set's identifier, the controller code and the cycles missed before the sample.
    """
    row[COL_T] = t
    row[COL_V_PITCH] = u[0]
    row[COL_V_YAW] = u[1]
    row[COL_PITCH] = pitch
    row[COL_YAW] = yaw
    row[COL_PITCH_REF] = ref[0]
    row[COL_YAW_REF] = ref[1]
    row[COL_TAU_P] = tau[0]
    row[COL_TAU_Y] = tau[1]
    row[COL_GAINS_VERSION] = gains_version
    row[COL_CONTROLLER] = controller
    row[COL_OVERRUN] = overrun


def warm_up() -> None:
    """Call each kernel once on scratch arrays, with the argument types of the per-sample path.

    The first call of a kernel in a process loads its machine code from the cache (or compiles
    it): milliseconds that must not fall into a real-time period. :class:`ControlLoop
    <evoctl.runtime.loop.ControlLoop>` calls this when it is built.
    """
    g = np.zeros(G_LEN)
    meas = np.zeros(4)
    two = np.zeros(2)
    guard_check(g, np.zeros(K_LEN), meas, two, two, True, np.zeros(I_LEN))
    slew_apply(np.zeros(S_LEN), np.ones(2), two, False)
    command(two, 0.0, 0.0, np.ones(2), np.zeros(2), np.zeros((0, 2)), 0, 1.0)
    fill_row(np.zeros(N_COLUMNS), 0.0, two, 0.0, 0.0, two, two, 0.0, 0.0, 0.0)
