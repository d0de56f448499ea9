"""Compiled kernels of the helicopter simulator and its sensors (numba only, no validation).

The public, validating wrappers live in :mod:`evoctl.plants.heli2dof` and
:mod:`evoctl.plants.sensors`; every kernel here has a plain-Python oracle in ``tests/oracles.py``.

Array layouts (all float64):

``p`` (11,)
    The fields of :class:`~evoctl.plants.heli2dof.HeliParams`, in order.
``cfg`` (6,)
    ``[dt, lag_tau, theta_min, theta_max, v_p_max, v_y_max]``: internal RK4 step (s), motor lag time
    constant (s, 0 for no lag), pitch stops (rad), amplifier limits (V).
``w`` (8,)
    Plant workspace ``[theta, psi, theta_dot, psi_dot, v_p_motor, v_y_motor, v_p_applied,
    v_y_applied]``: the state (rad, rad/s), the voltages the motors act on (lagged, V) and the last
    saturated command (V).
``s`` (8,)
    Sensor workspace ``[ref_p, ref_y, res_p, res_y, z1_p, z2_p, z1_y, z2_y]``: encoder reference
    angles (rad), encoder resolutions (rad/count, 0 for no quantisation) and the states of the two
    velocity filters (direct form II transposed).
``coef`` (5,)
    Velocity filter ``[b0, b1, b2, a1, a2]`` with ``a0 = 1``.
``y`` (4,)
    Sensor reading ``[pitch, yaw, pitch_rate, yaw_rate]`` (rad, rad/s).

References
----------
docs/plant.md, "Nonlinear equations of motion"; Quanser, ``setup_heli_2d_configuration.m`` (2006).
"""

from __future__ import annotations

import math

import numpy as np

from evoctl._jit import njit, njit_inline


@njit_inline
def accelerations(
    theta: float,
    theta_dot: float,
    psi_dot: float,
    v_p: float,
    v_y: float,
    p: np.ndarray,
    tau_p: float,
    tau_y: float,
) -> tuple[float, float]:
    """Pitch and yaw accelerations of the free (unconstrained) helicopter, rad/s^2."""
    k_pp = p[0]
    k_yy = p[1]
    k_py = p[2]
    k_yp = p[3]
    ml = p[8] * p[9]
    ml2 = ml * p[9]
    s = math.sin(theta)
    c = math.cos(theta)
    j_tp = p[4] + ml2
    j_ty = p[5] + ml2 * c * c
    theta_ddot = (
        k_pp * v_p
        + k_py * v_y
        - p[6] * theta_dot
        - ml * p[10] * c
        - ml2 * s * c * psi_dot * psi_dot
        + tau_p
    ) / j_tp
    psi_ddot = (
        k_yp * v_p + k_yy * v_y - p[7] * psi_dot + 2.0 * ml2 * s * c * theta_dot * psi_dot + tau_y
    ) / j_ty
    return theta_ddot, psi_ddot


