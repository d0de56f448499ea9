"""The Quanser 2 DOF helicopter: physical parameters and presets.

References
----------
Quanser, ``setup_heli_2d_configuration.m`` and ``HELI_2D_ABCD_eqns.m`` (2005-2006), as collected in
``shared/PLANT.md``; Patel, Deb, Modi, Shah, "Adaptive backstepping control scheme with integral
action for Quanser 2-DOF helicopter" (2017) for the Euler-Lagrange equations.
"""

from __future__ import annotations

from typing import NamedTuple

from evoctl.errors import ConfigError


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
}
"""Named parameter sets; ``quanser-2006`` is the default (PLANT.md)."""

DEFAULT_PRESET = "quanser-2006"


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
