import inspect

import evoctl.models as models


def test_public_names_are_pinned():
    assert sorted(models.__all__) == sorted(
        [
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
    )
    for name in models.__all__:
        assert hasattr(models, name), name


def test_every_public_argument_is_documented():
    for name in models.__all__:
        obj = getattr(models, name)
        if not inspect.isfunction(obj):
            continue
        doc = inspect.getdoc(obj) or ""
        assert "Parameters\n----------" in doc, name
        for param in inspect.signature(obj).parameters:
            assert f"{param} :" in doc, f"{name}({param}) is not documented"
