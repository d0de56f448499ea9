"""Compiled kernel of Quanser's FF + LQR + I step (numba only, no validation).

The validating wrapper is :class:`evoctl.control.lqr.LQRI`; the plain-Python oracle is
``lqri_step_oracle`` in ``tests/oracles.py``. The same kernel runs the controller sample by sample
(:meth:`LQRI.step`), in the fast mode's compiled chunks (:mod:`evoctl.runtime.fastpath`) and in
the compiled closed-loop driver (:mod:`evoctl.plants.drive`).

Array layouts (float64):

``c`` (N_CONFIG,)
    ``K`` row-major (12 values: pitch row, then yaw row), then ``Ts`` (s), the feed-forward
    amplitude ``gravity_ff`` (V), the output limits ``lo_p, lo_y, hi_p, hi_y`` (V), the integrator
    clamp (V) and the reset time ``T_r`` (s).
``st`` (N_STATE,)
    ``[v_p, v_y, u_p, u_y]``: the integrator voltages and the last output (V).

References
----------
Quanser, ``d_heli_2d_lqr_i.m`` (2005); docs/baseline.md.
"""

from __future__ import annotations

import math

import numpy as np

from evoctl._jit import njit
from evoctl.plants._kernels import step_and_sample

C_TS = 12
C_FF = 13
C_LO = 14  # lo_p, lo_y
C_HI = 16  # hi_p, hi_y
C_VMAX = 18
C_TR = 19
N_CONFIG = 20

V = 0  # v_p, v_y
U = 2  # u_p, u_y
N_STATE = 4


@njit
def lqri_step(
    st: np.ndarray,
    c: np.ndarray,
    r_p: float,
    r_y: float,
    th: float,
    ps: float,
    thd: float,
    psd: float,
) -> tuple[float, float]:
    """One sample of the LQR+I law; returns ``(V_p, V_y)`` and updates ``st`` in place.

    A non-finite reference, reading or output holds the last output and leaves ``st`` as it
    was. The operations are :meth:`LQRI.step`'s, in its order (Python's ``min``/``max``).
    """
    if not (
        math.isfinite(r_p)
        and math.isfinite(r_y)
        and math.isfinite(th)
        and math.isfinite(ps)
        and math.isfinite(thd)
        and math.isfinite(psd)
    ):
        return st[U], st[U + 1]
    e_p = r_p - th
    e_y = r_y - ps
    x2 = -thd
    x3 = -psd
    ff = c[C_FF] * math.cos(r_p)
    u0 = c[0] * e_p + c[1] * e_y + c[2] * x2 + c[3] * x3 + st[V]
    u1 = c[6] * e_p + c[7] * e_y + c[8] * x2 + c[9] * x3 + st[V + 1]
    u0 += ff
    if not (math.isfinite(u0) and math.isfinite(u1)):
        return st[U], st[U + 1]
    s0 = min(max(u0, c[C_LO]), c[C_HI])
    s1 = min(max(u1, c[C_LO + 1]), c[C_HI + 1])
    ts = c[C_TS]
    vmax = c[C_VMAX]
    tr = c[C_TR]
    dv0 = c[4] * e_p + c[5] * e_y + (s0 - u0) / tr
    dv1 = c[10] * e_p + c[11] * e_y + (s1 - u1) / tr
    v0 = st[V] + ts * dv0
    v1 = st[V + 1] + ts * dv1
    # Python's max(v, -vmax) then min(., vmax): the first argument unless the other wins
    v0 = -vmax if -vmax > v0 else v0
    v0 = vmax if vmax < v0 else v0
    v1 = -vmax if -vmax > v1 else v1
    v1 = vmax if vmax < v1 else v1
    st[V] = v0
    st[V + 1] = v1
    st[U] = s0
    st[U + 1] = s1
    return s0, s1


@njit
def closed_loop_lqri(
    c: np.ndarray,
    st: np.ndarray,
    w: np.ndarray,
    p: np.ndarray,
    cfg: np.ndarray,
    s: np.ndarray,
    y: np.ndarray,
    coef: np.ndarray,
    ptime: np.ndarray,
    ref: np.ndarray,
    exc: np.ndarray,
    tau: np.ndarray,
    noise: np.ndarray,
    ts: float,
    k0: int,
    k1: int,
    measured: np.ndarray,
    states: np.ndarray,
    volts: np.ndarray,
) -> int:
    """Run samples ``k0 <= k < k1`` of :func:`evoctl.plants.drive.run_closed_loop` (LQR+I).

    Per sample: record the reading ``y`` and the state, step the controller, add the excitation
    (row ``k`` of ``exc``; an empty ``exc`` adds nothing), hold the voltages on the plant for
    ``ts`` with the torques ``tau[k]`` and the noise row ``noise[k - k0]``, record the delivered
    voltages. The plant arrays (:mod:`evoctl.plants._kernels` layouts) and ``ptime`` (plant time,
    shape (1,)) are updated in place, as ``Heli2DOF.step`` does. Returns the count of
    non-finite voltages the amplifiers received.
    """
    bad = 0
    has_exc = exc.shape[0] > 0
    for k in range(k0, k1):
        measured[k, 0] = y[0]
        measured[k, 1] = y[1]
        for i in range(4):
            states[k, i] = w[i]
        u0, u1 = lqri_step(st, c, ref[k, 0], ref[k, 1], y[0], y[1], y[2], y[3])
        if has_exc:
            u0 = u0 + exc[k, 0]
            u1 = u1 + exc[k, 1]
        j = k - k0
        bad += step_and_sample(
            w, p, cfg, u0, u1, tau[k, 0], tau[k, 1], ts, s, coef, noise[j, 0], noise[j, 1], y
        )
        ptime[0] += ts
        volts[k, 0] = w[6]
        volts[k, 1] = w[7]
    return bad


__all__ = ["C_TS", "N_CONFIG", "N_STATE", "U", "V", "closed_loop_lqri", "lqri_step"]
