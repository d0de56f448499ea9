"""The fitness of the control-tuning loop: ITAE of the PID closed loop on the linear model (eq. 9).

The reference scenario (:class:`ReferenceScenario`, frozen; :data:`REFERENCE_SCENARIO` is the
default) is what every candidate gain set is rated on:

- the evolved linear model, discretised exactly (zero-order hold) at ``Ts = 0.01 s``, in
  deviation coordinates around hover: gravity is cancelled in the linear model, so the PID
  integral starts at 0 and the voltages are deviations from the trim voltages (the nominal hover
  voltages 12.53 V and -3.81 V by default; on line, the mean voltages of the data window);
- the voltage limits of the amplifiers as deviations from the trim:
  ``V_p in [-24 - Vp_trim, 24 - Vp_trim]``, ``V_y in [-15 - Vy_trim, 15 - Vy_trim]``;
- from a settled hover at 0 (a running, primed PID with e(-1) = 0), simultaneous steps of the
  references at t = 0: pitch 0 -> 10 deg and yaw 0 -> 30 deg, so that the pitch step disturbs yaw
  through k21 and both loops work against the cross-coupling;
- a load disturbance at t = 1.2 s: 1 V added to each motor voltage (V_p and V_y, beyond the
  PID's limits, as a torque would act), standing for the mismatch between the trim and what the
  rig really needs (gravity away from pitch 0, a re-identified thrust constant). The model needs
  no integral action for the steps alone (the plant integrates), and gains tuned without the
  disturbance lose the integral, which on the rig has to carry the hover voltage;
- torque pushes on pitch alone (1.9-2.4 s) and on yaw alone (2.7-3.2 s), each as the voltage of the
  axis' own motor that gives the torque (:data:`PUSH`), as a push on the rig acts: it reaches the
  other axis only through the loops' reaction;
- N = 400 samples (4 s): long enough for the steps, the load step and both pushes to settle; a
  10 s scenario (the paper's window, events at 5, 6.5 and 8 s) rates the gains alike on the
  ``paper`` scenario (docs/tuning.md) at 2.5 times the cost;
- the PID sees what the rig's sensors give, not the true angles (noise-aware tuning): the
  encoders' whole counts (4096 per revolution on pitch, 8192 on yaw) plus Gaussian measurement
  noise of 0.02 deg on each axis, one seeded sequence shared by every candidate;
- ``ITAE = sum_k t_k (|e_p[k]| / 10 deg + |e_y[k]| / 30 deg) Ts`` with ``t_k = k Ts`` on the true
  errors: the rectangle rule of eq. 9 on both axes, each axis' error normalised by its step size
  so that both count alike (the value is dimensionless, in s^2);
- the fitness is the ITAE plus the control variation
  ``w_du Ts sum_k (|V_p[k] - V_p[k-1]| + |V_y[k] - V_y[k-1]|)`` (:data:`DU_WEIGHT`): on a
  noise-free model the ITAE rewards gain without limit, while on the rig a high derivative gain
  turns every encoder count and the noise into voltage chatter; the term makes the search pay for
  it, as LQR-type costs weigh the control effort;
- a candidate whose error leaves ``divergence_factor`` times the step size (checked every 50
  samples) stops and gets the finite fitness ``1e9 (2 - k / N)``, ``k`` the samples it lasted:
  worse than any surviving candidate, never NaN.

References
----------
Tan, Cheong and Peng, "A Genetic Approach for Real-Time Identification and Control of a Helicopter
System", eq. 6-9 and section 3.3. docs/plant.md (amplifier limits, hover voltages, linear model).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from evoctl.control import _closed_loop_kernels as _k
from evoctl.control.pid import (
    DERIVATIVE_FILTER,
    PITCH_LIMIT_V,
    YAW_LIMIT_V,
    DecoupledGains,
    PIDGains,
)
from evoctl.errors import ConfigError
from evoctl.metrics import StepMetrics, step_metrics
from evoctl.models.discretize import check_sample_time, discretize
from evoctl.models.linear import LinearModel, check_model
from evoctl.plants.heli2dof import HeliParams, hover_voltages
from evoctl.plants.sensors import PITCH_COUNTS_PER_REV, YAW_COUNTS_PER_REV

FloatArray = npt.NDArray[np.float64]

GENE_NAMES = ("pitch.kp", "pitch.ki", "pitch.kd", "yaw.kp", "yaw.ki", "yaw.kd")
"""Columns of a population of gain sets (P, 6), in the ideal form of eq. 6."""

DIVERGED = _k.DIVERGED
"""Scale of the fitness of a diverged candidate (its fitness lies in [1e9, 2e9])."""

ENCODER_RESOLUTION = (2.0 * math.pi / PITCH_COUNTS_PER_REV, 2.0 * math.pi / YAW_COUNTS_PER_REV)
"""Angle of one encoder count (rad) of pitch and yaw: the rig's 4096 and 8192 counts per rev."""

