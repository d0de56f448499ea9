"""Quanser's FF + LQR + I controller, the baseline the tuned PID is compared with.

The control law of Quanser's lab controller (docs/baseline.md)::

    u = K[:, :4] [theta_d - theta, psi_d - psi, -theta', -psi'] + v + [V_ff, 0]
    v' = K[:, 4:] [theta_d - theta, psi_d - psi] + (sat(u) - u) / T_r
    V_ff = m g l_cm cos(theta_d) / K_pp

with ``K`` the LQR gain of the augmented model (states theta, psi, theta', psi' and the
integrals of theta and psi) for ``Q = diag(200, 150, 100, 200, 50, 50)``, ``R = I``; each
integrator voltage clamped to +-5 V, with back-calculation of the actuator saturation (reset time
``T_r = 1 s``), and the outputs limited to the amplifiers' +-24 V and +-15 V. The integrator is
advanced by the forward Euler rule at the sample period, as eq. 8 advances the PID's.

The rates theta' and psi' are the measurement's (the simulator's sensors give Quanser's filtered
velocity estimates, ``wc = 2 pi 20 rad/s``, ``zeta = 0.85``), so :meth:`LQRI.step` takes the four
readings ``(pitch, yaw, pitch_rate, yaw_rate)`` of a :class:`~evoctl.plants.sensors.Measurement`
where :meth:`evoctl.control.pid.DecoupledPID.step` reads only the first two.

References
----------
Quanser, ``d_heli_2d_lqr_i.m`` and ``setup_lab_heli_2d.m`` (2005-2006); docs/baseline.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from evoctl.control import _lqr_kernels as _k
from evoctl.control.pid import PITCH_LIMIT_V, YAW_LIMIT_V, gravity_ff_voltage
from evoctl.errors import ConfigError
from evoctl.models.linear import LinearModel, augmented, check_model, from_params
from evoctl.plants.heli2dof import HeliParams

FloatArray = npt.NDArray[np.float64]

LQR_Q = (200.0, 150.0, 100.0, 200.0, 50.0, 50.0)
"""Diagonal of Quanser's state weight Q (theta, psi, theta', psi', int theta, int psi)."""
LQR_R = (1.0, 1.0)
"""Diagonal of Quanser's input weight R."""
INTEGRATOR_LIMIT_V = 5.0
"""Clamp of each integrator voltage (V)."""
RESET_TIME_S = 1.0
"""Back-calculation reset time T_r (s)."""


def lqr_gain(
    model: LinearModel,
    q: Sequence[float] = LQR_Q,
    r: Sequence[float] = LQR_R,
) -> FloatArray:
    """LQR gain of the augmented model: python-control's ``lqr``, computed by :func:`care`.

    Parameters
    ----------
    model : LinearModel
        Linear model of the helicopter.
    q : sequence of float, length 6
        Diagonal of Q (Quanser: 200, 150, 100, 200, 50, 50).
    r : sequence of float, length 2
        Diagonal of R (Quanser: 1, 1).

    Returns
    -------
    ndarray, shape (2, 6)
        ``K`` of ``u = -K x_a``; for the default model about
        ``[[18.94, 1.98, 7.49, 1.53, 7.03, 0.77], [-2.22, 19.45, -0.45, 11.90, -0.77, 7.03]]``.

    Raises
    ------
    ConfigError
        For bad weights or a model whose augmented form is not stabilisable.

    References
    ----------
    Quanser, ``d_heli_2d_lqr_i.m``; docs/baseline.md.
    """
    qa = np.asarray(q, dtype=np.float64)
    ra = np.asarray(r, dtype=np.float64)
    if qa.shape != (6,) or not np.all(np.isfinite(qa)) or np.any(qa < 0.0):
        raise ConfigError(f"q must be 6 finite weights >= 0, got {q!r}")
    if ra.shape != (2,) or not np.all(np.isfinite(ra)) or np.any(ra <= 0.0):
        raise ConfigError(f"r must be 2 finite weights > 0, got {r!r}")
    a, b, _, _ = augmented(check_model(model))
    p = care(a, b, np.diag(qa), np.diag(ra))
    k = np.linalg.solve(np.diag(ra), b.T @ p)
    closed = np.linalg.eigvals(a - b @ k)
    if not (np.all(np.isfinite(k)) and np.all(closed.real < 0.0)):
        raise ConfigError("no stabilising LQR gain for this model and these weights")
    return np.asarray(k, dtype=np.float64)


