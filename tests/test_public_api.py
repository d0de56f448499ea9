"""The top-level public API is pinned: a change to it is a decision, not an accident."""

from __future__ import annotations

import inspect

import evoctl

PUBLIC = {
    "ConfigError",
    "DataFileError",
    "DecoupledGains",
    "DecoupledPID",
    "EvoctlError",
    "GeneticAlgorithm",
    "Heli2DOF",
    "HeliParams",
    "LinearModel",
    "PIDGains",
    "PlantIOError",
    "RunOptions",
    "__version__",
    "evolve",
    "from_params",
    "get_params",
    "identify",
    "load_scenario",
    "read_run",
    "run_experiment",
    "tune",
}


def test_all_is_pinned_and_importable():
    assert set(evoctl.__all__) == PUBLIC
    for name in evoctl.__all__:
        assert hasattr(evoctl, name), name


def test_every_public_callable_is_documented():
    for name in evoctl.__all__:
        obj = getattr(evoctl, name)
        if callable(obj):
            assert inspect.getdoc(obj), f"{name} has no docstring"
