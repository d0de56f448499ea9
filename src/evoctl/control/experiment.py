"""Closed-loop step experiments of a controller on the nonlinear simulated helicopter.

The experiment of ``evoctl tune --validate``, the tests and the reports: the helicopter starts in
a settled hover at pitch 0 (at rest, the controller's integrators already carrying the hover
voltages), holds it for a pre-roll so that the controller is running and primed, and then gets
the reference steps of the tuning scenario at t = 0: pitch 0 -> 10 deg and yaw 0 -> 30 deg, the
same ITAE (normalised by the step sizes) and step metrics as on the model, so that the model's
and the plant's numbers can be set side by side, and the PID beside Quanser's LQR+I.

References
----------
docs/plant.md (nonlinear equations, sensors), docs/baseline.md (LQR+I); Tan, Cheong and Peng,
eq. 9 (ITAE).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from evoctl.control.lqr import LQRI
from evoctl.control.pid import DecoupledPID, integral_state_for
from evoctl.errors import ConfigError
from evoctl.metrics import StepMetrics, step_metrics
from evoctl.metrics import itae as itae_of
from evoctl.plants.drive import Controller, run_closed_loop
from evoctl.plants.heli2dof import (
    DEFAULT_DT,
    THETA_MAX,
    THETA_MIN,
    Heli2DOF,
    HeliParams,
    hover_voltages,
)
from evoctl.plants.sensors import ENCODER_SENSORS, SensorConfig

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class StepExperiment:
    """A step experiment on the nonlinear plant from a settled hover.

    Parameters
    ----------
    pitch_step, yaw_step : float
        Reference steps at t = 0 (rad); 0 leaves an axis at its hover reference.
    n_steps : int
        Samples recorded from the step on (1000: 10 s).
    ts : float
        Sample period (s).
    pre_roll : float
        Time the controller holds hover before the step (s), >= 0.
    """

    pitch_step: float = math.radians(10.0)
    yaw_step: float = math.radians(30.0)
    n_steps: int = 1000
    ts: float = 0.01
    pre_roll: float = 1.0

    def __post_init__(self) -> None:
        for name in ("pitch_step", "yaw_step", "ts", "pre_roll"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"experiment {name} must be a finite number, got {v!r}")
        if self.ts <= 0.0 or self.pre_roll < 0.0:
            raise ConfigError("experiment ts must be > 0 s and pre_roll >= 0 s")
        n = self.n_steps
        if isinstance(n, bool) or not isinstance(n, int) or n < 2:
            raise ConfigError(f"experiment n_steps must be an integer >= 2, got {n!r}")


@dataclass(frozen=True, eq=False)
class ExperimentRun:
    """Outcome of a step experiment.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times from the step (s).
    reference : ndarray, shape (n, 2)
        ``[pitch_ref, yaw_ref]`` (rad).
    states : ndarray, shape (n, 4)
        True ``[theta, psi, theta_dot, psi_dot]`` at each sample (rad, rad/s).
    voltages : ndarray, shape (n, 2)
        Voltages the amplifiers applied over each sample (V).
    itae : float
        ``sum_k t_k (|e_p| / |pitch_step| + |e_y| / |yaw_step|) Ts`` on the true angles (axes
        without a step are left out), as in the tuning scenario (:func:`evoctl.metrics.itae`).
    pitch, yaw : StepMetrics
        Step metrics of each axis relative to its reference (NaN entries for an axis without a
        step).
    stable : bool
        The run stayed finite, off the pitch stops after the step and within 25 % of the step
        size of the references at the end (the mean error over the last second).
    """

    t: FloatArray
    reference: FloatArray
    states: FloatArray
    voltages: FloatArray
    itae: float
    pitch: StepMetrics
    yaw: StepMetrics
    stable: bool


def settle(controller: Controller, hover: tuple[float, float]) -> None:
    """Preload a controller's integrators with the hover voltages (a settled hover).

    :class:`~evoctl.control.pid.DecoupledPID` gets ``z0`` with ``kp ki z0`` equal to the hover
    voltage minus its gravity feed-forward (an axis without integral action keeps 0);
    :class:`~evoctl.control.lqr.LQRI` gets its integrator voltages. Other controllers are left
    as they are (the pre-roll then settles them).
    """
    if isinstance(controller, DecoupledPID):
        z = []
        ff = controller.gravity_ff
        for axis, volts in ((controller.pitch, hover[0] - ff), (controller.yaw, hover[1])):
            g = axis.gains
            z.append(integral_state_for(g, volts) if g.kp * g.ki != 0.0 else 0.0)
        controller.reset(z0=(z[0], z[1]))
    elif isinstance(controller, LQRI):
        controller.reset(controller.integrators_for(hover))


def run_step_experiment(
    controller: Controller,
    *,
    params: HeliParams | None = None,
    experiment: StepExperiment | None = None,
    sensors: SensorConfig = ENCODER_SENSORS,
    rng: np.random.Generator | None = None,
    dt: float = DEFAULT_DT,
    motor_lag_tau: float | None = None,
) -> ExperimentRun:
    """Run a controller on the nonlinear helicopter: settled hover, then reference steps.

    Parameters
    ----------
    controller : Controller
        E.g. :class:`~evoctl.control.pid.DecoupledPID` or :class:`~evoctl.control.lqr.LQRI`;
        it is reset (:func:`settle`) and then stepped once per sample with the plant's reading.
    params : HeliParams, optional
        Plant parameters (``quanser-2006`` by default).
    experiment : StepExperiment, optional
        Steps, length, sample period and pre-roll (10 deg pitch and 30 deg yaw, 10 s).
    sensors : SensorConfig
        The plant's sensors (encoder quantisation, no noise by default).
    rng : numpy.random.Generator, optional
        Source of sensor noise; needed when ``sensors`` has noise.
    dt : float
        Internal RK4 step of the plant (s).
    motor_lag_tau : float, optional
        Motor lag time constant (s).

    Returns
    -------
    ExperimentRun
    """
    p = HeliParams() if params is None else params
    ex = StepExperiment() if experiment is None else experiment
    plant = Heli2DOF(p, dt=dt, sensors=sensors, rng=rng, motor_lag_tau=motor_lag_tau)
    hover = tuple(hover_voltages(p))
    settle(controller, (hover[0], hover[1]))
    n0 = int(round(ex.pre_roll / ex.ts))
    n = ex.n_steps
    ref = (ex.pitch_step, ex.yaw_step)
    refs = np.zeros((n0 + n, 2))
    refs[n0:] = ref
    run = run_closed_loop(plant, controller, n0 + n, ex.ts, theta0=0.0, reference=refs)
    states = run.states[n0:]
    volts = run.voltages[n0:]
    t: FloatArray = np.arange(n, dtype=np.float64) * ex.ts
    reference = run.reference[n0:]
    finite = bool(np.all(np.isfinite(states)))
    itae = 0.0
    metrics = []
    for axis, step in ((0, ex.pitch_step), (1, ex.yaw_step)):
        if step == 0.0 or not finite:
            nan = float("nan")
            metrics.append(StepMetrics(nan, nan, nan, nan, nan, nan, nan))
            if step != 0.0:
                itae = float("nan")
            continue
        itae += itae_of(t, (step - states[:, axis]) / abs(step))
        metrics.append(step_metrics(t, states[:, axis], step, y_initial=0.0, y_final=step))
    stable = finite and _stable(t, states, ex, p)
    return ExperimentRun(
        t=t,
        reference=reference,
        states=states,
        voltages=volts,
        itae=itae,
        pitch=metrics[0],
        yaw=metrics[1],
        stable=stable,
    )


def _stable(t: FloatArray, states: FloatArray, ex: StepExperiment, p: HeliParams) -> bool:
    if np.any(states[:, 0] <= THETA_MIN + 1e-9) or np.any(states[:, 0] >= THETA_MAX - 1e-9):
        return False
    last = t >= t[-1] - 1.0
    for axis, step in ((0, ex.pitch_step), (1, ex.yaw_step)):
        scale = abs(step) if step != 0.0 else math.radians(1.0)
        if abs(float(np.mean(states[last, axis])) - step) > 0.25 * scale:
            return False
    return True


__all__ = [
    "Controller",
    "ExperimentRun",
    "StepExperiment",
    "run_step_experiment",
    "settle",
]
