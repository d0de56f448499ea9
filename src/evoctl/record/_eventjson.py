"""One event line of ``events.jsonl``: ``json.dumps`` text, with float vectors written faster.

An identification instance's event carries the fitness histories of its genetic loops (about
55 floats), and the standard encoder spends most of an event's time on ``float.__repr__``.
orjson writes the same shortest round-trip digits about ten times faster, and for finite
magnitudes in ``[1e-4, 1e16)`` (and zero) the same characters as ``repr``; outside that range
it writes exponents differently (``1e-5`` against ``1e-05``). So a float64 vector whose values
all lie in that range is written by orjson (with the standard encoder's ``", "`` separator),
any other by the standard encoder: the line is byte for byte ``json.dumps(obj,
default=...)``'s. If the installed orjson writes the probe values below differently, every
value goes through the standard encoder.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np
import orjson

__all__ = ["event_line"]

_LOW, _HIGH = 1e-4, 1e16
"""Magnitudes for which orjson's text of a float is ``repr``'s (zero as well)."""

_PROBES = [0.0, -0.0, 1.0, -2.5, 0.1, 1e-4, 1.0000000000000002e-4, 0.00012345678901234567,
           123.456, 1e15, 9999999999999998.0, 2.0**53, 1 / 3, -7.77e-3, 4.35e11]  # fmt: skip


def _orjson_matches() -> bool:
    """Whether the installed orjson writes the probe values as ``json.dumps`` does."""
    return bool(orjson.dumps(_PROBES).decode().replace(",", ", ") == json.dumps(_PROBES))


_FAST = _orjson_matches()


def _vector_text(values: list[float]) -> str | None:
    """Return orjson's text of a list of floats if it is ``json.dumps``'s, else None."""
    for x in values:
        m = abs(x)
        if not (m == 0.0 or _LOW <= m < _HIGH):  # NaN fails too
            return None
    return str(orjson.dumps(values).decode().replace(",", ", "))


def event_line(obj: dict[str, Any], default: Callable[[Any], Any]) -> str:
    """Return ``json.dumps(obj, default=default)`` and a newline, float64 vectors by orjson.

    Parameters
    ----------
    obj : dict
        The event (JSON types; numpy values are handed to ``default``).
    default : callable
        The standard encoder's ``default``: it must turn a 1-d float64 ndarray into
        ``ndarray.tolist()`` (the text this function writes for it).
    """
    if not _FAST:
        return json.dumps(obj, default=default) + "\n"
    texts: list[str] = []

    def vectors_first(o: Any) -> Any:
        if isinstance(o, np.ndarray) and o.dtype == np.float64 and o.ndim == 1:
            text = _vector_text(o.tolist())
            if text is not None:  # a placeholder, replaced by the vector's text below
                texts.append(text)
                return f"\0{len(texts) - 1}\0"
        return default(o)

    line = json.dumps(obj, default=vectors_first)
    for i, text in enumerate(texts):
        mark = f'"\\u0000{i}\\u0000"'
        if line.count(mark) != 1:  # a string of the event holds this mark itself
            return json.dumps(obj, default=default) + "\n"
        line = line.replace(mark, text, 1)
    return line + "\n"
