"""Validation of a gain set before it may go live.

A tuned gain set replaces the running one only if every check passes:

1. finite gains within the search bounds;
2. stability on the model: the closed loop "zero-order-hold model + discrete PID" (linear, no
   saturation) has every pole inside the unit circle with a margin, ``max |z| <= pole_margin``
   (0.995 by default: at Ts = 0.01 s the slowest mode decays with a time constant of 2 s or
   faster);
3. the candidate did not diverge in the reference scenario (its ITAE is below
   :data:`~evoctl.control.closed_loop.DIVERGED`);
4. hysteresis: with gains already running, the candidate's ITAE must beat theirs by the fraction
   ``min_improvement`` (5 % by default), so that equally good gain sets do not chatter.

The result names every failed check, so that a supervisor can log why it kept the running gains.

References
----------
Morse, Mayne and Goodwin, "Applications of hysteresis switching in parameter adaptive control",
IEEE TAC 37(9), 1992 (epsilon-hysteresis switching); model-based checks before a controller goes
live (discrete closed-loop poles with a margin). Tan, Cheong and Peng, eq. 6-8 (the discrete
PID whose loop is checked).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from evoctl.control.closed_loop import DIVERGED, GENE_NAMES, check_population
from evoctl.errors import ConfigError
from evoctl.models.discretize import check_sample_time, discretize
from evoctl.models.linear import LinearModel, check_model

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ValidationConfig:
    """Thresholds of :func:`validate_candidate`.

    Parameters
    ----------
    pole_margin : float
        Largest allowed modulus of a closed-loop pole, in (0, 1].
    min_improvement : float
        Fraction by which a candidate's ITAE must beat the running gains' ITAE, in [0, 1).
    """

    pole_margin: float = 0.995
    min_improvement: float = 0.05

    def __post_init__(self) -> None:
        pm = self.pole_margin
        if isinstance(pm, bool) or not isinstance(pm, int | float) or not 0.0 < pm <= 1.0:
            raise ConfigError(f"pole_margin must be a number in (0, 1], got {pm!r}")
        mi = self.min_improvement
        if isinstance(mi, bool) or not isinstance(mi, int | float) or not 0.0 <= mi < 1.0:
            raise ConfigError(f"min_improvement must be a number in [0, 1), got {mi!r}")


DEFAULT_VALIDATION = ValidationConfig()
"""Default thresholds: ``max |z| <= 0.995`` and a 5 % improvement."""


@dataclass(frozen=True)
class Validation:
    """Outcome of :func:`validate_candidate`.

    Attributes
    ----------
    passed : bool
        True when the gain set may go live.
    reasons : tuple of str
        One message per failed check (empty when passed).
    max_pole_modulus : float
        Largest modulus of the closed-loop poles on the model (NaN for non-finite gains).
    itae : float
        The candidate's ITAE in the reference scenario.
    live_itae : float or None
        The running gains' ITAE, None when none run.
    improvement : float or None
        ``1 - itae / live_itae``, None without running gains.
    """

    passed: bool
    reasons: tuple[str, ...]
    max_pole_modulus: float
    itae: float
    live_itae: float | None
    improvement: float | None

    def as_dict(self) -> dict[str, object]:
        """Plain dict for JSON output (NaN as None)."""
        mp = self.max_pole_modulus
        return {
            "passed": self.passed,
            "reasons": list(self.reasons),
            "max_pole_modulus": mp if math.isfinite(mp) else None,
            "itae": self.itae,
            "live_itae": self.live_itae,
            "improvement": self.improvement,
        }


def closed_loop_matrix(
    gains: npt.ArrayLike,
    model: LinearModel,
    ts: float,
    tf: tuple[float, float] = (0.0, 0.0),
) -> FloatArray:
    """State matrix of the linear discrete closed loop (no saturation, reference 0).

    State: the plant's ``[theta, psi, theta_dot, psi_dot]``, then per axis the PID states that
    act on the output: the integral z (when ``kp ki != 0``), the previous error e(k-1) and, with
    a derivative filter, the filtered derivative.

    Parameters
    ----------
    gains : array_like, shape (6,)
        ``[kp_p, ki_p, kd_p, kp_y, ki_y, kd_y]`` (ideal form, eq. 6).
    model : LinearModel
    ts : float
        Sample period (s).
    tf : tuple of float
        Derivative filter time constants (pitch, yaw) (s), 0 for eq. 6.

    Returns
    -------
    ndarray, shape (n, n)
        With n between 6 and 10.

    References
    ----------
    Tan, Cheong and Peng, eq. 6-8; the filtered derivative of
    :func:`evoctl.control._kernels.pid_step`.
    """
    row = check_population(gains)
    if row.shape[0] != 1:
        raise ConfigError(f"gains must be one gain set (6,), got shape {row.shape}")
    g = row[0]
    ts = check_sample_time(ts)
    ad, bd = discretize(check_model(model), ts)
    # Index the PID states of each axis after the 4 plant states.
    blocks = []
    n = 4
    for axis in range(2):
        kp, ki, kd = g[3 * axis : 3 * axis + 3]
        has_z = kp * ki != 0.0
        has_f = tf[axis] > 0.0
        idx = {"z": -1, "e": n, "d": -1}
        n += 1
        if has_z:
            idx["z"] = n
            n += 1
        if has_f:
            idx["d"] = n
            n += 1
        blocks.append((kp, ki, kd, idx, float(tf[axis])))
    m = np.zeros((n, n))
    # u = K X (row per input), built from eq. 6: u = kp (e + ki z + kd d), e = -y.
    k_u = np.zeros((2, n))
    # Per axis rows for the PID states.
    for axis, (kp, ki, kd, idx, tfa) in enumerate(blocks):
        e_row = np.zeros(n)
        e_row[axis] = -1.0  # e(k) = 0 - y(k)
        raw = (e_row - _unit(n, idx["e"])) / ts  # (e(k) - e(k-1)) / T
        if idx["d"] >= 0:
            alpha = tfa / (tfa + ts)
            d_row = alpha * _unit(n, idx["d"]) + (1.0 - alpha) * raw
        else:
            d_row = raw
        u_row = kp * (e_row + kd * d_row)
        if idx["z"] >= 0:
            u_row = u_row + kp * ki * _unit(n, idx["z"])
            m[idx["z"]] = _unit(n, idx["z"]) + ts * e_row  # eq. 8
        m[idx["e"]] = e_row
        if idx["d"] >= 0:
            m[idx["d"]] = d_row
        k_u[axis] = u_row
    m[:4, :4] += ad
    m[:4] += bd @ k_u
    return m


def _unit(n: int, i: int) -> FloatArray:
    v = np.zeros(n)
    v[i] = 1.0
    return v


def max_pole_modulus(
    gains: npt.ArrayLike, model: LinearModel, ts: float, tf: tuple[float, float] = (0.0, 0.0)
) -> float:
    """Return the largest modulus of the poles of the linear discrete closed loop.

    The loop of :func:`closed_loop_matrix`; below 1 means asymptotically stable.
    """
    eig = np.linalg.eigvals(closed_loop_matrix(gains, model, ts, tf))
    return float(np.max(np.abs(eig)))


def validate_candidate(
    gains: npt.ArrayLike,
    itae: float,
    model: LinearModel,
    *,
    ts: float,
    bounds: npt.ArrayLike,
    tf: tuple[float, float] = (0.0, 0.0),
    live_itae: float | None = None,
    config: ValidationConfig = DEFAULT_VALIDATION,
) -> Validation:
    """Decide whether a tuned gain set may go live (module docstring).

    Parameters
    ----------
    gains : array_like, shape (6,)
        Candidate ``[kp_p, ki_p, kd_p, kp_y, ki_y, kd_y]``.
    itae : float
        The candidate's ITAE in the reference scenario (as :func:`~evoctl.control.itae`).
    model : LinearModel
        The model the candidate was tuned on.
    ts : float
        Sample period (s).
    bounds : array_like, shape (6, 2)
        Search bounds ``(low, high)`` per gain.
    tf : tuple of float
        Derivative filter time constants of the PID that would run the gains (s).
    live_itae : float, optional
        ITAE of the running gains on the same model and scenario; None when none run.
    config : ValidationConfig
        Thresholds.

    Returns
    -------
    Validation
    """
    if not isinstance(config, ValidationConfig):
        raise ConfigError(f"config must be a ValidationConfig, got {type(config).__name__}")
    g = np.asarray(gains, dtype=np.float64).reshape(-1)
    b = np.asarray(bounds, dtype=np.float64)
    if g.shape != (6,) or b.shape != (6, 2):
        raise ConfigError(f"gains must have shape (6,) and bounds (6, 2), got {g.shape}, {b.shape}")
    reasons: list[str] = []
    pole = float("nan")
    if not np.all(np.isfinite(g)):
        reasons.append("gains are not all finite")
    else:
        outside = [GENE_NAMES[i] for i in range(6) if not b[i, 0] <= g[i] <= b[i, 1]]
        if outside:
            reasons.append(f"gains outside the bounds: {', '.join(outside)}")
        pole = max_pole_modulus(g, model, ts, tf)
        if not pole <= config.pole_margin:
            reasons.append(
                f"closed-loop pole modulus {pole:.6f} exceeds the margin {config.pole_margin}"
            )
    itae = float(itae)
    if not (math.isfinite(itae) and itae < DIVERGED):
        reasons.append("the candidate diverged in the reference scenario")
    improvement: float | None = None
    if live_itae is not None:
        live = float(live_itae)
        improvement = 1.0 - itae / live if live > 0.0 and math.isfinite(live) else float("inf")
        if not improvement >= config.min_improvement:
            reasons.append(
                f"ITAE {itae:.6g} does not beat the running gains' {live:.6g} by "
                f"{100 * config.min_improvement:g} % (improvement {100 * improvement:.2f} %)"
            )
    return Validation(
        passed=not reasons,
        reasons=tuple(reasons),
        max_pole_modulus=pole,
        itae=itae,
        live_itae=None if live_itae is None else float(live_itae),
        improvement=improvement,
    )


__all__ = [
    "DEFAULT_VALIDATION",
    "Validation",
    "ValidationConfig",
    "closed_loop_matrix",
    "max_pole_modulus",
    "validate_candidate",
]
