"""The linear model of the helicopter: structure, discretisation, responses, linearisation, files.

A model is a :class:`LinearModel` ``(k11, k12, k21, k22, a_p, a_y)``; a population of models is a
float64 array (P, 6) with the same columns, the form the numba kernels take.
"""

from evoctl.models.discretize import check_models, check_sample_time, discretize, discretize_batch
from evoctl.models.linear import (
    AUGMENTED_STATE_NAMES,
    INPUT_NAMES,
    STATE_NAMES,
    LinearModel,
    augmented,
    check_model,
    from_params,
    state_space,
    to_control,
)
from evoctl.models.linearize import linear_model_at, linearize, trim_inputs
from evoctl.models.modelfile import (
    ModelRecord,
    model_from_dict,
    model_to_dict,
    read_model,
    write_model,
)
from evoctl.models.response import frequency_response, step_response
from evoctl.models.structures import (
    STRUCTURES,
    Structure,
    genes_from_model,
    get_structure,
    models_from_genes,
)

__all__ = [
    "AUGMENTED_STATE_NAMES",
    "INPUT_NAMES",
    "STATE_NAMES",
    "STRUCTURES",
    "LinearModel",
    "ModelRecord",
    "Structure",
    "augmented",
    "check_model",
    "check_models",
    "check_sample_time",
    "discretize",
    "discretize_batch",
    "frequency_response",
    "from_params",
    "genes_from_model",
    "get_structure",
    "linear_model_at",
    "linearize",
    "model_from_dict",
    "model_to_dict",
    "models_from_genes",
    "read_model",
    "state_space",
    "step_response",
    "to_control",
    "trim_inputs",
    "write_model",
]
