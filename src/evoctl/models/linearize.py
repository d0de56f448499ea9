"""Numerical linearisation of the nonlinear helicopter at a trim point of any pitch angle.

The trim point holds the pitch angle ``theta`` (and a constant yaw rate ``psi_dot``) with constant
motor voltages; the Jacobians of the nonlinear right-hand side there, by central differences, are
the A, B of the local linear model. At theta = 0 they are the analytic A, B of
:func:`evoctl.models.linear.state_space` of :func:`evoctl.models.linear.from_params`.

References
----------
docs/plant.md, "Nonlinear equations of motion" and "Linear model"; Quanser, ``HELI_2D_ABCD_eqns.m``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from evoctl.errors import ConfigError
from evoctl.models.linear import FloatArray, LinearModel
from evoctl.plants import heli2dof
from evoctl.plants.heli2dof import THETA_MAX, THETA_MIN, HeliParams, validate_params

Rhs = Callable[[FloatArray, FloatArray, HeliParams, FloatArray], FloatArray]
"""``rhs(x, u, params, tau) -> xdot`` with x (4,), u (2,), tau (2,), the plant's signature."""

# Central differences: truncation error ~ h^2, rounding ~ eps / h; h = eps^(1/3) balances them
# (about 1e-10 relative here), scaled with the magnitude of each variable.
_REL_STEP = float(np.finfo(np.float64).eps) ** (1.0 / 3.0)


def _check_point(theta: float, psi_dot: float) -> tuple[float, float]:
    for name, value in (("theta", theta), ("psi_dot", psi_dot)):
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
            raise ConfigError(f"{name} must be a finite number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{name} must be a finite number, got {value!r}")
    if not THETA_MIN < theta < THETA_MAX:
        raise ConfigError(
            f"theta must lie strictly between the pitch stops, {THETA_MIN:.6f} < theta < "
            f"{THETA_MAX:.6f} rad ({math.degrees(THETA_MIN):g} to "
            f"{math.degrees(THETA_MAX):g} deg), got {theta!r}"
        )
    return float(theta), float(psi_dot)


def _trim(rhs: Rhs, params: HeliParams, theta: float, psi_dot: float) -> FloatArray:
    """Voltages (2,) that make the accelerations zero at ``[theta, 0, 0, psi_dot]``."""
    x0 = np.array([theta, 0.0, 0.0, psi_dot])
    tau = np.zeros(2)
    f0 = np.asarray(rhs(x0, np.zeros(2), params, tau), dtype=np.float64)[2:]
    # The accelerations are affine in the voltages: these differences are the input matrix, up
    # to rounding.
    gain = np.column_stack(
        [np.asarray(rhs(x0, e, params, tau), dtype=np.float64)[2:] - f0 for e in np.eye(2)]
    )
    if not np.linalg.cond(gain) < 1e12:
        raise ConfigError(
            "the motor torque matrix [[K_pp, K_py], [K_yp, K_yy]] is singular: no trim exists"
        )
    return np.asarray(np.linalg.solve(gain, -f0), dtype=np.float64)


def _linearize(
    rhs: Rhs, params: HeliParams, theta: float, psi_dot: float
) -> tuple[FloatArray, FloatArray]:
    """Central-difference A (4, 4), B (4, 2) of ``rhs`` at its trim point."""
    u0 = _trim(rhs, params, theta, psi_dot)
    z0 = np.concatenate([[theta, 0.0, 0.0, psi_dot], u0])
    tau = np.zeros(2)
    jac = np.empty((4, 6))
    for j in range(6):
        h = _REL_STEP * max(1.0, abs(z0[j]))
        zp = z0.copy()
        zm = z0.copy()
        zp[j] += h
        zm[j] -= h
        fp = np.asarray(rhs(zp[:4], zp[4:], params, tau), dtype=np.float64)
        fm = np.asarray(rhs(zm[:4], zm[4:], params, tau), dtype=np.float64)
        # Divide by the step actually represented in floating point, not the nominal one.
        jac[:, j] = (fp - fm) / (zp[j] - zm[j])
    return jac[:, :4], jac[:, 4:]


