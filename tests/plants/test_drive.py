"""The closed-loop driver against a loop written out here, sample by sample."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoctl.control.lqr import quanser_lqri
from evoctl.control.pid import DecoupledPID
from evoctl.errors import ConfigError
from evoctl.ident.datagen import HOVER_GAINS
from evoctl.plants.drive import run_closed_loop
from evoctl.plants.heli2dof import THETA_MIN, V_P_MAX, Heli2DOF, get_params
from evoctl.plants.sensors import SensorConfig

TS = 0.01


def _reference(t: float) -> tuple[float, float]:
    return (math.radians(8.0), math.radians(20.0)) if t >= 1.0 else (0.0, 0.0)


def _push(t: float) -> tuple[float, float]:
    return (0.3, -0.05) if 2.0 <= t < 2.5 else (0.0, 0.0)


def _by_hand(params, changed, make_ctrl, n, excitation, rng_seed):
    """The loop the driver replaces: change, push, read, control, integrate, read."""
    plant = Heli2DOF(
        params, sensors=SensorConfig(noise_std=(1e-3, 1e-3)), rng=np.random.default_rng(rng_seed)
    )
    ctrl = make_ctrl()
    meas = plant.reset(theta0=THETA_MIN)
    y, x, u = np.empty((n, 2)), np.empty((n, 4)), np.empty((n, 2))
    for k in range(n):
        tk = k * TS
        if abs(tk - 1.5) < 1e-9:
            plant.set_params(changed)
        plant.apply_disturbance(*_push(tk))
        y[k] = (meas.pitch, meas.yaw)
        x[k] = plant.state[:4]
        plant.step(ctrl.step(_reference(tk), meas) + excitation[k], TS)
        u[k] = plant.applied_voltages
        meas = plant.measure()
    return y, x, u


@pytest.mark.parametrize("kind", ["lqri", "pid"])
def test_driver_matches_a_hand_written_loop(kind):
    p = get_params("quanser-2006")
    changed = p._replace(K_pp=0.7 * p.K_pp, J_eq_p=1.2 * p.J_eq_p)
    n = 400
    exc = np.random.default_rng(5).uniform(-1.0, 1.0, (n, 2))

    def make_ctrl():
        return quanser_lqri(p, TS) if kind == "lqri" else DecoupledPID(HOVER_GAINS, TS)

    y, x, u = _by_hand(p, changed, make_ctrl, n, exc, 9)
    plant = Heli2DOF(p, sensors=SensorConfig(noise_std=(1e-3, 1e-3)), rng=np.random.default_rng(9))
    run = run_closed_loop(
        plant,
        make_ctrl(),
        n,
        TS,
        reference=_reference,
        excitation=exc,
        disturbance=_push,
        plant_changes=[(1.5, changed)],
    )
    np.testing.assert_array_equal(run.measured, y)
    np.testing.assert_array_equal(run.states, x)
    np.testing.assert_array_equal(run.voltages, u)
    np.testing.assert_allclose(run.t, np.arange(n) * TS)
    assert run.reference[150, 0] == pytest.approx(math.radians(8.0))
    assert np.all(np.abs(run.voltages[:, 0]) <= V_P_MAX)
    assert plant.params == changed


def test_driver_refuses_bad_shapes():
    plant = Heli2DOF(get_params())
    ctrl = DecoupledPID(HOVER_GAINS, TS)
    with pytest.raises(ConfigError, match="reference"):
        run_closed_loop(plant, ctrl, 10, TS, reference=np.zeros((9, 2)))
    with pytest.raises(ConfigError, match="excitation"):
        run_closed_loop(plant, ctrl, 10, TS, excitation=np.zeros((10, 3)))
    with pytest.raises(ConfigError, match="n must"):
        run_closed_loop(plant, ctrl, 0, TS)


class _PerSample:
    """The LQR+I without its compiled closed loop: the driver steps it sample by sample."""

    def __init__(self, ctrl):
        self.ctrl = ctrl

    def step(self, reference, measurement):
        return self.ctrl.step(reference, measurement)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_compiled_closed_loop_is_the_per_sample_loop_byte_for_byte(seed):
    # A unit with its constants moved, noisy quantised encoders, set-point steps, pushes from a
    # table, plant changes (one at t = 0, two at the same time), with and without excitation.
    rng = np.random.default_rng(seed)
    base = get_params("quanser-2006")
    p = base._replace(**{f: getattr(base, f) * rng.uniform(0.7, 1.3) for f in base._fields})
    n = 1500
    ref = np.zeros((n, 2))
    for k0 in sorted(rng.choice(n, 5, replace=False)):
        ref[k0:] = rng.uniform(-0.3, 0.6, 2)
    tau = np.zeros((n, 2))
    tau[700:750] = (0.4, -0.3)
    changes = [(0.0, p), (4.0, p._replace(K_pp=0.7 * p.K_pp)), (9.005, p._replace(B_y=2 * p.B_y))]
    changes.append((9.005, p._replace(B_y=1.5 * p.B_y)))
    exc = None if seed == 0 else rng.uniform(-2.0, 2.0, (n, 2))
    runs, plants, ctrls = [], [], []
    for compiled in (True, False):
        plant = Heli2DOF(
            p, sensors=SensorConfig(noise_std=(3e-4, 3e-4)), rng=np.random.default_rng(seed)
        )
        ctrl = quanser_lqri(p, TS)
        runs.append(
            run_closed_loop(
                plant,
                ctrl if compiled else _PerSample(ctrl),
                n,
                TS,
                reference=ref,
                excitation=exc,
                disturbance=tau,
                plant_changes=changes,
            )  # fmt: skip
        )
        plants.append(plant)
        ctrls.append(ctrl)
    a, b = runs
    for field in a._fields:
        assert getattr(a, field).tobytes() == getattr(b, field).tobytes(), field
    pa, pb = plants
    assert pa.time == pb.time and pa.params == pb.params and pa.disturbance == pb.disturbance
    assert pa.nonfinite_inputs == pb.nonfinite_inputs
    assert pa._w.tobytes() == pb._w.tobytes() and pa._s.tobytes() == pb._s.tobytes()
    assert np.array_equal(pa.noise_ahead(5), pb.noise_ahead(5))  # the same noise rows used up
    assert ctrls[0].state() == ctrls[1].state()
    assert np.ptp(a.voltages[:, 0]) > 5.0  # the loop did fly
