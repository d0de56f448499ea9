"""Option and path checks shared by the commands: refuse before any compute or output.

Each check raises :class:`~evoctl.errors.ConfigError` with a message that names the option and
says what is allowed; the command line turns it into one line on stderr and exit code 2.

The documented bounds:

- seeds: integers in [0, 2^64 - 1] (:data:`MAX_SEED`);
- durations: finite, > 0 and at most :data:`MAX_DURATION` (10^6 s, 11.6 days, as a scenario);
- output files: the directory they go into exists, and they are not a directory;
- output directories: not an existing file, their parent exists, and (for a new run) empty if
  they exist;
- input files: exist and are regular files.
"""

from __future__ import annotations

import math
from pathlib import Path

from evoctl.errors import ConfigError

__all__ = [
    "MAX_DURATION",
    "MAX_SEED",
    "check_input_file",
    "check_number",
    "check_output_dir",
    "check_output_file",
    "check_seed",
]

MAX_SEED = 2**64 - 1
"""Largest seed accepted."""
MAX_DURATION = 1e6
"""Longest run or service time accepted (s)."""


def check_seed(seed: int, name: str = "--seed") -> int:
    """Return ``seed`` if it is an integer in [0, :data:`MAX_SEED`]."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise ConfigError(f"{name} must be an integer in [0, 2^64 - 1], got {seed!r}")
    return seed


def check_number(
    value: float,
    name: str,
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    unit: str = "",
) -> float:
    """Return ``value`` if it is finite and within ``[lo, hi]`` (``(lo, hi]`` if ``lo_open``)."""
    u = f" {unit}" if unit else ""
    interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]{u}"
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{name} must be a finite number in {interval}, got {value!r}")
    if not (lo < value if lo_open else lo <= value) or value > hi:
        raise ConfigError(f"{name} must be in {interval}, got {value!r}")
    return float(value)


def check_input_file(path: str | Path, name: str) -> Path:
    """Return ``path`` if it names an existing regular file."""
    p = Path(path)
    if not str(path):
        raise ConfigError(f"{name}: give a file name")
    if not p.exists():
        raise ConfigError(f"{name} {str(path)!r}: no such file")
    if not p.is_file():
        raise ConfigError(f"{name} {str(path)!r}: not a regular file")
    return p


def check_output_file(path: str | Path, name: str) -> Path:
    """Return ``path`` if a file can be written there: its directory exists, it is no directory."""
    p = Path(path)
    if not str(path):
        raise ConfigError(f"{name}: give a file name")
    if p.is_dir():
        raise ConfigError(f"{name} {str(path)!r} is a directory; give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"{name} {str(path)!r}: directory {str(parent)!r} does not exist")
    return p


def check_output_dir(path: str | Path, name: str, *, empty: bool = True) -> Path:
    """Return ``path`` if a directory can be made there.

    It must not be a file, its parent must exist, and (with ``empty``) it must be empty if it
    exists.
    """
    p = Path(path)
    if not str(path):
        raise ConfigError(f"{name}: give a directory name")
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{name} {str(path)!r} is a file; give a directory")
    if empty and p.is_dir() and any(p.iterdir()):
        raise ConfigError(f"{name} {str(path)!r} exists and is not empty")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"{name} {str(path)!r}: directory {str(parent)!r} does not exist")
    return p
