"""Step experiments on the nonlinear plant: tuned PID, fallback and Quanser's LQR+I baseline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoctl.control.experiment import StepExperiment, run_step_experiment, settle
from evoctl.control.lqr import quanser_lqri
from evoctl.control.pid import DecoupledPID
from evoctl.control.tune import FALLBACK_GAINS, tune
from evoctl.errors import ConfigError
from evoctl.models.linear import from_params
from evoctl.plants.heli2dof import HeliParams, hover_voltages
from evoctl.plants.sensors import SensorConfig

MODEL = from_params(HeliParams())
PITCH_ONLY = StepExperiment(yaw_step=0.0)
YAW_ONLY = StepExperiment(pitch_step=0.0)


@pytest.fixture(scope="module")
def tuned():
    return [tune(MODEL, rng=np.random.default_rng(seed)).gains for seed in (0, 1, 2)]


@pytest.fixture(scope="module")
def baseline():
    return run_step_experiment(quanser_lqri())


@pytest.mark.parametrize("experiment", [StepExperiment(), PITCH_ONLY, YAW_ONLY],
                         ids=["both", "pitch", "yaw"])  # fmt: skip
def test_tuned_gains_on_the_nonlinear_plant(tuned, experiment):
    # A 10 deg pitch step and a 30 deg yaw step from a settled hover: stable and settled fast.
    # The noise-aware fitness drops most derivative action, so the steps overshoot more than
    # LQR+I's 15 % (docs/tuning.md); the bound keeps that cost in check.
    for gains in tuned:
        run = run_step_experiment(DecoupledPID(gains), experiment=experiment)
        assert run.stable
        for m, step in ((run.pitch, experiment.pitch_step), (run.yaw, experiment.yaw_step)):
            if step != 0.0:
                assert m.overshoot < 60.0
                assert m.settling_time < 3.5


RIG_SENSORS = SensorConfig(noise_std=(math.radians(0.02), math.radians(0.02)))
HOVER = StepExperiment(pitch_step=0.0, yaw_step=0.0)


def _mean_du(controller, seed):
    run = run_step_experiment(
        controller, experiment=HOVER, sensors=RIG_SENSORS, rng=np.random.default_rng(seed)
    )
    return np.abs(np.diff(run.voltages, axis=0)).mean(axis=0)


def _axis_itae(controller, seed):
    ex = StepExperiment()
    run = run_step_experiment(
        controller, experiment=ex, sensors=RIG_SENSORS, rng=np.random.default_rng(seed)
    )
    e = np.abs(run.reference - run.states[:, :2]) / [ex.pitch_step, ex.yaw_step]
    return (run.t[:, None] * e).sum(axis=0) * ex.ts


def test_noise_aware_gains_chatter_no_more_than_lqr_and_track_better(tuned):
    # On the nonlinear plant with the rig's encoders and 0.02 deg of noise: at hover the tuned
    # PID moves its voltages at most 1.2 times as much per sample as LQR+I, and in the steps its
    # ITAE is at most half of LQR+I's on each axis (the goal of the noise-aware fitness).
    lqr_du = _mean_du(quanser_lqri(), 1)
    lqr_itae = _axis_itae(quanser_lqri(), 2)
    for gains in tuned:
        assert np.all(_mean_du(DecoupledPID(gains), 1) <= 1.2 * lqr_du)
        assert np.all(_axis_itae(DecoupledPID(gains), 2) <= 0.5 * lqr_itae)


def test_tuned_gains_beat_the_lqr_baseline_on_itae(tuned, baseline):
    for gains in tuned:
        run = run_step_experiment(DecoupledPID(gains))
        assert run.itae < 0.5 * baseline.itae


def test_baseline_reproduces_plant_md(baseline):
    # docs/baseline.md: pitch overshoot 15.1 %, 2 % settling 6.74 s; yaw 16.0 %, 7.87 s.
    assert baseline.stable
    assert 10.0 < baseline.pitch.overshoot < 20.0 and 5.5 < baseline.pitch.settling_time < 8.0
    assert 12.0 < baseline.yaw.overshoot < 22.0 and 6.5 < baseline.yaw.settling_time < 9.0


def test_fallback_gains_are_stable_on_the_plant():
    run = run_step_experiment(DecoupledPID(FALLBACK_GAINS))
    assert run.stable and run.pitch.overshoot < 25.0 and run.yaw.overshoot < 25.0


def test_settled_hover_holds_still():
    # No step: the preloaded integrators carry gravity and the yaw reaction from the start.
    run = run_step_experiment(DecoupledPID(FALLBACK_GAINS),
                              experiment=StepExperiment(0.0, 0.0, n_steps=200))  # fmt: skip
    assert np.max(np.abs(run.states[:, :2])) < math.radians(0.2)
    hv = hover_voltages(HeliParams())
    np.testing.assert_allclose(run.voltages.mean(axis=0), hv, atol=0.2)
    assert run.itae == 0.0


def test_settle_preloads_the_integrators():
    pid = DecoupledPID(FALLBACK_GAINS)
    settle(pid, (12.0, -3.0))
    z = pid.state()
    g = FALLBACK_GAINS
    assert g.pitch.kp * g.pitch.ki * z.pitch.z == pytest.approx(12.0)
    assert g.yaw.kp * g.yaw.ki * z.yaw.z == pytest.approx(-3.0)


def test_trajectory_shapes(baseline):
    assert baseline.t.shape == (1000,) and baseline.states.shape == (1000, 4)
    assert baseline.voltages.shape == (1000, 2) and baseline.reference.shape == (1000, 2)
    assert np.all(np.abs(baseline.voltages[:, 0]) <= 24.0)
    assert np.all(np.abs(baseline.voltages[:, 1]) <= 15.0)


@pytest.mark.parametrize(
    "kwargs",
    [{"ts": 0.0}, {"pre_roll": -1.0}, {"n_steps": 1}, {"pitch_step": float("nan")}],
)
def test_bad_experiments_are_rejected(kwargs):
    with pytest.raises(ConfigError):
        StepExperiment(**kwargs)


def test_a_gain_swap_in_flight_is_bumpless(tuned):
    # The live loop's swap: hover on the fallback gains, then the tuned gains at a sample
    # boundary. A twin that keeps the old gains sees the same readings: at the swap both output
    # the same voltages, afterwards the new gains act.
    from evoctl.plants.heli2dof import Heli2DOF

    hover = tuple(hover_voltages(HeliParams()))
    pid, twin = DecoupledPID(FALLBACK_GAINS), DecoupledPID(FALLBACK_GAINS)
    settle(pid, hover)
    settle(twin, hover)
    plant = Heli2DOF(HeliParams())
    meas = plant.reset(theta0=0.0)
    ref = (math.radians(5.0), math.radians(10.0))
    for k in range(260):
        if k == 200:  # mid-manoeuvre: the errors are not zero
            pid.set_gains(tuned[0])
        u = pid.step(ref, meas)
        u_old = twin.step(ref, meas)
        if k <= 200:
            np.testing.assert_allclose(u, u_old, rtol=0, atol=1e-9)
        plant.step(u, 0.01)
        meas = plant.measure()
    assert pid.gains == tuned[0]
    assert not np.allclose(u, u_old)  # the new gains act after the swap


@pytest.mark.parametrize("which", ["tuned", "fallback"])
def test_take_off_from_the_lower_stop(tuned, which):
    # From rest on the lower stop with an empty integrator (no gravity feed-forward, as in the
    # paper): the integral builds up the hover voltage and the helicopter settles at pitch 0.
    from evoctl.plants.heli2dof import THETA_MIN, Heli2DOF

    gains = tuned[0] if which == "tuned" else FALLBACK_GAINS
    pid = DecoupledPID(gains)
    plant = Heli2DOF(HeliParams())
    meas = plant.reset()
    assert plant.state[0] == THETA_MIN
    for _ in range(1500):
        u = pid.step((0.0, 0.0), meas)
        plant.step(u, 0.01)
        meas = plant.measure()
    assert abs(plant.state[0]) < math.radians(0.5) and abs(plant.state[1]) < math.radians(1.0)
    g = gains.pitch
    hv = hover_voltages(HeliParams())
    assert g.kp * g.ki * pid.state().pitch.z == pytest.approx(hv.v_pitch, abs=0.3)