@njit
def derivatives(x: np.ndarray, u: np.ndarray, p: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Right-hand side ``[theta', psi', theta'', psi'']`` of the free equations, shape (4,)."""
    out = np.empty(4)
    thdd, psdd = accelerations(x[0], x[2], x[3], u[0], u[1], p, tau[0], tau[1])
    out[0] = x[2]
    out[1] = x[3]
    out[2] = thdd
    out[3] = psdd
    return out


@njit_inline
def constrained_rhs(
    theta: float,
    theta_dot: float,
    psi_dot: float,
    vm_p: float,
    vm_y: float,
    vc_p: float,
    vc_y: float,
    p: np.ndarray,
    tau_p: float,
    tau_y: float,
    cfg: np.ndarray,
) -> tuple[float, float, float, float, float, float]:
    """Right-hand side with the motor lag and the inelastic pitch stops.

    Returns the six derivatives of ``[theta, psi, theta_dot, psi_dot, v_p_motor, v_y_motor]``.
    At a stop, with the pitch rate into the stop, the rate is taken as zero and an acceleration
    into the stop is cancelled: the helicopter rests there until the net torque lifts it off.
    """
    lag = cfg[1]
    if lag > 0.0:
        v_p = vm_p
        v_y = vm_y
        dvm_p = (vc_p - vm_p) / lag
        dvm_y = (vc_y - vm_y) / lag
    else:
        v_p = vc_p
        v_y = vc_y
        dvm_p = 0.0
        dvm_y = 0.0
    # -1: on the lower stop, 1: on the upper one, with the rate into it; 0: free. One call of
    # the accelerations for the three cases keeps the inlined code small.
    stop = 0
    if theta <= cfg[2] and theta_dot <= 0.0:
        stop = -1
    elif theta >= cfg[3] and theta_dot >= 0.0:
        stop = 1
    rate = theta_dot if stop == 0 else 0.0
    thdd, psdd = accelerations(theta, rate, psi_dot, v_p, v_y, p, tau_p, tau_y)
    if stop < 0:
        thdd = max(thdd, 0.0)
    elif stop > 0:
        thdd = min(thdd, 0.0)
    return rate, psi_dot, thdd, psdd, dvm_p, dvm_y


@njit
def sanitize(v: float, v_max: float) -> tuple[float, int]:
    """Amplifier: a non-finite command becomes 0 V (flagged 1), then saturation at +-v_max."""
    if not math.isfinite(v):
        return 0.0, 1
    if v > v_max:
        return v_max, 0
    if v < -v_max:
        return -v_max, 0
    return v, 0


@njit
def integrate_interval(
    w: np.ndarray,
    p: np.ndarray,
    cfg: np.ndarray,
    vc_p: float,
    vc_y: float,
    tau_p: float,
    tau_y: float,
    duration: float,
) -> None:
    """Integrate ``w`` in place over ``duration`` s with the voltages ``vc_*`` held (RK4).

    The interval is cut into ``ceil(duration / dt)`` equal steps so that it ends exactly at
    ``duration``. After each step a pitch beyond a stop is put back on it and its rate into the
    stop cancelled (inelastic impact).
    """
    n_sub = int(math.ceil(duration / cfg[0] - 1e-9))
    if n_sub < 1:
        n_sub = 1
    h = duration / n_sub
    lo = cfg[2]
    hi = cfg[3]
    th = w[0]
    ps = w[1]
    thd = w[2]
    psd = w[3]
    vmp = w[4]
    vmy = w[5]
    for _ in range(n_sub):
        a0, a1, a2, a3, a4, a5 = constrained_rhs(
            th, thd, psd, vmp, vmy, vc_p, vc_y, p, tau_p, tau_y, cfg
        )
        b0, b1, b2, b3, b4, b5 = constrained_rhs(
            th + 0.5 * h * a0,
            thd + 0.5 * h * a2,
            psd + 0.5 * h * a3,
            vmp + 0.5 * h * a4,
            vmy + 0.5 * h * a5,
            vc_p,
            vc_y,
            p,
            tau_p,
            tau_y,
            cfg,
        )
        c0, c1, c2, c3, c4, c5 = constrained_rhs(
            th + 0.5 * h * b0,
            thd + 0.5 * h * b2,
            psd + 0.5 * h * b3,
            vmp + 0.5 * h * b4,
            vmy + 0.5 * h * b5,
            vc_p,
            vc_y,
            p,
            tau_p,
            tau_y,
            cfg,
        )
        d0, d1, d2, d3, d4, d5 = constrained_rhs(
            th + h * c0,
            thd + h * c2,
            psd + h * c3,
            vmp + h * c4,
            vmy + h * c5,
            vc_p,
            vc_y,
            p,
            tau_p,
            tau_y,
            cfg,
        )
        k = h / 6.0
        th += k * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
        ps += k * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        thd += k * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        psd += k * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
        vmp += k * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
        vmy += k * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
        if th <= lo:
            th = lo
            if thd < 0.0:
                thd = 0.0
        elif th >= hi:
            th = hi
            if thd > 0.0:
                thd = 0.0
    w[0] = th
    w[1] = ps
    w[2] = thd
    w[3] = psd
    if cfg[1] > 0.0:
        w[4] = vmp
        w[5] = vmy
    else:
        w[4] = vc_p
        w[5] = vc_y


@njit
def advance(
    w: np.ndarray,
    p: np.ndarray,
    cfg: np.ndarray,
    v_p: float,
    v_y: float,
    tau_p: float,
    tau_y: float,
    duration: float,
) -> int:
    """Sanitise and saturate one command, then integrate over ``duration``; return #non-finite."""
    vc_p, bad_p = sanitize(v_p, cfg[4])
    vc_y, bad_y = sanitize(v_y, cfg[5])
    w[6] = vc_p
    w[7] = vc_y
    integrate_interval(w, p, cfg, vc_p, vc_y, tau_p, tau_y, duration)
    return bad_p + bad_y


@njit
def simulate_zoh(
    w: np.ndarray,
    t: np.ndarray,
    u: np.ndarray,
    tau: np.ndarray,
    p_table: np.ndarray,
    p_index: np.ndarray,
    cfg: np.ndarray,
    states: np.ndarray,
    applied: np.ndarray,
    motor: np.ndarray,
) -> int:
    """Replay a zero-order-held voltage sequence; return the number of non-finite voltages.

    ``states[k]`` (n, 4) is the state at ``t[k]`` before ``u[k]`` acts, ``applied[k]`` (n, 2) the
    sanitised, saturated ``u[k]``, ``motor[k]`` (n, 2) the motor voltages at ``t[k]``. Row ``k``
    uses the parameters ``p_table[p_index[k]]`` and the disturbance ``tau[k]`` over
    ``[t[k], t[k+1])``. ``w`` (8,) holds the initial workspace and ends as the final one.
    """
    n = t.shape[0]
    bad = 0
    for k in range(n):
        states[k, 0] = w[0]
        states[k, 1] = w[1]
        states[k, 2] = w[2]
        states[k, 3] = w[3]
        motor[k, 0] = w[4]
        motor[k, 1] = w[5]
        vc_p, bad_p = sanitize(u[k, 0], cfg[4])
        vc_y, bad_y = sanitize(u[k, 1], cfg[5])
        bad += bad_p + bad_y
        applied[k, 0] = vc_p
        applied[k, 1] = vc_y
        w[6] = vc_p
        w[7] = vc_y
        if k + 1 < n:
            integrate_interval(
                w, p_table[p_index[k]], cfg, vc_p, vc_y, tau[k, 0], tau[k, 1], t[k + 1] - t[k]
            )
    return bad


@njit
def quantize(angle: float, ref: float, res: float) -> float:
    """Incremental-encoder reading: whole counts of ``res`` from ``ref`` (``res = 0``: exact)."""
    if res > 0.0:
        return ref + res * math.floor((angle - ref) / res)
    return angle


@njit
def sample_sensors(
    w: np.ndarray, s: np.ndarray, coef: np.ndarray, noise_p: float, noise_y: float, y: np.ndarray
) -> None:
    """Take one sensor sample of the state in ``w`` into ``y`` and advance the velocity filters."""
    pitch = quantize(w[0], s[0], s[2]) + noise_p
    yaw = quantize(w[1], s[1], s[3]) + noise_y
    # The filters see the deviation from the reference angle, so that a zero state is at rest.
    xp = pitch - s[0]
    rate_p = coef[0] * xp + s[4]
    s[4] = coef[1] * xp - coef[3] * rate_p + s[5]
    s[5] = coef[2] * xp - coef[4] * rate_p
    xy = yaw - s[1]
    rate_y = coef[0] * xy + s[6]
    s[6] = coef[1] * xy - coef[3] * rate_y + s[7]
    s[7] = coef[2] * xy - coef[4] * rate_y
    y[0] = pitch
    y[1] = yaw
    y[2] = rate_p
    y[3] = rate_y


@njit
def step_and_sample(
    w: np.ndarray,
    p: np.ndarray,
    cfg: np.ndarray,
    v_p: float,
    v_y: float,
    tau_p: float,
    tau_y: float,
    duration: float,
    s: np.ndarray,
    coef: np.ndarray,
    noise_p: float,
    noise_y: float,
    y: np.ndarray,
) -> int:
    """One sample period of the plant: :func:`advance` then :func:`sample_sensors`, one call."""
    bad = advance(w, p, cfg, v_p, v_y, tau_p, tau_y, duration)
    sample_sensors(w, s, coef, noise_p, noise_y, y)
    return bad


@njit
def quantize_array(angles: np.ndarray, ref: float, res: float, out: np.ndarray) -> None:
    """:func:`quantize` over a (n,) array into ``out``."""
    for k in range(angles.shape[0]):
        out[k] = quantize(angles[k], ref, res)
