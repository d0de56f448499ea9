"""Closed-loop identification data from the simulated helicopter, for tests, benchmarks and docs.

The experiment the identifier is built for: the helicopter hovers at theta = 0 under the paper's
decoupled PID, an identification-friendly excitation is added to the two motor voltages, and the
encoders (quantised, optionally noisy) are sampled at ``Ts``. Closed-loop data without excitation
identify poorly: the controller then moves the voltages only in response to the noise, so inputs
and outputs are dominated by the feedback path, not by the plant.

What the excitation provides (see also :mod:`evoctl.signals`):

- power over the whole band of the fit (0.3-5 Hz by default), in both inputs;
- independent signals on the two inputs (two PRBS from independent register states, or two
  multisines on interleaved harmonics), so that the four gains can be told apart;
- about +-1 V on each motor, small against the 12.5 V hover voltage, so that the pitch stays
  within a few degrees of 0 where the linear model holds.

References
----------
Tan, Cheong, Peng, section 3.2 (identification data: voltages in, pitch and yaw out);
Ljung, *System Identification* (1999), section 13.4 (identification in closed loop).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np
import numpy.typing as npt

from evoctl import signals
from evoctl.control.lqr import LQRI, quanser_lqri
from evoctl.control.pid import DecoupledGains, DecoupledPID, PIDGains, integral_state_for
from evoctl.datafile import DataTable
from evoctl.errors import ConfigError
from evoctl.models.linear import LinearModel
from evoctl.models.linearize import linear_model_at
from evoctl.plants.heli2dof import Heli2DOF, HeliParams, get_params, hover_voltages
from evoctl.plants.sensors import SensorConfig

FloatArray = npt.NDArray[np.float64]

HOVER_GAINS = DecoupledGains(PIDGains(kp=10.0, ki=0.5, kd=0.15), PIDGains(kp=8.0, ki=0.3, kd=0.5))
"""Decoupled PID (ideal form of eq. 6) that holds the default plant at hover with slow, well
damped loops, so that the excitation, not the feedback of sensor noise, dominates the voltages."""

HOVER_DERIVATIVE_FILTER = (0.05, 0.05)
"""Derivative filter time constants (s) of :data:`HOVER_GAINS`: without them the derivative term
turns every encoder count (1.5 mrad) into a voltage step of ``kp kd / Ts`` times a count."""


class Push(NamedTuple):
    """An unmeasured torque push during ``[t, t + duration)`` of the recorded time (s)."""

    t: float
    """Start (s), on the record's time axis."""
    tau_p: float
    """Pitch torque (N m)."""
    tau_y: float
    """Yaw torque (N m)."""
    duration: float
    """Length (s)."""


class IdentData(NamedTuple):
    """A closed-loop identification record (the data-file columns and the truth)."""

    t: FloatArray
    """Sample times (n,) (s), from 0."""
    u: FloatArray
    """Applied voltages (n, 2) ``[V_p, V_y]`` (V), held over ``[t_k, t_k + Ts)``."""
    y: FloatArray
    """Measured angles (n, 2) ``[pitch, yaw]`` (rad) at ``t_k``, before ``u_k`` acts."""
    ref: FloatArray
    """Set points (n, 2) ``[pitch_ref, yaw_ref]`` (rad)."""
    ts: float
    """Sampling period (s)."""
    true_model: LinearModel
    """Linearisation of the simulated plant at theta = 0 (the values an identifier should find)."""
    params: HeliParams
    """Physical parameters of the simulated plant."""

    def as_table(self) -> DataTable:
        """Return the record as a data table (for :func:`evoctl.datafile.write_data`)."""
        return DataTable(
            t=self.t,
            v_pitch=self.u[:, 0],
            v_yaw=self.u[:, 1],
            pitch=self.y[:, 0],
            yaw=self.y[:, 1],
            pitch_ref=self.ref[:, 0],
            yaw_ref=self.ref[:, 1],
            source="closed_loop_data",
        )


