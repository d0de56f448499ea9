"""Numba kernels of the control package: the discrete PID step of the paper's eq. 6-8.

The kernels are plain ``@njit`` functions over scalars and a small float64 state array, so that a
batch closed-loop kernel can call them from inside its own ``@njit`` loop and the live-loop
:class:`evoctl.control.pid.PID` calls the very same code: the two agree to the last bit.

State layout of one PID axis (a float64 array of length :data:`N_STATE`, updated in place):

=========  ==========================================================================
index      meaning
=========  ==========================================================================
``Z``      z(k), the integral of the error (rad s), eq. 8
``E_PREV`` e(k-1), the last finite error (rad)
``D_FILT`` the (optionally filtered) error derivative de/dt (rad/s), gain-free
``U_LAST`` the last output (V), always finite and within the limits: the fault hold value
``PRIMED`` 1.0 when ``E_PREV`` holds a valid previous error, else 0.0
=========  ==========================================================================

The derivative state is stored without the gains, so that a change of gains (see
:func:`pid_retune`) does not touch it.

References
----------
Tan, Cheong and Peng, "A Genetic Approach for Real-Time Identification and Control of a Helicopter
System", eq. 6-8. Astrom and Hagglund, *Advanced PID Control* (2006), section 3.5 (anti-windup by
conditional integration) and 3.4 (first-order derivative filter, backward difference).
"""

from __future__ import annotations

import math

import numpy as np

from evoctl._jit import njit

Z = 0
E_PREV = 1
D_FILT = 2
U_LAST = 3
PRIMED = 4
N_STATE = 5


@njit
def pid_init(state: np.ndarray, z0: float, u_min: float, u_max: float) -> None:
    """Reset a PID state array in place.

    Parameters
    ----------
    state : numpy.ndarray, shape (N_STATE,), float64
        The state to reset.
    z0 : float
        Initial integral of the error (rad s). The integral voltage is ``kp * ki * z0``; preload it
        with the hover voltage for a take-off with the integrator already carrying gravity.
    u_min, u_max : float
        Output limits (V); the hold output before the first good sample is 0 V clipped into them.
    """
    state[Z] = z0
    state[E_PREV] = 0.0
    state[D_FILT] = 0.0
    hold = 0.0
    if hold < u_min:
        hold = u_min
    if hold > u_max:
        hold = u_max
    state[U_LAST] = hold
    state[PRIMED] = 0.0


@njit
def _derivative(state: np.ndarray, e: float, T: float, tf: float) -> float:
    # Backward-difference first-order filter D(k) = (tf D(k-1) + T (e(k) - e(k-1)) / T) / (tf + T)
    # written as a D(k-1) + c (e(k) - e(k-1)) with c = 1 / (tf + T), a = tf c: per sample that
    # is multiplications only, which the batch tuning kernel (the same expressions, constants
    # hoisted) vectorises far better than divisions. At tf == 0 it is the paper's
    # (e(k) - e(k-1)) / T (times the reciprocal of T), hence the separate branch.
    c = 1.0 / (tf + T)
    if state[PRIMED] != 0.0:
        diff = e - state[E_PREV]
    else:
        # No valid previous error (first sample after a reset or a fault): no derivative kick.
        diff = 0.0
    if tf > 0.0:
        return (tf * c) * state[D_FILT] + c * diff
    return diff * c


