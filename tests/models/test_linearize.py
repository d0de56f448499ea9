import math

import numpy as np
import pytest

from evoctl.errors import ConfigError
from evoctl.models import (
    from_params,
    linear_model_at,
    linearize,
    state_space,
    trim_inputs,
)
from evoctl.plants import heli2dof
from evoctl.plants.heli2dof import HeliParams, get_params

PARAMS = get_params("quanser-2006")


def _analytic(p, theta, psi_dot):
    """Trim voltages and A, B of docs/plant.md's equations at [theta, 0, 0, psi_dot], by hand."""
    ml = p.m_heli * p.l_cm
    ml2 = ml * p.l_cm
    s, c = math.sin(theta), math.cos(theta)
    j_tp = p.J_eq_p + ml2
    j_ty = p.J_eq_y + ml2 * c * c
    torques = np.array([ml * p.g * c + ml2 * s * c * psi_dot**2, p.B_y * psi_dot])
    u = np.linalg.solve([[p.K_pp, p.K_py], [p.K_yp, p.K_yy]], torques)
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    a[2, 0] = (ml * p.g * s - ml2 * (c * c - s * s) * psi_dot**2) / j_tp
    a[2, 2] = -p.B_p / j_tp
    a[2, 3] = -2.0 * ml2 * s * c * psi_dot / j_tp
    a[3, 2] = 2.0 * ml2 * s * c * psi_dot / j_ty
    a[3, 3] = -p.B_y / j_ty
    b = np.array([[0, 0], [0, 0], [p.K_pp / j_tp, p.K_py / j_tp], [p.K_yp / j_ty, p.K_yy / j_ty]])
    return u, a, b


def test_at_hover_equals_the_analytic_model():
    a, b = linearize(PARAMS, 0.0)
    a0, b0, _, _ = state_space(from_params(PARAMS))
    np.testing.assert_allclose(a, a0, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(b, b0, rtol=1e-7, atol=1e-7)
    model = linear_model_at(PARAMS, 0.0)
    np.testing.assert_allclose(model, from_params(PARAMS), rtol=1e-7)


def test_hover_voltages_are_those_of_plant_md():
    u = trim_inputs(PARAMS, 0.0)
    np.testing.assert_allclose(u, [12.53, -3.81], atol=0.005)
    xdot = heli2dof.derivatives(np.zeros(4), u, PARAMS, np.zeros(2))
    np.testing.assert_allclose(xdot, 0.0, atol=1e-12)


@pytest.mark.parametrize("theta_deg", [-20.0, 0.0, 35.0])
def test_trim_at_rest_equals_the_plants_hover_voltages(theta_deg):
    theta = math.radians(theta_deg)
    np.testing.assert_allclose(
        trim_inputs(PARAMS, theta), heli2dof.hover_voltages(PARAMS, theta), rtol=1e-12
    )


@pytest.mark.parametrize("theta_deg", [-30.0, -5.0, 12.0, 20.0, 40.0])
@pytest.mark.parametrize("psi_dot", [0.0, 0.8, -2.0])
def test_linearisation_matches_the_hand_derived_jacobian(theta_deg, psi_dot):
    theta = math.radians(theta_deg)
    u_ref, a_ref, b_ref = _analytic(PARAMS, theta, psi_dot)
    np.testing.assert_allclose(trim_inputs(PARAMS, theta, psi_dot=psi_dot), u_ref, rtol=1e-12)
    a, b = linearize(PARAMS, theta, psi_dot=psi_dot)
    np.testing.assert_allclose(a, a_ref, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(b, b_ref, rtol=1e-7, atol=1e-7)


def test_at_20_degrees_the_yaw_gains_rise_as_the_yaw_inertia_shrinks():
    theta = math.radians(20.0)
    m0 = from_params(PARAMS)
    m20 = linear_model_at(PARAMS, theta)
    ml2 = PARAMS.m_heli * PARAMS.l_cm**2
    ratio = (PARAMS.J_eq_y + ml2) / (PARAMS.J_eq_y + ml2 * math.cos(theta) ** 2)
    assert m20.k21 == pytest.approx(m0.k21 * ratio, rel=1e-7)
    assert m20.k22 == pytest.approx(m0.k22 * ratio, rel=1e-7)
    assert m20.a_y == pytest.approx(m0.a_y * ratio, rel=1e-7)
    # the pitch inertia does not depend on theta
    assert m20.k11 == pytest.approx(m0.k11, rel=1e-7)
    assert m20.k12 == pytest.approx(m0.k12, rel=1e-7)
    assert m20.a_p == pytest.approx(m0.a_p, rel=1e-7)
    # gravity's pitch stiffness, which the paper's structure leaves out
    a, _ = linearize(PARAMS, theta)
    j_tp = PARAMS.J_eq_p + ml2
    assert a[2, 0] == pytest.approx(ml2 / PARAMS.l_cm * PARAMS.g * math.sin(theta) / j_tp, rel=1e-7)


def test_yaw_gains_rise_by_one_over_cos_squared_when_the_arm_inertia_dominates():
    # with the equivalent yaw inertia negligible, J_Ty = m l^2 cos^2(theta)
    p = PARAMS._replace(J_eq_y=1e-9)
    theta = math.radians(20.0)
    m0 = linear_model_at(p, 0.0)
    m20 = linear_model_at(p, theta)
    assert m20.k22 / m0.k22 == pytest.approx(1.0 / math.cos(theta) ** 2, rel=1e-6)
    assert m20.k21 / m0.k21 == pytest.approx(1.0 / math.cos(theta) ** 2, rel=1e-6)


@pytest.mark.parametrize("theta", [math.radians(40.5), -0.8, float("nan"), "0"])
def test_bad_pitch_angles_are_rejected(theta):
    with pytest.raises(ConfigError, match="theta"):
        linearize(PARAMS, theta)


def test_bad_params_are_rejected():
    with pytest.raises(ConfigError, match="B_p"):
        linear_model_at(HeliParams(B_p=0.0), 0.0)


def test_singular_motor_torques_have_no_trim():
    p = PARAMS._replace(K_py=PARAMS.K_pp, K_yp=PARAMS.K_yy)
    with pytest.raises(ConfigError, match="singular"):
        trim_inputs(p, 0.0)
