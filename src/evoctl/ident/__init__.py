"""Identification: preprocessing of the data window, and the genetic fit of the linear model.

:mod:`evoctl.ident.preprocess` holds the paper's preprocessing (section 3.2, Figure 3): trim and
initial-condition removal and the Butterworth band-pass applied alike to inputs and outputs.
:mod:`evoctl.ident.criterion` holds eq. 5 (log det of the prediction-error covariance, with the
initial state and trim estimated), :mod:`evoctl.ident.identify` the genetic identification
offline (:func:`identify`) and on line (:class:`IdentificationLoop`), :mod:`evoctl.ident.fit` the
NRMSE fit and the empirical frequency response, :mod:`evoctl.ident.datagen` closed-loop
identification data from the simulator.
"""

from evoctl.ident.criterion import (
    BAD_CRITERION,
    NuisanceBasis,
    Window,
    WindowFactor,
    criterion_batch,
    criterion_fixed_batch,
    log_det_criterion,
    make_window,
    prediction_error,
    prepare_window,
    window_factor,
)
from evoctl.ident.datagen import IdentData, closed_loop_data
from evoctl.ident.fit import (
    FitPercent,
    FrequencyResponseEstimate,
    empirical_frequency_response,
    fit_percent,
    nrmse_fit,
)
from evoctl.ident.identify import (
    DEFAULT_BOUNDS,
    IdentificationLoop,
    IdentResult,
    IdentStep,
    identify,
    uniform_sample_time,
)
from evoctl.ident.preprocess import (
    BandPass,
    preprocess,
    remove_initial_condition,
    remove_trim,
)

__all__ = [
    "BAD_CRITERION",
    "DEFAULT_BOUNDS",
    "BandPass",
    "FitPercent",
    "FrequencyResponseEstimate",
    "IdentData",
    "IdentResult",
    "IdentStep",
    "IdentificationLoop",
    "NuisanceBasis",
    "Window",
    "WindowFactor",
    "closed_loop_data",
    "criterion_batch",
    "criterion_fixed_batch",
    "empirical_frequency_response",
    "fit_percent",
    "identify",
    "log_det_criterion",
    "make_window",
    "nrmse_fit",
    "prediction_error",
    "prepare_window",
    "preprocess",
    "remove_initial_condition",
    "remove_trim",
    "uniform_sample_time",
    "window_factor",
]
