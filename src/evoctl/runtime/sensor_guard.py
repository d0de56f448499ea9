"""Sensor plausibility, glitch bridging, fault latching and the command slew limit of the loop.

:class:`SensorGuard` checks every measurement before the controller sees it, one channel per
encoder (``pitch_sensor``, ``yaw_sensor``), with these rules (:data:`RULES`):

``finite``
    The angle and its rate estimate are finite numbers.
``range``
    The angle lies in the physical range: pitch within the stops (+-40.5 deg) widened by
    :attr:`GuardConfig.range_margin` (5 deg), yaw within :attr:`GuardConfig.yaw_limit`
    (50 turns, far beyond any set point, +-360 deg).
``rate``
    The change since the last good angle is one the rig can make:
    ``|x - x_good| <= max_rate * Ts * (held + 1) + tolerance``, where ``held`` counts the
    samples bridged since ``x_good``, and ``|rate estimate| <= max_rate``. ``max_rate``
    (20 rad/s) is about twice the terminal pitch rate at full voltage (9.4 rad/s: thrust plus
    gravity against the viscous damping, (K_pp 24 V + m g l) / B_p) and four times that of yaw.
    One 2 pi encoder jump breaks it by a factor of 30 at 100 Hz.
``saturated`` (a motor, ``pitch_motor`` or ``yaw_motor``)
    The command stayed within :attr:`GuardConfig.saturation_band` (1 V) of its amplifier limit
    for :attr:`GuardConfig.saturation_time` (5 s) and, over those 5 s, the axis neither
    approached its set point by :attr:`GuardConfig.progress_min` (1 deg) nor ended within 1 deg
    of it: the plant does not follow its command (a lost or stuck actuator, a thrust loss
    beyond the controller's authority). An axis that does follow starts a new 5 s window, so a
    marginal unit climbing at full voltage towards its set point is not cut off. Each window
    that counts as progress uses up 1 deg of error, so a failed motor whose axis drifts towards
    the set point (gravity, the rotor coupling) delays the latch by a bounded time. Longest
    saturated run in the paper scenario (seed 0): 0.23 s on pitch, 0.50 s on yaw; a yaw push of
    3 N m for 1 s, three times what the yaw motor can oppose, saturates it for 3.1 s.
    Without set points (:meth:`SensorGuard.check` called without ``ref``) every saturated
    sample counts.
``upper_stop`` (``pitch_motor``)
    The measured pitch stayed within 1 deg of the upper stop for
    :attr:`GuardConfig.stop_time` (0.5 s). No set point goes there (they keep 2.5 deg clear of
    the stops) and normal flight stays far below it (largest pitch in the paper scenario:
    12 deg): the thrust is not under control (a motor stuck at full voltage).
``lower_stop`` (``pitch_motor``)
    The measured pitch stayed within 1 deg of the lower stop for ``stop_time`` while the pitch
    command was within ``saturation_band`` of +24 V: full thrust does not lift it (a dead
    motor, a thrust loss beyond the amplifier). A take-off leaves the stop within a few
    samples at that voltage.
``stuck``
    The reading stayed bit-identical for :attr:`GuardConfig.stuck_time` (0.5 s) counted from the
    moment the *drive* of its axis had moved over a span of at least
    :attr:`GuardConfig.stuck_span` (0.5 V) since the reading last changed (a helicopter resting
    on its stop reads the same count for as long as it rests: only the time after the drive
    moved can tell a stuck encoder). The drive is what accelerates the axis, in volts of its own
    motor: ``V_p + (k12 / k11) V_y`` on pitch, ``V_y + (k21 / k22) V_p`` on yaw
    (:attr:`GuardConfig.stuck_coupling`, the linear model's input matrix), low-passed with
    :attr:`GuardConfig.stuck_filter_time` (20 ms). A coupled controller (the LQR+I fallback)
    moves the yaw voltage with the pitch states to cancel the pitch motor's torque on yaw, and
    its rate feedback on the quantised encoders flickers the voltages from one sample to the
    next; neither moves the axis, and the voltage alone latched a healthy yaw 0.5 s into a pitch
    push (``tests/runtime/test_sensor_guard_coupled.py``).
    An encoder of a hovering helicopter may legitimately read the same count for a long time
    (longest run in the paper scenario: 28 samples), but not while its drive changes: 0.5 V on
    pitch accelerates it by 2.4 rad/s^2 (``k11`` of the nominal plant) and, against its damping,
    moves it by 0.05 rad, 33 counts, in 0.5 s. A constant reading under a constant
    drive is undetectable, and harmless until something moves.

A sample that breaks ``finite``, ``range`` or ``rate`` is **bridged**: the channel holds its last
good angle and rate (no extrapolation: a rate estimate next to a glitch is the least trustworthy
number, and holding never invents motion), and the glitch is counted per channel and rule. A
fault that persists **latches**: :attr:`GuardConfig.persist_time` (0.05 s, 5 samples at 100 Hz,
at least 2) of consecutive bad samples, or an error density above
:attr:`GuardConfig.density_limit` (a leaky counter, +``density_gain`` per bad sample and -1
per good one, as PX4's ``DataValidator``: it catches intermittent faults that never last
``persist_time``). A bad sample before
the first good one latches at once (there is nothing to bridge with); so do ``stuck`` and
``saturated``, whose time windows are their persistence. Once latched the guard
stays latched; the loop writes 0 V and stops (the safe state, as Quanser's watchdog), and the
reason names the sensor and the rule.

:class:`CommandSlewLimiter` bounds the change of each written voltage per sample
(:data:`DEFAULT_SLEW`: 24 V on pitch, 15 V on yaw: a full-scale reversal takes two samples). A
set-point change is the operator's intent, and the PID's proportional and derivative kick on
that one sample is exempt. The default was measured against normal flight: over the 120 s
``paper`` scenario (fast mode, Ts = 0.01 s, seeds 0 to 2 and repeated runs, whose learning
differs with the measured compute times) the largest per-sample change outside the set-point
samples is 14.6 to 17.9 V on pitch and at most 7.9 V on yaw (``summary.json``
``slew_limit.largest_step_v``); on the set-point samples themselves up to 41.9 V and 20.7 V.
Faster loops get the full range by default (:func:`default_slew`).

Both run inside :class:`~evoctl.runtime.loop.ControlLoop`, identical in fast mode and in real
time.

References
----------
PX4-Autopilot ``src/modules/sensors/data_validator/DataValidator.cpp`` (timeout, stale data,
leaky error density); ArduPilot ``ArduCopter/ekf_check.cpp`` (consecutive failing checks before
a failsafe) and ``ArduCopter/crash_check.cpp`` (thrust loss: high throttle while descending,
i.e. a saturated actuator together with a measurement moving the wrong way); Quanser HIL API
(watchdog: 0 V on expiry).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from evoctl.errors import ConfigError
from evoctl.plants.heli2dof import THETA_MAX, THETA_MIN, V_P_MAX, V_Y_MAX, HeliParams
from evoctl.runtime import _sample_kernels as _gk

__all__ = [
    "DEFAULT_SLEW",
    "RULES",
    "SENSORS",
    "CommandSlewLimiter",
    "GuardConfig",
    "SensorGuard",
    "default_slew",
    "motor_coupling",
]

SENSORS = ("pitch_sensor", "yaw_sensor")
"""Names of the guarded channels, in the order of the loop's measurement."""
RULES = ("finite", "range", "rate", "stuck", "saturated", "upper_stop", "lower_stop")
"""The plausibility rules, in the order they are checked."""
DEFAULT_SLEW = (V_P_MAX / 2.0, V_Y_MAX / 2.0)
"""Default slew limits (V per sample) of :class:`CommandSlewLimiter` at 100 Hz: half the amplifier
range, 12 V and 7.5 V. Normal flight (the five built-in scenarios, seeds 0-2, the noise-aware
gains) changes the command by at most 4.6 V and 3.2 V per sample outside set-point changes
(docs/safety.md), so the limit stays clear of it by a factor of 2.4 and halves what any fault that
gets past the sensor guard could ask of the motors in one period."""
ACTUATORS = ("pitch_motor", "yaw_motor")
"""Names of the motors, for the ``saturated`` rule."""
_LIMITS = (V_P_MAX, V_Y_MAX)
# A pitch reading within 1 deg of a stop may stay unchanged: the stop holds it (no `stuck`).
_STOP_LO = THETA_MIN + math.radians(1.0)
_STOP_HI = THETA_MAX - math.radians(1.0)


