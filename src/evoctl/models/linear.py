"""The linear model of the helicopter at hover and its augmented form with integrator states.

The model is two decoupled damped double integrators driven by the two motor voltages through a
2 x 2 gain matrix (the cross coupling of the rig sits in that matrix only):

    theta'' = -a_p theta' + k11 V_p + k12 V_y
    psi''   = -a_y psi'   + k21 V_p + k22 V_y

State ``x = [theta, psi, theta_dot, psi_dot]`` (rad, rad/s), input ``u = [V_p, V_y]`` (V).

References
----------
Quanser, ``HELI_2D_ABCD_eqns.m`` (2005-2006): A, B of the linearisation at theta = 0 with gravity
cancelled; ``d_heli_2d_lqr_i.m``: the augmented model with the integrals of the pitch and yaw
angles. Tan, Cheong and Peng, 3.2 (the structure whose k11..k22 the identification evolves).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError
from evoctl.plants.heli2dof import HeliParams, validate_params

if TYPE_CHECKING:
    import control

FloatArray = npt.NDArray[np.float64]

STATE_NAMES = ("theta", "psi", "theta_dot", "psi_dot")
"""Names of the four states, in order (rad, rad, rad/s, rad/s)."""
INPUT_NAMES = ("V_p", "V_y")
"""Names of the two inputs, in order (V)."""
AUGMENTED_STATE_NAMES = (*STATE_NAMES, "d", "z")
"""Names of the six states of the augmented model; ``d``, ``z`` are the integrals of theta, psi."""


class LinearModel(NamedTuple):
    """Parameters of the linear helicopter model (docs/plant.md, "Linear model").

    The field order is the column order of the batch representation: a population of models is a
    float64 array of shape (P, 6) with columns ``[k11, k12, k21, k22, a_p, a_y]``.
    """

    k11: float
    """Pitch acceleration per pitch-motor volt, K_pp / J_Tp (rad s^-2 V^-1)."""
    k12: float
    """Pitch acceleration per yaw-motor volt, K_py / J_Tp (rad s^-2 V^-1)."""
    k21: float
    """Yaw acceleration per pitch-motor volt, K_yp / J_Ty (rad s^-2 V^-1)."""
    k22: float
    """Yaw acceleration per yaw-motor volt, K_yy / J_Ty (rad s^-2 V^-1)."""
    a_p: float
    """Pitch damping rate, B_p / J_Tp (1/s)."""
    a_y: float
    """Yaw damping rate, B_y / J_Ty (1/s)."""


def check_model(model: LinearModel) -> LinearModel:
    """Return ``model`` as a :class:`LinearModel` of floats, or raise if a value is not finite.

    Parameters
    ----------
    model : LinearModel
        Any sequence of six numbers in the order of :class:`LinearModel` is accepted.

    Returns
    -------
    LinearModel

    Raises
    ------
    ConfigError
        If there are not six values or one of them is not a finite number.
    """
    if (
        type(model) is LinearModel
        and all(type(v) is float for v in model)
        and math.isfinite(sum(model))  # finite unless a value is not (or the sum overflows)
    ):
        return model  # already what the checks below would return (a model passes every step)
    values = tuple(model)
    if len(values) != len(LinearModel._fields):
        raise ConfigError(
            f"a linear model has {len(LinearModel._fields)} values {list(LinearModel._fields)}, "
            f"got {len(values)}"
        )
    for field, value in zip(LinearModel._fields, values, strict=True):
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
            raise ConfigError(f"linear model {field} must be a finite number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"linear model {field} must be a finite number, got {value!r}")
    return LinearModel(*(float(v) for v in values))


def from_params(params: HeliParams) -> LinearModel:
    """Analytic linear model of the helicopter at theta = 0 (gravity cancelled by the trim).

    Parameters
    ----------
    params : HeliParams
        Physical parameters of the rig.

    Returns
    -------
    LinearModel
        ``k11 = K_pp/J_Tp``, ``k12 = K_py/J_Tp``, ``k21 = K_yp/J_Ty``, ``k22 = K_yy/J_Ty``,
        ``a_p = B_p/J_Tp``, ``a_y = B_y/J_Ty`` with ``J_Tp = J_eq_p + m_heli l_cm^2`` and
        ``J_Ty = J_eq_y + m_heli l_cm^2``.

    References
    ----------
    Quanser, ``HELI_2D_ABCD_eqns.m``; docs/plant.md, "Linear model".
    """
    validate_params(params)
    ml2 = params.m_heli * params.l_cm**2
    j_tp = params.J_eq_p + ml2
    j_ty = params.J_eq_y + ml2
    return LinearModel(
        k11=params.K_pp / j_tp,
        k12=params.K_py / j_tp,
        k21=params.K_yp / j_ty,
        k22=params.K_yy / j_ty,
        a_p=params.B_p / j_tp,
        a_y=params.B_y / j_ty,
    )


def state_space(model: LinearModel) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Continuous-time state-space matrices of the linear model.

    Parameters
    ----------
    model : LinearModel

    Returns
    -------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4, 2)
    C : ndarray, shape (4, 4)
        The identity: every state is an output. The two angle outputs are ``C[:2]``.
    D : ndarray, shape (4, 2)
        Zero.

    References
    ----------
    Quanser, ``HELI_2D_ABCD_eqns.m``; docs/plant.md, "Linear model".
    """
    m = check_model(model)
    a = np.zeros((4, 4))
    a[0, 2] = 1.0
    a[1, 3] = 1.0
    a[2, 2] = -m.a_p
    a[3, 3] = -m.a_y
    b = np.zeros((4, 2))
    b[2] = (m.k11, m.k12)
    b[3] = (m.k21, m.k22)
    return a, b, np.eye(4), np.zeros((4, 2))


