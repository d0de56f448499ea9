"""Read and write the linear model JSON file (docs/file-formats.md, "Linear model").

The file is one JSON object::

    {"structure": "paper", "k11": 2.3613, "k12": 0.07871, "k21": 0.24015, "k22": 0.78955,
     "a_p": 9.2602, "a_y": 3.4872, "Ts": 0.01}

``structure`` is a name of :data:`evoctl.models.structures.STRUCTURES`; the six model values are
finite numbers; ``Ts`` (s) is the sample time the model is meant for. Other keys are allowed and
ignored on reading, so that files can carry extra information compatibly.

Reading also checks that the model is physically possible for the rig, because a controller is
tuned on it (:data:`PHYSICAL_RANGES`): the direct input gains ``k11``, ``k22`` and the damping
rates ``a_p``, ``a_y`` are positive (a thrust that pushes the wrong way or an undamped axis is
not the helicopter, and tuning on it gives positive feedback), the cross gains ``k12``, ``k21``
are finite of either sign, and ``Ts`` lies in [:data:`TS_MIN`, :data:`TS_MAX`] s. A file that
breaks a range is refused with a message naming the field.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

from evoctl._atomic import write_text_atomic
from evoctl.errors import ConfigError, DataFileError
from evoctl.models.discretize import check_sample_time
from evoctl.models.linear import LinearModel, check_model
from evoctl.models.structures import STRUCTURES

TS_MIN = 1.0e-4
"""Smallest sample time (s) a model file may give: 10 kHz, beyond any rig's loop rate."""

TS_MAX = 1.0
"""Largest sample time (s) a model file may give: the rig's pitch pole (a_p about 9 1/s) asks
for far faster sampling; at 1 s a discrete PID cannot hold the helicopter."""

PHYSICAL_RANGES: dict[str, str] = {
    "k11": "> 0",
    "k12": "finite",
    "k21": "finite",
    "k22": "> 0",
    "a_p": "> 0",
    "a_y": "> 0",
    "Ts": f"in [{TS_MIN:g}, {TS_MAX:g}] s",
}
"""What reading a model file requires of each value (module docstring)."""


class ModelRecord(NamedTuple):
    """The content of a linear model file."""

    structure: str
    """Name of the structure that produced the model, a key of ``STRUCTURES``."""
    model: LinearModel
    """The model's six values."""
    Ts: float
    """Sample time (s) the model was identified at or is meant for."""


def model_to_dict(record: ModelRecord) -> dict[str, Any]:
    """Return the JSON object of a model file, keys in the documented order.

    Parameters
    ----------
    record : ModelRecord

    Returns
    -------
    dict
        ``{"structure", "k11", "k12", "k21", "k22", "a_p", "a_y", "Ts"}``.

    Raises
    ------
    ConfigError
        For an unknown structure, a model value that is not finite, or a bad sample time.
    """
    if record.structure not in STRUCTURES:
        raise ConfigError(
            f"unknown model structure {record.structure!r}; allowed: {sorted(STRUCTURES)}"
        )
    model = check_model(record.model)
    ts = check_sample_time(record.Ts)
    return {"structure": record.structure, **model._asdict(), "Ts": ts}


def _number(data: Mapping[str, Any], field: str, source: str, allowed: str) -> float:
    if field not in data:
        raise DataFileError(f"{source}: missing field {field!r} ({allowed})")
    value = data[field]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DataFileError(f"{source}: field {field!r} must be {allowed}, got {value!r}")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond the float range
        number = math.inf
    if not math.isfinite(number):
        raise DataFileError(f"{source}: field {field!r} must be {allowed}, got {value!r}")
    return number


