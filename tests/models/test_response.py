import control
import numpy as np
import pytest

from evoctl.errors import ConfigError
from evoctl.models import LinearModel, frequency_response, from_params, step_response, to_control
from evoctl.plants.heli2dof import HeliParams
from tests.oracles import step_angles_oracle

NOMINAL = from_params(HeliParams())
MODELS = [NOMINAL, LinearModel(-1.2, 0.3, 0.05, 2.2, 0.0, 25.0)]


def _control_fresp(sys, omega):
    # python-control returns (outputs, inputs, n_omega); ours has the frequency axis first
    return np.moveaxis(control.frequency_response(sys[:2, :], omega).complex, -1, 0)


@pytest.mark.parametrize("model", MODELS)
def test_continuous_frequency_response_matches_python_control(model):
    omega = np.logspace(-2, 3, 200)
    g = frequency_response(model, omega)
    assert g.shape == (200, 2, 2) and g.dtype == np.complex128
    ref = _control_fresp(to_control(model), omega)
    np.testing.assert_allclose(g, ref, rtol=1e-9, atol=0.0)


@pytest.mark.parametrize("ts", [0.001, 0.01, 0.1])
@pytest.mark.parametrize("model", MODELS)
def test_discrete_frequency_response_matches_python_control(model, ts):
    omega = np.logspace(-2, np.log10(0.999 * np.pi / ts), 200)
    g = frequency_response(model, omega, ts=ts)
    ref = _control_fresp(control.c2d(to_control(model), ts, "zoh"), omega)
    np.testing.assert_allclose(g, ref, rtol=1e-9, atol=0.0)


def test_discrete_response_tends_to_the_continuous_one_at_low_frequency():
    omega = np.array([0.05, 0.1])
    gc = frequency_response(NOMINAL, omega)
    gd = frequency_response(NOMINAL, omega, ts=1e-3)
    # a zero-order hold is a delay of Ts / 2 at low frequency
    np.testing.assert_allclose(gd, gc * np.exp(-0.5j * omega * 1e-3)[:, None, None], rtol=1e-5)


@pytest.mark.parametrize("omega", [[0.0, 1.0], [-1.0], [np.nan], [[1.0, 2.0]], ["x"]])
def test_bad_frequencies_are_rejected(omega):
    with pytest.raises(ConfigError, match="omega"):
        frequency_response(NOMINAL, omega)


@pytest.mark.parametrize("input_index", [0, 1])
@pytest.mark.parametrize("model", MODELS)
def test_step_response_matches_python_control(model, input_index):
    t = np.linspace(0.0, 5.0, 501)
    y = step_response(model, t, input_index, amplitude=2.5)
    assert y.shape == (501, 2)
    u = np.zeros((2, t.size))
    u[input_index] = 2.5
    ref = control.forced_response(to_control(model)[:2, :], T=t, U=u).outputs.T
    np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-12 * np.max(np.abs(ref)))


def test_step_response_agrees_with_the_oracle():
    t = np.array([0.0, 1e-4, 0.01, 0.37, 2.0, 10.0, 0.5])  # any order
    for model in MODELS:
        for j in (0, 1):
            y = step_response(model, t, j, -3.0)
            ref = step_angles_oracle(np.array(model), t, j, -3.0)
            np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-15)


def test_step_response_tends_to_the_ramp_of_the_final_rate():
    # after the transient the angle grows at k A / a (rad/s), offset by -k A / a^2
    t = np.array([20.0])
    y = step_response(NOMINAL, t, 0, 1.0)
    assert y[0, 0] == pytest.approx(NOMINAL.k11 * (20.0 / NOMINAL.a_p - 1 / NOMINAL.a_p**2))
    assert y[0, 1] == pytest.approx(NOMINAL.k21 * (20.0 / NOMINAL.a_y - 1 / NOMINAL.a_y**2))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"t": [-0.1, 0.0]}, "t must"),
        ({"t": [[0.0]]}, "t must"),
        ({"t": [np.inf]}, "t must"),
        ({"input_index": 2}, "input_index"),
        ({"input_index": True}, "input_index"),
        ({"amplitude": np.nan}, "amplitude"),
    ],
)
def test_bad_step_arguments_are_rejected(kwargs, match):
    args = {"t": [0.0, 1.0], "input_index": 0, "amplitude": 1.0} | kwargs
    with pytest.raises(ConfigError, match=match):
        step_response(NOMINAL, **args)