def augmented(model: LinearModel) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Continuous-time augmented model with the integrals of the pitch and yaw angles.

    With ``x_a = [theta, psi, theta_dot, psi_dot, d, z]``, ``d' = theta`` and ``z' = psi``: at a
    zero reference ``d`` and ``z`` are the integrals of the pitch and yaw errors, the states that
    give an LQR design its integral action.

    Parameters
    ----------
    model : LinearModel

    Returns
    -------
    A_a : ndarray, shape (6, 6)
        ``[[A, 0], [1 0 0 0, 0 0], [0 1 0 0, 0 0]]``.
    B_a : ndarray, shape (6, 2)
        ``[[B], [0]]``.
    C_a : ndarray, shape (6, 6)
        The identity.
    D_a : ndarray, shape (6, 2)
        Zero.

    References
    ----------
    Tan, Cheong and Peng, 3.2 (augmented model, states d and z); Quanser, ``d_heli_2d_lqr_i.m``.
    """
    a, b, _, _ = state_space(model)
    a_a = np.zeros((6, 6))
    a_a[:4, :4] = a
    a_a[4, 0] = 1.0
    a_a[5, 1] = 1.0
    b_a = np.zeros((6, 2))
    b_a[:4] = b
    return a_a, b_a, np.eye(6), np.zeros((6, 2))


def to_control(model: LinearModel) -> control.StateSpace:
    """Return the continuous-time model as a python-control ``StateSpace`` (C = I, D = 0).

    States, inputs and outputs are named after :data:`STATE_NAMES` and :data:`INPUT_NAMES`; the
    angle outputs alone are ``sys[:2, :]``, a discrete model is ``control.c2d(sys, Ts, "zoh")``.

    Parameters
    ----------
    model : LinearModel

    Returns
    -------
    control.StateSpace
    """
    a, b, c, d = state_space(model)
    import control  # python-control (and matplotlib with it) only when asked for

    return control.ss(
        a, b, c, d, states=list(STATE_NAMES), inputs=list(INPUT_NAMES), outputs=list(STATE_NAMES)
    )


__all__ = [
    "AUGMENTED_STATE_NAMES",
    "INPUT_NAMES",
    "STATE_NAMES",
    "LinearModel",
    "augmented",
    "check_model",
    "from_params",
    "state_space",
    "to_control",
]
