"""Numba kernels of the linear model: closed-form zero-order hold and step response.

Each axis of the model is a damped double integrator ``q'' = -a q' + b u``. Its zero-order-hold
transition over a time ``T`` is exact in closed form::

    [q, q'](T) = [[1, beta], [0, e]] [q, q'](0) + [gamma, beta] b u,
    e = exp(-a T),  beta = (1 - e) / a = T phi1(a T),  gamma = (a T - 1 + e) / a^2 = T^2 phi2(a T),

with ``phi1(x) = (1 - exp(-x)) / x`` and ``phi2(x) = (x - 1 + exp(-x)) / x^2``. Both are entire
functions; near ``x = 0`` they are evaluated from their Taylor series, because the closed forms
cancel catastrophically there (and ``a = 0``, an undamped axis, is allowed). Kernels take models
as float64 arrays with columns ``[k11, k12, k21, k22, a_p, a_y]``; the public, validating wrappers
are in :mod:`evoctl.models.discretize` and :mod:`evoctl.models.response`.
"""

from __future__ import annotations

import math

import numpy as np

from evoctl._jit import njit

# Below this |a T| the Taylor series is used: with 9 terms its truncation error is below 1e-16
# relative, while the closed form of phi2 loses about 2 eps / |a T| to cancellation.
_SERIES_BELOW = 0.1
_N_TERMS = 9


@njit
def _zoh_coefficients(a: float, t: float) -> tuple[float, float, float]:
    """Return ``(exp(-a t), beta, gamma)`` of one axis over a time ``t`` (see module docstring)."""
    x = a * t
    e = math.exp(-x)
    if abs(x) < _SERIES_BELOW:
        # phi1 = sum_n (-x)^n / (n+1)!, phi2 = sum_n (-x)^n / (n+2)!
        phi1 = 0.0
        phi2 = 0.0
        term1 = 1.0
        term2 = 0.5
        for n in range(_N_TERMS):
            phi1 += term1
            phi2 += term2
            term1 *= -x / (n + 2.0)
            term2 *= -x / (n + 3.0)
    else:
        em1 = math.expm1(-x)
        phi1 = -em1 / x
        phi2 = (x + em1) / (x * x)
    return e, t * phi1, t * t * phi2


@njit
def _discretize_batch(models: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold Ad (P, 4, 4) and Bd (P, 4, 2) of a batch of models (P, 6)."""
    n = models.shape[0]
    ad = np.zeros((n, 4, 4))
    bd = np.zeros((n, 4, 2))
    for i in range(n):
        k11 = models[i, 0]
        k12 = models[i, 1]
        k21 = models[i, 2]
        k22 = models[i, 3]
        e_p, beta_p, gamma_p = _zoh_coefficients(models[i, 4], ts)
        e_y, beta_y, gamma_y = _zoh_coefficients(models[i, 5], ts)
        ad[i, 0, 0] = 1.0
        ad[i, 0, 2] = beta_p
        ad[i, 2, 2] = e_p
        ad[i, 1, 1] = 1.0
        ad[i, 1, 3] = beta_y
        ad[i, 3, 3] = e_y
        bd[i, 0, 0] = gamma_p * k11
        bd[i, 0, 1] = gamma_p * k12
        bd[i, 2, 0] = beta_p * k11
        bd[i, 2, 1] = beta_p * k12
        bd[i, 1, 0] = gamma_y * k21
        bd[i, 1, 1] = gamma_y * k22
        bd[i, 3, 0] = beta_y * k21
        bd[i, 3, 1] = beta_y * k22
    return ad, bd


@njit
def _step_angles(
    model: np.ndarray, t: np.ndarray, input_index: int, amplitude: float
) -> np.ndarray:
    """Angles (n, 2) at times ``t`` (n,) after a step of input ``input_index`` at t = 0."""
    n = t.shape[0]
    out = np.empty((n, 2))
    k_pitch = model[input_index] * amplitude
    k_yaw = model[2 + input_index] * amplitude
    for i in range(n):
        _, _, gamma_p = _zoh_coefficients(model[4], t[i])
        _, _, gamma_y = _zoh_coefficients(model[5], t[i])
        out[i, 0] = k_pitch * gamma_p
        out[i, 1] = k_yaw * gamma_y
    return out
