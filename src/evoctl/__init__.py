"""evoctl: real-time genetic identification and adaptive control of a 2 DOF helicopter.

The dual-stage genetic strategy of Tan, Cheong and Peng: a genetic identification loop evolves a
linear model of the plant from live data, a genetic control-tuning loop evolves decoupled PID gains
on that model, and a supervisor decides when either runs and which gains go live.

The names here are the stable public API; the subpackages hold the rest (``evoctl.ga``,
``evoctl.ident``, ``evoctl.control``, ``evoctl.models``, ``evoctl.plants``, ``evoctl.io``,
``evoctl.runtime``, ``evoctl.record``, ``evoctl.report``). They are imported on first use, so
that ``import evoctl`` (and the command line's start) stays quick.
"""

from __future__ import annotations

import importlib
from typing import Any

_PUBLIC = {
    "ConfigError": "evoctl.errors",
    "DataFileError": "evoctl.errors",
    "EvoctlError": "evoctl.errors",
    "PlantIOError": "evoctl.errors",
    "GeneticAlgorithm": "evoctl.ga",
    "evolve": "evoctl.ga",
    "identify": "evoctl.ident",
    "DecoupledGains": "evoctl.control",
    "DecoupledPID": "evoctl.control",
    "PIDGains": "evoctl.control",
    "tune": "evoctl.control",
    "LinearModel": "evoctl.models",
    "from_params": "evoctl.models",
    "Heli2DOF": "evoctl.plants.heli2dof",
    "HeliParams": "evoctl.plants.heli2dof",
    "get_params": "evoctl.plants.heli2dof",
    "read_run": "evoctl.record",
    "RunOptions": "evoctl.runtime.run",
    "run_experiment": "evoctl.runtime.run",
    "load_scenario": "evoctl.runtime.scenario",
}

__all__ = sorted([*_PUBLIC, "__version__"])


def _version() -> str:
    # importlib.metadata scans the path for the distribution: tens of milliseconds, paid only
    # by those who ask (the run's meta.json, --version), not by every start of the CLI.
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("evoctl")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "0+unknown"


def __getattr__(name: str) -> Any:
    """Import a public name from its module on first use (PEP 562)."""
    if name == "__version__":
        value = _version()
        globals()[name] = value
        return value
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'evoctl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC) | {"__version__"})