def _lyapunov(a: FloatArray, q: FloatArray) -> FloatArray:
    """``X`` of ``a^T X + X a + q = 0`` through its Kronecker form (small ``n`` only)."""
    n = a.shape[0]
    eye = np.eye(n)
    # row-major vec: vec(a^T X) = (a^T (x) I) vec(X), vec(X a) = (I (x) a^T) vec(X)
    op = np.kron(a.T, eye) + np.kron(eye, a.T)
    x = np.linalg.solve(op, -q.reshape(-1)).reshape(n, n)
    return np.asarray(0.5 * (x + x.T), dtype=np.float64)


def care(a: FloatArray, b: FloatArray, q: FloatArray, r: FloatArray) -> FloatArray:
    """Stabilising solution of the continuous algebraic Riccati equation, numpy only.

    ``a^T P + P a - P b r^-1 b^T P + q = 0``: the stable invariant subspace of the Hamiltonian
    ``[[a, -b r^-1 b^T], [-q, -a^T]]`` (its eigenvectors ``[U1; U2]``, ``P = U2 U1^-1``), refined
    by Newton-Kleinman steps (each a Lyapunov equation of the closed loop) until ``P`` stops
    changing. numpy has no Schur decomposition; the eigenvectors are accurate enough for the
    Newton steps, which converge quadratically from there.

    Parameters
    ----------
    a : ndarray, shape (n, n)
    b : ndarray, shape (n, m)
    q : ndarray, shape (n, n)
        Symmetric, positive semi-definite.
    r : ndarray, shape (m, m)
        Symmetric, positive definite.

    Returns
    -------
    ndarray, shape (n, n)
        ``P``, symmetric; ``a - b r^-1 b^T P`` is stable.

    Raises
    ------
    ConfigError
        If the Hamiltonian has eigenvalues on the imaginary axis (the pair is not stabilisable
        or not detectable through ``q``) or the subspace is singular.

    References
    ----------
    Laub, "A Schur method for solving algebraic Riccati equations", IEEE TAC 24 (1979);
    Kleinman, "On an iterative technique for Riccati equation computations", IEEE TAC 13 (1968).
    """
    n = a.shape[0]
    rinv_bt = np.linalg.solve(r, b.T)
    g = b @ rinv_bt
    h = np.block([[a, -g], [-q, -a.T]])
    w, vec = np.linalg.eig(h)
    scale = max(1.0, float(np.max(np.abs(w))))
    stable = w.real < 0.0
    if int(np.count_nonzero(stable)) != n or np.min(np.abs(w.real)) <= 1e-10 * scale:
        raise ConfigError(
            "no LQR gain for this model and these weights: the Hamiltonian has eigenvalues on "
            "the imaginary axis (not stabilisable or not detectable)"
        )
    u1 = vec[:n, stable]
    u2 = vec[n:, stable]
    if np.linalg.cond(u1) > 1e12:
        raise ConfigError("no LQR gain for this model and these weights: singular subspace")
    p = np.real(np.linalg.solve(u1.T, u2.T).T)
    p = 0.5 * (p + p.T)
    for _ in range(20):  # 2-3 steps in practice
        k = rinv_bt @ p
        p_new = _lyapunov(a - b @ k, q + k.T @ r @ k)
        change = float(np.max(np.abs(p_new - p)))
        p = p_new
        if not np.all(np.isfinite(p)):
            raise ConfigError("no LQR gain for this model and these weights")
        if change <= 8.0 * np.finfo(np.float64).eps * float(np.max(np.abs(p))):
            break
    return np.asarray(p, dtype=np.float64)


class LQRIState(NamedTuple):
    """A snapshot of :class:`LQRI`."""

    v: tuple[float, float]
    """Integrator voltages (pitch, yaw) (V)."""
    u_last: tuple[float, float]
    """Last output (V), held on a fault."""