NOISE_STD = (math.radians(0.02), math.radians(0.02))
"""Assumed standard deviation of the angle measurement noise (rad): 0.02 deg on each axis."""

DU_WEIGHT = 0.2
"""Default weight ``w_du`` (s/V) of the control variation in the fitness (module docstring).

Chosen by measurement on the nonlinear plant with quantised, noisy sensors (docs/tuning.md):
at 0.1 one of five tuning seeds still moved the yaw voltage 1.3 times as much per sample at
hover as Quanser's LQR+I; at 0.2 all five stay below 0.5 times, with a step ITAE about a
tenth of LQR+I's. The price is damping: the search drops most of the derivative gain, whose
differences of encoder counts are the chatter, and the steps overshoot more (docs/tuning.md).
"""

PUSH = (2.0, 4.0)
"""Default torque pushes of the reference scenario on pitch and on yaw, in volts of the axis' own
motor (V): about the 0.4 N m (pitch) and 0.3 N m (yaw) pushes of the rig's disturbance tests
(0.4 / K_pp = 1.96 V, 0.3 / K_yy = 4.2 V with the nominal thrust constants)."""

PUSH_TIMES = (1.9, 2.7)
"""Start times (s) of the pitch and the yaw push, after the load step, each settled before the
next event (the steps are at 0 s, the load step at 1.2 s, the end at 4 s)."""

PUSH_DURATION = 0.5
"""Length of each push (s), as on the rig."""

_NOMINAL_TRIM = tuple(float(v) for v in hover_voltages(HeliParams()))


