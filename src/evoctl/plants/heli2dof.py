"""The Quanser 2 DOF helicopter: parameters, nonlinear equations of motion and the simulator.

State ``x = [theta, psi, theta_dot, psi_dot]`` (rad, rad/s, nose up and yaw positive as in
docs/plant.md), input ``u = [V_p, V_y]`` (V, the two motors), disturbance ``tau = [tau_p, tau_y]``
(N m). With ``J_Tp = J_eq_p + m l^2`` and ``J_Ty(theta) = J_eq_y + m l^2 cos^2(theta)``::

    J_Tp theta''      = K_pp V_p + K_py V_y - B_p theta' - m g l cos(theta)
                        - m l^2 sin(theta) cos(theta) psi'^2 + tau_p
    J_Ty(theta) psi'' = K_yp V_p + K_yy V_y - B_y psi' + 2 m l^2 sin(theta) cos(theta) theta' psi'
                        + tau_y

The simulator (:class:`Heli2DOF` for a running plant, :func:`simulate` for a whole voltage
sequence) integrates these with a compiled fixed-step RK4 at an internal step ``dt`` (default 1 ms)
while the voltages are held over each sample period (zero-order hold). Inside the plant a
non-finite voltage becomes 0 V and is counted, the amplifiers saturate at |V_p| <= 24 V and
|V_y| <= 15 V, an optional first-order lag delays the motors, and the pitch stops at +-40.5 deg are
inelastic: at a stop the rate and acceleration into it are cancelled until the net torque lifts the
helicopter off.

References
----------
Quanser, ``setup_heli_2d_configuration.m`` and ``HELI_2D_ABCD_eqns.m`` (2005-2006), as collected in
docs/plant.md; Patel, Deb, Modi, Shah, "Adaptive backstepping control scheme with integral
action for Quanser 2-DOF helicopter" (2017) for the Euler-Lagrange equations.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError
from evoctl.plants import _kernels
from evoctl.plants.sensors import (
    ENCODER_SENSORS,
    Measurement,
    SensorConfig,
    filter_coefficient_array,
)

FloatArray = npt.NDArray[np.float64]


class HeliParams(NamedTuple):
    """Physical parameters of the 2 DOF helicopter (SI units).

    The field order is part of the numba kernels' calling convention: kernels take the parameters
    as this NamedTuple (or as a float64 array in this order).
    """

    K_pp: float = 0.204
    """Thrust torque on pitch from the pitch motor (N m/V)."""
    K_yy: float = 0.072
    """Thrust torque on yaw from the yaw motor (N m/V)."""
    K_py: float = 0.0068
    """Cross torque on pitch from the yaw motor (N m/V)."""
    K_yp: float = 0.0219
    """Cross torque on yaw from the pitch motor (N m/V)."""
    J_eq_p: float = 0.0384
    """Equivalent inertia about the pitch axis (kg m^2)."""
    J_eq_y: float = 0.0432
    """Equivalent inertia about the yaw axis (kg m^2)."""
    B_p: float = 0.800
    """Pitch viscous damping (N m s/rad)."""
    B_y: float = 0.318
    """Yaw viscous damping (N m s/rad)."""
    m_heli: float = 1.3872
    """Moving mass (kg)."""
    l_cm: float = 0.186
    """Pivot to centre of mass (m)."""
    g: float = 9.81
    """Gravity (m/s^2)."""


PRESETS: dict[str, HeliParams] = {
    "quanser-2006": HeliParams(),
    "reidentified": HeliParams(
        K_pp=0.051,
        K_yy=0.018,
        K_py=0.0017,
        K_yp=0.0055,
        B_p=0.2,
        B_y=0.0795,
        l_cm=0.0465,
    ),
}
"""Named parameter sets; ``quanser-2006`` is the default (docs/plant.md).