def model_from_dict(data: Any, *, source: str = "linear model") -> ModelRecord:
    """Check a decoded JSON object and return its :class:`ModelRecord`.

    Parameters
    ----------
    data : Any
        The decoded JSON value; it must be an object with the fields of docs/file-formats.md.
    source : str, optional
        Name of the origin (e.g. the file path) for error messages.

    Returns
    -------
    ModelRecord

    Raises
    ------
    DataFileError
        Naming the field and its allowed values, for a missing or bad field.
    """
    if not isinstance(data, Mapping):
        raise DataFileError(
            f"{source}: a linear model must be a JSON object with fields "
            f"['structure', {', '.join(repr(f) for f in LinearModel._fields)}, 'Ts'], "
            f"got {type(data).__name__}"
        )
    allowed = sorted(STRUCTURES)
    if "structure" not in data:
        raise DataFileError(f"{source}: missing field 'structure' (one of {allowed})")
    structure = data["structure"]
    if not isinstance(structure, str) or structure not in STRUCTURES:
        raise DataFileError(
            f"{source}: field 'structure' must be one of {allowed}, got {structure!r}"
        )
    values = [_number(data, f, source, "a finite number") for f in LinearModel._fields]
    ts = _number(data, "Ts", source, f"a finite number of seconds {PHYSICAL_RANGES['Ts']}")
    record = ModelRecord(structure=structure, model=LinearModel(*values), Ts=ts)
    check_physical(record, source=source)
    return record


def check_physical(record: ModelRecord, *, source: str = "linear model") -> ModelRecord:
    """Return ``record`` if its values are physically possible (:data:`PHYSICAL_RANGES`), or raise.

    Parameters
    ----------
    record : ModelRecord
        A model with finite values.
    source : str, optional
        Name of the origin for the message.

    Returns
    -------
    ModelRecord
        ``record`` itself.

    Raises
    ------
    DataFileError
        Naming the first field out of its range, the range and the value.
    """
    values = {**record.model._asdict(), "Ts": record.Ts}
    for name, value in values.items():
        rule = PHYSICAL_RANGES[name]
        bad = not math.isfinite(value)
        if rule == "> 0":
            bad = bad or not value > 0.0
        elif name == "Ts":
            bad = bad or not TS_MIN <= value <= TS_MAX
        if bad:
            why = {
                "k11": "the pitch thrust gain must be positive",
                "k22": "the yaw torque gain must be positive",
                "a_p": "the pitch damping rate must be positive",
                "a_y": "the yaw damping rate must be positive",
            }.get(name, "out of range")
            raise DataFileError(
                f"{source}: field {name!r} must be {rule}, got {value!r} ({why}; a controller "
                f"tuned on this model could not hold the helicopter)"
            )
    return record


def read_model(path: str | os.PathLike[str]) -> ModelRecord:
    """Read a linear model JSON file.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    ModelRecord

    Raises
    ------
    DataFileError
        If the file cannot be read, is not JSON, or a field is missing or bad.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise DataFileError(f"{p}: cannot read the linear model file: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise DataFileError(f"{p}: a linear model file must be UTF-8 JSON text") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataFileError(
            f"{p}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})"
        ) from None
    except RecursionError:  # nesting deeper than the decoder's stack
        raise DataFileError(f"{p}: JSON nested too deeply for a linear model file") from None
    return model_from_dict(data, source=str(p))


def write_model(path: str | os.PathLike[str], record: ModelRecord) -> None:
    """Write a linear model JSON file, atomically (a failed write leaves no partial file).

    Parameters
    ----------
    path : str or path-like
    record : ModelRecord

    Raises
    ------
    ConfigError
        If ``record`` holds an unknown structure or a bad value (nothing is written).
    DataFileError
        If the file cannot be written.
    """
    data = model_to_dict(record)
    p = Path(path)
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    try:
        write_text_atomic(p, text)
    except OSError as exc:
        raise DataFileError(f"{p}: cannot write the linear model file: {exc.strerror}") from None


__all__ = [
    "PHYSICAL_RANGES",
    "TS_MAX",
    "TS_MIN",
    "ModelRecord",
    "check_physical",
    "model_from_dict",
    "model_to_dict",
    "read_model",
    "write_model",
]
