"""Frequency and step responses of the linear model, angles over voltages, in closed form.

Each axis is ``k / (s (s + a))`` in continuous time; its zero-order-hold equivalent is
``k (gamma z - gamma e + beta^2) / ((z - 1)(z - e))`` with ``e``, ``beta``, ``gamma`` of
:mod:`evoctl.models._kernels` (from ``(zI - Ad)^-1 Bd`` of the 2 x 2 axis blocks).

References
----------
docs/plant.md, "Linear model" (the transfer functions); Tan, Cheong and Peng, section 3.2.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError
from evoctl.models._kernels import _step_angles, _zoh_coefficients
from evoctl.models.discretize import check_sample_time
from evoctl.models.linear import FloatArray, LinearModel, check_model

ComplexArray = npt.NDArray[np.complex128]


def _check_vector(values: npt.ArrayLike, name: str, what: str) -> FloatArray:
    try:
        arr = np.ascontiguousarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a 1-D array of {what}: {exc}") from None
    if arr.ndim != 1:
        raise ConfigError(f"{name} must be a 1-D array of {what}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be a 1-D array of {what}, got a value that is not finite")
    return arr


def frequency_response(
    model: LinearModel, omega: npt.ArrayLike, *, ts: float | None = None
) -> ComplexArray:
    """Frequency response of the pitch and yaw angles to the two motor voltages.

    Parameters
    ----------
    model : LinearModel
    omega : array_like, shape (n_omega,)
        Angular frequencies (rad/s), finite and positive (both axes have a pole at 0).
    ts : float or None, optional
        None (default) for the continuous-time model at ``s = j omega``; a sample time (s) for its
        zero-order-hold equivalent at ``z = exp(j omega ts)``.

    Returns
    -------
    ndarray, shape (n_omega, 2, 2), complex128
        ``G[i, output, input]`` with outputs ``[theta, psi]`` (rad) and inputs ``[V_p, V_y]`` (V),
        as ``control.frequency_response(sys[:2, :], omega)`` with the frequency axis first.

    Raises
    ------
    ConfigError
        For a bad model, frequency or sample time.
    """
    m = check_model(model)
    w = _check_vector(omega, "omega", "finite positive frequencies (rad/s)")
    if np.any(w <= 0.0):
        raise ConfigError(
            "omega must hold positive frequencies (rad/s): both axes have a pole at 0"
        )
    if ts is None:
        s = 1j * w
        h_p = 1.0 / (s * (s + m.a_p))
        h_y = 1.0 / (s * (s + m.a_y))
    else:
        t = check_sample_time(ts)
        z = np.exp(1j * w * t)
        e_p, beta_p, gamma_p = _zoh_coefficients(m.a_p, t)
        e_y, beta_y, gamma_y = _zoh_coefficients(m.a_y, t)
        h_p = (gamma_p * (z - e_p) + beta_p**2) / ((z - 1.0) * (z - e_p))
        h_y = (gamma_y * (z - e_y) + beta_y**2) / ((z - 1.0) * (z - e_y))
    out = np.empty((w.shape[0], 2, 2), dtype=np.complex128)
    out[:, 0, 0] = m.k11 * h_p
    out[:, 0, 1] = m.k12 * h_p
    out[:, 1, 0] = m.k21 * h_y
    out[:, 1, 1] = m.k22 * h_y
    return out


def step_response(
    model: LinearModel, t: npt.ArrayLike, input_index: int, amplitude: float = 1.0
) -> FloatArray:
    """Pitch and yaw angles after a voltage step, from rest, in continuous time.

    Parameters
    ----------
    model : LinearModel
    t : array_like, shape (n,)
        Times (s) since the step, finite and non-negative, in any order.
    input_index : int
        0 for a step of ``V_p``, 1 for a step of ``V_y``.
    amplitude : float, optional
        Step height (V), default 1.

    Returns
    -------
    ndarray, shape (n, 2)
        ``[theta, psi]`` (rad) at each time: ``k amplitude (a t - 1 + exp(-a t)) / a^2`` per axis.

    Raises
    ------
    ConfigError
        For a bad model, time grid, input index or amplitude.
    """
    m = check_model(model)
    times = _check_vector(t, "t", "finite non-negative times (s)")
    if np.any(times < 0.0):
        raise ConfigError("t must hold non-negative times (s) since the step")
    if isinstance(input_index, bool) or input_index not in (0, 1):
        raise ConfigError(f"input_index must be 0 (V_p) or 1 (V_y), got {input_index!r}")
    if isinstance(amplitude, bool) or not isinstance(amplitude, int | float | np.floating):
        raise ConfigError(f"amplitude must be a finite number (V), got {amplitude!r}")
    if not math.isfinite(float(amplitude)):
        raise ConfigError(f"amplitude must be a finite number (V), got {amplitude!r}")
    row = np.array(m, dtype=np.float64)
    return _step_angles(row, times, int(input_index), float(amplitude))


__all__ = ["frequency_response", "step_response"]