def motor_coupling(params: HeliParams) -> tuple[float, float]:
    """Return ``(K_py / K_pp, K_yp / K_yy)``, the motors' cross coupling of a plant.

    Each motor's torque on the other axis, in volts of that axis's own motor (``k12 / k11`` and
    ``k21 / k22`` of :func:`evoctl.models.from_params`; the inertias cancel), for
    :attr:`GuardConfig.stuck_coupling`.
    """
    return (params.K_py / params.K_pp, params.K_yp / params.K_yy)


_NOMINAL_COUPLING = motor_coupling(HeliParams())


def _positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} must be finite and > 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class GuardConfig:
    """Thresholds of :class:`SensorGuard` (SI units; the module doc explains each)."""

    range_margin: float = math.radians(5.0)
    """Pitch range beyond the stops (rad)."""
    yaw_limit: float = 50 * 2 * math.pi
    """Largest plausible |yaw| (rad)."""
    max_rate: float = 20.0
    """Largest plausible rate of either axis (rad/s)."""
    tolerance: float = 0.01
    """Slack of the rate rule for quantisation and noise (rad)."""
    persist_time: float = 0.05
    """Consecutive bad samples for this long latch a fault (s)."""
    density_gain: int = 10
    """Error density added per bad sample."""
    density_limit: int = 100
    """Error density that latches a fault."""
    stuck_time: float = 0.5
    """Identical readings for this long under a moving voltage latch a fault (s)."""
    stuck_span: float = 0.5
    """Voltage span on the axis that makes an unchanged reading implausible (V)."""
    stuck_coupling: tuple[float, float] = _NOMINAL_COUPLING
    """``(k12 / k11, k21 / k22)``: the yaw motor's volts on pitch and the pitch motor's volts on
    yaw, each in volts of the axis's own motor (the linear model's input matrix,
    :mod:`evoctl.models.linear`); the nominal plant's by default."""
    stuck_filter_time: float = 0.02
    """Time constant of the low-pass on the axis drive of the ``stuck`` rule (s)."""
    saturation_time: float = 5.0
    """A motor commanded at its amplifier limit this long latches a fault (s)."""
    stop_time: float = 0.5
    """A pitch resting on the upper stop this long latches a fault (s)."""
    saturation_band: float = 1.0
    """A command within this much of the limit counts as saturated (V): the excitation (0.25 V
    by default) rides on a saturated controller output."""
    progress_min: float = math.radians(1.0)
    """A saturated axis that approached its set point by this much over one
    ``saturation_time`` window (1 deg in 5 s, 0.2 deg/s), or ends the window this close to it,
    follows its motor: no ``saturated`` fault (rad)."""

    def __post_init__(self) -> None:
        for name in (
            "range_margin",
            "yaw_limit",
            "max_rate",
            "tolerance",
            "persist_time",
            "stuck_time",
            "stuck_span",
            "stuck_filter_time",
            "saturation_time",
            "saturation_band",
            "stop_time",
            "progress_min",
        ):
            _positive(name, getattr(self, name))
        cross = self.stuck_coupling
        if not (
            isinstance(cross, tuple)
            and len(cross) == 2
            and all(isinstance(v, int | float) and math.isfinite(v) for v in cross)
        ):
            raise ConfigError(f"stuck_coupling must be two finite numbers, got {cross!r}")
        for name in ("density_gain", "density_limit"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"{name} must be an int >= 1, got {v!r}")