def _finite(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    if not math.isfinite(float(value)):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def _pair(value: Any, name: str) -> tuple[float, float]:
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a pair of numbers, got {value!r}") from None
    return (_finite(a, f"{name}[0]"), _finite(b, f"{name}[1]"))


@dataclass(frozen=True)
class ReferenceScenario:
    """The closed-loop experiment on the linear model that rates a gain set (module docstring).

    Parameters
    ----------
    n_steps : int
        Samples simulated, N (400: 4 s at the paper's Ts).
    ts : float
        Sample period (s); the PID's T of eq. 6-8.
    pitch_step, yaw_step : float
        Reference steps at t = 0 (rad), non-zero: 10 deg and 30 deg.
    trim : tuple of float
        Trim voltages ``(Vp_trim, Vy_trim)`` (V) that the linear model's deviations are taken
        around; the nominal hover voltages by default. Strictly within the amplifier limits.
    pitch_limits, yaw_limits : tuple of float
        Absolute amplifier limits (V): +-24 V and +-15 V.
    tf : tuple of float
        Derivative filter time constants (pitch, yaw) (s) of the PID that will run the gains,
        >= 0; 0 (eq. 6 exactly) by default.
    disturbance : tuple of float
        Input disturbance ``(d_p, d_y)`` (V) added to the motor voltages from
        ``disturbance_time`` on; (0, 0) for none.
    disturbance_time : float
        Time of the disturbance step (s), >= 0.
    push : tuple of float
        Torque pushes on pitch and on yaw (:data:`PUSH`), each as the voltage of that axis' own
        motor that gives the torque (V); it acts on its axis only. (0, 0) for none.
    push_times : tuple of float
        Start times of the pitch and the yaw push (s), >= 0.
    push_duration : float
        Length of each push (s), >= 0.
    divergence_factor : float
        A candidate whose error exceeds this many step sizes is stopped as diverged, > 1.
    check_every : int
        Samples between divergence checks, >= 1.
    quantization : tuple of float
        Angle of one encoder count (pitch, yaw) (rad), >= 0; 0 for exact angles
        (:data:`ENCODER_RESOLUTION` by default).
    noise_std : tuple of float
        Standard deviation of the measurement noise (pitch, yaw) (rad), >= 0
        (:data:`NOISE_STD` by default).
    noise_seed : int
        Seed of the noise sequence (the same for every candidate and every instance).
    du_weight : float
        Weight of the control variation in the fitness (s/V), >= 0 (:data:`DU_WEIGHT`); 0 for
        the ITAE of eq. 9 alone.
    """

    n_steps: int = 400
    ts: float = 0.01
    pitch_step: float = math.radians(10.0)
    yaw_step: float = math.radians(30.0)
    trim: tuple[float, float] = field(default=_NOMINAL_TRIM)  # type: ignore[assignment]
    pitch_limits: tuple[float, float] = (-PITCH_LIMIT_V, PITCH_LIMIT_V)
    yaw_limits: tuple[float, float] = (-YAW_LIMIT_V, YAW_LIMIT_V)
    tf: tuple[float, float] = DERIVATIVE_FILTER
    disturbance: tuple[float, float] = (1.0, 1.0)
    disturbance_time: float = 1.2
    push: tuple[float, float] = PUSH
    push_times: tuple[float, float] = PUSH_TIMES
    push_duration: float = PUSH_DURATION
    divergence_factor: float = 10.0
    check_every: int = 50
    quantization: tuple[float, float] = ENCODER_RESOLUTION
    noise_std: tuple[float, float] = NOISE_STD
    noise_seed: int = 0
    du_weight: float = DU_WEIGHT

    def __post_init__(self) -> None:
        for name in ("n_steps", "check_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ConfigError(f"scenario {name} must be an integer >= 1, got {v!r}")
            object.__setattr__(self, name, int(v))
        object.__setattr__(self, "ts", check_sample_time(self.ts))
        for name in ("pitch_step", "yaw_step"):
            v = _finite(getattr(self, name), f"scenario {name}")
            if v == 0.0:
                raise ConfigError(f"scenario {name} must be a non-zero angle (rad), got 0")
            object.__setattr__(self, name, v)
        for name in (
            "trim", "pitch_limits", "yaw_limits", "tf", "disturbance", "quantization", "noise_std",
            "push", "push_times",
        ):  # fmt: skip
            object.__setattr__(self, name, _pair(getattr(self, name), f"scenario {name}"))
        for name in ("quantization", "noise_std"):
            if min(getattr(self, name)) < 0.0:
                raise ConfigError(f"scenario {name} must be >= 0 rad, got {getattr(self, name)!r}")
        seed = self.noise_seed
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ConfigError(f"scenario noise_seed must be an integer >= 0, got {seed!r}")
        object.__setattr__(self, "noise_seed", int(seed))
        w = _finite(self.du_weight, "scenario du_weight")
        if w < 0.0:
            raise ConfigError(f"scenario du_weight must be >= 0 s/V, got {w!r}")
        object.__setattr__(self, "du_weight", w)
        for axis, (lo, hi), v in (
            ("pitch", self.pitch_limits, self.trim[0]),
            ("yaw", self.yaw_limits, self.trim[1]),
        ):
            if not lo < hi:
                raise ConfigError(f"scenario {axis}_limits must satisfy low < high, got {lo, hi}")
            if not lo < v < hi:
                raise ConfigError(
                    f"scenario trim voltage of {axis} ({v!r} V) must lie strictly within the "
                    f"amplifier limits ({lo!r}, {hi!r}) V"
                )
        if self.tf[0] < 0.0 or self.tf[1] < 0.0:
            raise ConfigError(f"scenario tf must be >= 0 s, got {self.tf!r}")
        dt = _finite(self.disturbance_time, "scenario disturbance_time")
        if dt < 0.0:
            raise ConfigError(f"scenario disturbance_time must be >= 0 s, got {dt!r}")
        object.__setattr__(self, "disturbance_time", dt)
        if min(self.push_times) < 0.0:
            raise ConfigError(f"scenario push_times must be >= 0 s, got {self.push_times!r}")
        pd = _finite(self.push_duration, "scenario push_duration")
        if pd < 0.0:
            raise ConfigError(f"scenario push_duration must be >= 0 s, got {pd!r}")
        object.__setattr__(self, "push_duration", pd)
        df = _finite(self.divergence_factor, "scenario divergence_factor")
        if df <= 1.0:
            raise ConfigError(f"scenario divergence_factor must be > 1, got {df!r}")
        object.__setattr__(self, "divergence_factor", df)

    @property
    def duration(self) -> float:
        """Simulated time N Ts (s)."""
        return self.n_steps * self.ts

    @property
    def deviation_limits(self) -> tuple[float, float, float, float]:
        """Voltage limits as deviations from the trim: ``(lo_p, hi_p, lo_y, hi_y)`` (V)."""
        return (
            self.pitch_limits[0] - self.trim[0],
            self.pitch_limits[1] - self.trim[0],
            self.yaw_limits[0] - self.trim[1],
            self.yaw_limits[1] - self.trim[1],
        )

    @property
    def weights(self) -> tuple[float, float]:
        """Weights of the absolute errors, 1 / |step| (1/rad)."""
        return (1.0 / abs(self.pitch_step), 1.0 / abs(self.yaw_step))


REFERENCE_SCENARIO = ReferenceScenario()
"""The default reference scenario (module docstring)."""


def check_population(gains: npt.ArrayLike, name: str = "gains") -> FloatArray:
    """Return a population of gain sets as a C-contiguous float64 array (P, 6), or raise.

    Parameters
    ----------
    gains : array_like, shape (P, 6) or (6,)
        Rows ``[kp_p, ki_p, kd_p, kp_y, ki_y, kd_y]`` (:data:`GENE_NAMES`); one row may be given
        as a vector.
    name : str
        Name for error messages.

    Returns
    -------
    ndarray, shape (P, 6)

    Raises
    ------
    ConfigError
        For a wrong shape or a value that is not finite.
    """
    try:
        arr = np.array(gains, dtype=np.float64, ndmin=2, order="C")
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a numeric array of shape (P, 6): {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != len(GENE_NAMES):
        raise ConfigError(
            f"{name} must have shape (P, 6) with columns {list(GENE_NAMES)}, got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        col = int(np.argwhere(~np.isfinite(arr))[0, 1])
        raise ConfigError(f"{name} column {GENE_NAMES[col]} must hold finite numbers only")
    return arr


def gains_to_row(gains: DecoupledGains) -> FloatArray:
    """Return the gain set as a row (6,) ``[kp_p, ki_p, kd_p, kp_y, ki_y, kd_y]``."""
    if not isinstance(gains, DecoupledGains):
        raise ConfigError(f"gains must be DecoupledGains(pitch, yaw), got {type(gains).__name__}")
    row = np.array([*gains.pitch, *gains.yaw], dtype=np.float64)
    return check_population(row)[0]


def row_to_gains(row: npt.ArrayLike) -> DecoupledGains:
    """Return the row (6,) ``[kp_p, ki_p, kd_p, kp_y, ki_y, kd_y]`` as :class:`DecoupledGains`."""
    r = check_population(row, "row")
    if r.shape[0] != 1:
        raise ConfigError(f"row must be a single gain set (6,), got shape {r.shape}")
    v = [float(x) for x in r[0]]
    return DecoupledGains(PIDGains(v[0], v[1], v[2]), PIDGains(v[3], v[4], v[5]))


def plant_coefficients(model: LinearModel, ts: float) -> FloatArray:
    """Return the twelve discrete-model coefficients (12,) that the kernels take.

    Parameters
    ----------
    model : LinearModel
    ts : float
        Sample period (s).

    Returns
    -------
    ndarray, shape (12,)
        ``[a01p, a11p, g11, g12, b11, b12, a01y, a11y, g21, g22, b21, b22]``, the non-zero
        entries of the exact zero-order-hold ``Ad`` and ``Bd`` (see
        :mod:`evoctl.control._closed_loop_kernels`).
    """
    ad, bd = discretize(check_model(model), ts)
    return np.array(
        [
            ad[0, 2], ad[2, 2], bd[0, 0], bd[0, 1], bd[2, 0], bd[2, 1],
            ad[1, 3], ad[3, 3], bd[1, 0], bd[1, 1], bd[3, 0], bd[3, 1],
        ],
        dtype=np.float64,
    )  # fmt: skip


class _KernelArgs(NamedTuple):
    plant: FloatArray
    scen: FloatArray
    noise: FloatArray


def scenario_array(scenario: ReferenceScenario) -> FloatArray:
    """Pack a scenario into the float64 array (N_SCEN,) that the kernels take.

    Parameters
    ----------
    scenario : ReferenceScenario

    Returns
    -------
    ndarray, shape (N_SCEN,)
        Layout of the ``S_*`` indices of :mod:`evoctl.control._closed_loop_kernels`.
    """
    if not isinstance(scenario, ReferenceScenario):
        raise ConfigError(f"scenario must be a ReferenceScenario, got {type(scenario).__name__}")
    sc = np.empty(_k.N_SCEN)
    sc[_k.S_TS] = scenario.ts
    sc[_k.S_N] = scenario.n_steps
    sc[_k.S_REF_P] = scenario.pitch_step
    sc[_k.S_REF_Y] = scenario.yaw_step
    sc[_k.S_LO_P : _k.S_HI_Y + 1] = scenario.deviation_limits
    sc[_k.S_TF_P] = scenario.tf[0]
    sc[_k.S_TF_Y] = scenario.tf[1]
    sc[_k.S_W_P], sc[_k.S_W_Y] = scenario.weights
    sc[_k.S_BOUND_P] = scenario.divergence_factor * abs(scenario.pitch_step)
    sc[_k.S_BOUND_Y] = scenario.divergence_factor * abs(scenario.yaw_step)
    sc[_k.S_CHECK] = scenario.check_every
    sc[_k.S_K_DIST] = math.ceil(scenario.disturbance_time / scenario.ts - 1e-9)
    sc[_k.S_D_P] = scenario.disturbance[0]
    sc[_k.S_D_Y] = scenario.disturbance[1]
    sc[_k.S_Q_P], sc[_k.S_Q_Y] = scenario.quantization
    sc[_k.S_W_DU] = scenario.du_weight
    sc[_k.S_PUSH_P], sc[_k.S_PUSH_Y] = scenario.push
    width = round(scenario.push_duration / scenario.ts)
    for k0, t in (
        (_k.S_K_PUSH_P0, scenario.push_times[0]),
        (_k.S_K_PUSH_Y0, scenario.push_times[1]),
    ):
        sc[k0] = math.ceil(t / scenario.ts - 1e-9)
        sc[k0 + 1] = sc[k0] + width
    return sc


def noise_array(scenario: ReferenceScenario) -> FloatArray:
    """Return the scenario's measurement noise (n_steps, 2) (rad), drawn from its ``noise_seed``.

    Parameters
    ----------
    scenario : ReferenceScenario

    Returns
    -------
    ndarray, shape (n_steps, 2)
        Gaussian, standard deviations ``scenario.noise_std``; zeros without noise.
    """
    return _noise(scenario.n_steps, scenario.noise_std, scenario.noise_seed).copy()


@functools.lru_cache(maxsize=8)
def _noise(n_steps: int, noise_std: tuple[float, float], seed: int) -> FloatArray:
    # Drawn once per scenario: every tuning instance rates on the same sequence, and drawing it
    # costs as much as rating a few candidates. Shared by the kernels, which only read it (it
    # stays writable: a read-only array is another numba type, compiled again).
    std = np.array(noise_std)
    if not np.any(std > 0.0):
        out = np.zeros((n_steps, 2))
    else:
        rng = np.random.default_rng(seed)
        out = np.ascontiguousarray(rng.standard_normal((n_steps, 2)) * std)
    return out


def _kernel_args(model: LinearModel, scenario: ReferenceScenario) -> _KernelArgs:
    scen = scenario_array(scenario)
    return _KernelArgs(
        plant=plant_coefficients(model, scenario.ts),
        scen=scen,
        noise=_noise(scenario.n_steps, scenario.noise_std, scenario.noise_seed),
    )


def itae(
    gains: npt.ArrayLike,
    model: LinearModel,
    scenario: ReferenceScenario = REFERENCE_SCENARIO,
) -> FloatArray:
    """ITAE of the closed loop on the linear model for a population of gain sets (eq. 9).

    Parameters
    ----------
    gains : array_like, shape (P, 6) or (6,)
        Gain sets ``[kp_p, ki_p, kd_p, kp_y, ki_y, kd_y]`` (ideal form, eq. 6).
    model : LinearModel
        The (evolved) linear model.
    scenario : ReferenceScenario
        The experiment (module docstring).

    Returns
    -------
    ndarray, shape (P,)
        Finite fitness to minimise: the normalised ITAE (s^2), or ``1e9 (2 - k / N)`` for a
        candidate that diverged after k samples.

    Raises
    ------
    ConfigError
        For a bad population, model or scenario.

    References
    ----------
    Tan, Cheong and Peng, eq. 9.
    """
    pop = check_population(gains)
    args = _kernel_args(model, scenario)
    out = np.empty(pop.shape[0])
    _k.itae_batch_kernel(pop, *args, out)
    return out


def batch_fitness(
    model: LinearModel, scenario: ReferenceScenario = REFERENCE_SCENARIO
) -> Callable[[FloatArray], FloatArray]:
    """Return a fast batch fitness ``(P, 6) -> (P,)`` for the GA, bound to one model.

    The model is discretised once; each call only runs the kernel. The argument is not checked
    beyond its shape (the genetic algorithm hands over finite rows within the bounds); use
    :func:`itae` for a checked call.

    Parameters
    ----------
    model : LinearModel
    scenario : ReferenceScenario

    Returns
    -------
    callable
        ``f(X) -> ndarray (P,)``, the values of :func:`itae`.
    """
    args = _kernel_args(model, scenario)
    kernel = _k.itae_batch_kernel

    def fitness(x: FloatArray) -> FloatArray:
        if x.ndim != 2 or x.shape[1] != len(GENE_NAMES):
            raise ConfigError(f"population must have shape (P, 6), got {x.shape}")
        out = np.empty(x.shape[0])
        kernel(x, *args, out)
        return out

    return fitness


@dataclass(frozen=True, eq=False)
class ModelRun:
    """One gain set run through the reference scenario on the linear model.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times (s), from 0.
    reference : ndarray, shape (n, 2)
        Pitch and yaw references (rad, deviation from hover).
    states : ndarray, shape (n, 4)
        ``[theta, psi, theta_dot, psi_dot]`` at each sample (rad, rad/s, deviation from hover).
    voltages : ndarray, shape (n, 2)
        Absolute PID output voltages ``[V_p, V_y]`` (trim plus the PID's deviation; the
        scenario's disturbance is not included) (V).
    itae : float
        The fitness of the run (as :func:`itae`, without the divergence check).
    mean_du : tuple of float
        Mean ``|V[k] - V[k-1]|`` per sample of pitch and yaw (V), from the settled hover on.
    pitch : StepMetrics
        Step metrics of the pitch response to its reference step, from the samples before the
        first disturbance (load step or push).
    yaw : StepMetrics
        Step metrics of the yaw response, likewise.
    """

    t: FloatArray
    reference: FloatArray
    states: FloatArray
    voltages: FloatArray
    itae: float
    pitch: StepMetrics
    yaw: StepMetrics
    mean_du: tuple[float, float] = (math.nan, math.nan)


def simulate_closed_loop(
    gains: DecoupledGains | npt.ArrayLike,
    model: LinearModel,
    scenario: ReferenceScenario = REFERENCE_SCENARIO,
) -> ModelRun:
    """Run one gain set through the reference scenario on the linear model.

    The loop calls the live controller's kernel (:func:`evoctl.control._kernels.pid_step`)
    sample by sample, so its ITAE equals :func:`itae` of the same gains to the last bit for a
    candidate that does not diverge.

    Parameters
    ----------
    gains : DecoupledGains or array_like, shape (6,)
    model : LinearModel
    scenario : ReferenceScenario

    Returns
    -------
    ModelRun
        Trajectory, voltages, ITAE and step metrics (overshoot, rise and 2 % settling time).
    """
    row = gains_to_row(gains) if isinstance(gains, DecoupledGains) else check_population(gains)
    row = np.ascontiguousarray(row.reshape(-1))
    if row.shape != (6,):
        raise ConfigError(f"gains must be one gain set (6,), got shape {row.shape}")
    args = _kernel_args(model, scenario)
    n = scenario.n_steps
    ref = np.tile(np.array([scenario.pitch_step, scenario.yaw_step]), (n, 1))
    states = np.empty((n, 4))
    volts = np.empty((n, 2))
    value = _k.simulate_kernel(row, args.plant, args.scen, args.noise, ref, states, volts)
    t = np.arange(n, dtype=np.float64) * scenario.ts
    volts += np.array(scenario.trim)
    finite = bool(np.all(np.isfinite(states)))
    # Step metrics before the load disturbance, so that its (small) excursion is not mistaken
    # for overshoot or a late settling.
    k = n
    arr = scenario_array(scenario)
    if scenario.disturbance != (0.0, 0.0):
        k = min(k, int(arr[_k.S_K_DIST]))
    for axis, k0 in ((0, _k.S_K_PUSH_P0), (1, _k.S_K_PUSH_Y0)):
        if scenario.push[axis] != 0.0 and arr[k0 + 1] > arr[k0]:
            k = min(k, int(arr[k0]))
    return ModelRun(
        t=t,
        reference=ref,
        states=states,
        voltages=volts,
        itae=float(value),
        mean_du=_mean_du(volts - np.array(scenario.trim)),
        pitch=_metrics(t[:k], states[:k, 0], scenario.pitch_step, finite),
        yaw=_metrics(t[:k], states[:k, 1], scenario.yaw_step, finite),
    )


def _mean_du(volts: FloatArray) -> tuple[float, float]:
    du = np.abs(np.diff(np.vstack([np.zeros((1, 2)), volts]), axis=0)).mean(axis=0)
    return (float(du[0]), float(du[1]))


def _metrics(t: FloatArray, y: FloatArray, step: float, finite: bool) -> StepMetrics:
    if not finite or t.size < 2:
        nan = float("nan")
        return StepMetrics(nan, nan, nan, nan, nan, nan, nan)
    # Metrics relative to the reference: the final value is the set point, so that a loop that
    # has not settled within the run shows up as a long settling time, not a moved target.
    return step_metrics(t, y, step, y_initial=0.0, y_final=step)


__all__ = [
    "DIVERGED",
    "DU_WEIGHT",
    "ENCODER_RESOLUTION",
    "GENE_NAMES",
    "NOISE_STD",
    "PUSH",
    "PUSH_DURATION",
    "PUSH_TIMES",
    "REFERENCE_SCENARIO",
    "ModelRun",
    "ReferenceScenario",
    "batch_fitness",
    "check_population",
    "gains_to_row",
    "itae",
    "noise_array",
    "plant_coefficients",
    "row_to_gains",
    "scenario_array",
    "simulate_closed_loop",
]