def _pair(value: Sequence[float], name: str) -> tuple[float, float]:
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a pair (pitch, yaw), got {value!r}") from None
    out = (float(a), float(b))
    if not all(math.isfinite(x) for x in out):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    return out


class LQRI:
    """Quanser's FF + LQR + I controller (module docstring), stepped once per sample.

    Parameters
    ----------
    gain : array_like, shape (2, 6)
        LQR gain ``K`` of the augmented model (:func:`lqr_gain`).
    Ts : float
        Sample period (s), > 0.
    gravity_ff : float
        Amplitude ``m g l_cm / K_pp`` (V) of the pitch feed-forward ``gravity_ff cos(theta_d)``;
        :func:`~evoctl.control.pid.gravity_ff_voltage` gives the plant's value.
    pitch_limits, yaw_limits : tuple of float
        Output limits (V): +-24 V and +-15 V.
    integrator_limit : float
        Clamp of each integrator voltage (V), > 0 (Quanser: 5 V).
    reset_time : float
        Back-calculation reset time (s), > 0 (Quanser: 1 s).
    v0 : tuple of float
        Initial integrator voltages (V), clamped to the integrator limit.

    Notes
    -----
    Like :class:`~evoctl.control.pid.DecoupledPID`: ``step(reference, measurement)`` returns
    ``[V_p, V_y]``, always finite and within the limits; a non-finite reference or reading holds
    the last output and leaves the state unchanged.
    """

    def __init__(
        self,
        gain: npt.ArrayLike,
        Ts: float = 0.01,
        *,
        gravity_ff: float = 0.0,
        pitch_limits: tuple[float, float] = (-PITCH_LIMIT_V, PITCH_LIMIT_V),
        yaw_limits: tuple[float, float] = (-YAW_LIMIT_V, YAW_LIMIT_V),
        integrator_limit: float = INTEGRATOR_LIMIT_V,
        reset_time: float = RESET_TIME_S,
        v0: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        k = np.array(gain, dtype=np.float64)
        if k.shape != (2, 6) or not np.all(np.isfinite(k)):
            raise ConfigError(f"gain must be a finite (2, 6) array, got shape {k.shape}")
        self._k = k
        ts = float(Ts)
        if not (math.isfinite(ts) and ts > 0.0):
            raise ConfigError(f"Ts must be a finite time > 0 (s), got {Ts!r}")
        self._ts = ts
        self._ff = float(gravity_ff)
        if not math.isfinite(self._ff):
            raise ConfigError(f"gravity_ff must be finite, got {gravity_ff!r}")
        self._lo = np.array(
            [_pair(pitch_limits, "pitch_limits")[0], _pair(yaw_limits, "yaw_limits")[0]]
        )
        self._hi = np.array(
            [_pair(pitch_limits, "pitch_limits")[1], _pair(yaw_limits, "yaw_limits")[1]]
        )
        if not np.all(self._lo < self._hi):
            raise ConfigError("output limits must satisfy low < high")
        for name, value in (("integrator_limit", integrator_limit), ("reset_time", reset_time)):
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")
        self._vmax = float(integrator_limit)
        self._tr = float(reset_time)
        # The compiled kernel's configuration and state (evoctl.control._lqr_kernels).
        c = np.zeros(_k.N_CONFIG)
        c[:12] = k.reshape(-1)
        c[_k.C_TS] = ts
        c[_k.C_FF] = self._ff
        c[_k.C_LO : _k.C_LO + 2] = self._lo
        c[_k.C_HI : _k.C_HI + 2] = self._hi
        c[_k.C_VMAX] = self._vmax
        c[_k.C_TR] = self._tr
        self._c = c
        self._st = np.zeros(_k.N_STATE)
        self._v = self._st[_k.V : _k.V + 2]  # views of the state
        self._u = self._st[_k.U : _k.U + 2]
        self.reset(v0)

    @property
    def gain(self) -> FloatArray:
        """The LQR gain K (2, 6), a copy."""
        return self._k.copy()

    @property
    def Ts(self) -> float:
        """Sample period (s)."""
        return self._ts

    @property
    def gravity_ff(self) -> float:
        """Amplitude of the pitch gravity feed-forward (V)."""
        return self._ff

    def reset(self, v0: tuple[float, float] = (0.0, 0.0)) -> None:
        """Set the integrator voltages (V, clamped to the integrator limit); hold output 0 V."""
        v = np.array(_pair(v0, "v0"))
        self._v[:] = np.clip(v, -self._vmax, self._vmax)
        self._u[:] = np.clip(0.0, self._lo, self._hi)

    def integrators_for(
        self, voltages: tuple[float, float], pitch_ref: float = 0.0
    ) -> tuple[float, float]:
        """Integrator voltages that make the output equal ``voltages`` at zero error and rates.

        Parameters
        ----------
        voltages : tuple of float
            Wanted ``(V_p, V_y)`` (V), e.g. the hover voltages.
        pitch_ref : float
            Pitch reference (rad) of the feed-forward.

        Returns
        -------
        tuple of float
            ``(v_p, v_y)`` for :meth:`reset` (before the clamp).
        """
        vp, vy = _pair(voltages, "voltages")
        return (vp - self._ff * math.cos(pitch_ref), vy)

    def step(
        self, reference: Sequence[float] | FloatArray, measurement: Sequence[float] | FloatArray
    ) -> FloatArray:
        """Run one sample.

        Parameters
        ----------
        reference : sequence of float, shape (2,)
            ``[pitch_ref, yaw_ref]`` (rad).
        measurement : sequence of float, shape (4,)
            ``[pitch, yaw, pitch_rate, yaw_rate]`` (rad, rad/s), e.g. a
            :class:`~evoctl.plants.sensors.Measurement`.

        Returns
        -------
        ndarray, shape (2,)
            ``[V_p, V_y]`` (V), finite and within the limits.
        """
        if len(measurement) < 4:
            raise ConfigError(
                "LQRI.step needs the four readings (pitch, yaw, pitch_rate, yaw_rate), "
                f"got {len(measurement)}"
            )
        u0, u1 = _k.lqri_step(
            self._st,
            self._c,
            float(reference[0]),
            float(reference[1]),
            float(measurement[0]),
            float(measurement[1]),
            float(measurement[2]),
            float(measurement[3]),
        )
        return np.array((u0, u1))

    def closed_loop_kernel(self) -> tuple[Callable[..., int], FloatArray, FloatArray]:
        """Return the compiled closed loop of this controller (:mod:`evoctl.plants.drive`).

        Returns
        -------
        tuple
            ``(kernel, config, state)``: :func:`evoctl.control._lqr_kernels.closed_loop_lqri`
            and this controller's arrays (the state is updated in place, as :meth:`step` does).
        """
        return _k.closed_loop_lqri, self._c, self._st

    def state(self) -> LQRIState:
        """Return a snapshot of the integrators and the last output."""
        return LQRIState(
            (float(self._v[0]), float(self._v[1])), (float(self._u[0]), float(self._u[1]))
        )

    def __repr__(self) -> str:
        return f"LQRI(gain={self._k.round(4).tolist()}, Ts={self._ts}, gravity_ff={self._ff:.4g})"


def quanser_lqri(params: HeliParams | None = None, Ts: float = 0.01) -> LQRI:
    """Build Quanser's baseline controller for a parameter set.

    The LQR gain of its linear model with the weights of ``d_heli_2d_lqr_i.m``, and the gravity
    feed-forward of its mass, arm and thrust constant.

    Parameters
    ----------
    params : HeliParams, optional
        Plant parameters; the ``quanser-2006`` preset by default.
    Ts : float
        Sample period (s).

    Returns
    -------
    LQRI
    """
    p = HeliParams() if params is None else params
    return LQRI(lqr_gain(from_params(p)), Ts, gravity_ff=gravity_ff_voltage(p))


__all__ = [
    "INTEGRATOR_LIMIT_V",
    "LQRI",
    "LQR_Q",
    "LQR_R",
    "RESET_TIME_S",
    "LQRIState",
    "care",
    "lqr_gain",
    "quanser_lqri",
]