class SensorGuard:
    """Check, bridge and latch the loop's measurements (module doc: the rules).

    The rules are compiled (:func:`evoctl.runtime._sample_kernels.guard_check`, also run by the
    fast mode's chunks); this object owns their state and words the outcome.

    Parameters
    ----------
    Ts : float
        Loop period (s), > 0.
    config : GuardConfig, optional
        Thresholds.

    Attributes
    ----------
    latched : dict or None
        ``{"sensor", "rule", "detail", "value", "sample"}`` once a fault latched, else None.
    state : numpy.ndarray, shape (G_LEN,)
        The rules' state (layout in :mod:`evoctl.runtime._sample_kernels`); whoever advances the
        guard by other means (the fast mode's chunks) reads and writes it here.
    constants : numpy.ndarray, shape (K_LEN,)
        The thresholds as the compiled rules read them.
    """

    def __init__(self, Ts: float, config: GuardConfig | None = None) -> None:
        self.Ts = _positive("Ts", Ts)
        self.config = c = config if config is not None else GuardConfig()
        self.persist = max(2, round(c.persist_time / self.Ts))
        self.stuck_n = max(2, round(c.stuck_time / self.Ts))
        self.saturation_n = max(2, round(c.saturation_time / self.Ts))
        self.stop_n = max(2, round(c.stop_time / self.Ts))
        k = np.zeros(_gk.K_LEN)
        k[_gk.K_BAND] = c.saturation_band
        k[_gk.K_SAT_N] = self.saturation_n
        k[_gk.K_LIM0], k[_gk.K_LIM1] = _LIMITS
        k[_gk.K_STEP] = c.max_rate * self.Ts
        k[_gk.K_TOL] = c.tolerance
        k[_gk.K_MAXRATE] = c.max_rate
        k[_gk.K_SPAN] = c.stuck_span
        k[_gk.K_STUCK_N] = self.stuck_n
        k[_gk.K_STOP_N] = self.stop_n
        k[_gk.K_STOP_LO] = _STOP_LO
        k[_gk.K_STOP_HI] = _STOP_HI
        k[_gk.K_LO0] = THETA_MIN - c.range_margin
        k[_gk.K_HI0] = THETA_MAX + c.range_margin
        k[_gk.K_LO1] = -c.yaw_limit
        k[_gk.K_HI1] = c.yaw_limit
        k[_gk.K_PROGRESS] = c.progress_min
        k[_gk.K_PERSIST] = self.persist
        k[_gk.K_DENS_GAIN] = c.density_gain
        k[_gk.K_DENS_LIMIT] = c.density_limit
        k[_gk.K_CROSS0], k[_gk.K_CROSS1] = c.stuck_coupling
        k[_gk.K_DRIVE_GAIN] = 1.0 - math.exp(-self.Ts / c.stuck_filter_time)
        self.constants = k
        g = np.zeros(_gk.G_LEN)
        g[_gk.G_SERR0] = g[_gk.G_SERR1] = math.nan  # unknown: never counts as progress
        for i in (0, 1):
            ch = _gk.G_CH + i * _gk.C_LEN
            g[ch + _gk.C_RAW] = math.nan
            g[ch + _gk.C_UMIN] = math.inf
            g[ch + _gk.C_UMAX] = -math.inf
            g[ch + _gk.C_DRIVE] = math.nan  # no voltage seen yet
        self.state = g
        self._meas = np.zeros(4)
        self._ref = np.zeros(2)
        self._info = np.zeros(_gk.I_LEN)
        self.latched: dict[str, Any] | None = None

    @property
    def samples(self) -> int:
        """Samples checked so far."""
        return int(self.state[_gk.G_SAMPLES])

    def check(
        self,
        meas: list[float] | NDArray[np.float64],
        u: NDArray[np.float64],
        ref: NDArray[np.float64] | None = None,
    ) -> str | None:
        """Check one measurement; bridge it in place; return a fault reason once latched.

        Parameters
        ----------
        meas : list of float or numpy.ndarray, length 4
            ``[pitch, yaw, pitch_rate, yaw_rate]`` (rad, rad/s) as read; a bad channel is
            replaced by its last good angle and rate.
        u : numpy.ndarray, shape (2,)
            The voltages written at the previous sample (V), for the ``stuck`` and
            ``saturated`` rules.
        ref : numpy.ndarray, shape (2,), optional
            This sample's set points ``[pitch, yaw]`` (rad). A saturated axis that approaches
            its set point is recovering, not failed (``saturated`` rule); without set points
            every saturated sample counts.

        Returns
        -------
        str or None
            None while the data are usable; otherwise the reason of the latched fault (also in
            :attr:`latched`), naming the sensor and the rule.
        """
        if self.latched is not None:
            return self._reason()
        # The loop hands its own float64 arrays (checked in place); anything else is copied.
        own = isinstance(meas, np.ndarray) and meas.dtype == np.float64
        m = meas if isinstance(meas, np.ndarray) and own else self._meas
        if not own:
            m[:] = meas
        if type(u) is not np.ndarray or u.dtype != np.float64:
            u = np.asarray(u, dtype=np.float64)
        has_ref = ref is not None
        if ref is None:
            r = self._ref
        elif type(ref) is not np.ndarray or ref.dtype != np.float64:
            r = np.asarray(ref, dtype=np.float64)
        else:
            r = ref
        code = _gk.guard_check(self.state, self.constants, m, u, r, has_ref, self._info)
        if code == _gk.PLAUSIBLE:
            return None
        if code == _gk.BRIDGED:
            if not own:
                meas[:] = m.tolist()
            return None
        return self._word(code)

    def _word(self, code: int) -> str:
        """Latch the fault the compiled rules found (``code``, their ``info``) and word it."""
        axis, value, n, a, b = self._info.tolist()
        i = int(axis)
        if code == _gk.LATCH_SATURATED:
            why = (
                f"saturated (at {value:+.1f} V for {int(n)} samples, "
                f"error {math.degrees(a):.1f} -> {math.degrees(b):.1f} deg)"
            )
            return self._latch(ACTUATORS[i], why, value)
        if code == _gk.LATCH_STUCK:
            why = f"stuck (unchanged for {int(n)} samples, voltage span {a:.2f} V)"
            return self._latch(SENSORS[i], why, value)
        if code == _gk.LATCH_BAD:
            rule = RULES[int(a)]
            if int(b) == _gk.BAD_FIRST:
                why = f"{rule} (before any good sample)"
            elif int(b) == _gk.BAD_PERSIST:
                why = f"{rule} ({int(n)} consecutive samples)"
            else:
                why = f"{rule} (error density {int(n)} >= {self.config.density_limit})"
            return self._latch(SENSORS[i], why, value)
        if code == _gk.LATCH_UPPER_STOP:
            why = f"upper_stop (pitch on the upper stop for {int(n)} samples)"
        else:
            assert code == _gk.LATCH_LOWER_STOP
            why = f"lower_stop (pitch on the lower stop at full thrust for {int(n)} samples)"
        return self._latch(ACTUATORS[0], why, value)

    def _latch(self, sensor: str, why: str, value: float) -> str:
        rule = why.split(" ", 1)[0]
        self.latched = {
            "sensor": sensor,
            "rule": rule,
            "detail": why,
            "value": value if math.isfinite(value) else None,  # JSON has no NaN
            "sample": self.samples,
        }
        return self._reason()

    def _reason(self) -> str:
        assert self.latched is not None
        info = self.latched
        return f"sensor guard: {info['sensor']} failed rule {info['detail']}; 0 V"

    def _counts(self, i: int) -> dict[str, int]:
        """Return the samples of channel ``i`` that broke each sensor rule."""
        c = _gk.G_CH + i * _gk.C_LEN + _gk.C_COUNT
        counts = self.state[c : c + 4].tolist()
        return {rule: int(n) for rule, n in zip(RULES[:4], counts, strict=True)}

    @property
    def bridged(self) -> int:
        """Samples bridged so far, both channels."""
        return sum(sum(self._counts(i)[r] for r in ("finite", "range", "rate")) for i in (0, 1))

    def stats(self) -> dict[str, Any]:
        """Return the counts per sensor and rule, the latch and the thresholds (summary.json)."""
        return {
            "samples": self.samples,
            "bridged": self.bridged,
            "counts": {SENSORS[i]: self._counts(i) for i in (0, 1)},
            "latched": self.latched,
            "persist_samples": self.persist,
            "stuck_samples": self.stuck_n,
        }