def trim_inputs(params: HeliParams, theta: float, *, psi_dot: float = 0.0) -> FloatArray:
    """Constant voltages that hold the helicopter at pitch ``theta`` with yaw rate ``psi_dot``.

    Parameters
    ----------
    params : HeliParams
    theta : float
        Pitch angle (rad), strictly between the stops ``THETA_MIN``, ``THETA_MAX``
        of :mod:`evoctl.plants.heli2dof` (-40.5 and 40.5 deg).
    psi_dot : float, optional
        Constant yaw rate (rad/s), default 0.

    Returns
    -------
    ndarray, shape (2,)
        ``[V_p, V_y]`` (V); at theta = 0 the hover voltages (about 12.53 V and -3.81 V for the
        ``quanser-2006`` preset). Amplifier limits are not applied.

    Raises
    ------
    ConfigError
        For bad parameters or a pitch angle outside the stops.
    """
    validate_params(params)
    th, pd = _check_point(theta, psi_dot)
    return _trim(heli2dof.derivatives, params, th, pd)


def linearize(
    params: HeliParams, theta: float, *, psi_dot: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    """Numerical linearisation of the nonlinear plant at a trim point of pitch angle ``theta``.

    The trim point is ``x* = [theta, 0, 0, psi_dot]`` with the voltages of :func:`trim_inputs`;
    A and B are central differences of :func:`evoctl.plants.heli2dof.derivatives` there, with a
    relative step of ``eps^(1/3)`` (about 6e-6) per variable.

    Parameters
    ----------
    params : HeliParams
    theta : float
        Pitch angle (rad), strictly between the stops ``THETA_MIN``, ``THETA_MAX``
        of :mod:`evoctl.plants.heli2dof` (-40.5 and 40.5 deg).
    psi_dot : float, optional
        Constant yaw rate of the trim point (rad/s), default 0.

    Returns
    -------
    A : ndarray, shape (4, 4)
        d xdot / d x for ``x = [theta, psi, theta_dot, psi_dot]``.
    B : ndarray, shape (4, 2)
        d xdot / d u for ``u = [V_p, V_y]``.

    Raises
    ------
    ConfigError
        For bad parameters or a pitch angle outside the stops.

    References
    ----------
    docs/plant.md, "Nonlinear equations of motion"; Quanser, ``HELI_2D_ABCD_eqns.m`` (the case
    theta = 0).
    """
    validate_params(params)
    th, pd = _check_point(theta, psi_dot)
    return _linearize(heli2dof.derivatives, params, th, pd)


def linear_model_at(params: HeliParams, theta: float, *, psi_dot: float = 0.0) -> LinearModel:
    """Return the paper's linear model read off the linearisation at pitch ``theta``.

    ``k11, k12 = B[2]``, ``k21, k22 = B[3]``, ``a_p = -A[2, 2]``, ``a_y = -A[3, 3]``. The yaw
    gains and damping rate grow as the yaw inertia ``J_eq_y + m l^2 cos^2(theta)`` shrinks.

    At theta != 0 gravity also adds a pitch stiffness ``A[2, 0] = m g l sin(theta) / J_Tp``
    (a destabilising one for theta > 0), and at psi_dot != 0 the centrifugal and Coriolis terms
    couple the axes through A; the paper's structure has no place for these terms and ignores
    them, so use :func:`linearize` where they matter.

    Parameters
    ----------
    params : HeliParams
    theta : float
        Pitch angle (rad), strictly between the stops ``THETA_MIN``, ``THETA_MAX``
        of :mod:`evoctl.plants.heli2dof` (-40.5 and 40.5 deg).
    psi_dot : float, optional
        Constant yaw rate of the trim point (rad/s), default 0.

    Returns
    -------
    LinearModel
        Equal to :func:`evoctl.models.linear.from_params` at theta = 0 (to about 1e-9).

    Raises
    ------
    ConfigError
        For bad parameters or a pitch angle outside the stops.
    """
    a, b = linearize(params, theta, psi_dot=psi_dot)
    return LinearModel(
        k11=float(b[2, 0]),
        k12=float(b[2, 1]),
        k21=float(b[3, 0]),
        k22=float(b[3, 1]),
        a_p=float(-a[2, 2]),
        a_y=float(-a[3, 3]),
    )


__all__ = ["linear_model_at", "linearize", "trim_inputs"]