def _excitation(
    kind: str,
    n: int,
    ts: float,
    amplitude: tuple[float, float],
    band: tuple[float, float],
    rng: np.random.Generator,
) -> FloatArray:
    out = np.empty((n, 2))
    if kind == "prbs":
        # One bit per 1 / (2 f_high) s puts the flat part of the spectrum up to about 0.9 f_high.
        clock = max(1, round(1.0 / (2.0 * band[1] * ts)))
        for j in range(2):
            out[:, j] = signals.prbs(n, amplitude=amplitude[j], rng=rng, clock=clock)
    elif kind == "multisine":
        # Even harmonics of 1 / (n ts) on V_p (a multisine of period n / 2), odd ones on V_y:
        # the two inputs are orthogonal over the record.
        half = n // 2
        even = signals.multisine(
            half, ts, w_low=2.0 * math.pi * band[0], w_high=2.0 * math.pi * band[1], amplitude=1.0
        )
        out[:, 0] = np.resize(even, n) * amplitude[0]
        odd = _odd_harmonics(n, ts, band)
        out[:, 1] = odd / np.max(np.abs(odd)) * amplitude[1]
    else:
        raise ConfigError(f"excitation must be 'prbs' or 'multisine', got {kind!r}")
    return out


def _odd_harmonics(n: int, ts: float, band: tuple[float, float]) -> FloatArray:
    # Schroeder-phased odd harmonics of 1 / (n ts), orthogonal over n samples to the even ones.
    f0 = 1.0 / (n * ts)
    k = np.arange(math.ceil(band[0] / f0), math.floor(band[1] / f0) + 1)
    k = k[k % 2 == 1]
    if k.size == 0:
        raise ConfigError(f"no odd harmonic of {f0} Hz lies in the band {band} Hz")
    m = np.arange(1, k.size + 1, dtype=np.float64)
    phases = -np.pi * m * (m - 1.0) / k.size
    t = np.arange(n) * ts
    return np.cos(2.0 * np.pi * f0 * np.outer(t, k) + phases).sum(axis=1)