def default_slew(Ts: float) -> tuple[float, float]:
    """Return the default slew limits (V per sample) for the loop period ``Ts`` (s).

    :data:`DEFAULT_SLEW` at 100 Hz and slower. Faster loops get the full range (twice the
    amplifier limits, which never binds): at 1 kHz the PID's derivative on the quantised
    encoders steps the command by up to 29.1 V per sample in normal flight (``setpoints``,
    30 s, seed 0), so no lower limit stays clear of normal flight there.
    """
    if Ts >= 0.01 - 1e-12:
        return DEFAULT_SLEW
    return (2 * V_P_MAX, 2 * V_Y_MAX)


class CommandSlewLimiter:
    """Bound the per-sample change of the written voltages (module doc).

    Parameters
    ----------
    max_step : tuple of float, optional
        Largest change per sample ``(dV_p, dV_y)`` (V), each > 0; :data:`DEFAULT_SLEW`.
    """

    def __init__(self, max_step: tuple[float, float] = DEFAULT_SLEW) -> None:
        if len(max_step) != 2:
            raise ConfigError(f"max_step must be two voltages (V), got {max_step!r}")
        self.max_step = (
            _positive("slew limit on pitch (V/sample)", max_step[0]),
            _positive("slew limit on yaw (V/sample)", max_step[1]),
        )
        self.limits = np.array(self.max_step)
        """:attr:`max_step` as the compiled rule reads it (V)."""
        self.state = np.zeros(_gk.S_LEN)  # the plant is armed at 0 V
        """The limiter's state (layout in :mod:`evoctl.runtime._sample_kernels`)."""

    @property
    def limited(self) -> int:
        """Samples on which the limit changed a command."""
        return int(self.state[_gk.S_LIMITED])

    @property
    def largest_step(self) -> list[float]:
        """Largest |dV| asked for outside the exempt samples (V), per axis [pitch, yaw]."""
        return self.state[_gk.S_LARGEST : _gk.S_LARGEST + 2].tolist()

    def apply(self, u: NDArray[np.float64], exempt: bool = False) -> None:
        """Limit ``u = [V_p, V_y]`` (V, float64) in place against the last output.

        Each voltage may move by at most its limit per sample, except towards 0 V, which is always
        allowed: a reversal from +24 V to -24 V goes through 0 V at once, then on at the limit
        (:func:`evoctl.runtime._sample_kernels.slew_apply`).

        ``exempt``: a set-point change on this sample; the command passes unchanged.
        """
        _gk.slew_apply(self.state, self.limits, u, bool(exempt))

    def stats(self) -> dict[str, Any]:
        """Return the limits, the samples limited and the largest non-exempt step seen."""
        return {
            "max_step_v": list(self.max_step),
            "limited": self.limited,
            "largest_step_v": self.largest_step,
        }
