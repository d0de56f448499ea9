"""Sensors of the 2 DOF helicopter: encoders, measurement noise and Quanser's velocity estimate.

The rig measures pitch and yaw with incremental optical encoders (4096 and 8192 counts per
revolution in quadrature) and estimates the rates with a second-order derivative filter

    H(s) = wc^2 s / (s^2 + 2 zeta wc s + wc^2),   wc = 2 pi 20 rad/s,  zeta = 0.85.

Here the filter is discretised with the bilinear (Tustin) transform at the sample period: it keeps
H(s) ~ s near zero frequency, so a constant rate is estimated without bias even at Ts = 0.01 s
(a zero-order-hold discretisation under-reads a ramp by about (wc Ts)^2 / 12, 13 % there).

The encoder model counts whole increments from a reference angle, the angle at reset, as the
rig's software sets the pitch encoder to the rest angle at start-up; optional zero-mean Gaussian
noise is added after quantisation (electrical and vibration noise of the measurement).

References
----------
Quanser, ``setup_heli_2d_configuration.m`` (encoder resolutions, ``K_EC_P``, ``K_EC_Y``) and
``setup_lab_heli_2d.m`` (velocity filter ``wcf``, ``zetaf``), 2005-2006; docs/plant.md, "Signals and
conventions".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError
from evoctl.plants import _kernels

FloatArray = npt.NDArray[np.float64]

PITCH_COUNTS_PER_REV = 4096
"""Pitch encoder resolution (counts/rev): 0.0879 deg per count."""
YAW_COUNTS_PER_REV = 8192
"""Yaw encoder resolution (counts/rev): 0.0439 deg per count."""
VELOCITY_FILTER_HZ = 20.0
"""Natural frequency of Quanser's velocity filter, wc / (2 pi) (Hz)."""
VELOCITY_FILTER_ZETA = 0.85
"""Damping ratio of Quanser's velocity filter."""


class Measurement(NamedTuple):
    """One sensor reading of the helicopter (rad, rad/s)."""

    pitch: float
    """Measured pitch angle (rad, nose up positive)."""
    yaw: float
    """Measured yaw angle (rad)."""
    pitch_rate: float
    """Velocity estimate of the pitch rate (rad/s)."""
    yaw_rate: float
    """Velocity estimate of the yaw rate (rad/s)."""