``reidentified`` is illustrative, not a measured unit: a rig whose thrust and damping constants are
four times smaller than Quanser's and whose centre of mass sits four times closer to the pivot
(a counterweighted unit), so that it still hovers near 12.5 V. It stands for the re-identified lab
units of docs/plant.md, to exercise on-line identification on a plant far from the nominal model.
"""

DEFAULT_PRESET = "quanser-2006"

PARAM_INFO: dict[str, tuple[str, str]] = {
    "K_pp": ("N m/V", "thrust torque on pitch from the pitch motor"),
    "K_yy": ("N m/V", "thrust torque on yaw from the yaw motor"),
    "K_py": ("N m/V", "cross torque on pitch from the yaw motor"),
    "K_yp": ("N m/V", "cross torque on yaw from the pitch motor"),
    "J_eq_p": ("kg m^2", "equivalent inertia about the pitch axis"),
    "J_eq_y": ("kg m^2", "equivalent inertia about the yaw axis"),
    "B_p": ("N m s/rad", "pitch viscous damping"),
    "B_y": ("N m s/rad", "yaw viscous damping"),
    "m_heli": ("kg", "moving mass"),
    "l_cm": ("m", "pivot to centre of mass"),
    "g": ("m/s^2", "gravity"),
}
"""Unit and meaning of each field of :class:`HeliParams`, for display."""


def get_params(name: str = DEFAULT_PRESET, **overrides: float) -> HeliParams:
    """Return a parameter preset with optional per-parameter overrides.

    Parameters
    ----------
    name : str
        Preset name, one of :data:`PRESETS`.
    **overrides : float
        Replacement values by field name of :class:`HeliParams`, e.g. ``K_pp=0.15``.

    Returns
    -------
    HeliParams

    Raises
    ------
    ConfigError
        For an unknown preset, an unknown field, or a value that is not finite and positive
        (the cross torques ``K_py`` and ``K_yp`` may be of either sign or zero).
    """
    if name not in PRESETS:
        raise ConfigError(f"unknown plant parameter preset {name!r}; allowed: {sorted(PRESETS)}")
    params = PRESETS[name]
    unknown = set(overrides) - set(HeliParams._fields)
    if unknown:
        raise ConfigError(
            f"unknown plant parameter(s) {sorted(unknown)}; allowed: {list(HeliParams._fields)}"
        )
    params = params._replace(**{k: float(v) for k, v in overrides.items()})
    validate_params(params)
    return params


def validate_params(params: HeliParams) -> None:
    """Raise :class:`ConfigError` if a parameter is not physically meaningful."""
    for field, value in zip(HeliParams._fields, params, strict=True):
        if not isinstance(value, int | float) or value != value or abs(value) == float("inf"):
            raise ConfigError(f"plant parameter {field} must be a finite number, got {value!r}")
        if field in ("K_py", "K_yp"):
            continue
        if value <= 0.0:
            raise ConfigError(f"plant parameter {field} must be positive, got {value!r}")


PITCH_STOP_DEG = 40.5
"""Mechanical pitch stops at +-40.5 deg (Quanser 2 DOF helicopter user manual; docs/plant.md)."""
THETA_MIN = math.radians(-PITCH_STOP_DEG)
"""Lower pitch stop and rest angle of the unpowered helicopter (rad)."""
THETA_MAX = math.radians(PITCH_STOP_DEG)
"""Upper pitch stop (rad)."""
V_P_MAX = 24.0
"""Pitch amplifier limit, |V_p| <= 24 V (Quanser UPM-24-05)."""
V_Y_MAX = 15.0
"""Yaw amplifier limit, |V_y| <= 15 V (Quanser UPM-15-03)."""
DEFAULT_DT = 1e-3
"""Default internal RK4 step (s)."""
MAX_INTERNAL_STEPS = 1_000_000_000
"""Most internal steps one call of :func:`simulate` may take (about a minute of compute)."""


def params_array(params: HeliParams) -> FloatArray:
    """Validate ``params`` and return them as the float64 array (11,) that the kernels take."""
    validate_params(params)
    return np.array(tuple(params), dtype=np.float64)


def _vector(value: npt.ArrayLike, n: int, name: str) -> FloatArray:
    # A fresh, writeable copy: numba compiles read-only arrays as a separate type.
    arr = np.array(value, dtype=np.float64)
    if arr.shape != (n,):
        raise ConfigError(f"{name} must have shape ({n},), got {arr.shape}")
    return arr


def derivatives(
    x: npt.ArrayLike, u: npt.ArrayLike, params: HeliParams, tau: npt.ArrayLike | None = None
) -> FloatArray:
    """Right-hand side of the nonlinear equations of motion (free flight: no stops, no limits).

    Parameters
    ----------
    x : array_like, shape (4,)
        State ``[theta, psi, theta_dot, psi_dot]`` (rad, rad/s).
    u : array_like, shape (2,)
        Motor voltages ``[V_p, V_y]`` (V), used as given: no saturation.
    params : HeliParams
        Physical parameters.
    tau : array_like, shape (2,), optional
        External disturbance torques ``[tau_p, tau_y]`` (N m); default zero.

    Returns
    -------
    ndarray, shape (4,)
        ``[theta_dot, psi_dot, theta_ddot, psi_ddot]`` (rad/s, rad/s^2).

    Notes
    -----
    The pitch stops and the amplifier limits act in the integrator, not here, so that this
    function is smooth for linearisation and for ODE solvers.

    References
    ----------
    docs/plant.md, "Nonlinear equations of motion"; Patel et al. (2017), equations of motion.
    """
    xa = _vector(x, 4, "x")
    ua = _vector(u, 2, "u")
    ta = np.zeros(2) if tau is None else _vector(tau, 2, "tau")
    p = np.array(tuple(params), dtype=np.float64)
    if p.shape != (len(HeliParams._fields),):
        raise ConfigError(f"params must be a HeliParams, got {params!r}")
    return _kernels.derivatives(xa, ua, p, ta)


class HoverVoltages(NamedTuple):
    """Motor voltages that hold the helicopter still at a pitch angle (V)."""

    v_pitch: float
    """Pitch motor voltage V_p (V)."""
    v_yaw: float
    """Yaw motor voltage V_y (V)."""


def hover_voltages(params: HeliParams, theta: float = 0.0) -> HoverVoltages:
    """Voltages of the static equilibrium at pitch ``theta`` (at rest, no disturbance).

    Solves the two torque balances with the cross terms::

        K_pp V_p + K_py V_y = m g l cos(theta)    (pitch: thrust carries gravity)
        K_yp V_p + K_yy V_y = 0                   (yaw: the back motor cancels the reaction)

    Parameters
    ----------
    params : HeliParams
    theta : float
        Pitch angle (rad), within the stops.

    Returns
    -------
    HoverVoltages
        12.53 V and -3.81 V at theta = 0 with the default parameters. The values may exceed the
        amplifier limits for weak parameter sets: they are what the equilibrium needs.

    Raises
    ------
    ConfigError
        If ``theta`` is not finite or the balances are singular (``K_pp K_yy = K_py K_yp``).

    References
    ----------
    docs/plant.md, "Hover voltages".
    """
    validate_params(params)
    if not math.isfinite(theta):
        raise ConfigError(f"theta must be a finite angle (rad), got {theta!r}")
    det = params.K_pp * params.K_yy - params.K_py * params.K_yp
    if abs(det) <= 1e-12 * abs(params.K_pp * params.K_yy):
        raise ConfigError("hover voltages are undefined: K_pp K_yy = K_py K_yp")
    gravity = params.m_heli * params.g * params.l_cm * math.cos(theta)
    return HoverVoltages(v_pitch=gravity * params.K_yy / det, v_yaw=-gravity * params.K_yp / det)


def _config_array(dt: float, motor_lag_tau: float | None) -> FloatArray:
    if not (isinstance(dt, int | float) and math.isfinite(dt) and 0.0 < dt <= 0.05):
        raise ConfigError(f"internal step dt must be in (0, 0.05] s, got {dt!r}")
    if motor_lag_tau is None:
        lag = 0.0
    elif (
        isinstance(motor_lag_tau, int | float)
        and math.isfinite(motor_lag_tau)
        and motor_lag_tau > 0
    ):
        lag = float(motor_lag_tau)
    else:
        raise ConfigError(
            f"motor_lag_tau must be None (no lag) or a time constant > 0 (s), got {motor_lag_tau!r}"
        )
    return np.array([float(dt), lag, THETA_MIN, THETA_MAX, V_P_MAX, V_Y_MAX])


def _initial_state(x0: npt.ArrayLike | None) -> FloatArray:
    x = np.array([THETA_MIN, 0.0, 0.0, 0.0]) if x0 is None else _vector(x0, 4, "x0")
    if not np.all(np.isfinite(x)):
        raise ConfigError(f"initial state x0 must be finite, got {x.tolist()}")
    if not THETA_MIN <= x[0] <= THETA_MAX:
        raise ConfigError(
            f"initial pitch {x[0]!r} rad is outside the stops [{THETA_MIN:.6f}, {THETA_MAX:.6f}]"
        )
    return x


@dataclass(frozen=True, eq=False)
class SimResult:
    """A simulated trajectory at the sample times of :func:`simulate`.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times (s).
    states : ndarray, shape (n, 4)
        True ``[theta, psi, theta_dot, psi_dot]`` at ``t[k]``, before ``u[k]`` acts (rad, rad/s).
    applied : ndarray, shape (n, 2)
        The voltages the amplifiers delivered over ``[t[k], t[k+1])``: non-finite inputs as 0 V,
        then saturated (V).
    motor : ndarray, shape (n, 2)
        Voltages the motors act on at ``t[k]`` (equal to ``applied[k-1]`` without motor lag) (V).
    nonfinite_inputs : int
        How many input voltages were not finite and were replaced by 0 V.
    """

    t: FloatArray
    states: FloatArray
    applied: FloatArray
    motor: FloatArray
    nonfinite_inputs: int


def simulate(
    params: HeliParams,
    t: npt.ArrayLike,
    u: npt.ArrayLike,
    *,
    dt: float = DEFAULT_DT,
    tau: npt.ArrayLike | None = None,
    x0: npt.ArrayLike | None = None,
    motor_lag_tau: float | None = None,
    param_schedule: Sequence[tuple[float, HeliParams]] = (),
) -> SimResult:
    """Replay a zero-order-held voltage sequence through the nonlinear plant, in one compiled call.

    Parameters
    ----------
    params : HeliParams
        Parameters from ``t[0]`` on.
    t : array_like, shape (n,)
        Strictly increasing sample times (s).
    u : array_like, shape (n, 2)
        Voltages ``[V_p, V_y]`` held over ``[t[k], t[k+1])`` (V); the last row is not applied.
        Non-finite values act as 0 V and are counted; values beyond the limits saturate.
    dt : float
        Internal RK4 step (s); each sample interval is cut into ``ceil(interval / dt)`` equal steps.
    tau : array_like, shape (n, 2), optional
        Disturbance torques ``[tau_p, tau_y]`` held like ``u`` (N m); default zero.
    x0 : array_like, shape (4,), optional
        Initial state at ``t[0]``; default at rest on the lower stop, ``[-40.5 deg, 0, 0, 0]``.
    motor_lag_tau : float, optional
        Time constant of a first-order motor lag (s); default none (thrust follows the voltage).
        With a lag the motors start at 0 V.
    param_schedule : sequence of (float, HeliParams)
        Parameter changes during the run: from the first sample with ``t[k] >= t_switch`` on, the
        interval ``[t[k], t[k+1])`` uses the new parameters. Switch times must not decrease.

    Returns
    -------
    SimResult
        True states at the sample times and the voltages applied.

    Raises
    ------
    ConfigError
        For inconsistent shapes, non-increasing or non-finite times, a non-finite disturbance, an
        initial pitch outside the stops, or a run longer than :data:`MAX_INTERNAL_STEPS` steps.

    References
    ----------
    docs/plant.md, "Nonlinear equations of motion" and "Signals and conventions".
    """
    cfg = _config_array(dt, motor_lag_tau)
    # Fresh, writeable copies: numba would compile read-only arrays as a separate type.
    ta = np.array(t, dtype=np.float64)
    if ta.ndim != 1 or ta.shape[0] < 1:
        raise ConfigError(f"t must be a 1-D array of at least one time (s), got shape {ta.shape}")
    if not np.all(np.isfinite(ta)):
        raise ConfigError(f"t must be finite; first bad sample {int(np.argmin(np.isfinite(ta)))}")
    steps = np.diff(ta)
    if np.any(steps <= 0.0):
        k = int(np.argmax(steps <= 0.0))
        raise ConfigError(f"t must be strictly increasing; t[{k + 1}] = {ta[k + 1]!r} <= t[{k}]")
    n = ta.shape[0]
    if (ta[-1] - ta[0]) / dt > MAX_INTERNAL_STEPS:
        raise ConfigError(
            f"simulated span {ta[-1] - ta[0]:.6g} s at dt = {dt} s exceeds "
            f"{MAX_INTERNAL_STEPS} internal steps"
        )
    ua = np.array(u, dtype=np.float64)
    if ua.shape != (n, 2):
        raise ConfigError(f"u must have shape ({n}, 2) like t, got {ua.shape}")
    if tau is None:
        tau_a = np.zeros((n, 2))
    else:
        tau_a = np.array(tau, dtype=np.float64)
        if tau_a.shape != (n, 2):
            raise ConfigError(f"tau must have shape ({n}, 2) like u, got {tau_a.shape}")
        if not np.all(np.isfinite(tau_a)):
            raise ConfigError("disturbance torques tau must be finite")
    rows = [params_array(params)]
    switch_times: list[float] = []
    for t_switch, new in param_schedule:
        if not math.isfinite(t_switch) or (switch_times and t_switch < switch_times[-1]):
            raise ConfigError(
                f"param_schedule switch times must be finite and not decrease, got {t_switch!r}"
            )
        switch_times.append(float(t_switch))
        rows.append(params_array(new))
    p_table = np.vstack(rows)
    p_index = np.searchsorted(np.asarray(switch_times, dtype=np.float64), ta, side="right")
    w = np.zeros(8)
    w[:4] = _initial_state(x0)
    states = np.empty((n, 4))
    applied = np.empty((n, 2))
    motor = np.empty((n, 2))
    bad = _kernels.simulate_zoh(
        w, ta, ua, tau_a, p_table, p_index.astype(np.int64), cfg, states, applied, motor
    )
    return SimResult(t=ta, states=states, applied=applied, motor=motor, nonfinite_inputs=int(bad))


_NOISE_BLOCK = 1024
_FILTER_CACHE_SIZE = 64


class Heli2DOF:
    """The simulated helicopter as a running plant: hold voltages, advance, read the sensors.

    Each :meth:`step` holds the voltages over one sample period and integrates it with many
    internal RK4 steps in one compiled call, then takes the sensor sample at its end, so the
    per-sample Python overhead stays at a few microseconds.

    Parameters
    ----------
    params : HeliParams
        Physical parameters; default the ``quanser-2006`` preset. :meth:`set_params` changes them
        during a run.
    dt : float
        Internal RK4 step (s), in (0, 0.05].
    sensors : SensorConfig
        Sensor effects; default :data:`~evoctl.plants.sensors.ENCODER_SENSORS` (quantised
        encoders, no noise).
    rng : numpy.random.Generator, optional
        Source of the sensor noise; required when ``sensors`` has noise.
    motor_lag_tau : float, optional
        Time constant of a first-order motor lag (s); default none.

    Notes
    -----
    The velocity estimates come from Quanser's filter discretised at the period of each step
    (:func:`~evoctl.plants.sensors.velocity_filter_coefficients`, cached per period), so steps
    of one constant period give the filter of the rig's sample rate.

    References
    ----------
    docs/plant.md; Quanser, ``setup_heli_2d_configuration.m``, ``setup_lab_heli_2d.m`` (2005-2006).
    """

    def __init__(
        self,
        params: HeliParams = PRESETS[DEFAULT_PRESET],
        *,
        dt: float = DEFAULT_DT,
        sensors: SensorConfig = ENCODER_SENSORS,
        rng: np.random.Generator | None = None,
        motor_lag_tau: float | None = None,
    ) -> None:
        if not isinstance(sensors, SensorConfig):
            raise ConfigError(f"sensors must be a SensorConfig, got {sensors!r}")
        if sensors.has_noise and rng is None:
            raise ConfigError("sensor noise needs a random generator: pass rng")
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng must be a numpy.random.Generator, got {rng!r}")
        self._cfg = _config_array(dt, motor_lag_tau)
        self._dt = float(dt)
        self._lag = motor_lag_tau
        self._sensors = sensors
        self._rng = rng
        self._noise_std = np.asarray(sensors.noise_std, dtype=np.float64)
        self._noise = np.zeros((0, 2))
        self._noise_next = 0
        self._noise_ahead: list[FloatArray] = []
        self._params = params
        self._p = params_array(params)
        self._coef: dict[float, FloatArray] = {}
        self._w = np.zeros(8)
        self._s = np.zeros(8)
        self._y = np.zeros(4)
        self._tau_p = 0.0
        self._tau_y = 0.0
        self._time = 0.0
        self._nonfinite = 0
        self.reset()

    def reset(
        self,
        *,
        theta0: float = THETA_MIN,
        psi0: float = 0.0,
        theta_dot0: float = 0.0,
        psi_dot0: float = 0.0,
    ) -> Measurement:
        """Start a new run: set the state, zero the clock, encoders, filters and disturbances.

        Parameters
        ----------
        theta0 : float
            Initial pitch (rad), within the stops; default at rest on the lower stop.
        psi0, theta_dot0, psi_dot0 : float
            Initial yaw (rad) and rates (rad/s).

        Returns
        -------
        Measurement
            The reading at time 0: the encoders count from the initial angles, so it is exactly
            ``(theta0, psi0, 0, 0)`` (no noise on the zeroed encoders, filters at rest).

        Notes
        -----
        The parameters (including changes by :meth:`set_params`) are kept; the motors start at
        0 V and the count of non-finite inputs restarts at zero.
        """
        x = _initial_state([theta0, psi0, theta_dot0, psi_dot0])
        self._w[:] = 0.0
        self._w[:4] = x
        res_p, res_y = self._sensors.resolutions
        self._s[:] = (x[0], x[1], res_p, res_y, 0.0, 0.0, 0.0, 0.0)
        self._y[:] = (x[0], x[1], 0.0, 0.0)
        self._tau_p = 0.0
        self._tau_y = 0.0
        self._time = 0.0
        self._nonfinite = 0
        return self.measure()

    def step(self, u: Sequence[float] | FloatArray, duration: float) -> None:
        """Hold the voltages ``u = [V_p, V_y]`` (V) for ``duration`` s, then sample the sensors.

        Non-finite voltages act as 0 V (counted in :attr:`nonfinite_inputs`); voltages beyond
        the amplifier limits saturate. ``duration`` must be finite and > 0.
        """
        d = float(duration)
        if not 0.0 < d < math.inf:
            raise ConfigError(f"step duration must be a finite time > 0 (s), got {duration!r}")
        v_p, v_y = u
        coef = self._coef.get(d)
        if coef is None:
            coef = self._filter_for(d)
        if self._rng is None:
            n_p = n_y = 0.0
        else:
            n_p, n_y = self._draw_noise()
        bad = _kernels.step_and_sample(
            self._w,
            self._p,
            self._cfg,
            float(v_p),
            float(v_y),
            self._tau_p,
            self._tau_y,
            d,
            self._s,
            coef,
            n_p,
            n_y,
            self._y,
        )
        if bad:
            self._nonfinite += bad
        self._time += d

    def _filter_for(self, duration: float) -> FloatArray:
        # Steps of a few distinct periods are the rule; a bounded cache keeps jittered periods
        # (a wall-clock driven loop) from growing it without limit.
        if len(self._coef) >= _FILTER_CACHE_SIZE:
            self._coef.clear()
        coef = self._coef[duration] = filter_coefficient_array(duration, self._sensors)
        return coef

    def _new_noise_block(self) -> FloatArray:
        # Blocks drawn ahead by noise_ahead() come first: the generator's blocks are used in
        # the order it drew them, whoever asked first.
        if self._noise_ahead:
            return self._noise_ahead.pop(0)
        assert self._rng is not None
        return self._rng.standard_normal((_NOISE_BLOCK, 2)) * self._noise_std

    def _draw_noise(self) -> tuple[float, float]:
        # Drawn in blocks: one generator call per 1024 samples keeps the step overhead small.
        if self._noise_next >= self._noise.shape[0]:
            self._noise = self._new_noise_block()
            self._noise_next = 0
        row = self._noise[self._noise_next]
        self._noise_next += 1
        return float(row[0]), float(row[1])

    def noise_ahead(self, n: int) -> FloatArray:
        """Return the sensor-noise rows of the next ``n`` steps without using them up.

        Parameters
        ----------
        n : int
            Steps (>= 0).

        Returns
        -------
        numpy.ndarray, shape (n, 2)
            Noise (rad) added to the pitch and yaw readings of the next ``n`` :meth:`step`
            calls, in order (zeros without a generator). Blocks drawn to look ahead are kept
            and used by the steps that come: looking ahead never changes the noise.
        """
        if self._rng is None:
            return np.zeros((n, 2))
        parts = [self._noise[self._noise_next :]]
        have = parts[0].shape[0]
        i = 0
        while have < n:
            if i == len(self._noise_ahead):
                self._noise_ahead.append(
                    self._rng.standard_normal((_NOISE_BLOCK, 2)) * self._noise_std
                )
            parts.append(self._noise_ahead[i])
            have += _NOISE_BLOCK
            i += 1
        return parts[0][:n] if len(parts) == 1 else np.concatenate(parts)[:n]

    def skip_noise(self, n: int) -> None:
        """Use up the noise of ``n`` steps, as ``n`` calls of :meth:`step` would.

        For a caller that advanced the plant's arrays itself with the rows of
        :meth:`noise_ahead` (the fast mode's compiled chunks).
        """
        if self._rng is None:
            return
        left = self._noise.shape[0] - self._noise_next
        while n > left:
            n -= left
            self._noise = self._new_noise_block()
            self._noise_next = 0
            left = self._noise.shape[0]
        self._noise_next += n

    def measure(self) -> Measurement:
        """Return the sensor reading taken at the end of the last step (or at reset)."""
        return Measurement._make(self._y.tolist())

    def set_params(self, params: HeliParams) -> None:
        """Change the physical parameters from the next step on (e.g. a scenario lowers K_pp)."""
        self._p[:] = params_array(params)
        self._params = params

    def apply_disturbance(self, tau_p: float, tau_y: float) -> None:
        """Hold external disturbance torques (N m) on pitch and yaw from the next step on."""
        for name, value in (("tau_p", tau_p), ("tau_y", tau_y)):
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ConfigError(
                    f"disturbance {name} must be a finite torque (N m), got {value!r}"
                )
        self._tau_p = float(tau_p)
        self._tau_y = float(tau_y)

    @property
    def time(self) -> float:
        """Plant time since the last reset (s)."""
        return self._time

    @property
    def state(self) -> FloatArray:
        """True state ``[theta, psi, theta_dot, psi_dot]`` (rad, rad/s), a copy."""
        return self._w[:4].copy()

    @property
    def params(self) -> HeliParams:
        """Current physical parameters."""
        return self._params

    @property
    def applied_voltages(self) -> tuple[float, float]:
        """Voltages the amplifiers delivered in the last step, after sanitising and saturation."""
        return float(self._w[6]), float(self._w[7])

    @property
    def motor_voltages(self) -> tuple[float, float]:
        """Voltages the motors act on now (lagged when there is a motor lag)."""
        return float(self._w[4]), float(self._w[5])

    @property
    def disturbance(self) -> tuple[float, float]:
        """Disturbance torques currently held (N m)."""
        return self._tau_p, self._tau_y

    @property
    def nonfinite_inputs(self) -> int:
        """Non-finite voltages received since the last reset (each acted as 0 V)."""
        return self._nonfinite

    @property
    def dt(self) -> float:
        """Internal RK4 step (s)."""
        return self._dt

    @property
    def sensors(self) -> SensorConfig:
        """Sensor configuration."""
        return self._sensors

    @property
    def motor_lag_tau(self) -> float | None:
        """Motor lag time constant (s), None without lag."""
        return self._lag
