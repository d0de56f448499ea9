"""Control: the paper's discrete decoupled PID (eq. 6-8), its gains file, and its kernels.

:mod:`evoctl.control.pid` holds the live-loop controllers, :mod:`evoctl.control.gainsfile` the
PID gains JSON file, and :mod:`evoctl.control._kernels` the numba step kernel shared with batch
closed-loop simulation.

The genetic tuning of the gains (paper section 3.3): :mod:`evoctl.control.closed_loop` (the ITAE
fitness of eq. 9 on the linear model, reference scenario), :mod:`evoctl.control.tune`
(:func:`tune`, :class:`TuningLoop`), :mod:`evoctl.control.validate` (checks before gains go
live), :mod:`evoctl.control.lqr` (Quanser's FF+LQR+I baseline) and
:mod:`evoctl.control.experiment` (step experiments on the nonlinear plant).
"""

from evoctl.control.closed_loop import (
    REFERENCE_SCENARIO,
    ModelRun,
    ReferenceScenario,
    itae,
    simulate_closed_loop,
)
from evoctl.control.experiment import ExperimentRun, StepExperiment, run_step_experiment
from evoctl.control.gainsfile import gains_from_dict, gains_to_dict, read_gains, write_gains
from evoctl.control.lqr import LQRI, lqr_gain, quanser_lqri
from evoctl.control.pid import (
    PID,
    PITCH_LIMIT_V,
    YAW_LIMIT_V,
    DecoupledGains,
    DecoupledPID,
    DecoupledState,
    PIDGains,
    PIDState,
    gravity_ff_voltage,
    integral_state_for,
    validate_gains,
)
from evoctl.control.tune import DEFAULT_BOUNDS, FALLBACK_GAINS, TuneResult, TuningLoop, tune
from evoctl.control.validate import Validation, ValidationConfig, validate_candidate

__all__ = [
    "DEFAULT_BOUNDS",
    "FALLBACK_GAINS",
    "LQRI",
    "PID",
    "PITCH_LIMIT_V",
    "REFERENCE_SCENARIO",
    "YAW_LIMIT_V",
    "DecoupledGains",
    "DecoupledPID",
    "DecoupledState",
    "ExperimentRun",
    "ModelRun",
    "PIDGains",
    "PIDState",
    "ReferenceScenario",
    "StepExperiment",
    "TuneResult",
    "TuningLoop",
    "Validation",
    "ValidationConfig",
    "gains_from_dict",
    "gains_to_dict",
    "gravity_ff_voltage",
    "integral_state_for",
    "itae",
    "lqr_gain",
    "quanser_lqri",
    "read_gains",
    "run_step_experiment",
    "simulate_closed_loop",
    "tune",
    "validate_candidate",
    "validate_gains",
    "write_gains",
]
