import control
import numpy as np
import pytest

from evoctl.errors import ConfigError
from evoctl.models import (
    AUGMENTED_STATE_NAMES,
    STATE_NAMES,
    LinearModel,
    augmented,
    check_model,
    from_params,
    state_space,
    to_control,
)
from evoctl.plants.heli2dof import HeliParams, get_params

# docs/plant.md, "Linear model" (computed from the quanser-2006 preset, 4 significant digits).
REFERENCE = {
    "k11": 2.3613,
    "k12": 0.07871,
    "k21": 0.24015,
    "k22": 0.78955,
    "a_p": 9.2602,
    "a_y": 3.4872,
}


def test_from_params_matches_plant_md_reference_values():
    model = from_params(get_params("quanser-2006"))
    for field, ref in REFERENCE.items():
        assert getattr(model, field) == pytest.approx(ref, rel=5e-5), field


def test_from_params_follows_the_inertias():
    p = HeliParams(m_heli=2.0, l_cm=0.2, J_eq_p=0.05, J_eq_y=0.07, B_p=1.1, B_y=0.4)
    model = from_params(p)
    j_tp = 0.05 + 2.0 * 0.2**2
    j_ty = 0.07 + 2.0 * 0.2**2
    assert model.k11 == pytest.approx(p.K_pp / j_tp, rel=1e-15)
    assert model.k12 == pytest.approx(p.K_py / j_tp, rel=1e-15)
    assert model.k21 == pytest.approx(p.K_yp / j_ty, rel=1e-15)
    assert model.k22 == pytest.approx(p.K_yy / j_ty, rel=1e-15)
    assert model.a_p == pytest.approx(1.1 / j_tp, rel=1e-15)
    assert model.a_y == pytest.approx(0.4 / j_ty, rel=1e-15)


def test_from_params_rejects_bad_params():
    with pytest.raises(ConfigError, match="J_eq_p"):
        from_params(HeliParams(J_eq_p=-1.0))


def test_state_space_has_the_plant_md_structure():
    m = LinearModel(1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    a, b, c, d = state_space(m)
    np.testing.assert_array_equal(a, [[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, -5.0, 0], [0, 0, 0, -6.0]])
    np.testing.assert_array_equal(b, [[0, 0], [0, 0], [1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(c, np.eye(4))
    np.testing.assert_array_equal(d, np.zeros((4, 2)))
    assert all(x.dtype == np.float64 for x in (a, b, c, d))


def test_transfer_functions_are_those_of_plant_md():
    m = from_params(HeliParams())
    sys = control.ss(*state_space(m))
    s = 0.7 + 2.3j
    g = sys(s)
    assert g[0, 0] == pytest.approx(m.k11 / (s * (s + m.a_p)), rel=1e-12)
    assert g[0, 1] == pytest.approx(m.k12 / (s * (s + m.a_p)), rel=1e-12)
    assert g[1, 0] == pytest.approx(m.k21 / (s * (s + m.a_y)), rel=1e-12)
    assert g[1, 1] == pytest.approx(m.k22 / (s * (s + m.a_y)), rel=1e-12)
    # the rates are s times the angles
    assert g[2, 0] == pytest.approx(s * g[0, 0], rel=1e-12)
    assert g[3, 1] == pytest.approx(s * g[1, 1], rel=1e-12)


def test_augmented_adds_the_integrals_of_the_angles():
    m = from_params(HeliParams())
    a, b, _, _ = state_space(m)
    a_a, b_a, c_a, d_a = augmented(m)
    assert a_a.shape == (6, 6) and b_a.shape == (6, 2)
    np.testing.assert_array_equal(a_a[:4, :4], a)
    np.testing.assert_array_equal(a_a[:4, 4:], 0.0)
    np.testing.assert_array_equal(a_a[4:], [[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0]])
    np.testing.assert_array_equal(b_a[:4], b)
    np.testing.assert_array_equal(b_a[4:], 0.0)
    np.testing.assert_array_equal(c_a, np.eye(6))
    np.testing.assert_array_equal(d_a, np.zeros((6, 2)))
    assert len(AUGMENTED_STATE_NAMES) == 6


def test_augmented_gives_plant_md_lqr_gain():
    # docs/baseline.md: LQR on the augmented model, Q = diag(200, 150, 100, 200, 50, 50), R = I.
    a_a, b_a, _, _ = augmented(from_params(HeliParams()))
    k, _, _ = control.lqr(a_a, b_a, np.diag([200.0, 150, 100, 200, 50, 50]), np.eye(2))
    ref = [[18.94, 1.98, 7.49, 1.53, 7.03, 0.77], [-2.22, 19.45, -0.45, 11.90, -0.77, 7.03]]
    np.testing.assert_allclose(k, ref, atol=0.006)


def test_to_control_equals_control_ss():
    m = from_params(HeliParams())
    sys = to_control(m)
    ref = control.ss(*state_space(m))
    assert sys.isctime() and sys.nstates == 4 and sys.ninputs == 2 and sys.noutputs == 4
    for x, y in zip((sys.A, sys.B, sys.C, sys.D), (ref.A, ref.B, ref.C, ref.D), strict=True):
        np.testing.assert_array_equal(x, y)
    assert sys.state_labels == list(STATE_NAMES)
    assert sys.input_labels == ["V_p", "V_y"]


@pytest.mark.parametrize(
    "bad",
    [
        (1.0, 2.0, 3.0, 4.0, 5.0),
        (1.0, 2.0, 3.0, 4.0, 5.0, float("nan")),
        (1.0, 2.0, 3.0, 4.0, float("inf"), 1.0),
        (1.0, 2.0, "3", 4.0, 5.0, 6.0),
        (True, 2.0, 3.0, 4.0, 5.0, 6.0),
    ],
)
def test_check_model_rejects_bad_values(bad):
    with pytest.raises(ConfigError, match="linear model"):
        check_model(bad)
    with pytest.raises(ConfigError):
        state_space(bad)


def test_check_model_accepts_numpy_scalars():
    m = check_model(np.array([1, 2, 3, 4, 5, 6], dtype=np.float32))
    assert m == LinearModel(1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    assert all(type(v) is float for v in m)
