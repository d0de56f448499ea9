"""Read and write the PID gains JSON file (docs/file-formats.md).

Format: ``{"form": "ideal", "pitch": {"kp", "ki", "kd"}, "yaw": {"kp", "ki", "kd"},
"validated": true}`` with the gains of the paper's eq. 6,
``u = kp (e + ki z + kd (e(k) - e(k-1)) / T)``. Unknown keys are ignored on reading, so that files
written by later versions with extra fields still load.

``validated`` (a compatible extension) says whether the gains passed the go-live validation when
they were written; ``false`` only for gains that ``evoctl tune --force`` wrote although their
validation failed. A file without the key (written before it existed) counts as validated:
:func:`gains_validated` reads it.

References
----------
Tan, Cheong and Peng, "A Genetic Approach for Real-Time Identification and Control of a Helicopter
System", eq. 6.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from evoctl._atomic import write_text_atomic
from evoctl.control.pid import DecoupledGains, PIDGains, validate_gains
from evoctl.errors import ConfigError, DataFileError

FORM = "ideal"
"""The only gains form: the ideal form of eq. 6."""

_AXES = ("pitch", "yaw")


def gains_from_dict(obj: Any) -> DecoupledGains:
    """Parse the decoded JSON object of a gains file.

    Parameters
    ----------
    obj : Any
        The decoded JSON value.

    Returns
    -------
    DecoupledGains

    Raises
    ------
    DataFileError
        Naming the offending field (``form``, ``pitch.kp`` and so on) and what is allowed.
    """
    if not isinstance(obj, dict):
        raise DataFileError(f"gains file must hold a JSON object, got {type(obj).__name__}")
    if "form" not in obj:
        raise DataFileError(f"gains file: missing field 'form' (allowed: {FORM!r})")
    if obj["form"] != FORM:
        raise DataFileError(f"gains file: field 'form' must be {FORM!r}, got {obj['form']!r}")
    axes: list[PIDGains] = []
    for axis in _AXES:
        if axis not in obj:
            raise DataFileError(f"gains file: missing field {axis!r} (an object with kp, ki, kd)")
        sub = obj[axis]
        if not isinstance(sub, dict):
            raise DataFileError(
                f"gains file: field {axis!r} must be an object with kp, ki, kd, "
                f"got {type(sub).__name__}"
            )
        values: list[float] = []
        for name in PIDGains._fields:
            if name not in sub:
                raise DataFileError(f"gains file: missing field '{axis}.{name}'")
            value = sub[name]
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise DataFileError(
                    f"gains file: field '{axis}.{name}' must be a finite number, got {value!r}"
                )
            if not math.isfinite(value):
                raise DataFileError(
                    f"gains file: field '{axis}.{name}' must be a finite number, got {value!r}"
                )
            values.append(float(value))
        axes.append(PIDGains(*values))
    return DecoupledGains(axes[0], axes[1])


def gains_validated(obj: Any) -> bool:
    """Return whether the decoded gains file ``obj`` is marked validated (True without the key).

    Parameters
    ----------
    obj : Any
        The decoded JSON object of a gains file.

    Raises
    ------
    DataFileError
        If ``validated`` is present but not a boolean.
    """
    if not isinstance(obj, dict) or "validated" not in obj:
        return True
    value = obj["validated"]
    if not isinstance(value, bool):
        raise DataFileError(f"gains file: field 'validated' must be true or false, got {value!r}")
    return value


def gains_to_dict(gains: DecoupledGains, *, validated: bool | None = None) -> dict[str, Any]:
    """Return the JSON object of a gains file for ``gains``.

    Parameters
    ----------
    gains : DecoupledGains
        Finite gains.
    validated : bool or None
        Value of the ``validated`` key; None leaves the key out.

    Returns
    -------
    dict
        ``{"form": "ideal", "pitch": {...}, "yaw": {...}}``.

    Raises
    ------
    ConfigError
        If a gain is not finite.
    """
    if not isinstance(gains, DecoupledGains):
        raise ConfigError(f"gains must be DecoupledGains(pitch, yaw), got {type(gains).__name__}")
    out: dict[str, Any] = {"form": FORM}
    for axis, g in zip(_AXES, gains, strict=True):
        out[axis] = validate_gains(g, axis)._asdict()
    if validated is not None:
        out["validated"] = bool(validated)
    return out


def read_gains(path: str | os.PathLike[str]) -> DecoupledGains:
    """Read a PID gains JSON file.

    Parameters
    ----------
    path : str or os.PathLike
        File to read.

    Returns
    -------
    DecoupledGains

    Raises
    ------
    DataFileError
        If the file cannot be read, is not JSON, or a field is missing or invalid.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise DataFileError(f"cannot read gains file {str(p)!r}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise DataFileError(f"gains file {str(p)!r} must be UTF-8 JSON text") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataFileError(f"gains file {str(p)!r} is not valid JSON: {exc}") from None
    except RecursionError:  # nesting deeper than the decoder's stack
        raise DataFileError(f"gains file {str(p)!r}: JSON nested too deeply") from None
    return gains_from_dict(obj)


def write_gains(
    path: str | os.PathLike[str], gains: DecoupledGains, *, validated: bool = True
) -> None:
    """Write a PID gains JSON file atomically (a reader never sees a half-written file).

    Parameters
    ----------
    path : str or os.PathLike
        File to write (replaced if present).
    gains : DecoupledGains
        Finite gains.
    validated : bool
        Whether the gains passed their validation (the file's ``validated`` key).

    Raises
    ------
    DataFileError
        If the file cannot be written (nothing is left behind).
    """
    text = json.dumps(gains_to_dict(gains, validated=validated), indent=2) + "\n"
    p = Path(path)
    try:
        write_text_atomic(p, text)
    except OSError as exc:
        raise DataFileError(f"{p}: cannot write the gains file: {exc.strerror}") from None


__all__ = [
    "FORM",
    "gains_from_dict",
    "gains_to_dict",
    "gains_validated",
    "read_gains",
    "write_gains",
]
