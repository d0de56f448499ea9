"""Exact zero-order-hold discretisation of the linear model, for one model or a population.

``x[k+1] = Ad x[k] + Bd u[k]`` with the input held constant over each sample period ``Ts``: the
same as ``control.c2d(sys, Ts, "zoh")`` or ``scipy.signal.cont2discrete``, from a closed form
(see :mod:`evoctl.models._kernels`) that costs a few exponentials per model.

References
----------
Tan, Cheong and Peng, section 3.2, eq. 3 (the model ``G(Theta, q)`` in the shift operator, sampled
at ``Ts``).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError
from evoctl.models._kernels import _discretize_batch
from evoctl.models.linear import FloatArray, LinearModel, check_model


def check_sample_time(ts: float) -> float:
    """Return a sample time as a float, or raise unless it is finite and positive.

    Parameters
    ----------
    ts : float
        Sample time (s).

    Returns
    -------
    float

    Raises
    ------
    ConfigError
        If ``ts`` is not a finite positive number (a bool is not a number here).
    """
    if isinstance(ts, bool) or not isinstance(ts, int | float | np.floating | np.integer):
        raise ConfigError(f"sample time Ts must be a finite positive number (s), got {ts!r}")
    if not (math.isfinite(float(ts)) and ts > 0.0):
        raise ConfigError(f"sample time Ts must be a finite positive number (s), got {ts!r}")
    return float(ts)


def check_models(models: npt.ArrayLike) -> FloatArray:
    """Return a population of models as a C-contiguous float64 array (P, 6), or raise.

    Parameters
    ----------
    models : array_like, shape (P, 6)
        Rows ``[k11, k12, k21, k22, a_p, a_y]``.

    Returns
    -------
    ndarray, shape (P, 6), float64

    Raises
    ------
    ConfigError
        If the shape is not (P, 6) or a value is not finite.
    """
    try:
        arr = np.ascontiguousarray(models, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"models must be a numeric array of shape (P, 6): {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != len(LinearModel._fields):
        raise ConfigError(
            f"models must have shape (P, 6) with columns {list(LinearModel._fields)}, "
            f"got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        bad = int(np.argwhere(~np.isfinite(arr))[0, 1])
        raise ConfigError(f"models column {LinearModel._fields[bad]} must hold finite numbers only")
    return arr


def discretize_batch(models: npt.ArrayLike, ts: float) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation of a population of models.

    Parameters
    ----------
    models : array_like, shape (P, 6)
        Rows ``[k11, k12, k21, k22, a_p, a_y]`` (see :class:`LinearModel`).
    ts : float
        Sample time (s), finite and positive.

    Returns
    -------
    Ad : ndarray, shape (P, 4, 4)
    Bd : ndarray, shape (P, 4, 2)
        For the state ``[theta, psi, theta_dot, psi_dot]`` and input ``[V_p, V_y]``.

    Raises
    ------
    ConfigError
        For a bad shape, a value that is not finite, or a bad sample time.
    """
    arr = check_models(models)
    return _discretize_batch(arr, check_sample_time(ts))


def discretize(model: LinearModel, ts: float) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation of one model.

    Parameters
    ----------
    model : LinearModel
    ts : float
        Sample time (s), finite and positive.

    Returns
    -------
    Ad : ndarray, shape (4, 4)
    Bd : ndarray, shape (4, 2)
        Equal to ``control.c2d(to_control(model), ts, "zoh")`` (A and B) to rounding.

    Raises
    ------
    ConfigError
        For a value of ``model`` that is not finite, or a bad sample time.
    """
    row = np.array([check_model(model)], dtype=np.float64)
    ad, bd = _discretize_batch(row, check_sample_time(ts))
    return ad[0], bd[0]


__all__ = ["check_models", "check_sample_time", "discretize", "discretize_batch"]