@njit
def pid_step(
    state: np.ndarray,
    kp: float,
    ki: float,
    kd: float,
    e: float,
    T: float,
    u_min: float,
    u_max: float,
    tf: float,
    u_ff: float,
) -> float:
    """Advance one PID axis by one sample and return its output.

    ``u(k) = kp (e(k) + ki z(k) + kd D(k)) + u_ff`` clipped to ``[u_min, u_max]``, with
    ``D(k) = (e(k) - e(k-1)) / T`` (or its first-order filtered version
    ``D(k) = (tf D(k-1) + e(k) - e(k-1)) / (tf + T)`` when ``tf > 0``) and
    ``z(k+1) = z(k) + T e(k)`` (eq. 6-8) under conditional-integration anti-windup.

    Parameters
    ----------
    state : numpy.ndarray, shape (N_STATE,), float64
        Axis state (layout in the module docstring), updated in place.
    kp, ki, kd : float
        Gains of the ideal form of eq. 6: kp (V/rad), ki (1/s), kd (s). Finite.
    e : float
        Error ``v - y`` at this sample (rad), eq. 7. A non-finite error is a fault: the last output
        is held, the state is kept, and the derivative restarts at the next good sample.
    T : float
        Sample period (s), > 0.
    u_min, u_max : float
        Output limits (V), finite, ``u_min <= u_max``.
    tf : float
        Derivative filter time constant (s); 0 gives eq. 6 exactly.
    u_ff : float
        Feed-forward voltage added before the limits (V), e.g. gravity; 0 in the paper.

    Returns
    -------
    float
        Output voltage (V), always finite and within ``[u_min, u_max]``.

    Notes
    -----
    Anti-windup by conditional integration: the integrator does not integrate at a sample where
    the unsaturated output lies beyond a limit and the error would drive it further beyond. In
    addition the integral voltage ``kp ki z`` is clamped to ``[u_min, u_max]``. While the output is
    within its limits this is eq. 8 exactly; it needs no extra tuning constant (back-calculation
    would need a tracking time that the genetic tuner does not evolve). With ``kp ki == 0`` the
    integral has no effect on the output and is frozen.

    If the unsaturated output is NaN (an overflow such as ``inf - inf`` with absurd gains or
    measurements), the sample is treated like a non-finite error: hold and keep the state.
    """
    if not (math.isfinite(e) and math.isfinite(u_ff)):
        state[PRIMED] = 0.0
        return state[U_LAST]
    z = state[Z]
    d = _derivative(state, e, T, tf)
    v = kp * (e + ki * z + kd * d) + u_ff
    if v != v or not math.isfinite(d):
        state[PRIMED] = 0.0
        return state[U_LAST]
    u = v
    if u < u_min:
        u = u_min
    if u > u_max:
        u = u_max
    g = kp * ki
    z_new = z
    if g != 0.0:
        drive = g * e
        winding = (v > u_max and drive > 0.0) or (v < u_min and drive < 0.0)
        if not winding:
            z_new = z + T * e
            lo = u_min / g
            hi = u_max / g
            if g < 0.0:
                lo, hi = hi, lo
            if z_new < lo:
                z_new = lo
            if z_new > hi:
                z_new = hi
            if not math.isfinite(z_new):
                z_new = z
    state[Z] = z_new
    state[E_PREV] = e
    state[D_FILT] = d
    state[U_LAST] = u
    state[PRIMED] = 1.0
    return u


@njit
def pid_retune(
    state: np.ndarray,
    kp_old: float,
    ki_old: float,
    kd_old: float,
    kp_new: float,
    ki_new: float,
    kd_new: float,
    e: float,
    T: float,
    u_min: float,
    u_max: float,
    tf: float,
    u_ff: float,
) -> bool:
    """Correct the integral state for a bumpless change of gains at the coming sample.

    Call it just before :func:`pid_step` with the new gains and the same ``e``: it sets ``z`` so
    that the new gains' output at this sample equals the output the old gains would give (the
    integrator-state correction of bumpless parameter changes). The correction is clamped to the
    integral-voltage limits ``[u_min, u_max]``, so a change that would need more integral than that
    gives a bump of the excess.

    Parameters
    ----------
    state : numpy.ndarray, shape (N_STATE,), float64
        Axis state; only ``state[Z]`` changes.
    kp_old, ki_old, kd_old : float
        Gains in use up to now (ideal form, eq. 6).
    kp_new, ki_new, kd_new : float
        Gains from this sample on.
    e, T, u_min, u_max, tf, u_ff : float
        As for :func:`pid_step`, for the coming sample.

    Returns
    -------
    bool
        False if the sample is a fault (non-finite error or feed-forward, or a NaN old output):
        nothing changed, retry at the next sample. True otherwise, including the case
        ``kp_new * ki_new == 0``, where no integrator can absorb the difference: ``z`` is left as
        it is and the output jumps to the new proportional and derivative terms.
    """
    if not (math.isfinite(e) and math.isfinite(u_ff)):
        return False
    d = _derivative(state, e, T, tf)
    v_old = kp_old * (e + ki_old * state[Z] + kd_old * d) + u_ff
    if v_old != v_old or not math.isfinite(d):
        return False
    u_old = v_old
    if u_old < u_min:
        u_old = u_min
    if u_old > u_max:
        u_old = u_max
    g = kp_new * ki_new
    if g == 0.0:
        return True
    z_new = (u_old - u_ff - kp_new * (e + kd_new * d)) / g
    lo = u_min / g
    hi = u_max / g
    if g < 0.0:
        lo, hi = hi, lo
    if z_new < lo:
        z_new = lo
    if z_new > hi:
        z_new = hi
    if math.isfinite(z_new):
        state[Z] = z_new
    return True


__all__ = [
    "D_FILT",
    "E_PREV",
    "N_STATE",
    "PRIMED",
    "U_LAST",
    "Z",
    "pid_init",
    "pid_retune",
    "pid_step",
]