@dataclass(frozen=True)
class SensorConfig:
    """Which sensor effects the simulated helicopter applies to its readings.

    Parameters
    ----------
    quantize : bool
        Encoder quantisation on (True) or exact angles (False).
    pitch_counts, yaw_counts : int
        Encoder resolutions in counts per revolution.
    noise_std : tuple of float
        Standard deviations (rad) of the Gaussian noise added to the pitch and yaw readings;
        ``(0.0, 0.0)`` for none. Noise needs a random generator in the simulator.
    velocity_hz : float
        Natural frequency wc / (2 pi) of the velocity filter (Hz).
    velocity_zeta : float
        Damping ratio of the velocity filter.
    """

    quantize: bool = True
    pitch_counts: int = PITCH_COUNTS_PER_REV
    yaw_counts: int = YAW_COUNTS_PER_REV
    noise_std: tuple[float, float] = (0.0, 0.0)
    velocity_hz: float = VELOCITY_FILTER_HZ
    velocity_zeta: float = VELOCITY_FILTER_ZETA

    def __post_init__(self) -> None:
        if not isinstance(self.quantize, bool):
            raise ConfigError(f"sensor quantize must be True or False, got {self.quantize!r}")
        for name in ("pitch_counts", "yaw_counts"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ConfigError(f"sensor {name} must be a positive integer, got {value!r}")
        noise = tuple(self.noise_std)
        if len(noise) != 2 or not all(
            isinstance(v, int | float) and math.isfinite(v) and v >= 0.0 for v in noise
        ):
            raise ConfigError(
                "sensor noise_std must be two finite standard deviations >= 0 (rad), "
                f"got {self.noise_std!r}"
            )
        object.__setattr__(self, "noise_std", (float(noise[0]), float(noise[1])))
        for name in ("velocity_hz", "velocity_zeta"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0.0:
                raise ConfigError(f"sensor {name} must be a finite number > 0, got {value!r}")

    @property
    def resolutions(self) -> tuple[float, float]:
        """Encoder resolutions (rad per count) of pitch and yaw; zeros without quantisation."""
        if not self.quantize:
            return 0.0, 0.0
        return 2.0 * math.pi / self.pitch_counts, 2.0 * math.pi / self.yaw_counts

    @property
    def has_noise(self) -> bool:
        """Whether the readings carry random noise (and so need a generator)."""
        return self.noise_std[0] > 0.0 or self.noise_std[1] > 0.0


IDEAL_SENSORS = SensorConfig(quantize=False)
"""Exact angles, no noise; the rates are still Quanser's filtered estimates."""
ENCODER_SENSORS = SensorConfig()
"""The rig's encoders (quantisation on), no noise: the simulator's default."""


def velocity_filter_coefficients(
    ts: float, velocity_hz: float = VELOCITY_FILTER_HZ, zeta: float = VELOCITY_FILTER_ZETA
) -> tuple[FloatArray, FloatArray]:
    """Discrete coefficients of Quanser's velocity filter at the sample period ``ts``.

    Parameters
    ----------
    ts : float
        Sample period (s), > 0.
    velocity_hz : float
        Natural frequency wc / (2 pi) (Hz).
    zeta : float
        Damping ratio.

    Returns
    -------
    b : ndarray, shape (3,)
        Numerator of ``H(z)`` in powers of ``z^-1``.
    a : ndarray, shape (3,)
        Denominator, ``a[0] = 1``.

    References
    ----------
    Quanser, ``setup_lab_heli_2d.m`` (``wcf = 2 pi 20``, ``zetaf = 0.85``); the bilinear (Tustin)
    transform ``s = K (1 - z^-1) / (1 + z^-1)``, ``K = 2 / ts``, in closed form (equal to
    ``scipy.signal.cont2discrete(..., method="bilinear")``, which the tests check).
    """
    if not (isinstance(ts, int | float) and math.isfinite(ts) and ts > 0.0):
        raise ConfigError(f"sample period ts must be a finite number > 0 (s), got {ts!r}")
    wc = 2.0 * math.pi * velocity_hz
    k = 2.0 / float(ts)
    b = np.array([wc * wc * k, 0.0, -wc * wc * k])
    a = np.array(
        [
            k * k + 2.0 * zeta * wc * k + wc * wc,
            2.0 * (wc * wc - k * k),
            k * k - 2.0 * zeta * wc * k + wc * wc,
        ]
    )
    return b / a[0], a / a[0]


def filter_coefficient_array(ts: float, config: SensorConfig) -> FloatArray:
    """Velocity filter of ``config`` at ``ts`` packed for the kernels: ``[b0, b1, b2, a1, a2]``."""
    b, a = velocity_filter_coefficients(ts, config.velocity_hz, config.velocity_zeta)
    return np.array([b[0], b[1], b[2], a[1], a[2]])


def quantize(angles: npt.ArrayLike, ref: float, counts_per_rev: int) -> FloatArray:
    """Quantise ``angles`` like an encoder: whole counts from the reference angle ``ref``.

    Parameters
    ----------
    angles : array_like, shape (n,)
        True angles (rad).
    ref : float
        Angle at which the encoder count was zeroed (rad).
    counts_per_rev : int
        Encoder resolution (counts/rev).

    Returns
    -------
    ndarray, shape (n,)
        ``ref + res floor((angle - ref) / res)`` with ``res = 2 pi / counts_per_rev`` (rad).
    """
    x = np.array(angles, dtype=np.float64)  # a writeable copy: one compiled kernel type
    if x.ndim != 1:
        raise ConfigError(f"angles must be a 1-D array, got shape {x.shape}")
    if isinstance(counts_per_rev, bool) or int(counts_per_rev) != counts_per_rev:
        raise ConfigError(f"counts_per_rev must be a positive integer, got {counts_per_rev!r}")
    if counts_per_rev < 1:
        raise ConfigError(f"counts_per_rev must be a positive integer, got {counts_per_rev!r}")
    out = np.empty_like(x)
    _kernels.quantize_array(x, float(ref), 2.0 * math.pi / int(counts_per_rev), out)
    return out


def measure_angles(
    states: npt.ArrayLike,
    config: SensorConfig,
    rng: np.random.Generator | None = None,
    ref: tuple[float, float] | None = None,
) -> FloatArray:
    """Measured pitch and yaw of a state trajectory (batch form of the simulator's sensors).

    Parameters
    ----------
    states : array_like, shape (n, 4) or (n, 2)
        True ``[theta, psi, ...]`` at the sample times (rad).
    config : SensorConfig
        Sensor effects to apply.
    rng : numpy.random.Generator, optional
        Source of the noise; required when ``config`` has noise.
    ref : tuple of float, optional
        Encoder reference angles (rad); default the first sample, where the encoders are zeroed.

    Returns
    -------
    ndarray, shape (n, 2)
        Measured ``[pitch, yaw]`` (rad).
    """
    x = np.asarray(states, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] < 2 or x.shape[0] < 1:
        raise ConfigError(f"states must have shape (n, 4) or (n, 2), got {x.shape}")
    if config.has_noise and rng is None:
        raise ConfigError("sensor noise needs a random generator: pass rng")
    ref_p, ref_y = (float(x[0, 0]), float(x[0, 1])) if ref is None else ref
    out = np.array(x[:, :2], dtype=np.float64)
    if config.quantize:
        out[:, 0] = quantize(x[:, 0], ref_p, config.pitch_counts)
        out[:, 1] = quantize(x[:, 1], ref_y, config.yaw_counts)
    if config.has_noise:
        assert rng is not None
        out += rng.standard_normal(out.shape) * np.asarray(config.noise_std)
    return out


def estimate_velocity(angles: npt.ArrayLike, ts: float, config: SensorConfig) -> FloatArray:
    """Quanser's velocity estimate of sampled angles, starting at rest at the first sample.

    Parameters
    ----------
    angles : array_like, shape (n, k)
        Measured angles at a uniform sample period (rad), time-major.
    ts : float
        Sample period (s).
    config : SensorConfig
        Supplies the filter's natural frequency and damping.

    Returns
    -------
    ndarray, shape (n, k)
        Rate estimates (rad/s).
    """
    x = np.asarray(angles, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 1:
        raise ConfigError(f"angles must have shape (n, k), got {x.shape}")
    b, a = velocity_filter_coefficients(ts, config.velocity_hz, config.velocity_zeta)
    from scipy import signal  # offline use only: keeps scipy.signal out of the plant's import

    return np.asarray(signal.lfilter(b, a, x - x[0], axis=0), dtype=np.float64)


__all__ = [
    "ENCODER_SENSORS",
    "IDEAL_SENSORS",
    "PITCH_COUNTS_PER_REV",
    "VELOCITY_FILTER_HZ",
    "VELOCITY_FILTER_ZETA",
    "YAW_COUNTS_PER_REV",
    "Measurement",
    "SensorConfig",
    "estimate_velocity",
    "filter_coefficient_array",
    "measure_angles",
    "quantize",
    "velocity_filter_coefficients",
]