def closed_loop_data(
    params: HeliParams | None = None,
    *,
    rng: np.random.Generator,
    duration: float = 10.0,
    ts: float = 0.01,
    excitation: Literal["prbs", "multisine"] = "prbs",
    amplitude: tuple[float, float] = (1.0, 1.0),
    band: tuple[float, float] = (0.3, 5.0),
    noise_std: tuple[float, float] = (0.0, 0.0),
    quantize: bool = True,
    gains: DecoupledGains = HOVER_GAINS,
    derivative_filter: tuple[float, float] = HOVER_DERIVATIVE_FILTER,
    settle: float = 2.0,
    motor_lag_tau: float | None = None,
    controller: Literal["pid", "lqri"] = "pid",
    setpoint_square: tuple[float, float, float] | None = None,
    pushes: Sequence[Push] = (),
) -> IdentData:
    """Simulate a hover experiment in closed loop with excitation and return its record.

    The plant starts at rest at theta = psi = 0 with the PID integrators preloaded with the hover
    voltages, runs ``settle`` seconds with excitation (not recorded, so that the record starts in
    motion, as a window cut from a live run does), then ``duration`` seconds recorded.

    Parameters
    ----------
    params : HeliParams, optional
        Plant parameters; the ``quanser-2006`` preset by default.
    rng : numpy.random.Generator
        Source of the PRBS phases and of the sensor noise.
    duration : float
        Recorded length (s); ``round(duration / ts)`` samples.
    ts : float
        Sampling period (s).
    excitation : {"prbs", "multisine"}
        Independent PRBS on the two inputs, or multisines on interleaved harmonics.
    amplitude : tuple of float
        Excitation level on ``[V_p, V_y]`` (V).
    band : tuple of float
        Band of the excitation (Hz).
    noise_std : tuple of float
        Gaussian noise on the pitch and yaw readings (rad), on top of the quantisation.
    quantize : bool
        Encoder quantisation (0.0879 deg pitch, 0.0439 deg yaw).
    gains : DecoupledGains
        PID gains holding the hover.
    derivative_filter : tuple of float
        Derivative filter time constants (s) of the two PID loops.
    settle : float
        Unrecorded lead-in (s), >= 0.
    motor_lag_tau : float, optional
        First-order motor lag of the simulator (s); none by default.
    controller : {"pid", "lqri"}
        ``pid``: the decoupled PID of ``gains``; ``lqri``: Quanser's FF + LQR + I designed for
        ``params`` (:func:`evoctl.control.lqr.quanser_lqri`), which reads the sensor rates.
    setpoint_square : tuple of float, optional
        ``(pitch_amplitude, yaw_amplitude, period)`` (rad, rad, s): square-wave set points
        ``+-amplitude`` around 0 during the record (none by default: hover at 0).
    pushes : sequence of Push
        Unmeasured torque pushes on the recorded time axis (none by default).

    Returns
    -------
    IdentData
    """
    p = get_params() if params is None else params
    if not (isinstance(duration, int | float) and math.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration must be a finite time > 0 (s), got {duration!r}")
    if not (isinstance(ts, int | float) and math.isfinite(ts) and 0 < ts <= 0.1):
        raise ConfigError(f"ts must be in (0, 0.1] s, got {ts!r}")
    if not (isinstance(settle, int | float) and math.isfinite(settle) and settle >= 0):
        raise ConfigError(f"settle must be a finite time >= 0 (s), got {settle!r}")
    n = round(duration / ts)
    n0 = round(settle / ts)
    exc = _excitation(excitation, n0 + n, ts, amplitude, band, rng)
    sensors = SensorConfig(quantize=quantize, noise_std=noise_std)
    plant = Heli2DOF(
        p, sensors=sensors, rng=rng if sensors.has_noise else None, motor_lag_tau=motor_lag_tau
    )
    hover = hover_voltages(p, 0.0)
    ctrl: DecoupledPID | LQRI
    if controller == "pid":
        ctrl = DecoupledPID(gains, ts, tf=derivative_filter)
        ctrl.reset(
            (
                integral_state_for(gains.pitch, hover.v_pitch),
                integral_state_for(gains.yaw, hover.v_yaw),
            )
        )
    elif controller == "lqri":
        ctrl = quanser_lqri(p, ts)
        ctrl.reset(ctrl.integrators_for((hover.v_pitch, hover.v_yaw)))
    else:
        raise ConfigError(f"controller must be 'pid' or 'lqri', got {controller!r}")
    ref = np.zeros((n0 + n, 2))
    if setpoint_square is not None:
        amp_p, amp_y, period = (float(v) for v in setpoint_square)
        if not (math.isfinite(period) and period > 2.0 * ts):
            raise ConfigError(f"setpoint_square period must be > 2 Ts, got {period!r}")
        sign = np.where((np.arange(n) * ts) % period < 0.5 * period, 1.0, -1.0)
        ref[n0:, 0] = amp_p * sign
        ref[n0:, 1] = amp_y * sign
    tau = np.zeros((n0 + n, 2))
    for push in pushes:
        k0 = n0 + round(push.t / ts)
        k1 = k0 + max(1, round(push.duration / ts))
        tau[k0:k1] += (push.tau_p, push.tau_y)
    m = plant.reset(theta0=0.0)
    u = np.empty((n0 + n, 2))
    y = np.empty((n0 + n, 2))
    for k in range(n0 + n):
        y[k] = (m.pitch, m.yaw)
        u[k] = (ctrl.step(ref[k], m) if controller == "lqri" else ctrl.step(ref[k], y[k])) + exc[k]
        if k == 0 or np.any(tau[k] != tau[k - 1]):
            plant.apply_disturbance(float(tau[k, 0]), float(tau[k, 1]))
        plant.step(u[k], ts)
        u[k] = plant.applied_voltages  # what the amplifiers delivered (saturated)
        m = plant.measure()
    return IdentData(
        t=np.arange(n, dtype=np.float64) * float(ts),
        u=u[n0:].copy(),
        y=y[n0:].copy(),
        ref=ref[n0:].copy(),
        ts=float(ts),
        true_model=linear_model_at(p, 0.0),
        params=p,
    )


__all__ = ["HOVER_DERIVATIVE_FILTER", "HOVER_GAINS", "IdentData", "Push", "closed_loop_data"]
