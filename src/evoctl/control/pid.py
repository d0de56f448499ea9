"""The discrete PID of the paper (eq. 6-8) as controller objects for the live loop.

``u(k) = kp (e(k) + ki z(k) + kd (e(k) - e(k-1)) / T)``, ``e(k) = v - y(k)``,
``z(k+1) = z(k) + T e(k)``: the ideal form of eq. 6, with kp in V/rad, ki in 1/s and kd in s.
:class:`PID` is one axis, :class:`DecoupledPID` the paper's two decoupled loops (pitch error ->
V_p, yaw error -> V_y). Both run the numba kernel :func:`evoctl.control._kernels.pid_step`, the
same one that batch closed-loop simulation calls, so live and simulated controllers agree exactly.

What the controllers add to eq. 6-8, and why:

- Output saturation at the amplifier limits (24 V pitch, 15 V yaw).
- Anti-windup by conditional integration, plus a clamp of the integral voltage to the limits
  (see :func:`~evoctl.control._kernels.pid_step`): the take-off from the lower stop saturates
  the pitch motor for a while, and an unbounded integrator would overshoot badly afterwards.
- An optional first-order derivative filter, off by default to match eq. 6.
- Bumpless change of gains at a sample boundary (:meth:`PID.set_gains`).
- Fault handling: a non-finite measurement or reference never gives a non-finite output; the
  controller holds its last output and keeps its state (the loop counts such faults).
- No derivative kick on the first sample after a reset: e(-1) is taken equal to e(0).

Gravity: as in the paper there is no gravity feed-forward by default, so the integral term carries
the hover voltage (about 12.5 V on pitch, and about -3.8 V on yaw for the pitch motor's reaction
torque) from the take-off on. :func:`integral_state_for` gives the ``z0`` that preloads it, and
:func:`gravity_ff_voltage` the amplitude of an optional feed-forward
``V_ff = m g l_cm cos(theta_ref) / K_pp`` as in Quanser's LQR+I controller.

References
----------
Tan, Cheong and Peng, "A Genetic Approach for Real-Time Identification and Control of a Helicopter
System", eq. 6-8. Quanser, ``d_heli_2d_lqr_i.m`` (2006), for the gravity feed-forward.
Astrom and Hagglund, *Advanced PID Control* (2006), sections 3.4-3.5 and 13.5 (bumpless parameter
changes).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from evoctl.control import _kernels
from evoctl.errors import ConfigError
from evoctl.plants.heli2dof import V_P_MAX, V_Y_MAX, HeliParams

PITCH_LIMIT_V = V_P_MAX
"""Amplifier limit of the pitch motor, |V_p| <= 24 V (the plant's ``V_P_MAX``)."""
YAW_LIMIT_V = V_Y_MAX
"""Amplifier limit of the yaw motor, |V_y| <= 15 V (the plant's ``V_Y_MAX``)."""


DERIVATIVE_FILTER = (0.04, 0.04)
"""Derivative filter time constants (pitch, yaw) (s) of the two loops as they fly and as the
tuning rates them (:class:`DecoupledPID`, :class:`evoctl.control.closed_loop.ReferenceScenario`).

A first-order filter on the derivative (Astrom and Hagglund 2006, section 3.4): the derivative of
eq. 6 differences encoder counts and noise, and unfiltered it turns them into voltage chatter.
Chosen by measurement on the ``paper`` scenario (docs/tuning.md)."""


class PIDGains(NamedTuple):
    """Gains of one axis in the ideal form of eq. 6."""

    kp: float
    """Proportional gain (V/rad)."""
    ki: float
    """Integral gain (1/s): the integral voltage is kp ki z."""
    kd: float
    """Derivative gain (s): the derivative voltage is kp kd de/dt."""


class DecoupledGains(NamedTuple):
    """Gains of the paper's two decoupled PID loops (a gains file, docs/file-formats.md)."""

    pitch: PIDGains
    """Pitch loop: pitch error -> V_p."""
    yaw: PIDGains
    """Yaw loop: yaw error -> V_y."""


class PIDState(NamedTuple):
    """A snapshot of one PID axis (see the layout in :mod:`evoctl.control._kernels`)."""

    z: float
    """Integral of the error z(k) (rad s)."""
    e_prev: float
    """Last finite error e(k-1) (rad)."""
    d_filt: float
    """(Filtered) error derivative used at the last sample (rad/s)."""
    u_last: float
    """Last output (V), the value held on a fault."""
    primed: bool
    """Whether ``e_prev`` is valid (False after a reset or a fault)."""


class DecoupledState(NamedTuple):
    """A snapshot of both axes of a :class:`DecoupledPID`."""

    pitch: PIDState
    yaw: PIDState


def validate_gains(gains: PIDGains, name: str = "gains") -> PIDGains:
    """Return ``gains`` as floats, or raise :class:`ConfigError` naming a non-finite field.

    Parameters
    ----------
    gains : PIDGains
        Gains to check.
    name : str
        Prefix for the field name in the message, e.g. ``"pitch"``.

    Returns
    -------
    PIDGains
        The same gains with every field converted to ``float``.
    """
    if not isinstance(gains, PIDGains):
        raise ConfigError(f"{name} must be a PIDGains(kp, ki, kd), got {type(gains).__name__}")
    out = []
    for field, value in zip(PIDGains._fields, gains, strict=True):
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
            raise ConfigError(f"{name}.{field} must be a finite number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{name}.{field} must be a finite number, got {value!r}")
        out.append(float(value))
    return PIDGains(*out)


def integral_state_for(gains: PIDGains, volts: float) -> float:
    """Return the integral state z that makes the integral voltage ``kp ki z`` equal ``volts``.

    Parameters
    ----------
    gains : PIDGains
        Gains of the axis.
    volts : float
        Wanted integral voltage (V), e.g. the hover voltage 12.53 V on pitch.

    Returns
    -------
    float
        z (rad s), for :meth:`PID.reset`.

    Raises
    ------
    ConfigError
        If ``kp * ki == 0`` (no integral action to preload) or ``volts`` is not finite.
    """
    gains = validate_gains(gains)
    if not math.isfinite(volts):
        raise ConfigError(f"volts must be a finite number, got {volts!r}")
    g = gains.kp * gains.ki
    if g == 0.0:
        raise ConfigError("cannot preload the integral: kp * ki is 0 (no integral action)")
    return float(volts) / g


def gravity_ff_voltage(params: HeliParams) -> float:
    """Return the amplitude of the pitch gravity feed-forward, ``m g l_cm / K_pp`` (V).

    The feed-forward at a pitch reference theta_ref is this amplitude times ``cos(theta_ref)``
    (Quanser's ``d_heli_2d_lqr_i.m``). About 12.4 V with the default parameters; the paper runs
    without it (amplitude 0).

    Parameters
    ----------
    params : HeliParams
        Plant parameters.

    Returns
    -------
    float
        Amplitude (V).
    """
    return params.m_heli * params.g * params.l_cm / params.K_pp


def _finite(value: float, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    return float(value)


class PID:
    """One axis of the discrete PID of eq. 6-8, with limits, anti-windup and bumpless gains.

    Parameters
    ----------
    gains : PIDGains
        Initial gains (ideal form, eq. 6), finite.
    Ts : float
        Sample period T (s), > 0, fixed for the life of the controller.
    u_min, u_max : float
        Output limits (V), finite, ``u_min < u_max``.
    tf : float, optional
        Time constant of the first-order derivative filter (s), >= 0; 0 (default) is eq. 6
        exactly. In the usual ``N`` form, ``tf = kd / N`` (kd is the derivative time here).
    z0 : float, optional
        Initial integral state (rad s), see :func:`integral_state_for`.

    Notes
    -----
    The output of every :meth:`step` is finite and within ``[u_min, u_max]``. A non-finite
    reference, measurement or feed-forward is a fault: the last output is held (0 V clipped into
    the limits before the first good sample), the integrator does not move, and the derivative
    restarts without a kick at the next good sample.
    """

    def __init__(
        self,
        gains: PIDGains,
        Ts: float,
        u_min: float,
        u_max: float,
        *,
        tf: float = 0.0,
        z0: float = 0.0,
    ) -> None:
        self._gains = validate_gains(gains)
        self._Ts = _finite(Ts, "Ts")
        if self._Ts <= 0.0:
            raise ConfigError(f"Ts must be > 0 s, got {Ts!r}")
        self._u_min = _finite(u_min, "u_min")
        self._u_max = _finite(u_max, "u_max")
        if not self._u_min < self._u_max:
            raise ConfigError(f"u_min must be < u_max, got u_min={u_min!r}, u_max={u_max!r}")
        self._tf = _finite(tf, "tf")
        if self._tf < 0.0:
            raise ConfigError(f"tf must be >= 0 s, got {tf!r}")
        self._state = np.zeros(_kernels.N_STATE, dtype=np.float64)
        self._pending: PIDGains | None = None
        self._started = False
        self.reset(z0=z0)

    @property
    def gains(self) -> PIDGains:
        """The gains set last (they act from the next sample on)."""
        return self._pending if self._pending is not None else self._gains

    @property
    def Ts(self) -> float:
        """Sample period (s)."""
        return self._Ts

    @property
    def limits(self) -> tuple[float, float]:
        """Output limits ``(u_min, u_max)`` (V)."""
        return (self._u_min, self._u_max)

    @property
    def tf(self) -> float:
        """Derivative filter time constant (s); 0 when off."""
        return self._tf

    def reset(self, z0: float = 0.0) -> None:
        """Forget the past: integral ``z0``, no previous error, hold output 0 V (clipped).

        Parameters
        ----------
        z0 : float, optional
            Initial integral state (rad s); :func:`integral_state_for` converts a voltage.
            Pending gains (set with :meth:`set_gains`) take effect at once, without correction.
        """
        z0 = _finite(z0, "z0")
        if self._pending is not None:
            self._gains = self._pending
            self._pending = None
        _kernels.pid_init(self._state, z0, self._u_min, self._u_max)
        self._started = False

    def set_gains(self, gains: PIDGains) -> None:
        """Change the gains bumplessly at the next sample.

        At the next :meth:`step` the integral state is recomputed so that the new gains' output
        at that sample equals the output the old gains would have given (clamped to the
        integral-voltage limits); later samples follow the new gains. Before the first sample
        after a reset there is no output to match and the gains change without correction.

        With ``ki == 0`` (or ``kp == 0``) in the new gains there is no integrator to absorb the
        difference: the output jumps to the new proportional and derivative terms, and the
        integral voltage it carried (e.g. the hover voltage) is lost. The integral state is kept
        frozen meanwhile, so a later change back to ``ki != 0`` is again bumpless.

        Parameters
        ----------
        gains : PIDGains
            New gains, finite.
        """
        gains = validate_gains(gains)
        if not self._started:
            self._gains = gains
            self._pending = None
            return
        self._pending = gains

    def step(self, reference: float, measurement: float, feedforward: float = 0.0) -> float:
        """Run one sample: e = reference - measurement, return the output voltage.

        Parameters
        ----------
        reference : float
            Set point v (rad).
        measurement : float
            Measured output y(k) (rad).
        feedforward : float, optional
            Voltage added before the limits (V), e.g. gravity.

        Returns
        -------
        float
            Output (V), finite and within the limits.
        """
        e = float(reference) - float(measurement)
        ff = float(feedforward)
        pending = self._pending
        if pending is not None:
            old = self._gains
            applied = _kernels.pid_retune(
                self._state,
                old.kp,
                old.ki,
                old.kd,
                pending.kp,
                pending.ki,
                pending.kd,
                e,
                self._Ts,
                self._u_min,
                self._u_max,
                self._tf,
                ff,
            )
            if applied:
                self._gains = pending
                self._pending = None
        g = self._gains
        u = _kernels.pid_step(
            self._state, g.kp, g.ki, g.kd, e, self._Ts, self._u_min, self._u_max, self._tf, ff
        )
        self._started = True
        return float(u)

    def state(self) -> PIDState:
        """Return a snapshot of the internal state."""
        s = self._state
        return PIDState(
            z=float(s[_kernels.Z]),
            e_prev=float(s[_kernels.E_PREV]),
            d_filt=float(s[_kernels.D_FILT]),
            u_last=float(s[_kernels.U_LAST]),
            primed=bool(s[_kernels.PRIMED] != 0.0),
        )

    def __repr__(self) -> str:
        g = self.gains
        return (
            f"PID(PIDGains(kp={g.kp!r}, ki={g.ki!r}, kd={g.kd!r}), Ts={self._Ts!r}, "
            f"u_min={self._u_min!r}, u_max={self._u_max!r}, tf={self._tf!r})"
        )


def _pair(value: Sequence[float], name: str) -> tuple[float, float]:
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a pair (pitch, yaw), got {value!r}") from None
    return (_finite(a, f"{name}[0]"), _finite(b, f"{name}[1]"))


class DecoupledPID:
    """The paper's two decoupled PID loops: pitch error -> V_p, yaw error -> V_y.

    Parameters
    ----------
    gains : DecoupledGains
        Pitch and yaw gains (ideal form, eq. 6).
    Ts : float, optional
        Sample period (s); the paper's 0.01 s by default.
    pitch_limits, yaw_limits : tuple of float, optional
        Output limits (V) of the two amplifiers, +-24 V and +-15 V by default.
    tf : tuple of float, optional
        Derivative filter time constants (pitch, yaw) (s); :data:`DERIVATIVE_FILTER` by default,
        (0, 0) for eq. 6 exactly.
    gravity_ff : float, optional
        Amplitude A (V) of the pitch gravity feed-forward ``A cos(pitch_ref)``; 0 (off, as in the
        paper) by default; :func:`gravity_ff_voltage` gives the plant's value.
    z0 : tuple of float, optional
        Initial integral states (pitch, yaw) (rad s).

    Notes
    -----
    Signals are ordered ``[pitch, yaw]`` (rad) and outputs ``[V_p, V_y]`` (V). Each axis is a
    :class:`PID`; faults are handled per axis.
    """

    def __init__(
        self,
        gains: DecoupledGains,
        Ts: float = 0.01,
        *,
        pitch_limits: tuple[float, float] = (-PITCH_LIMIT_V, PITCH_LIMIT_V),
        yaw_limits: tuple[float, float] = (-YAW_LIMIT_V, YAW_LIMIT_V),
        tf: tuple[float, float] = DERIVATIVE_FILTER,
        gravity_ff: float = 0.0,
        z0: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        if not isinstance(gains, DecoupledGains):
            raise ConfigError(
                f"gains must be DecoupledGains(pitch, yaw), got {type(gains).__name__}"
            )
        p_lim = _pair(pitch_limits, "pitch_limits")
        y_lim = _pair(yaw_limits, "yaw_limits")
        tf_p, tf_y = _pair(tf, "tf")
        z_p, z_y = _pair(z0, "z0")
        validate_gains(gains.pitch, "pitch")
        validate_gains(gains.yaw, "yaw")
        self._gravity_ff = _finite(gravity_ff, "gravity_ff")
        self.pitch = PID(gains.pitch, Ts, p_lim[0], p_lim[1], tf=tf_p, z0=z_p)
        """The pitch axis controller."""
        self.yaw = PID(gains.yaw, Ts, y_lim[0], y_lim[1], tf=tf_y, z0=z_y)
        """The yaw axis controller."""

    @property
    def gains(self) -> DecoupledGains:
        """The gains set last (they act from the next sample on)."""
        return DecoupledGains(self.pitch.gains, self.yaw.gains)

    @property
    def Ts(self) -> float:
        """Sample period (s)."""
        return self.pitch.Ts

    @property
    def gravity_ff(self) -> float:
        """Amplitude of the pitch gravity feed-forward (V); 0 when off."""
        return self._gravity_ff

    def reset(self, z0: tuple[float, float] = (0.0, 0.0)) -> None:
        """Reset both axes; ``z0`` = initial integral states (pitch, yaw) (rad s)."""
        z_p, z_y = _pair(z0, "z0")
        self.pitch.reset(z_p)
        self.yaw.reset(z_y)

    def set_gains(self, gains: DecoupledGains) -> None:
        """Change both axes' gains bumplessly at the next sample (see :meth:`PID.set_gains`)."""
        if not isinstance(gains, DecoupledGains):
            raise ConfigError(
                f"gains must be DecoupledGains(pitch, yaw), got {type(gains).__name__}"
            )
        p = validate_gains(gains.pitch, "pitch")
        y = validate_gains(gains.yaw, "yaw")
        self.pitch.set_gains(p)
        self.yaw.set_gains(y)

    def step(
        self,
        reference: Sequence[float] | NDArray[np.float64],
        measurement: Sequence[float] | NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Run one sample of both loops.

        Parameters
        ----------
        reference : sequence of float, shape (2,)
            Set points ``[pitch_ref, yaw_ref]`` (rad).
        measurement : sequence of float, shape (2,)
            Measured ``[pitch, yaw]`` (rad).

        Returns
        -------
        numpy.ndarray, shape (2,), float64
            ``[V_p, V_y]`` (V), finite and within the limits.
        """
        r_p, r_y = float(reference[0]), float(reference[1])
        ff = 0.0
        if self._gravity_ff != 0.0 and math.isfinite(r_p):  # a bad r_p is a fault in the PID
            ff = self._gravity_ff * math.cos(r_p)
        u = np.empty(2, dtype=np.float64)
        u[0] = self.pitch.step(r_p, measurement[0], ff)
        u[1] = self.yaw.step(r_y, measurement[1])
        return u

    def state(self) -> DecoupledState:
        """Return a snapshot of both axes."""
        return DecoupledState(self.pitch.state(), self.yaw.state())


__all__ = [
    "PITCH_LIMIT_V",
    "YAW_LIMIT_V",
    "DecoupledGains",
    "DecoupledPID",
    "DecoupledState",
    "PID",
    "PIDGains",
    "PIDState",
    "gravity_ff_voltage",
    "integral_state_for",
    "validate_gains",
]
